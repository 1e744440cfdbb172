//! Swing-up and balance combined: the mode switch with hysteresis, the gains of one system, and the
//! safety layer in front of the amplifier.
//!
//! [`SwingUpBalance`] runs the energy swing-up ([`swingup`]) until the pendulum enters
//! the [`CaptureRegion`] and then the linear balance law ([`balance`]); it falls back
//! to swing-up when the pendulum leaves the (wider) exit region. It takes the model in use as
//! `&dyn LagrangianModel<2>` at every call, so the analytic, SysID and DeLaN models plug in unchanged
//! (and can be swapped live); it knows the system's motor, never the model's kind. [`SafeController`]
//! puts the [`SafetyLayer`] behind it: the only voltage it returns is the filtered one.

use super::balance::{self, BalanceGains};
use super::safety::{SafetyAction, SafetyConfig, SafetyLayer};
use super::swingup::{self, SwingUpGains};
use crate::math;
use crate::model::{LagrangianModel, State};
use crate::patch::{self, PatchError};
use crate::systems::{AnalyticModel, MotorModel, System};
use alloc::format;
use serde::{Deserialize, Serialize};

/// Which law is active.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// Energy-based swing-up.
    #[default]
    SwingUp,
    /// Linear state feedback about the upright.
    Balance,
}

impl ControlMode {
    /// The code of the data set's `mode` column (`1` swing-up, `2` balance).
    pub fn code(self) -> f64 {
        match self {
            Self::SwingUp => crate::dataset::columns::MODE_SWING_UP,
            Self::Balance => crate::dataset::columns::MODE_BALANCE,
        }
    }
    /// Lower-case identifier.
    pub const fn id(self) -> &'static str {
        match self {
            Self::SwingUp => "swing_up",
            Self::Balance => "balance",
        }
    }
}

/// Where balance takes over, with hysteresis: balance is **entered** when all of
/// `|wrap(α)| < enter_angle_rad`, `|α̇| < max_pendulum_speed_rad_s`, `|q_a − q*_a| < max_active_offset`
/// and `|E_p − E*| ≤ energy_tolerance · |E*|` hold, and **left** only when `|wrap(α)| > exit_angle_rad`
/// (> `enter_angle_rad`) or `|q_a − q*_a| > max_active_offset`: a pendulum hovering at the entry
/// angle does not chatter between the laws.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaptureRegion {
    /// Pendulum angle from upright below which balance may engage (rad).
    pub enter_angle_rad: f64,
    /// Pendulum angle from upright beyond which balance gives up (rad).
    pub exit_angle_rad: f64,
    /// Pendulum speed below which balance may engage (rad/s).
    pub max_pendulum_speed_rad_s: f64,
    /// Active-joint offset from `q*_a` within which balance may engage and stays (rad or m).
    pub max_active_offset: f64,
    /// Largest relative energy error `|E_p − E*| / |E*|` at which balance may engage.
    pub energy_tolerance: f64,
}

impl Default for CaptureRegion {
    fn default() -> Self {
        Self::furuta()
    }
}

impl CaptureRegion {
    /// QUBE: Quanser's 20° capture angle, left beyond 30°; the pendulum slower than 6 rad/s (falling
    /// from rest upright it has 3.7 rad/s at 20°), the arm within 1.2 rad, the energy within 30 %.
    pub const fn furuta() -> Self {
        Self {
            enter_angle_rad: 20.0 * core::f64::consts::PI / 180.0,
            exit_angle_rad: 30.0 * core::f64::consts::PI / 180.0,
            max_pendulum_speed_rad_s: 6.0,
            max_active_offset: 1.2,
            energy_tolerance: 0.3,
        }
    }
    /// IP02: Quanser's 10° capture angle, left beyond 20°; the pendulum slower than 2 rad/s (0.8 rad/s
    /// at 10° from rest upright), the cart within 0.3 m, the energy within 20 %.
    pub const fn cartpole() -> Self {
        Self {
            enter_angle_rad: 10.0 * core::f64::consts::PI / 180.0,
            exit_angle_rad: 20.0 * core::f64::consts::PI / 180.0,
            max_pendulum_speed_rad_s: 2.0,
            max_active_offset: 0.3,
            energy_tolerance: 0.2,
        }
    }
    /// The defaults for a system.
    pub const fn for_system(system: System) -> Self {
        match system {
            System::Furuta => Self::furuta(),
            System::Cartpole => Self::cartpole(),
        }
    }
}

