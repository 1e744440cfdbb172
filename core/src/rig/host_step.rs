//! The host's per-frame step without I/O: bytes from the bridge in, bytes to the bridge out.
//!
//! [`RigHost`] ties the frame [`Decoder`], the [`HostLink`] and the run's [`Session`] together the way
//! `lab-native`'s loop does (`docs/serial-protocol.md` §8 and §16): every decoded segment goes to the
//! link; the handshake's Info creates the session (the gains' voltage limit clamped to the bridge's);
//! every accepted State frame goes to the session and is answered at once with its command (the safe
//! one once anything stopped the run). Any stop — a link fault, the session's own stop, a non-finite
//! number, the shell's request — writes the safe command for the latest `seq` and Stop **once**, in the
//! same call that saw it. The shell only moves bytes and passes a monotonic clock (µs): the page's rig
//! worker calls it from Web Serial or a WebSocket, and its tests (`core/tests/protocol/host_step.rs`)
//! drive it with the bytes of the bridge firmware's own logic ([`Runner`](crate::protocol::Runner)) in
//! front of a simulated plant.
//!
//! It also keeps what the page shows beside the run: a fixed-memory histogram of the loop latency the
//! shell measures ([`LatencyHistogram`]), the link's counters (the bridge's missing and late command
//! counts among them), and the recorded rows as a data set in the lab's format (`record`).

use super::calibrate::CalPhase;
use super::session::{Session, SessionConfig, SessionPhase, Step, StopCause};
use super::PolicyKind;
use crate::control::explore::ExplorationSettings;
use crate::control::ControlGains;
use crate::dataset::{self, Dataset, ExtraColumn};
use crate::model::LagrangianModel;
use crate::protocol::frame::{status, Command, DeviceKind, Frame, Info, State};
use crate::protocol::host::{Fault, HostStop, LinkConfig, LinkCounters, LinkEvent, Sample};
use crate::protocol::{Decoder, HostLink};
use crate::systems::{AnalyticModel, MotorModel, System};
use alloc::boxed::Box;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use core::fmt;

/// Width of a latency bin (µs).
const BIN_US: f64 = 10.0;
/// Bins: 10 µs up to 100 ms, then one overflow bin.
const BINS: usize = 10_000;
/// Commands remembered to fill in the voltage in force at each sample.
const SENT_RING: usize = 16;

/// A fixed-memory record of latencies (µs) with nearest-rank quantiles at 10 µs resolution.
#[derive(Clone, Debug)]
pub struct LatencyHistogram {
    bins: Vec<u32>,
    count: u64,
    max_us: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { bins: vec![0; BINS + 1], count: 0, max_us: 0.0 }
    }
}

impl LatencyHistogram {
    /// Record one latency (negative or NaN count as 0).
    pub fn record(&mut self, us: f64) {
        let us = if us.is_finite() { us.max(0.0) } else { 0.0 };
        let bin = ((us / BIN_US) as usize).min(BINS);
        self.bins[bin] = self.bins[bin].saturating_add(1);
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The nearest-rank `q` quantile (µs, the upper edge of its bin; the maximum in the overflow bin);
    /// 0 when empty.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((self.count - 1) as f64 * q.clamp(0.0, 1.0)) as u64;
        let mut seen = 0u64;
        for (i, n) in self.bins.iter().enumerate() {
            seen += u64::from(*n);
            if seen > rank {
                return if i == BINS { self.max_us } else { ((i + 1) as f64 * BIN_US).min(self.max_us) };
            }
        }
        self.max_us
    }

    /// The largest value (µs).
    pub fn max_us(&self) -> f64 {
        self.max_us
    }
}

