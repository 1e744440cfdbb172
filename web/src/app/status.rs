//! The state mirrored on the page: `<body data-*>` for the tests every frame; the HUD, the readouts,
//! the status line and the play button on the frames that draw the view.

use super::{now_ms, App};
use crate::dom::{set_data, set_text};
use lab_core::control::ControlMode;
use lab_core::lab::Snapshot;
use lab_core::systems::System;

impl App {
    /// Mirror the session's snapshot on the page (`work_ms`: this frame's work so far; the visible
    /// readouts only if `readouts_due`).
    pub(super) fn publish(&mut self, work_ms: f64, readouts_due: bool) {
        let s = self.lab.snapshot();
        set_data("ready", "1");
        if self.renderer.frames() == 1 {
            set_data("firstFrameMs", &format!("{:.1}", now_ms()));
        }
        set_data("frames", &self.renderer.frames().to_string());
        set_data("t", &format!("{:.3}", s.t_s));
        set_data("active", &format!("{:.5}", s.q[0]));
        set_data("theta", &format!("{:.5}", s.q[0]));
        set_data("alpha", &format!("{:.5}", s.q[1]));
        set_data("energy", &format!("{:.6}", s.pendulum_energy_j));
        set_data("trueEnergy", &format!("{:.6}", s.true_pendulum_energy_j));
        set_data("targetEnergy", &format!("{:.6}", s.target_energy_j));
        set_data("ke", &format!("{}", s.energy_gain));
        set_data("mode", if s.faulted { "stopped" } else { s.mode.id() });
        if s.faulted && !self.fault_shown {
            // Once per fault: the banner-like notice says what and how to go on.
            self.fault_shown = true;
            let msg = self.lab.fault().unwrap_or("the run stopped on a fault").to_string();
            set_data("fault", &msg);
            self.notify(&msg);
        } else if !s.faulted {
            self.fault_shown = false;
        }
        if let Some(msg) = self.lab.take_notice() {
            // The lab acted on its own (it removed a failing ghost): say so, and show the setup it has.
            self.notify(&msg);
            self.setup_changed();
        }
        set_data("model", s.model.id());
        set_data("running", if s.running { "1" } else { "0" });
        set_data("frameMs", &format!("{:.2}", self.frame_ms));
        set_data("workMs", &format!("{work_ms:.2}"));
        // The visible readouts follow the view's cadence (`?draw-every`; every frame by default): each
        // changed text is a layout, paint and composite, which under software rendering cost the
        // tests' browser as much as the view itself.
        if readouts_due {
            self.show_readouts(&s);
        }
        if self.lab.dataset().map(|d| d.len()) != self.dataset_len_shown && self.lab.recording_progress().is_none() {
            self.dataset_changed(false);
        }
    }

    /// The HUD, the readouts, the status line and the play button, from `s`.
    fn show_readouts(&self, s: &Snapshot) {
        let mode_text = match s.mode {
            _ if s.faulted => "stopped",
            ControlMode::SwingUp => "swing-up",
            ControlMode::Balance => "balance",
        };
        set_text(&self.el.hud_mode, mode_text);
        let _ = self.el.hud_mode.set_attribute("class", &format!("badge {}", mode_text.replace('-', "")));
        set_text(
            &self.el.hud_energy,
            &format!(
                "E_p {:.1} / E* {:.1} mJ ({})",
                1e3 * s.pendulum_energy_j,
                1e3 * s.target_energy_j,
                s.model.display_name()
            ),
        );
        let unit = if s.system == System::Cartpole { "m" } else { "rad" };
        let r = &self.el.readouts;
        set_text(&r[0], &format!("{:.2} s", s.t_s));
        set_text(&r[1], &format!("{:+.1}°", lab_core::math::wrap_angle(s.q[1]).to_degrees()));
        set_text(&r[2], &format!("{:+.3} {unit}", s.q[0]));
        set_text(&r[3], &format!("{:.1} / {:.1} mJ", 1e3 * s.pendulum_energy_j, 1e3 * s.target_energy_j));
        set_text(&r[4], &format!("{:+.2} V{}", s.voltage_v, if s.safety_intervened { " (safety)" } else { "" }));
        set_text(&r[5], self.renderer.backend());
        set_text(&r[6], &format!("{:.1} ms ({:.0} fps)", self.frame_ms, 1000.0 / self.frame_ms.max(1.0)));
        set_text(
            &self.el.status,
            &format!(
                "{} · {} plant · {} · {:.1} s{}",
                s.system.display_name(),
                self.lab.setup().plant.mode.id(),
                self.renderer.backend(),
                s.t_s,
                if s.running { String::new() } else { " · paused".into() }
            ),
        );
        let play = if s.running { "Pause" } else { "Play" };
        set_text(&self.el.play, play);
        let _ = self.el.play.set_attribute("aria-pressed", if s.running { "true" } else { "false" });
    }
}