/// How the controller conditions the state it is given before acting on it.
///
/// The rig measures velocities by a filtered difference (Quanser's first-order 50 rad/s filter over
/// the encoder differences), which delays them by about `1/ω_c + T/2` ≈ 21 ms — a tenth of the QUBE
/// pendulum's swing, enough for the swing-up to misjudge the energy systematically (it brakes the
/// rising pendulum and never reaches `E*`). With `velocity_lag_s > 0` the controller predicts the
/// velocity over the lag with the model in use, `q̇̂ = q̇_meas + lag · q̈`, `q̈` the model's forward
/// dynamics at the measured state under the voltage last applied. 0 (the default) acts on the state as
/// given — right for the ideal plant, whose feedback is the true state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeedbackSettings {
    /// Lag of the velocity feedback to compensate (s); 0 = none.
    pub velocity_lag_s: f64,
    /// Predict the state this far ahead (s) before acting: the actuation delay of the rig (one 2 ms
    /// period on the realistic plant); 0 = none.
    pub prediction_s: f64,
    /// Compensate the velocities the balance law sees too (not only the swing-up and the switch).
    pub compensate_balance: bool,
}

impl Default for FeedbackSettings {
    fn default() -> Self {
        Self { velocity_lag_s: 0.0, prediction_s: 0.0, compensate_balance: false }
    }
}

impl FeedbackSettings {
    /// The compensation for a rig: velocities from a first-order filter with cutoff `cutoff_rad_s`
    /// (`None`: exact velocities) over a backward difference at period `period_s` lag by
    /// `1/ω_c + T/2`; the command acts, held, over the period after the next one with an actuation
    /// delay (else the next one), so the controller predicts to the middle of it,
    /// `(delay ? T : 0) + T/2`.
    pub fn for_rig(cutoff_rad_s: Option<f64>, period_s: f64, actuation_delay: bool) -> Self {
        let lag = match cutoff_rad_s {
            Some(w) if w > 0.0 && w.is_finite() => 1.0 / w + 0.5 * period_s,
            _ => 0.0,
        };
        let prediction_s = if actuation_delay { 1.5 * period_s } else { 0.5 * period_s };
        Self { velocity_lag_s: lag, prediction_s, compensate_balance: false }
    }
}

/// Every gain of the swing-up-and-balance controller of one system, as one serde document.
///
/// JSON: `{"swing_up": {…SwingUpGains…}, "balance": {"k": [..4]}, "capture": {…CaptureRegion…},
/// "safety": {…SafetyConfig…}, "feedback": {…FeedbackSettings…}}`; load partial files over the system's defaults with
/// [`ControlGains::from_json_patch`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlGains {
    /// The energy swing-up.
    pub swing_up: SwingUpGains,
    /// The balance state feedback.
    pub balance: BalanceGains,
    /// The switch between them.
    pub capture: CaptureRegion,
    /// The safety layer.
    pub safety: SafetyConfig,
    /// Conditioning of the feedback.
    pub feedback: FeedbackSettings,
}

impl Default for ControlGains {
    fn default() -> Self {
        Self::for_system(System::Furuta)
    }
}

impl ControlGains {
    /// The documented defaults of a system (see each part's `for_system`).
    pub fn for_system(system: System) -> Self {
        Self {
            swing_up: SwingUpGains::for_system(system),
            balance: BalanceGains::for_system(system),
            capture: CaptureRegion::for_system(system),
            safety: SafetyConfig::for_system(system),
            feedback: FeedbackSettings::default(),
        }
    }

    /// Lay partial JSON over `base`: missing fields keep `base`'s values; unknown fields, wrong types
    /// and out-of-range values are errors naming the field's dotted path.
    pub fn from_json_patch(base: &ControlGains, text: &str) -> Result<Self, PatchError> {
        let gains: Self = patch::load_over(base, text)?;
        gains.validate()?;
        Ok(gains)
    }