/// What a run is asked to do, before the bridge has said what it is.
#[derive(Clone, Debug)]
pub struct RunSettings {
    /// The link's limits (timeouts, the bad-frame streak, the expected device).
    pub link: LinkConfig,
    /// The system the model and gains are for (the bridge must drive it).
    pub system: System,
    /// The controller's gains; their voltage limit is the one the user confirmed.
    pub gains: ControlGains,
    /// The policy.
    pub policy: PolicyKind,
    /// Calibrate first (else trust the counters).
    pub calibrate: bool,
    /// Run the policy this long after calibration (s); None = until stopped.
    pub duration_s: Option<f64>,
    /// The excite policy's settings.
    pub exploration: ExplorationSettings,
    /// Keep the rows as a data set.
    pub record: bool,
    /// Test suite only: from this time into the run (s) the state handed to the policy has a NaN
    /// velocity (as `lab-native --test-hook nan@S`).
    pub nan_at_s: Option<f64>,
}

/// Why a run stopped.
#[derive(Clone, Debug, PartialEq)]
pub enum RunStop {
    /// The link stopped (fault bits, timeouts, a disconnect, the shell's request…).
    Link(Fault),
    /// The session stopped (duration over, NaN, calibration failed, limit switch).
    Session(StopCause),
}

impl RunStop {
    /// A short code for tests and data attributes (`finished`, `device-fault`, `timeout`, …).
    pub fn code(&self) -> &'static str {
        match self {
            Self::Session(StopCause::Finished) | Self::Link(Fault::Host(HostStop::Finished)) => "finished",
            Self::Session(StopCause::NonFinite) | Self::Link(Fault::Host(HostStop::NonFiniteCommand)) => "non-finite",
            Self::Session(StopCause::Calibration(_)) => "calibration",
            Self::Session(StopCause::LimitSwitch) | Self::Link(Fault::LimitSwitch { .. }) => "limit-switch",
            Self::Link(Fault::Host(HostStop::Interrupted)) => "stopped",
            Self::Link(Fault::Host(HostStop::Safety(_))) => "safety",
            Self::Link(Fault::DeviceFault { .. }) => "device-fault",
            Self::Link(Fault::StateTimeout { .. }) => "timeout",
            Self::Link(Fault::DecodeErrorStreak { .. }) => "bad-frames",
            Self::Link(Fault::Disconnected) => "disconnected",
            Self::Link(Fault::HandshakeTimeout { .. }) => "no-connection",
            Self::Link(Fault::IncompatibleVersion { .. } | Fault::WrongDevice { .. }) => "no-connection",
            Self::Link(Fault::DeviceReset | Fault::StreamEnded) => "link",
            Self::Link(_) => "link",
        }
    }
}

impl fmt::Display for RunStop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Link(Fault::DeviceFault { status: st, seq }) => {
                let names: Vec<&str> = crate::protocol::host::status_names(*st & status::FAULTS).collect();
                write!(f, "the device reported {} (State {seq})", names.join(", "))
            }
            Self::Link(fault) => write!(f, "{fault}"),
            Self::Session(StopCause::Finished) => f.write_str("the run's duration is over"),
            Self::Session(StopCause::NonFinite) => {
                f.write_str("a non-finite number (NaN/∞) in the state or the command")
            }
            Self::Session(StopCause::Calibration(m)) => write!(f, "calibration failed: {m}"),
            Self::Session(StopCause::LimitSwitch) => f.write_str("a limit switch closed"),
        }
    }
}

/// What one call did, for the shell to show (the bytes to write are in the `out` buffer it passed).
#[derive(Clone, Debug, Default)]
pub struct StepReport {
    /// The handshake finished in this call.
    pub connected: Option<Info>,
    /// State frames answered in this call.
    pub answered: u32,
    /// The last session step of this call.
    pub last_step: Option<Step>,
    /// The run stopped in this call (the safe frames are in `out`).
    pub stopped: Option<RunStop>,
}

