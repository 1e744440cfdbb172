//! Running the simulated rig: one control period ([`Lab::step`]: controller, safety layer, plant,
//! ghost, history), playback against wall time ([`Lab::advance`]), reset, placing and pushing the
//! pendulum, and what the shells read to draw ([`Lab::snapshot`], [`Lab::history`]).

use super::*;

impl Lab {
    /// Play or pause. After a fault ([`fault`](Self::fault)) only a [`reset`](Self::reset) runs again:
    /// playing on would feed the plant the same non-finite commands at 0 V, silently.
    pub fn set_running(&mut self, running: bool) {
        self.running = running && self.fault.is_none();
        self.backlog_s = 0.0;
    }

    /// True while playing.
    pub fn is_running(&self) -> bool {
        self.running
    }

    /// Set the playback speed (clamped to 1/8× … 8×).
    pub fn set_speed(&mut self, speed: f64) {
        if speed.is_finite() {
            self.speed = speed.clamp(0.125, 8.0);
        }
    }

    /// Back to the initial state and time zero (setup and models kept).
    pub fn reset(&mut self) -> Result<(), LabError> {
        self.plant
            .reset(self.initial, self.setup.seed)
            .map_err(|e| setup_err(&format!("plant.{}", e.field), e.message))?;
        self.controller.reset();
        if self.fault.take().is_some() {
            // The fault stopped the run; a reset starts it again.
            self.running = true;
        }
        self.steps = 0;
        self.backlog_s = 0.0;
        self.history.clear();
        self.rebuild_ghost();
        self.refresh_last();
        Ok(())
    }

    /// Put the pendulum at `alpha` (rad, 0 upright), at rest, the active joint where it is; this also
    /// becomes the state [`reset`](Self::reset) returns to (dragging the pendulum in the view).
    pub fn place_pendulum(&mut self, alpha: f64) -> Result<(), LabError> {
        if !alpha.is_finite() {
            return Err(setup_err("alpha", format!("the pendulum angle must be a finite number, found {alpha}")).into());
        }
        let q_a = self.plant.state().q[0];
        let initial = State::new([q_a, alpha], [0.0, 0.0]);
        self.plant.set_state(initial).map_err(|e| setup_err(&format!("state.{}", e.field), e.message))?;
        self.initial = initial;
        self.controller.reset();
        self.history.clear();
        self.rebuild_ghost();
        self.refresh_last();
        Ok(())
    }

    /// Give the pendulum a push: add `d_alpha_dot` (rad/s) to its velocity.
    pub fn push(&mut self, d_alpha_dot: f64) -> Result<(), LabError> {
        if !d_alpha_dot.is_finite() {
            return Err(setup_err("push", format!("the push must be a finite speed, found {d_alpha_dot}")).into());
        }
        let state_err = |e: ConfigError| LabError::from(setup_err(&format!("state.{}", e.field), e.message));
        let mut s = *self.plant.state();
        s.dq[1] += d_alpha_dot.clamp(-50.0, 50.0);
        self.plant.set_state(s).map_err(state_err)?;
        if let Some(g) = &mut self.ghost {
            let mut gs = *g.plant.state();
            gs.dq[1] += d_alpha_dot.clamp(-50.0, 50.0);
            g.plant.set_state(gs).map_err(state_err)?;
        }
        Ok(())
    }

    /// Simulate one control period: controller (model in use), safety layer, plant; ghost likewise.
    pub fn step(&mut self) {
        let learned = &self.learned[system_index(self.setup.system)];
        let model = model_of(self.setup.model, &self.nominal, learned).unwrap_or(&self.nominal);
        if !self.plant.state().is_finite() {
            // The plant itself left the finite numbers (an extreme plant parameter): said as such, not
            // blamed on the model that then sees the state.
            if self.fault.is_none() {
                self.fault = Some(
                    "the simulated plant's state is no longer finite (an extreme plant parameter?): stopped (reset to run again)"
                        .into(),
                );
            }
            self.running = false;
            return;
        }
        let cmd = self.controller.command(model, &self.plant.feedback_state());
        if cmd.safety == SafetyAction::NonFinite && self.fault.is_none() {
            // The model in use gave no finite command (its terms overflowed at this state): stop the
            // run visibly instead of coasting at 0 V.
            let s = self.plant.state();
            self.fault = Some(format!(
                "the {} gave a non-finite command at q = [{:.2}, {:.2}], q̇ = [{:.2}, {:.2}]: stopped with 0 V (reset to run again)",
                self.setup.model.display_name(),
                s.q[0],
                s.q[1],
                s.dq[0],
                s.dq[1]
            ));
            self.running = false;
        }
        let sample = self.plant.step(cmd.voltage_v);
        self.last = Last {
            voltage_v: sample.applied_v,
            mode: cmd.control.mode,
            safety: Some(cmd.safety),
            pendulum_energy_j: cmd.control.pendulum_energy_j,
            target_energy_j: cmd.control.target_energy_j,
        };
        let mut ghost_failed = None;
        let ghost_alpha = if let Some(g) = &mut self.ghost {
            let gm = model_of(g.kind, &self.nominal, learned).unwrap_or(&self.nominal);
            let gc = g.controller.command(gm, &g.plant.feedback_state());
            if gc.safety == SafetyAction::NonFinite {
                ghost_failed = Some(g.kind);
            }
            let gs = g.plant.step(gc.voltage_v);
            Some([math::wrap_angle(gs.state.q[1]), gs.state.dq[1]])
        } else {
            None
        };
        if let Some(kind) = ghost_failed {
            // The ghost's model gave no finite command: the ghost goes, said once (the main run is
            // not the ghost's business).
            self.ghost = None;
            self.setup.ghost = None;
            self.notice =
                Some(format!("the ghost's {} gave a non-finite command: the ghost was removed", kind.display_name()));
        }
        if self.history.due() {
            record(&mut self.history, model, &sample, &self.setup.gains, cmd.mode_code(), ghost_alpha);
        }
        self.steps += 1;
    }

