//! The lab's one exploration policy: what drives a system while it records training data, on the
//! simulated rigs (`lab-native collect`, the page's recording, Table I — through
//! [`crate::collect::Explorer`]) and on the real rig (`lab-native record --policy excite` —
//! through [`crate::rig::policy::Policy`]).
//!
//! ## The policy
//!
//! The paper (§5.A) explores with "a smooth exploration policy, i.e. the energy controller using the
//! analytic model". The policy is the lab's swing-up law ([`SafeController`]: [`SwingUpBalance`](super::SwingUpBalance) and
//! the safety layer) with **balance disabled** (the capture region's angles set to 0), so the data
//! cover the orbits from hanging to upright and over the top rather than a pendulum standing still:
//!
//! * the desired energy steps through [`ExplorationSettings::energy_levels`] (fractions of `E*`),
//!   `level_duration_s` each, visited in a **seeded random order** (a fresh shuffle after every pass
//!   through the levels);
//! * white noise of standard deviation `voltage_noise_v` is added to every command after the
//!   controller's safety layer (the paper adds noise to the torques), so the active joint is excited at
//!   every frequency, not only the pendulum's. Whoever hands the voltage to an amplifier passes it
//!   through a safety layer once more: the rig's session does so for every policy
//!   ([`crate::rig::session`]), so on the rig the noisy command obeys the clamp and the soft walls too;
//!   the simulated plant clamps at the amplifier's saturation, as before.
//!
//! The policy is stepped once per control period with the model, the state the controller acts on
//! and the time since the policy started, `t_s`; the level schedule counts periods
//! (`round(t_s / period_s)`), so lost periods on a rig do not shift it and a simulated run is
//! reproducible to the bit. The randomness (level order, noise) is one [`Rng`] stream of the seed
//! ([`EXPLORE_STREAM`]).
//!
//! ## Why this design (and not the rig's former `excite`)
//!
//! Until issue 14 the rig had a second exploration policy: energy targets `r E*` with `r ~ U(0.1,
//! 0.9)` redrawn every `U(1.5, 3)` s plus band-limited random arm acceleration. Both are now this one.
//! The simulated explorer's design was kept because every learning result of the lab (Table I, the
//! DeLaN and SysID threshold tests, the page's Learn button, the documented reproduction and
//! benchmarks) was established on its data — which this type reproduces bit for bit — and because it
//! reaches `E*` and beyond (levels up to 1.2 `E*`), which the energy model needs to see the upright,
//! whereas the rig's targets stopped at 0.9 `E*`.

use super::safety::SafetyAction;
use super::{ControlGains, SafeCommand, SafeController};
use crate::dataset::columns;
use crate::math;
use crate::model::{LagrangianModel, State};
use crate::rng::Rng;
use crate::sim::plant::ConfigError;
use crate::systems::{MotorModel, System};
use alloc::string::String;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// Random-stream id of the exploration noise and level order.
pub const EXPLORE_STREAM: u64 = 0x6578_706c_6f72; // ASCII "explor"

/// Most energy levels one [`ExplorationPolicy::step`] catches up after a jump in time (a bound on the
/// work per period; a run only ever advances one level at a time).
pub const MAX_LEVEL_CATCH_UP: u64 = 4096;

/// The exploration policy's settings (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorationSettings {
    /// Seed of the command noise and the level order.
    pub seed: u64,
    /// Desired energies as fractions of `E*`.
    pub energy_levels: Vec<f64>,
    /// Time spent at each level (s).
    pub level_duration_s: f64,
    /// Standard deviation of the white noise added to each command (V).
    pub voltage_noise_v: f64,
}

impl Default for ExplorationSettings {
    fn default() -> Self {
        Self::for_system(System::Furuta)
    }
}

impl ExplorationSettings {
    /// The lab's settings: levels 0.3, 0.55, 0.8, 0.95, 1.05 and 1.2 `E*`, 4 s each on the Furuta
    /// pendulum and 8 s on the Cartpole (its slower pendulum), 0.3 V of noise, seed 0.
    pub fn for_system(system: System) -> Self {
        let level_duration_s = match system {
            System::Furuta => 4.0,
            System::Cartpole => 8.0,
        };
        Self {
            seed: 0,
            energy_levels: alloc::vec![0.3, 0.55, 0.8, 0.95, 1.05, 1.2],
            level_duration_s,
            voltage_noise_v: 0.3,
        }
    }

