//! Swing-up trials: the online control evaluation of the paper's §5.C (Table I).
//!
//! A trial starts the simulated rig ([`Plant`], ideal or realistic) at a random configuration near
//! hanging, runs the [`SafeController`] (swing-up + balance + safety layer) on the model in use at
//! 500 Hz for at most [`time_limit_s`](TrialConfig::time_limit_s), and succeeds when the pendulum stays
//! within [`band_rad`](TrialConfig::band_rad) of upright for [`hold_s`](TrialConfig::hold_s) without
//! the active joint reaching its hard stop / track end. The controller sees only what the rig would
//! give it — [`Plant::feedback_state`] (the sensor readings on the realistic plant); success is judged
//! on the true state.
//!
//! ## Initial configurations and seeds
//!
//! Trial `i` of a run with seed `s` draws from `Rng::stream(s, TRIAL_STREAM + i)`, in this order:
//! `α₀ = π + U(−a, a)`, `α̇₀ = U(−w, w)`, `q_a,0 = U(−p, p)`, `q̇_a,0 = U(−v, v)` with the spreads of
//! [`InitialDistribution`], then the seed of the plant's motor noise (one `u64`). So a trial depends only
//! on `(s, i)` and the settings — never on the other trials or their order.
//!
//! ## Success
//!
//! `|wrap(α)| < band_rad` continuously for `hold_s` seconds (true state); `time_to_balance_s` is the
//! time the successful hold began. A trial fails on reaching `|q_a| ≥` the hard stop / track end
//! (checked on both plants; only the realistic plant also simulates the contact), on a non-finite
//! state, or at the time limit.

use crate::control::safety::SafetyAction;
use crate::control::{ControlGains, ControlMode, FeedbackSettings, SafeController};
use crate::math;
use crate::model::{LagrangianModel, State};
use crate::rng::Rng;
use crate::sim::{Plant, PlantConfig, CONTROL_PERIOD_S};
use crate::systems::System;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// Most trials one run takes: far above the paper's 30, low enough that a typo does not allocate
/// gigabytes of results (`lab-native --trials`, Table I's `trials`).
pub const MAX_TRIALS: u32 = 100_000;

/// Base of the random sub-streams of the trials (`Rng::stream(seed, TRIAL_STREAM + i)`).
pub const TRIAL_STREAM: u64 = 0x7472_6961_6c00; // ASCII "trial\0"

/// The distribution of the initial configurations (uniform, symmetric about hanging at rest, the
/// active joint at its centre).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialDistribution {
    /// `α₀ − π ~ U(−this, this)` (rad).
    pub alpha_spread_rad: f64,
    /// `α̇₀ ~ U(−this, this)` (rad/s).
    pub alpha_dot_spread_rad_s: f64,
    /// `q_a,0 ~ U(−this, this)` (rad or m).
    pub active_spread: f64,
    /// `q̇_a,0 ~ U(−this, this)` (rad/s or m/s).
    pub active_velocity_spread: f64,
}

impl Default for InitialDistribution {
    fn default() -> Self {
        Self::for_system(System::Furuta)
    }
}

impl InitialDistribution {
    /// The lab's default: `α₀ = π + U(−0.3, 0.3)` rad, `α̇₀ = U(−0.3, 0.3)` rad/s, the arm within
    /// ±0.1 rad (QUBE) or the cart within ±0.02 m (IP02) of the centre, at rest.
    pub const fn for_system(system: System) -> Self {
        let active_spread = match system {
            System::Furuta => 0.1,
            System::Cartpole => 0.02,
        };
        Self { alpha_spread_rad: 0.3, alpha_dot_spread_rad_s: 0.3, active_spread, active_velocity_spread: 0.0 }
    }
}

/// Settings of a run of trials.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrialConfig {
    /// Number of trials.
    pub trials: u32,
    /// Seed of the run.
    pub seed: u64,
    /// Longest trial (s).
    pub time_limit_s: f64,
    /// How long the pendulum must stay in the band (s).
    pub hold_s: f64,
    /// Half-width of the band about upright (rad).
    pub band_rad: f64,
    /// Initial configurations.
    pub initial: InitialDistribution,
    /// Record every `orbit_stride`-th period of each trial's orbit (0: no orbit).
    pub orbit_stride: u32,
}

impl Default for TrialConfig {
    fn default() -> Self {
        Self::for_system(System::Furuta)
    }
}