    /// Advance by `wall_dt_s` of wall time at the current speed; returns the periods simulated.
    pub fn advance(&mut self, wall_dt_s: f64) -> u32 {
        if !(self.running && wall_dt_s.is_finite() && wall_dt_s > 0.0) {
            return 0;
        }
        self.backlog_s += wall_dt_s * self.speed;
        let mut n = 0;
        while self.backlog_s >= CONTROL_PERIOD_S && n < Self::MAX_STEPS_PER_ADVANCE && self.running {
            self.step();
            self.backlog_s -= CONTROL_PERIOD_S;
            n += 1;
        }
        if n == Self::MAX_STEPS_PER_ADVANCE {
            self.backlog_s = 0.0;
        }
        n
    }

    pub(super) fn refresh_last(&mut self) {
        let learned = &self.learned[system_index(self.setup.system)];
        let model = model_of(self.setup.model, &self.nominal, learned).unwrap_or(&self.nominal);
        let s = *self.plant.state();
        self.last = Last {
            voltage_v: 0.0,
            mode: ControlMode::SwingUp,
            safety: None,
            pendulum_energy_j: swingup::pendulum_energy(model, &s),
            target_energy_j: swingup::desired_energy(model, &self.setup.gains.swing_up),
        };
    }

    /// A message for the user the lab raised on its own since the last call (e.g. a ghost it removed).
    pub fn take_notice(&mut self) -> Option<String> {
        self.notice.take()
    }

    /// Why the run stopped on its own (a model or the plant turned non-finite), if it did (cleared by
    /// [`reset`](Self::reset)).
    pub fn fault(&self) -> Option<&str> {
        self.fault.as_deref()
    }

    /// The plant's true state.
    pub fn state(&self) -> &State<2> {
        self.plant.state()
    }

    /// The simulated rig.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The model the controller uses.
    pub fn model(&self) -> &dyn LagrangianModel<2> {
        model_of(self.setup.model, &self.nominal, &self.learned[system_index(self.setup.system)])
            .unwrap_or(&self.nominal)
    }

    /// What to draw.
    pub fn snapshot(&self) -> Snapshot {
        let s = self.plant.state();
        let truth = self.plant.config().model;
        Snapshot {
            system: self.setup.system,
            t_s: self.plant.time_s(),
            running: self.running,
            speed: self.speed,
            q: s.q,
            dq: s.dq,
            ghost_q: self.ghost.as_ref().map(|g| g.plant.state().q),
            model: self.setup.model,
            ghost_model: self.ghost.as_ref().map(|g| g.kind),
            mode: self.last.mode,
            safety_intervened: matches!(self.last.safety, Some(a) if a != SafetyAction::Pass),
            voltage_v: self.last.voltage_v,
            pendulum_energy_j: self.last.pendulum_energy_j,
            target_energy_j: self.last.target_energy_j,
            faulted: self.fault.is_some(),
            true_pendulum_energy_j: swingup::pendulum_energy(&truth, s),
            true_target_energy_j: truth.upright_energy_j(),
            energy_gain: self.setup.gains.swing_up.energy_gain,
            steps: self.steps,
        }
    }

    /// The plot histories.
    pub fn history(&self) -> &Histories {
        &self.history
    }

    /// The `E*` orbit of the model in use in `(α, α̇)`, `n` points per half (upper half, a NaN break,
    /// lower half), the active joint at its set point.
    pub fn target_orbit(&self, n: usize) -> Vec<[f64; 2]> {
        let model = self.model();
        let e = swingup::desired_energy(model, &self.setup.gains.swing_up);
        let pi = core::f64::consts::PI;
        let upper = swingup::energy_orbit(model, e, self.setup.gains.swing_up.active_target, -pi, pi, n);
        let mut out = upper.clone();
        out.push([f64::NAN, f64::NAN]);
        out.extend(upper.iter().map(|p| [p[0], -p[1]]));
        out
    }
}

/// Append one history record for `sample` (the plant's truth at the start of the period) and the
/// model in use's view of the same motion.
fn record(
    h: &mut Histories,
    model: &dyn LagrangianModel<2>,
    sample: &PlantSample,
    gains: &ControlGains,
    mode_code: f64,
    ghost_alpha: Option<[f64; 2]>,
) {
    let s = &sample.state;
    let terms = StateTerms::evaluate(model, &s.q, &s.dq);
    let d = terms.decompose(&sample.ddq);
    let f = &sample.forces;
    h.t_s.push(sample.t_s);
    for j in 0..2 {
        h.truth[j].push([f.motor[j], f.inertial[j], f.coriolis[j], f.gravity[j], f.friction[j]]);
        h.model[j].push([d.motor[j], d.inertial[j], d.coriolis[j], d.gravity[j], d.friction[j]]);
    }
    h.energy_true.push([
        sample.kinetic_energy_j,
        sample.potential_energy_j,
        sample.kinetic_energy_j + sample.potential_energy_j,
    ]);
    h.energy_model.push([
        terms.kinetic_energy(),
        terms.potential_energy(),
        swingup::pendulum_energy(model, s),
        swingup::desired_energy(model, &gains.swing_up),
    ]);
    h.voltage.push(sample.applied_v);
    h.mode.push(mode_code);
    h.orbit.push([math::wrap_angle(s.q[1]), s.dq[1]]);
    if let Some(g) = ghost_alpha {
        h.ghost_orbit.push(g);
    }
}