    /// Check the numbers; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &str, message: String| Err(ConfigError { field: field.into(), message });
        if !(self.level_duration_s.is_finite() && self.level_duration_s > 0.0) {
            return bad("level_duration_s", alloc::format!("must be > 0 s, got {}", self.level_duration_s));
        }
        if !(self.voltage_noise_v.is_finite() && self.voltage_noise_v >= 0.0) {
            return bad("voltage_noise_v", alloc::format!("must be ≥ 0 V, got {}", self.voltage_noise_v));
        }
        if self.energy_levels.is_empty() || self.energy_levels.iter().any(|e| !(e.is_finite() && *e > 0.0 && *e < 3.0))
        {
            return bad("energy_levels", "needs at least one fraction of E* in (0, 3)".into());
        }
        Ok(())
    }
}

/// What the policy decided in one period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExplorationStep {
    /// The voltage to apply (V): the controller's command (through its safety layer) plus the noise;
    /// 0 when the controller's safety layer found a non-finite number.
    pub voltage_v: f64,
    /// The controller's command before the noise (its energies, its mode, what its safety layer did).
    pub command: SafeCommand,
    /// The data set's `mode` code: swing-up (1), or stopped (3) when the safety layer found a
    /// non-finite number.
    pub mode_code: f64,
    /// The desired energy in force, as a fraction of `E*`.
    pub energy_level: f64,
    /// The controller's safety layer found the command or the state non-finite (the voltage is then 0).
    pub non_finite: bool,
}

/// The exploration policy (module docs).
#[derive(Clone, Debug)]
pub struct ExplorationPolicy {
    controller: SafeController,
    gains: ControlGains,
    settings: ExplorationSettings,
    rng: Rng,
    order: Vec<usize>,
    level: u64,
    periods_per_level: u64,
    period_s: f64,
}

impl ExplorationPolicy {
    /// The policy with `settings` for the actuator `motor`, the controller's `gains` (their safety
    /// limits and feedback compensation are used; balance is switched off and the energy scale set by
    /// the levels), stepped every `period_s`.
    pub fn new(
        settings: ExplorationSettings,
        motor: MotorModel,
        gains: ControlGains,
        period_s: f64,
    ) -> Result<Self, ConfigError> {
        settings.validate()?;
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(ConfigError {
                field: "period_s".into(),
                message: alloc::format!("must be > 0 s, got {period_s}"),
            });
        }
        let mut gains = gains;
        // Balance never engages: the policy only regulates energy.
        gains.capture.enter_angle_rad = 0.0;
        gains.capture.exit_angle_rad = 0.0;
        let mut rng = Rng::stream(settings.seed, EXPLORE_STREAM);
        let mut order: Vec<usize> = (0..settings.energy_levels.len()).collect();
        rng.shuffle(&mut order);
        let periods_per_level = math::round(settings.level_duration_s / period_s).max(1.0) as u64;
        Ok(Self {
            controller: SafeController::new(motor, gains),
            gains,
            settings,
            rng,
            order,
            level: 0,
            periods_per_level,
            period_s,
        })
    }

    /// Change the controller's gains live (as [`ExplorationPolicy::new`] takes them: balance stays
    /// off, the energy scale stays the levels').
    pub fn set_gains(&mut self, gains: ControlGains) {
        let mut gains = gains;
        gains.capture.enter_angle_rad = 0.0;
        gains.capture.exit_angle_rad = 0.0;
        self.gains = gains;
        self.controller.set_gains(gains);
    }

    /// The settings.
    pub fn settings(&self) -> &ExplorationSettings {
        &self.settings
    }

    /// The current desired energy as a fraction of `E*`.
    pub fn energy_level(&self) -> f64 {
        let n = self.order.len() as u64;
        self.settings.energy_levels[self.order[(self.level % n) as usize]]
    }

    /// One period at `t_s` since the policy started, on the state the controller acts on, with the
    /// model `model` (the analytic model when exploring for learning, as in the paper).
    pub fn step(&mut self, model: &dyn LagrangianModel<2>, state: &State<2>, t_s: f64) -> ExplorationStep {
        // `as` saturates: a negative or NaN time is period 0.
        let period = math::round(t_s / self.period_s) as u64;
        let target = period / self.periods_per_level;
        let n = self.order.len() as u64;
        let mut catch_up = 0;
        while self.level < target && catch_up < MAX_LEVEL_CATCH_UP {
            self.level += 1;
            catch_up += 1;
            if self.level % n == 0 {
                self.rng.shuffle(&mut self.order);
            }
        }
        let mut gains = self.gains;
        gains.swing_up.energy_scale = self.energy_level();
        self.controller.set_gains(gains);
        let command = self.controller.command(model, state);
        let noisy = command.voltage_v + self.settings.voltage_noise_v * self.rng.normal();
        let non_finite = command.safety == SafetyAction::NonFinite || !noisy.is_finite();
        ExplorationStep {
            voltage_v: if non_finite { 0.0 } else { noisy },
            command,
            mode_code: if non_finite { columns::MODE_STOPPED } else { command.mode_code() },
            energy_level: gains.swing_up.energy_scale,
            non_finite,
        }
    }
}