    /// Range check: every number finite, limits and saturations non-negative, exit angle ≥ entry angle.
    pub fn validate(&self) -> Result<(), PatchError> {
        let err = |path: &str, message: alloc::string::String| Err(PatchError { field: path.into(), message });
        let s = &self.swing_up;
        for (name, v) in [
            ("swing_up.energy_gain", s.energy_gain),
            ("swing_up.position_gain", s.position_gain),
            ("swing_up.velocity_gain", s.velocity_gain),
            ("swing_up.active_target", s.active_target),
            ("swing_up.energy_scale", s.energy_scale),
        ] {
            if !v.is_finite() {
                return err(name, format!("must be finite, got {v}"));
            }
        }
        for (name, v) in [
            ("swing_up.max_pump_acceleration", s.max_pump_acceleration),
            ("swing_up.max_acceleration", s.max_acceleration),
            ("capture.enter_angle_rad", self.capture.enter_angle_rad),
            ("capture.exit_angle_rad", self.capture.exit_angle_rad),
            ("capture.max_pendulum_speed_rad_s", self.capture.max_pendulum_speed_rad_s),
            ("capture.max_active_offset", self.capture.max_active_offset),
            ("capture.energy_tolerance", self.capture.energy_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return err(name, format!("must be a finite number ≥ 0, got {v}"));
            }
        }
        // The feedback compensation looks a few control periods back and ahead: a second is far beyond
        // any filter or delay it models, and larger values push the predicted state to infinity.
        for (name, v) in [
            ("feedback.velocity_lag_s", self.feedback.velocity_lag_s),
            ("feedback.prediction_s", self.feedback.prediction_s),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return err(name, format!("must be in [0, 1] s, got {v}"));
            }
        }
        for (i, v) in self.balance.k.iter().enumerate() {
            if !v.is_finite() {
                return err(&format!("balance.k[{i}]"), format!("must be finite, got {v}"));
            }
        }
        if self.capture.exit_angle_rad < self.capture.enter_angle_rad {
            return err(
                "capture.exit_angle_rad",
                format!(
                    "must be ≥ capture.enter_angle_rad ({}) for the hysteresis, got {}",
                    self.capture.enter_angle_rad, self.capture.exit_angle_rad
                ),
            );
        }
        self.safety.validate().map_err(|e| PatchError { field: format!("safety.{}", e.field), message: e.message })
    }

    /// The gains as pretty-printed JSON.
    pub fn to_json_pretty(&self) -> alloc::string::String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

/// What the controller decided at one state (before the safety layer).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlOutput {
    /// Voltage command of the active law (V), not yet through the safety layer.
    pub voltage_v: f64,
    /// The law that produced it.
    pub mode: ControlMode,
    /// The mode changed at this call.
    pub switched: bool,
    /// Pendulum energy `E_p` from the model in use (J).
    pub pendulum_energy_j: f64,
    /// Desired energy `E*` from the model in use (J).
    pub target_energy_j: f64,
}

/// The energy swing-up with balance capture (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingUpBalance {
    motor: MotorModel,
    gains: ControlGains,
    mode: ControlMode,
    switches: u32,
    applied_v: f64,
}

impl SwingUpBalance {
    /// A controller for the system whose actuator is `motor`, starting in swing-up.
    pub fn new(motor: MotorModel, gains: ControlGains) -> Self {
        Self { motor, gains, mode: ControlMode::SwingUp, switches: 0, applied_v: 0.0 }
    }
    /// The gains.
    pub fn gains(&self) -> &ControlGains {
        &self.gains
    }
    /// Change the gains live (mode kept).
    pub fn set_gains(&mut self, gains: ControlGains) {
        self.gains = gains;
    }
    /// The active law.
    pub fn mode(&self) -> ControlMode {
        self.mode
    }
    /// Mode changes since construction or the last [`reset`](Self::reset).
    pub fn switches(&self) -> u32 {
        self.switches
    }
    /// Back to swing-up, switch count zeroed.
    pub fn reset(&mut self) {
        self.mode = ControlMode::SwingUp;
        self.switches = 0;
        self.applied_v = 0.0;
    }
    /// Tell the controller which voltage was finally applied (after the safety layer); the velocity
    /// lag compensation uses it.
    pub fn set_applied_voltage(&mut self, voltage_v: f64) {
        self.applied_v = if voltage_v.is_finite() { voltage_v } else { 0.0 };
    }

    /// The state with the velocity lag compensated ([`FeedbackSettings`]); the state as given when the
    /// lag is 0 or the model's forward dynamics fails.
    pub fn compensated_state(&self, model: &dyn LagrangianModel<2>, state: &State<2>) -> State<2> {
        let lag = self.gains.feedback.velocity_lag_s;
        let ahead = self.gains.feedback.prediction_s;
        if !(lag > 0.0) && !(ahead > 0.0) {
            return *state;
        }
        let (lag, ahead) = (lag.max(0.0), ahead.max(0.0));
        let tau = self.motor.generalised_force(self.applied_v, &state.dq);
        match crate::model::forward_dynamics(model, &state.q, &state.dq, &tau) {
            Some(a) if a.iter().all(|x| x.is_finite()) => {
                let v: [f64; 2] = core::array::from_fn(|i| state.dq[i] + lag * a[i]);
                State::new(
                    core::array::from_fn(|i| state.q[i] + ahead * v[i] + 0.5 * ahead * ahead * a[i]),
                    core::array::from_fn(|i| v[i] + ahead * a[i]),
                )
            }
            _ => *state,
        }
    }