/// Where the run is, for the page's panel.
#[derive(Clone, Debug, PartialEq)]
pub enum RunPhase {
    /// Waiting for the bridge's Info.
    Handshake,
    /// Calibrating: the step (1–4) and its name.
    Calibrating(u8, &'static str),
    /// Running the policy.
    Running,
    /// Stopped.
    Stopped,
}

/// The host of one run (module docs).
pub struct RigHost {
    settings: RunSettings,
    link: HostLink,
    decoder: Decoder,
    model: Option<Box<dyn LagrangianModel<2>>>,
    session: Option<Session>,
    info: Option<Info>,
    stop: Option<RunStop>,
    safe_sent: bool,
    stop_sent_us: Option<u64>,
    stop_resent: bool,
    confirmed: bool,
    gains_updates: u64,
    latency: LatencyHistogram,
    misses: u64,
    period_us: f64,
    motor: MotorModel,
    sent: [(u32, i16, bool); SENT_RING],
    sent_next: usize,
    rows: Vec<dataset::Sample<2>>,
    extras: [Vec<f64>; 2],
}

impl RigHost {
    /// A run of `model` with `settings`, starting its handshake (Hello nonce `nonce`) at `now_us`.
    pub fn new(settings: RunSettings, model: Box<dyn LagrangianModel<2>>, nonce: u16, now_us: u64) -> Self {
        let mut link_config = settings.link;
        link_config.expected_device = Some(match settings.system {
            System::Furuta => DeviceKind::Furuta,
            System::Cartpole => DeviceKind::Cartpole,
        });
        // Limit switches are the session's business (the calibration may look for them).
        link_config.stop_on_limit_switch = false;
        let motor = AnalyticModel::default_for(settings.system).motor();
        Self {
            settings,
            link: HostLink::new(link_config, nonce | 1, now_us),
            decoder: Decoder::new(),
            model: Some(model),
            session: None,
            info: None,
            stop: None,
            safe_sent: false,
            stop_sent_us: None,
            stop_resent: false,
            confirmed: false,
            gains_updates: 0,
            latency: LatencyHistogram::default(),
            misses: 0,
            period_us: 2000.0,
            motor,
            sent: [(u32::MAX, 0, false); SENT_RING],
            sent_next: 0,
            rows: Vec::new(),
            extras: [Vec::new(), Vec::new()],
        }
    }

    /// Time-driven work (Hello retries, the handshake and state timeouts, the Stop resent once after
    /// 50 ms without the bridge's confirmation); frames to write are appended to `out`.
    pub fn poll(&mut self, now_us: u64, out: &mut Vec<u8>) -> StepReport {
        let mut report = StepReport::default();
        if self.safe_sent {
            if !self.confirmed && !self.stop_resent && self.stop_sent_us.is_some_and(|t| now_us >= t + 50_000) {
                self.stop_resent = true;
                out.extend_from_slice(Frame::Stop.encode().as_bytes());
            }
            return report;
        }
        let poll = self.link.poll(now_us);
        if let Some(f) = poll.send {
            out.extend_from_slice(f.encode().as_bytes());
        }
        if let Some(f) = poll.stopped {
            self.stop_with(RunStop::Link(f), now_us, out, &mut report);
        }
        report
    }

    /// Bytes from the bridge, received at `now_us`: every State frame answered, frames appended to `out`.
    pub fn on_bytes(&mut self, bytes: &[u8], now_us: u64, out: &mut Vec<u8>) -> StepReport {
        let mut report = StepReport::default();
        let results: Vec<_> = self.decoder.feed(bytes).collect();
        for r in results {
            if self.safe_sent {
                // After the stop: only the bridge's confirmation matters.
                if let Ok(Frame::State(s)) = &r {
                    if s.has(status::STREAM_END) {
                        self.confirmed = true;
                    }
                }
                continue;
            }
            let ev = match &r {
                Ok(f) => self.link.on_frame(f, now_us),
                Err(e) => self.link.on_decode_error(e, now_us),
            };
            match ev {
                LinkEvent::Connected(info) => {
                    report.connected = Some(info);
                    if let Err(stop) = self.start_session(info) {
                        self.stop_with(stop, now_us, out, &mut report);
                    }
                }
                LinkEvent::State(sample) => self.answer(&sample, now_us, out, &mut report),
                LinkEvent::SafeStop(f) => self.stop_with(RunStop::Link(f), now_us, out, &mut report),
                LinkEvent::Nothing => {}
            }
        }
        report
    }