impl TrialConfig {
    /// 30 trials (as the paper), seed 0, 20 s each, success = 3 s within 0.2 rad of upright.
    pub const fn for_system(system: System) -> Self {
        Self {
            trials: 30,
            seed: 0,
            time_limit_s: 20.0,
            hold_s: 3.0,
            band_rad: 0.2,
            initial: InitialDistribution::for_system(system),
            orbit_stride: 1,
        }
    }
}

/// Why a trial failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialFailure {
    /// The time limit passed without a successful hold.
    Timeout,
    /// The active joint reached its hard stop / track end.
    HardStop,
    /// The state became NaN or infinite.
    NonFinite,
}

impl TrialFailure {
    /// Lower-case identifier.
    pub const fn id(self) -> &'static str {
        match self {
            Self::Timeout => "timeout",
            Self::HardStop => "hard_stop",
            Self::NonFinite => "non_finite",
        }
    }
}

/// A change of the controller's mode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeSwitch {
    /// Time of the period the new mode started (s).
    pub t_s: f64,
    /// The new mode.
    pub mode: ControlMode,
}

/// One recorded period of a trial.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrbitPoint {
    /// Time (s).
    pub t_s: f64,
    /// True pendulum angle `α` (rad, not wrapped; 0 upright).
    pub alpha_rad: f64,
    /// True pendulum velocity (rad/s).
    pub alpha_dot_rad_s: f64,
    /// The model's pendulum energy `E_p` at the true state (J).
    pub energy_j: f64,
    /// The model's `E_p` at the state the controller saw (J).
    pub controller_energy_j: f64,
    /// True active-joint position (rad or m).
    pub active: f64,
    /// True active-joint velocity (rad/s or m/s).
    pub active_dot: f64,
    /// Voltage after the safety layer (V).
    pub voltage_v: f64,
    /// The controller's mode.
    pub mode: ControlMode,
    /// What the safety layer did.
    pub safety: SafetyAction,
}

/// The outcome of one trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Trial index `i`.
    pub index: u32,
    /// Initial true state.
    pub initial: State<2>,
    /// Seed of the plant's motor noise.
    pub plant_seed: u64,
    /// Balanced for the hold time.
    pub success: bool,
    /// When the successful hold began (s).
    pub time_to_balance_s: Option<f64>,
    /// Why it failed.
    pub failure: Option<TrialFailure>,
    /// Simulated time until the trial ended (s).
    pub duration_s: f64,
    /// The model's `E*` (J).
    pub target_energy_j: f64,
    /// Largest `|q_a|` reached (rad or m).
    pub max_active_excursion: f64,
    /// Periods in which the safety layer pushed back from the soft wall.
    pub wall_periods: u32,
    /// Periods in which the safety layer stopped a non-finite command.
    pub stopped_periods: u32,
    /// Every change of mode.
    pub mode_switches: Vec<ModeSwitch>,
    /// The recorded orbit (every `orbit_stride`-th period).
    pub orbit: Vec<OrbitPoint>,
}

/// The outcome of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialSummary {
    /// Each trial, by index.
    pub results: Vec<TrialResult>,
    /// Number of successful trials.
    pub successes: u32,
    /// `successes / trials` (0 for no trials).
    pub success_rate: f64,
}

/// The initial state and plant-noise seed of trial `index` (module docs).
pub fn initial_condition(dist: &InitialDistribution, seed: u64, index: u32) -> (State<2>, u64) {
    let mut rng = Rng::stream(seed, TRIAL_STREAM + u64::from(index));
    let mut sym = |half: f64| if half > 0.0 { rng.uniform_range(-half, half) } else { 0.0 };
    let alpha = core::f64::consts::PI + sym(dist.alpha_spread_rad);
    let alpha_dot = sym(dist.alpha_dot_spread_rad_s);
    let active = sym(dist.active_spread);
    let active_dot = sym(dist.active_velocity_spread);
    let plant_seed = rng.next_u64();
    (State::new([active, alpha], [active_dot, alpha_dot]), plant_seed)
}

/// The feedback compensation the rig's sensors call for: the velocity filter's lag on the realistic
/// plant (whose feedback is the sensor pipeline), none on the ideal plant (whose feedback is the truth).
pub fn feedback_settings(plant_config: &PlantConfig) -> FeedbackSettings {
    let cutoff = plant_config.is_realistic().then_some(plant_config.sensor.velocity_cutoff_rad_s);
    FeedbackSettings::for_rig(cutoff, CONTROL_PERIOD_S, plant_config.actuation_delay)
}

