//! The safety layer every command passes, whatever the controller or its model says.
//!
//! [`SafetyLayer::filter`] maps a voltage command and the state the controller acted on to the voltage
//! the amplifier gets:
//!
//! 1. a NaN or infinite command, or a state with a NaN or infinite component ⇒ **0 V**
//!    ([`SafetyAction::NonFinite`]);
//! 2. the command is clamped to ±[`voltage_limit_v`](SafetyConfig::voltage_limit_v)
//!    ([`SafetyAction::Clamped`]);
//! 3. beyond the soft wall of the active joint (`|q_a| > soft_limit`: the QUBE arm's ±1.5 rad, the IP02
//!    cart's ±0.35 m, inside the hard stop / track end) no command may drive the joint further out:
//!    the outward part of the command is dropped and the joint is pushed back with
//!    `k_w (|q_a| − soft) + d_w max(0, outward speed)` volts (clamped), or with the command if it
//!    pushes back harder ([`SafetyAction::Wall`]).
//!
//! Invariants (property-tested in `core/tests/control/control_prop.rs` with arbitrary states, commands and
//! adversarial models): the output is finite and within ±limit; it is exactly 0 for a non-finite
//! command or state; beyond the soft wall it never has the sign of `q_a`; inside the walls a finite
//! command is only clamped.

use crate::math;
use crate::model::State;
use crate::systems::{AnalyticModel, ParamError, System};
use serde::{Deserialize, Serialize};

/// Limits and wall gains of the safety layer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Voltage clamp (V); at most the amplifier's saturation.
    pub voltage_limit_v: f64,
    /// Soft wall of the active joint: `|q_a| ≤` this (rad or m).
    pub soft_limit: f64,
    /// Push-back gain per unit of penetration beyond the soft wall (V/rad or V/m).
    pub wall_stiffness_v: f64,
    /// Push-back gain per unit of outward speed beyond the soft wall (V·s/rad or V·s/m).
    pub wall_damping_v: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self::for_system(System::Furuta)
    }
}

impl SafetyConfig {
    /// The lab's defaults: the amplifier's 10 V, the soft walls of the default plants, and wall gains
    /// that stop the joint well inside the hard stop (QUBE: 20 V/rad, 2 V·s/rad — full reverse voltage
    /// stops a 10 rad/s arm in ≈ 0.2 rad of the 0.8 rad to the stop; IP02: 200 V/m, 20 V·s/m — a
    /// 1 m/s cart stops in ≈ 2 cm of the 5.7 cm to the track end).
    pub fn for_system(system: System) -> Self {
        Self::for_model(&AnalyticModel::default_for(system))
    }
    /// The defaults for a plant with these parameters (its voltage limit and soft wall).
    pub fn for_model(model: &AnalyticModel) -> Self {
        let (k, d) = match model.system() {
            System::Furuta => (20.0, 2.0),
            System::Cartpole => (200.0, 20.0),
        };
        Self {
            voltage_limit_v: model.motor().voltage_limit_v,
            soft_limit: model.active_limits().soft,
            wall_stiffness_v: k,
            wall_damping_v: d,
        }
    }
    /// Range check; the error names the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        crate::systems::check_positive("voltage_limit_v", self.voltage_limit_v, true)?;
        crate::systems::check_positive("soft_limit", self.soft_limit, false)?;
        crate::systems::check_positive("wall_stiffness_v", self.wall_stiffness_v, true)?;
        crate::systems::check_positive("wall_damping_v", self.wall_damping_v, true)
    }
}

/// What the safety layer did to a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SafetyAction {
    /// The command passed unchanged.
    Pass,
    /// The command was clamped to the voltage limit.
    Clamped,
    /// Beyond the soft wall: the outward command was dropped and/or replaced by the push-back.
    Wall,
    /// The command or the state was not finite: 0 V.
    NonFinite,
}

/// The voltage the amplifier gets and what the safety layer did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafetyOutput {
    /// Voltage to apply (V): finite, within ±limit.
    pub voltage_v: f64,
    /// What happened.
    pub action: SafetyAction,
}

/// The safety layer (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafetyLayer {
    config: SafetyConfig,
}

impl SafetyLayer {
    /// A safety layer with these limits. Limits that are not finite or negative make every command 0 V
    /// (a misconfigured safety layer fails safe); use [`SafetyConfig::validate`] to report them.
    pub const fn new(config: SafetyConfig) -> Self {
        Self { config }
    }
    /// The defaults for a plant ([`SafetyConfig::for_model`]).
    pub fn for_model(model: &AnalyticModel) -> Self {
        Self::new(SafetyConfig::for_model(model))
    }
    /// The limits in use.
    pub fn config(&self) -> &SafetyConfig {
        &self.config
    }

    /// The voltage to apply for `command_v` at `state` (module docs).
    pub fn filter(&self, state: &State<2>, command_v: f64) -> SafetyOutput {
        let c = &self.config;
        let usable = |x: f64| x.is_finite() && x >= 0.0;
        let config_ok =
            usable(c.voltage_limit_v) && usable(c.soft_limit) && usable(c.wall_stiffness_v) && usable(c.wall_damping_v);
        if !command_v.is_finite() || !state.is_finite() || !config_ok {
            return SafetyOutput { voltage_v: 0.0, action: SafetyAction::NonFinite };
        }
        let lim = c.voltage_limit_v;
        let mut v = command_v.clamp(-lim, lim);
        let mut action = if v == command_v { SafetyAction::Pass } else { SafetyAction::Clamped };
        let x = state.q[0];
        let depth = x.abs() - c.soft_limit;
        if depth > 0.0 {
            let out = math::sign(x);
            let outward_speed = (state.dq[0] * out).max(0.0);
            let push = (c.wall_stiffness_v * depth + c.wall_damping_v * outward_speed).clamp(0.0, lim);
            let inward = (-v * out).max(push);
            let walled = -out * inward;
            if walled != v {
                action = SafetyAction::Wall;
            }
            v = walled;
        }
        // Belt and braces: never hand the amplifier anything but a finite in-range number.
        if !v.is_finite() {
            return SafetyOutput { voltage_v: 0.0, action: SafetyAction::NonFinite };
        }
        SafetyOutput { voltage_v: v.clamp(-lim, lim), action }
    }
}