    /// The port went away: nothing can be written (the bridge's watchdog makes it safe).
    pub fn on_disconnect(&mut self, now_us: u64) -> StepReport {
        let mut report = StepReport::default();
        let fault = match self.link.on_disconnect() {
            LinkEvent::SafeStop(f) => f,
            _ => Fault::Disconnected,
        };
        self.safe_sent = true;
        if self.stop.is_none() {
            self.stop = Some(RunStop::Link(fault));
            report.stopped = self.stop.clone();
        }
        let _ = now_us;
        report
    }

    /// Stop on the shell's account (the stop button, a hidden tab, …): the safe frames go to `out`
    /// now (once; nothing if the run had stopped already).
    pub fn stop(&mut self, reason: HostStop, now_us: u64, out: &mut Vec<u8>) -> StepReport {
        let mut report = StepReport::default();
        let f = self.link.stop(reason);
        self.stop_with(RunStop::Link(f), now_us, out, &mut report);
        report
    }

    /// The page's swing-up, balance and capture gains, live: the session's policy takes them at its
    /// next State frame (before the handshake they replace the settings'). The run's safety limits and
    /// feedback conditioning are kept (the confirmed voltage limit stays); gains that do not validate
    /// are refused with the reason and the old ones stay. After a stop nothing changes.
    pub fn set_gains(&mut self, gains: &ControlGains) -> Result<(), String> {
        if self.stop.is_some() {
            return Err("the run has stopped".into());
        }
        match self.session.as_mut() {
            Some(s) => s.set_gains(gains).map_err(|e| e.to_string())?,
            None => {
                let g = &mut self.settings.gains;
                let merged =
                    ControlGains { swing_up: gains.swing_up, balance: gains.balance, capture: gains.capture, ..*g };
                merged.validate().map_err(|e| e.to_string())?;
                *g = merged;
            }
        }
        self.gains_updates += 1;
        Ok(())
    }

    /// Gain changes taken during the run.
    pub fn gains_updates(&self) -> u64 {
        self.gains_updates
    }

    /// The shell's latency for one answered State frame: from its bytes' arrival to the command's
    /// write returning (µs). A latency above one period counts as a deadline miss.
    pub fn record_latency(&mut self, us: f64) {
        self.latency.record(us);
        if us > self.period_us {
            self.misses += 1;
        }
    }

    /// The loop latency so far.
    pub fn latency(&self) -> &LatencyHistogram {
        &self.latency
    }

    /// Commands written more than one period after their State frame arrived.
    pub fn deadline_misses(&self) -> u64 {
        self.misses
    }

    /// The link's counters (the bridge's `CMD_MISSING` / `CMD_LATE` counts among them).
    pub fn counters(&self) -> &LinkCounters {
        self.link.counters()
    }

    /// The `seq` of the latest State frame (what a safe command written from elsewhere answers).
    pub fn last_seq(&self) -> Option<u32> {
        self.link.last_seq()
    }

    /// The bridge's identification, once connected.
    pub fn info(&self) -> Option<&Info> {
        self.info.as_ref()
    }

    /// Why the run stopped, if it did.
    pub fn stopped(&self) -> Option<&RunStop> {
        self.stop.as_ref()
    }

    /// The safe command and Stop were written (or nothing can be written any more).
    pub fn is_safe(&self) -> bool {
        self.safe_sent
    }

    /// The bridge confirmed the stop (its `STREAM_END` frame).
    pub fn confirmed(&self) -> bool {
        self.confirmed
    }

