//! The host's decisions, one per State frame, without any I/O: estimate the state from the counts,
//! calibrate, then run the policy until the duration is over.
//!
//! A [`Session`] is a state machine driven by plain data: each accepted State frame
//! ([`Sample`], from [`HostLink`](crate::protocol::HostLink)) goes in, the command to answer it with
//! and the row to record come out ([`Step`]). Time is the frames' sequence number times the period, so
//! the same session runs against the real rig (the shell `lab-native` owns the port, the clock, the
//! files, the threads and the signals), against the emulator, or against a simulated plant in
//! simulated time (`core/tests/protocol/rig_session.rs`) — and, later, in the page over Web Serial or on the
//! bridge.
//!
//! Every voltage passes a safety layer: while calibrating one limited to the calibration's push
//! voltage without walls (the offsets are not known yet), afterwards the run's (`gains.safety`:
//! clamp, soft walls, NaN ⇒ 0 V) on whatever the policy commands.

use super::calibrate::{CalPhase, CalStep, Calibration, CalibrationSettings, Calibrator};
use super::estimator::{Estimator, Offsets, RawEstimate};
use super::policy::{voltage_for_acceleration, Policy, PolicyKind};
use crate::control::explore::ExplorationSettings;
use crate::control::led::LedPhase;
use crate::control::safety::{SafetyAction, SafetyConfig, SafetyLayer};
use crate::control::ControlGains;
use crate::dataset::columns;
use crate::model::{LagrangianModel, State};
use crate::patch::PatchError;
use crate::protocol::frame::{status, Info};
use crate::protocol::host::Sample;
use crate::sensor::SensorConfig;
use crate::sim::plant::ConfigError;
use crate::systems::{AnalyticModel, MotorModel, System};
use alloc::boxed::Box;
use alloc::string::String;

/// Everything a session needs besides the model.
#[derive(Clone, Debug)]
pub struct SessionConfig {
    /// The system.
    pub system: System,
    /// The bridge's identification (encoder scales, voltage clamp).
    pub info: Info,
    /// The control period (s), `1 / tick_hz`.
    pub period_s: f64,
    /// Calibrate (else trust the counters).
    pub calibrate: bool,
    /// Run the policy this long after calibration (s); None = until stopped.
    pub duration_s: Option<f64>,
    /// The policy.
    pub policy: PolicyKind,
    /// The controller's gains (safety limits included).
    pub gains: ControlGains,
    /// The excite policy's settings (its seed included).
    pub exploration: ExplorationSettings,
    /// Test suite only (`--test-hook nan@S`): from this time into the run (s) the state handed to the
    /// policy has a NaN velocity.
    pub nan_at_s: Option<f64>,
}

/// Why the session asks to stop.
#[derive(Clone, Debug, PartialEq)]
pub enum StopCause {
    /// The run's duration is over.
    Finished,
    /// A non-finite number reached the controller or the safety layer.
    NonFinite,
    /// Calibration failed.
    Calibration(String),
    /// A limit switch closed while running.
    LimitSwitch,
}

/// Where the session is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SessionPhase {
    /// Calibrating.
    Calibrating(CalPhase),
    /// Running the policy.
    Running,
}

/// A recorded row (the state the policy acted on and its decision), completed by the recorder.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowData {
    /// Time since the run started (s).
    pub t_s: f64,
    /// Calibrated positions, velocities, accelerations.
    pub q: [f64; 2],
    /// Velocities.
    pub dq: [f64; 2],
    /// Accelerations.
    pub ddq: [f64; 2],
    /// The `mode` code.
    pub mode_code: f64,
}

/// What to do with one State frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// Voltage to command (V; the safety layer already passed it).
    pub voltage_v: f64,
    /// Amplifier enable.
    pub amp_enable: bool,
    /// LED colour.
    pub led_rgb: [u8; 3],
    /// Stop after answering this frame (the answer is then the safe command).
    pub stop: Option<StopCause>,
    /// The row to record (running phase only).
    pub row: Option<RowData>,
    /// For the status line: phase / mode name.
    pub mode: &'static str,
    /// Calibrated state (None while calibrating).
    pub state: Option<State<2>>,
    /// Pendulum energy and its target (J), running phase only.
    pub energy_j: Option<(f64, f64)>,
}

