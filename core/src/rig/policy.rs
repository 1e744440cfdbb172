//! What drives the rig once it is calibrated.
//!
//! * **swingup** — the lab's swing-up and balance through [`SafeController`] (controller + safety
//!   layer) with the model in use. It starts with a short **kick** of the active joint (an
//!   acceleration pulse `+a_k` then `−a_k`, 50 ms each on the QUBE, 100 ms on the IP02, through the same
//!   safety layer): the energy law pumps with `sign(α̇ cos α)`, which is 0 for a pendulum hanging exactly
//!   at rest, so without a kick a well-calibrated rig would never start.
//! * **excite** — exploration for training data: the lab's one exploration policy,
//!   [`ExplorationPolicy`] (module [`crate::control::explore`]), the same that `lab-native collect`
//!   and the page record simulated data with — the swing-up law with balance off, the desired energy
//!   stepping through the levels of [`ExplorationSettings`] (0.3 … 1.2 `E*`, 4 s each on the QUBE,
//!   8 s on the IP02, in a seeded random order) and white noise (0.3 V) on every command, all through
//!   the safety layer (clamp, soft walls). Its randomness is seeded (`--seed`). The law's own P-D keeps
//!   the active joint near its centre; the noise needs no kick to start the swing.

use crate::control::explore::{ExplorationPolicy, ExplorationSettings};
use crate::control::safety::SafetyAction;
use crate::control::swingup;
use crate::control::{ControlGains, ControlMode, SafeController};
use crate::dataset::columns;
use crate::model::{LagrangianModel, State};
use crate::sim::plant::ConfigError;
use crate::systems::{MotorModel, System};
use alloc::boxed::Box;
use alloc::string::String;

/// Which policy runs after calibration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyKind {
    /// Swing-up and balance.
    SwingUp,
    /// Exploration for training data ([`ExplorationPolicy`]).
    Excite,
}

impl PolicyKind {
    /// Identifier on the command line and in files.
    pub fn id(self) -> &'static str {
        match self {
            Self::SwingUp => "swingup",
            Self::Excite => "excite",
        }
    }
}

/// `--policy swingup|excite`.
pub fn parse_policy(s: &str) -> Result<PolicyKind, String> {
    match s {
        "swingup" => Ok(PolicyKind::SwingUp),
        "excite" => Ok(PolicyKind::Excite),
        _ => Err(alloc::format!("unknown policy `{s}` (expected swingup or excite)")),
    }
}

/// What a policy decided at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyOutput {
    /// Voltage after the safety layer (V).
    pub voltage_v: f64,
    /// The data set's `mode` code (0 open loop / kick, 1 swing-up or excite, 2 balance, 3 stopped).
    pub mode_code: f64,
    /// Short mode name for the status line.
    pub mode: &'static str,
    /// The controller's balance mode is on.
    pub balancing: bool,
    /// Pendulum energy from the model in use (J).
    pub energy_j: f64,
    /// The energy the law regulates to (J).
    pub target_energy_j: f64,
    /// The safety layer found the command or the state non-finite (the voltage is then 0).
    pub non_finite: bool,
}

/// The kick that starts the swing-up (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kick {
    /// Acceleration of each half (rad/s² or m/s²).
    pub acceleration: f64,
    /// Duration of each half (s).
    pub half_s: f64,
}

impl Kick {
    /// QUBE 20 rad/s² for 2 × 50 ms (the arm moves ≈ 0.05 rad); IP02 1 m/s² for 2 × 100 ms (≈ 1 cm).
    pub fn for_system(system: System) -> Self {
        match system {
            System::Furuta => Self { acceleration: 20.0, half_s: 0.05 },
            System::Cartpole => Self { acceleration: 1.0, half_s: 0.1 },
        }
    }
    /// The kick's acceleration at `t_s` since the start, None when it is over.
    pub fn at(&self, t_s: f64) -> Option<f64> {
        if t_s < self.half_s {
            Some(self.acceleration)
        } else if t_s < 2.0 * self.half_s {
            Some(-self.acceleration)
        } else {
            None
        }
    }
}