    /// The session, once connected.
    pub fn session(&self) -> Option<&Session> {
        self.session.as_ref()
    }

    /// Where the run is.
    pub fn phase(&self) -> RunPhase {
        if self.stop.is_some() {
            return RunPhase::Stopped;
        }
        match self.session.as_ref().map(Session::phase) {
            None => RunPhase::Handshake,
            Some(SessionPhase::Running) => RunPhase::Running,
            Some(SessionPhase::Calibrating(p)) => {
                let k = match p {
                    CalPhase::SeekPositive => 1,
                    CalPhase::SeekNegative => 2,
                    CalPhase::Centre => 3,
                    CalPhase::Settle => 4,
                };
                RunPhase::Calibrating(k, p.name())
            }
        }
    }

    /// Rows recorded so far.
    pub fn recorded_rows(&self) -> usize {
        self.rows.len()
    }

    /// The recording as a data set in the lab's format (the required columns and `voltage`,
    /// `voltage_applied`), with the comments a `lab-native record` file has; None without rows.
    pub fn recording(&self, source: &str) -> Option<Dataset<2>> {
        if self.rows.is_empty() {
            return None;
        }
        let info = self.info?;
        let mut comments = vec![
            format!("system={}", self.settings.system.id()),
            "plant=rig".to_string(),
            format!("source={source}"),
            format!("device={}", info.firmware_id_str()),
            format!("policy={}", self.settings.policy.id()),
            "columns=sensor-online".to_string(),
            format!("period_s={}", 1.0 / f64::from(info.tick_hz.max(1))),
        ];
        comments.push(format!("calibration={}", if self.settings.calibrate { "ends-and-centre" } else { "skipped" }));
        let extras = vec![
            ExtraColumn { name: "voltage".to_string(), values: self.extras[0].clone() },
            ExtraColumn { name: "voltage_applied".to_string(), values: self.extras[1].clone() },
        ];
        Some(Dataset { samples: self.rows.clone(), extras, comments })
    }

    fn start_session(&mut self, info: Info) -> Result<(), RunStop> {
        let mut gains = self.settings.gains;
        let bridge_limit_v = f64::from(info.max_voltage_mv) * 1e-3;
        if gains.safety.voltage_limit_v > bridge_limit_v {
            gains.safety.voltage_limit_v = bridge_limit_v;
        }
        let period_s = 1.0 / f64::from(info.tick_hz.max(1));
        self.period_us = period_s * 1e6;
        self.info = Some(info);
        let config = SessionConfig {
            system: self.settings.system,
            info,
            period_s,
            calibrate: self.settings.calibrate,
            duration_s: self.settings.duration_s,
            policy: self.settings.policy,
            gains,
            exploration: self.settings.exploration.clone(),
            nan_at_s: self.settings.nan_at_s,
        };
        let Some(model) = self.model.take() else {
            return Err(RunStop::Link(self.link.stop(HostStop::Safety("the bridge restarted the handshake"))));
        };
        match Session::new(config, model) {
            Ok(s) => {
                self.session = Some(s);
                Ok(())
            }
            Err(_) => Err(RunStop::Link(self.link.stop(HostStop::Safety("unusable policy settings")))),
        }
    }