/// The session (module docs).
pub struct Session {
    config: SessionConfig,
    model: Box<dyn LagrangianModel<2>>,
    nominal: AnalyticModel,
    motor: MotorModel,
    estimator: Estimator,
    calibrator: Option<Calibrator>,
    calibration_safety: SafetyLayer,
    run_safety: SafetyLayer,
    calibration: Option<Calibration>,
    offsets: Offsets,
    policy: Policy,
    first_seq: Option<u32>,
    run_start_seq: Option<u32>,
    seq_count: u64,
    last_seq: Option<u32>,
    balance_periods: u64,
    first_balance_s: Option<f64>,
    balancing: bool,
    max_active: f64,
}

/// Summary of a session for the report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SessionReport {
    /// The calibration (None if it did not finish).
    pub calibration: Option<Calibration>,
    /// Time the policy ran (s).
    pub run_s: f64,
    /// Time in balance (s).
    pub balance_s: f64,
    /// When balance was first engaged (s into the run).
    pub first_balance_s: Option<f64>,
    /// Balancing at the end.
    pub balancing_at_end: bool,
    /// Largest `|q_a|` while running (rad or m).
    pub max_active_excursion: f64,
}

impl Session {
    /// A session running `model` (the controller's model) with `config`. Fails, naming the field, on
    /// exploration settings or a period the policy cannot use.
    pub fn new(config: SessionConfig, model: Box<dyn LagrangianModel<2>>) -> Result<Self, ConfigError> {
        let nominal = AnalyticModel::default_for(config.system);
        let motor = nominal.motor();
        let estimator = Estimator::new(&config.info, &SensorConfig::for_system(config.system), config.period_s);
        let settings = CalibrationSettings::for_system(config.system);
        let push = settings.push_limit_v.min(config.gains.safety.voltage_limit_v);
        let calibration_safety = SafetyLayer::new(SafetyConfig {
            voltage_limit_v: push,
            soft_limit: 1e9,
            wall_stiffness_v: 0.0,
            wall_damping_v: 0.0,
        });
        let (calibrator, calibration) = if config.calibrate {
            (Some(Calibrator::new(settings, estimator.si_per_count())), None)
        } else {
            (None, Some(Calibration::trusted()))
        };
        let run_safety = SafetyLayer::new(config.gains.safety);
        let policy =
            Policy::new(config.policy, config.system, config.gains, motor, &config.exploration, config.period_s)?;
        Ok(Self {
            config,
            model,
            nominal,
            motor,
            estimator,
            calibrator,
            calibration_safety,
            run_safety,
            offsets: calibration.map(|c| c.offsets).unwrap_or_default(),
            calibration,
            policy,
            first_seq: None,
            run_start_seq: None,
            seq_count: 0,
            last_seq: None,
            balance_periods: 0,
            first_balance_s: None,
            balancing: false,
            max_active: 0.0,
        })
    }

    /// Change the policy's swing-up, balance and capture gains live (the page's sliders during a run).
    /// The run's safety limits and feedback conditioning stay those the session started with (the
    /// voltage limit the user confirmed); gains that do not validate are refused, naming the field,
    /// and the old ones stay.
    pub fn set_gains(&mut self, gains: &ControlGains) -> Result<(), PatchError> {
        let merged = ControlGains {
            swing_up: gains.swing_up,
            balance: gains.balance,
            capture: gains.capture,
            safety: self.config.gains.safety,
            feedback: self.config.gains.feedback,
        };
        merged.validate()?;
        self.config.gains = merged;
        self.policy.set_gains(merged);
        Ok(())
    }

    /// The gains in force (safety limits included).
    pub fn gains(&self) -> &ControlGains {
        &self.config.gains
    }

    /// Where the session is.
    pub fn phase(&self) -> SessionPhase {
        match &self.calibrator {
            Some(c) if self.calibration.is_none() => SessionPhase::Calibrating(c.phase()),
            _ => SessionPhase::Running,
        }
    }

    /// The report so far.
    pub fn report(&self) -> SessionReport {
        SessionReport {
            calibration: self.calibration,
            run_s: self.run_time_s(),
            balance_s: self.balance_periods as f64 * self.config.period_s,
            first_balance_s: self.first_balance_s,
            balancing_at_end: self.balancing,
            max_active_excursion: self.max_active,
        }
    }

    fn run_time_s(&self) -> f64 {
        match (self.run_start_seq, self.last_seq) {
            (Some(s0), Some(s)) => f64::from(s.wrapping_sub(s0)) * self.config.period_s,
            _ => 0.0,
        }
    }