/// The voltage that gives the active joint acceleration `accel` according to `model` (collocated
/// linearisation with friction compensation, as the swing-up converts its commands).
pub fn voltage_for_acceleration(
    model: &dyn LagrangianModel<2>,
    motor: &MotorModel,
    state: &State<2>,
    accel: f64,
) -> f64 {
    let force = swingup::force_for_acceleration(model, state, accel, true);
    motor.voltage_for_force(force, state.dq[0])
}

/// A running policy.
#[derive(Clone, Debug)]
pub enum Policy {
    /// Swing-up and balance.
    SwingUp(Box<SwingUp>),
    /// Exploration.
    Excite(Box<ExplorationPolicy>),
}

/// The swing-up policy's state.
#[derive(Clone, Debug)]
pub struct SwingUp {
    controller: SafeController,
    kick: Kick,
    motor: MotorModel,
}

impl Policy {
    /// The policy `kind` for `system` with `gains` (safety limits included) and actuator `motor`,
    /// stepped every `period_s`; `exploration` configures the excite policy. Fails, naming the field,
    /// on settings the exploration policy cannot use.
    pub fn new(
        kind: PolicyKind,
        system: System,
        gains: ControlGains,
        motor: MotorModel,
        exploration: &ExplorationSettings,
        period_s: f64,
    ) -> Result<Self, ConfigError> {
        Ok(match kind {
            PolicyKind::SwingUp => Self::SwingUp(Box::new(SwingUp {
                controller: SafeController::new(motor, gains),
                kick: Kick::for_system(system),
                motor,
            })),
            PolicyKind::Excite => {
                Self::Excite(Box::new(ExplorationPolicy::new(exploration.clone(), motor, gains, period_s)?))
            }
        })
    }

    /// Change the controller's gains live (the run's mode kept): `gains` as given to [`Policy::new`],
    /// their safety limits included.
    pub fn set_gains(&mut self, gains: ControlGains) {
        match self {
            Self::SwingUp(p) => p.controller.set_gains(gains),
            Self::Excite(x) => x.set_gains(gains),
        }
    }

    /// One period at `t_s` since the policy started, on the calibrated `state`.
    pub fn step(&mut self, model: &dyn LagrangianModel<2>, state: &State<2>, t_s: f64) -> PolicyOutput {
        match self {
            Self::SwingUp(p) => {
                let SwingUp { controller, kick, motor } = p.as_mut();
                if let Some(a) = kick.at(t_s) {
                    let v = voltage_for_acceleration(model, motor, state, a);
                    let out = controller.safety().filter(state, v);
                    let e = swingup::pendulum_energy(model, state);
                    let target = swingup::target_energy(model, controller.controller().gains().swing_up.active_target);
                    return PolicyOutput {
                        voltage_v: out.voltage_v,
                        mode_code: columns::MODE_OPEN_LOOP,
                        mode: "kick",
                        balancing: false,
                        energy_j: e,
                        target_energy_j: target,
                        non_finite: out.action == SafetyAction::NonFinite,
                    };
                }
                let cmd = controller.command(model, state);
                let balancing = cmd.control.mode == ControlMode::Balance;
                PolicyOutput {
                    voltage_v: cmd.voltage_v,
                    mode_code: cmd.mode_code(),
                    mode: if balancing { "balance" } else { "swing-up" },
                    balancing,
                    energy_j: cmd.control.pendulum_energy_j,
                    target_energy_j: cmd.control.target_energy_j,
                    non_finite: cmd.safety == SafetyAction::NonFinite,
                }
            }
            Self::Excite(x) => {
                let s = x.step(model, state, t_s);
                PolicyOutput {
                    voltage_v: s.voltage_v,
                    mode_code: s.mode_code,
                    mode: "excite",
                    balancing: false,
                    energy_j: s.command.control.pendulum_energy_j,
                    target_energy_j: s.command.control.target_energy_j,
                    non_finite: s.non_finite,
                }
            }
        }
    }
}