/// Run trial `index` (module docs). `model` is the model the controller uses; the plant's truth is
/// `plant_config`.
pub fn run_trial(
    plant_config: &PlantConfig,
    model: &dyn LagrangianModel<2>,
    gains: &ControlGains,
    config: &TrialConfig,
    index: u32,
) -> Result<TrialResult, crate::sim::plant::ConfigError> {
    let (initial, plant_seed) = initial_condition(&config.initial, config.seed, index);
    let mut plant = Plant::new(*plant_config, initial, plant_seed)?;
    let mut controller = SafeController::new(plant_config.model.motor(), *gains);
    let hard = plant_config.model.active_limits().hard;
    let steps = if config.time_limit_s.is_finite() && config.time_limit_s > 0.0 {
        math::round(config.time_limit_s / CONTROL_PERIOD_S) as u64
    } else {
        0
    };
    let hold_steps = math::round(config.hold_s.max(0.0) / CONTROL_PERIOD_S) as u64;
    let target_energy_j = crate::control::swingup::target_energy(model, gains.swing_up.active_target);
    let mut result = TrialResult {
        index,
        initial,
        plant_seed,
        success: false,
        time_to_balance_s: None,
        failure: None,
        duration_s: 0.0,
        target_energy_j,
        max_active_excursion: initial.q[0].abs(),
        wall_periods: 0,
        stopped_periods: 0,
        mode_switches: Vec::new(),
        orbit: Vec::new(),
    };
    let mut in_band_since: Option<u64> = None;
    for k in 0..=steps {
        let truth = *plant.state();
        let t_s = k as f64 * CONTROL_PERIOD_S;
        result.duration_s = t_s;
        if !truth.is_finite() {
            result.failure = Some(TrialFailure::NonFinite);
            break;
        }
        result.max_active_excursion = result.max_active_excursion.max(truth.q[0].abs());
        if truth.q[0].abs() >= hard {
            result.failure = Some(TrialFailure::HardStop);
            break;
        }
        if math::wrap_angle(truth.q[1]).abs() < config.band_rad {
            let since = *in_band_since.get_or_insert(k);
            if k - since >= hold_steps {
                result.success = true;
                result.time_to_balance_s = Some(since as f64 * CONTROL_PERIOD_S);
                break;
            }
        } else {
            in_band_since = None;
        }
        if k == steps {
            break;
        }
        let cmd = controller.command(model, &plant.feedback_state());
        if cmd.control.switched {
            result.mode_switches.push(ModeSwitch { t_s, mode: cmd.control.mode });
        }
        match cmd.safety {
            SafetyAction::Wall => result.wall_periods += 1,
            SafetyAction::NonFinite => result.stopped_periods += 1,
            _ => {}
        }
        if config.orbit_stride > 0 && k % u64::from(config.orbit_stride) == 0 {
            result.orbit.push(OrbitPoint {
                t_s,
                alpha_rad: truth.q[1],
                alpha_dot_rad_s: truth.dq[1],
                energy_j: crate::control::swingup::pendulum_energy(model, &truth),
                controller_energy_j: cmd.control.pendulum_energy_j,
                active: truth.q[0],
                active_dot: truth.dq[0],
                voltage_v: cmd.voltage_v,
                mode: cmd.control.mode,
                safety: cmd.safety,
            });
        }
        plant.step(cmd.voltage_v);
    }
    if !result.success && result.failure.is_none() {
        result.failure = Some(TrialFailure::Timeout);
    }
    Ok(result)
}

/// Run `config.trials` trials (module docs).
pub fn run_trials(
    plant_config: &PlantConfig,
    model: &dyn LagrangianModel<2>,
    gains: &ControlGains,
    config: &TrialConfig,
) -> Result<TrialSummary, crate::sim::plant::ConfigError> {
    let mut results = Vec::with_capacity(config.trials as usize);
    for i in 0..config.trials {
        results.push(run_trial(plant_config, model, gains, config, i)?);
    }
    let successes = results.iter().filter(|r| r.success).count() as u32;
    let success_rate = if config.trials == 0 { 0.0 } else { f64::from(successes) / f64::from(config.trials) };
    Ok(TrialSummary { results, successes, success_rate })
}