    fn safe(&self, mode: &'static str, stop: Option<StopCause>) -> Step {
        Step {
            voltage_v: 0.0,
            amp_enable: false,
            led_rgb: LedPhase::Idle.rgb(),
            stop,
            row: None,
            mode,
            state: None,
            energy_j: None,
        }
    }

    /// The decision for one State frame.
    pub fn on_sample(&mut self, sample: &Sample) -> Step {
        let seq = sample.state.seq;
        self.first_seq.get_or_insert(seq);
        self.last_seq = Some(seq);
        self.seq_count += 1;
        let raw = self.estimator.update(sample.position_counts, sample.missed_before);
        if self.calibration.is_none() {
            return self.calibrate(&raw, sample);
        }
        self.run_start_seq.get_or_insert(seq);
        self.run(&raw, sample)
    }

    fn calibrate(&mut self, raw: &RawEstimate, sample: &Sample) -> Step {
        let seq = sample.state.seq;
        let t_s = f64::from(seq.wrapping_sub(self.first_seq.unwrap_or(seq))) * self.config.period_s;
        let Some(cal) = self.calibrator.as_mut() else { return self.safe("calibrate", None) };
        let name = cal.phase().name();
        match cal.step(raw, sample.state.status, t_s) {
            CalStep::Done(c) => {
                self.offsets = c.offsets;
                self.calibration = Some(c);
                self.safe("calibrated", None)
            }
            CalStep::Failed(msg) => self.safe("calibration failed", Some(StopCause::Calibration(msg))),
            CalStep::Accelerate(a) => {
                // The nominal analytic model converts the acceleration; α assumed near hanging.
                let state = State::new([raw.q[0], cal.pendulum_angle_estimate(raw.counts[1])], raw.dq);
                let v = voltage_for_acceleration(&self.nominal, &self.motor, &state, a);
                let out = self.calibration_safety.filter(&state, v);
                if out.action == SafetyAction::NonFinite {
                    return self.safe(name, Some(StopCause::NonFinite));
                }
                Step {
                    voltage_v: out.voltage_v,
                    amp_enable: true,
                    led_rgb: LedPhase::Calibrating.rgb(),
                    stop: None,
                    row: None,
                    mode: name,
                    state: None,
                    energy_j: None,
                }
            }
        }
    }

    fn run(&mut self, raw: &RawEstimate, sample: &Sample) -> Step {
        let seq = sample.state.seq;
        let t_s = f64::from(seq.wrapping_sub(self.run_start_seq.unwrap_or(seq))) * self.config.period_s;
        let mut state = self.estimator.calibrated(raw, &self.offsets);
        let row = RowData { t_s, q: state.q, dq: raw.dq, ddq: raw.ddq, mode_code: columns::MODE_STOPPED };
        if self.config.duration_s.is_some_and(|d| t_s >= d) {
            return Step { row: Some(row), state: Some(state), ..self.safe("finished", Some(StopCause::Finished)) };
        }
        if sample.state.status & (status::LIMIT_NEG | status::LIMIT_POS) != 0 {
            return Step {
                row: Some(row),
                state: Some(state),
                ..self.safe("limit switch", Some(StopCause::LimitSwitch))
            };
        }
        if self.config.nan_at_s.is_some_and(|t| t_s >= t) {
            state.dq[1] = f64::NAN;
        }
        self.max_active = self.max_active.max(state.q[0].abs());
        let out = self.policy.step(self.model.as_ref(), &state, t_s);
        // Whatever the policy: the voltage passes the run's safety layer (the swing-up's already did;
        // the exploration's noise is added after its controller's).
        let safe = self.run_safety.filter(&state, out.voltage_v);
        self.balancing = out.balancing;
        if out.balancing {
            self.balance_periods += 1;
            self.first_balance_s.get_or_insert(t_s);
        }
        let row = RowData { mode_code: out.mode_code, ..row };
        if out.non_finite || safe.action == SafetyAction::NonFinite {
            return Step {
                row: Some(RowData { mode_code: columns::MODE_STOPPED, ..row }),
                state: Some(state),
                ..self.safe(out.mode, Some(StopCause::NonFinite))
            };
        }
        Step {
            voltage_v: safe.voltage_v,
            amp_enable: true,
            led_rgb: LedPhase::of_run(out.balancing).rgb(),
            stop: None,
            row: Some(row),
            mode: out.mode,
            state: Some(state),
            energy_j: Some((out.energy_j, out.target_energy_j)),
        }
    }
}