    /// Would the capture region let balance engage (or stay engaged, when `engaged`) at this state?
    pub fn in_capture(&self, state: &State<2>, pendulum_energy_j: f64, target_energy_j: f64, engaged: bool) -> bool {
        let c = &self.gains.capture;
        let angle = math::wrap_angle(state.q[1]).abs();
        let offset = (state.q[0] - self.gains.swing_up.active_target).abs();
        if engaged {
            // NaN-safe: a non-finite state leaves balance.
            return angle <= c.exit_angle_rad && offset <= c.max_active_offset;
        }
        let energy_ok = (pendulum_energy_j - target_energy_j).abs() <= c.energy_tolerance * target_energy_j.abs();
        angle < c.enter_angle_rad
            && state.dq[1].abs() < c.max_pendulum_speed_rad_s
            && offset < c.max_active_offset
            && energy_ok
    }

    /// One control period: update the mode from the state and compute the active law's command.
    pub fn update(&mut self, model: &dyn LagrangianModel<2>, measured: &State<2>) -> ControlOutput {
        let state = &self.compensated_state(model, measured);
        let e_p = swingup::pendulum_energy(model, state);
        let e_star = swingup::desired_energy(model, &self.gains.swing_up);
        let engaged = self.mode == ControlMode::Balance;
        let capture = self.in_capture(state, e_p, e_star, engaged);
        let next = if capture { ControlMode::Balance } else { ControlMode::SwingUp };
        let switched = next != self.mode;
        if switched {
            self.switches += 1;
            self.mode = next;
        }
        let voltage_v = match self.mode {
            ControlMode::Balance => {
                let x = if self.gains.feedback.compensate_balance { state } else { measured };
                balance::balance_voltage(x, &self.gains.balance, self.gains.swing_up.active_target)
            }
            ControlMode::SwingUp => swingup::swingup_command(model, &self.motor, state, &self.gains.swing_up).voltage_v,
        };
        ControlOutput { voltage_v, mode: self.mode, switched, pendulum_energy_j: e_p, target_energy_j: e_star }
    }
}

/// One command that passed the safety layer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafeCommand {
    /// The voltage for the amplifier (V): finite and within the safety limit.
    pub voltage_v: f64,
    /// What the controller asked for and why.
    pub control: ControlOutput,
    /// What the safety layer did.
    pub safety: SafetyAction,
}

impl SafeCommand {
    /// The data set's `mode` code: `3` when the safety layer stopped a non-finite command, else the
    /// controller's mode.
    pub fn mode_code(&self) -> f64 {
        if self.safety == SafetyAction::NonFinite {
            crate::dataset::columns::MODE_STOPPED
        } else {
            self.control.mode.code()
        }
    }
}

/// [`SwingUpBalance`] followed by the [`SafetyLayer`]: the only way the lab's closed loops get a
/// voltage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafeController {
    controller: SwingUpBalance,
    safety: SafetyLayer,
}

impl SafeController {
    /// From a motor and gains (the safety limits are `gains.safety`).
    pub fn new(motor: MotorModel, gains: ControlGains) -> Self {
        Self { controller: SwingUpBalance::new(motor, gains), safety: SafetyLayer::new(gains.safety) }
    }
    /// The controller for a plant with the default gains of its system and safety limits from its
    /// parameters.
    pub fn for_plant(model: &AnalyticModel) -> Self {
        let mut gains = ControlGains::for_system(model.system());
        gains.safety = SafetyConfig::for_model(model);
        Self::new(model.motor(), gains)
    }
    /// The wrapped controller.
    pub fn controller(&self) -> &SwingUpBalance {
        &self.controller
    }
    /// The safety layer.
    pub fn safety(&self) -> &SafetyLayer {
        &self.safety
    }
    /// Back to swing-up.
    pub fn reset(&mut self) {
        self.controller.reset();
    }
    /// Change every gain live, the safety limits included (the mode is kept).
    pub fn set_gains(&mut self, gains: ControlGains) {
        self.controller.set_gains(gains);
        self.safety = SafetyLayer::new(gains.safety);
    }
    /// One control period: controller, then safety layer.
    pub fn command(&mut self, model: &dyn LagrangianModel<2>, state: &State<2>) -> SafeCommand {
        let control = self.controller.update(model, state);
        let out = self.safety.filter(state, control.voltage_v);
        self.controller.set_applied_voltage(out.voltage_v);
        SafeCommand { voltage_v: out.voltage_v, control, safety: out.action }
    }
}