    fn answer(&mut self, sample: &Sample, now_us: u64, out: &mut Vec<u8>, report: &mut StepReport) {
        let Some(session) = self.session.as_mut() else { return };
        let step = session.on_sample(sample);
        if let Some(cause) = &step.stop {
            self.link.stop(match cause {
                StopCause::Finished => HostStop::Finished,
                StopCause::NonFinite => HostStop::NonFiniteCommand,
                StopCause::Calibration(_) => HostStop::Safety("calibration failed"),
                StopCause::LimitSwitch => HostStop::Safety("limit switch"),
            });
        }
        let frame = self.link.command(sample.state.seq, step.voltage_v, step.amp_enable, step.led_rgb);
        out.extend_from_slice(frame.encode().as_bytes());
        report.answered += 1;
        if let Frame::Command(cmd) = frame {
            self.note_sent(&cmd);
            if self.settings.record {
                if let Some(row) = &step.row {
                    self.record_row(row, sample, &cmd);
                }
            }
        }
        let stop = match (&sample.fault, &step.stop) {
            (Some(f), _) => Some(RunStop::Link(*f)),
            (None, Some(c)) => Some(RunStop::Session(c.clone())),
            // A non-finite voltage stopped the link inside `command`.
            (None, None) => self.link.fault().map(RunStop::Link),
        };
        report.last_step = Some(step);
        if let Some(s) = stop {
            self.stop_with(s, now_us, out, report);
        }
    }

    fn note_sent(&mut self, cmd: &Command) {
        self.sent[self.sent_next] = (cmd.seq, cmd.motor, cmd.amp_enable());
        self.sent_next = (self.sent_next + 1) % SENT_RING;
    }

    fn record_row(&mut self, row: &super::RowData, sample: &Sample, sent: &Command) {
        let st = sample.state;
        let applied_v = self.info.map_or(0.0, |info| applied_voltage_v(&self.sent, &st, &info));
        let voltage = if sent.amp_enable() { f64::from(sent.motor) * 1e-3 } else { 0.0 };
        let tau0 = if st.has(status::AMP_ENABLED) { self.motor.force(applied_v, row.dq[0]) } else { 0.0 };
        if !(row.q.iter().chain(&row.dq).chain(&row.ddq).all(|v| v.is_finite()) && tau0.is_finite()) {
            return;
        }
        self.rows.push(dataset::Sample { t: row.t_s, q: row.q, dq: row.dq, ddq: row.ddq, tau: [tau0, 0.0] });
        self.extras[0].push(voltage);
        self.extras[1].push(applied_v);
    }

    fn stop_with(&mut self, stop: RunStop, now_us: u64, out: &mut Vec<u8>, report: &mut StepReport) {
        if self.stop.is_none() {
            // The link stays stopped: every later command is the safe one.
            if self.link.fault().is_none() {
                self.link.stop(HostStop::Safety("stopped"));
            }
            self.stop = Some(stop);
            report.stopped = self.stop.clone();
        }
        if !self.safe_sent {
            self.safe_sent = true;
            self.stop_sent_us = Some(now_us);
            for f in self.link.safe_stop_frames() {
                out.extend_from_slice(f.encode().as_bytes());
            }
        }
    }
}

/// The voltage the bridge drives for a millivolt command: clamped to the bridge's limit, then rounded to
/// its duty grid (per mille of the full scale, docs/serial-protocol.md §5.5).
pub fn driven_voltage_v(mv: i16, info: &Info) -> f64 {
    let max = i32::from(info.max_voltage_mv);
    let fs = i32::from(info.full_scale_mv.max(1));
    let mv = i32::from(mv).clamp(-max, max);
    let half = if mv >= 0 { fs / 2 } else { -(fs / 2) };
    let duty = ((mv * 1000 + half) / fs).clamp(-999, 999);
    f64::from(duty) * f64::from(fs) * 1e-6
}

/// The voltage the bridge applied in the period a State frame reports: the driven voltage of the sent
/// command (`sent`: recent `(seq, millivolts, amplifier on)`) whose `seq` the frame names as applied, or 0 V
/// when the amplifier is off or that command is unknown. What a recording's `voltage_applied` holds.
pub fn applied_voltage_v(sent: &[(u32, i16, bool)], state: &State, info: &Info) -> f64 {
    if !state.has(status::AMP_ENABLED) {
        return 0.0;
    }
    sent.iter()
        .find(|(seq, _, amp)| *seq == state.applied_seq && *amp)
        .map_or(0.0, |(_, mv, _)| driven_voltage_v(*mv, info))
}
