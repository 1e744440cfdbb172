//! The rig worker's loop without the browser: a [`RigLoop`] owns the core's [`RigHost`] and a
//! [`Transport`], turns every chunk of bytes from the bridge into the commands written at once, and
//! produces the messages for the page ([`RigResponse`]): a status a few times a second, state batches
//! for the 3D view, and at the end the recording and why the run stopped.
//!
//! The browser shell (`worker`, wasm only) supplies the transports (Web Serial, the tests' WebSocket
//! relay), the clock (`performance.now()`) and a 5 ms timer; the unit tests below drive the same loop
//! with a transport that records what was written, on frame streams from the bridge firmware's logic.

use crate::protocol::{RigRequest, RigResponse, RigStatus, RigTransport};
use lab_core::any_model::load_model_file;
use lab_core::control::explore::ExplorationSettings;
use lab_core::control::safety::SafetyConfig;
use lab_core::control::{ControlGains, FeedbackSettings};
use lab_core::model::LagrangianModel;
use lab_core::protocol::host::{HostStop, LinkConfig};
use lab_core::rig::{parse_policy, RigHost, RunPhase, RunSettings, Step};
use lab_core::sensor::SensorConfig;
use lab_core::sim::CONTROL_PERIOD_S;
use lab_core::systems::{AnalyticModel, System};

/// How often the page gets a status (µs).
const STATUS_EVERY_US: u64 = 100_000;
/// How often the page gets a batch of states (µs).
const STATES_EVERY_US: u64 = 33_000;
/// After the safe frames, how long to wait for the bridge's confirmation before closing (µs).
const CONFIRM_WAIT_US: u64 = 120_000;

/// A byte pipe to the bridge. Reading is the shell's business (it calls [`RigLoop::on_bytes`]).
pub trait Transport {
    /// Write `bytes` now (queued in order). An error means the port is gone.
    fn send(&mut self, bytes: &[u8]) -> Result<(), String>;
    /// Close the port.
    fn close(&mut self);
}

/// What a [`RigRequest::Start`] asks for, checked: the settings and the model.
pub struct StartPlan {
    /// The run's settings.
    pub settings: RunSettings,
    /// The controller's model.
    pub model: Box<dyn LagrangianModel<2>>,
    /// The model's name.
    pub model_name: String,
    /// How to reach the bridge.
    pub transport: RigTransport,
    /// Test suite only (`panic@S`): the worker panics this long into the run (s).
    pub panic_at_s: Option<f64>,
}

/// A test hook (`nan@S` or `panic@S`, as `lab-native --test-hook`): (NaN at, panic at).
fn parse_test_hook(hook: &str) -> Result<(Option<f64>, Option<f64>), String> {
    let bad = || format!("the test hook must be nan@S or panic@S, got `{hook}`");
    let (name, t) = hook.split_once('@').ok_or_else(bad)?;
    let t: f64 = t.parse().map_err(|_| bad())?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(bad());
    }
    match name {
        "nan" => Ok((Some(t), None)),
        "panic" => Ok((None, Some(t))),
        _ => Err(bad()),
    }
}

/// Check a start request: the system, the model file, the gains, the confirmed voltage limit, the
/// policy. Nothing is opened before this succeeds.
pub fn plan(request: &RigRequest) -> Result<StartPlan, String> {
    let RigRequest::Start {
        transport,
        system,
        model,
        model_name,
        gains,
        voltage_limit_v,
        policy,
        calibrate,
        duration_s,
        record,
        seed,
        state_timeout_ms,
        test_hook,
    } = request
    else {
        return Err("not a start request".into());
    };
    let system = System::from_id(system).ok_or_else(|| format!("unknown system `{system}`"))?;
    let model: Box<dyn LagrangianModel<2>> = match model {
        None => Box::new(AnalyticModel::default_for(system)),
        Some(text) => Box::new(load_model_file(text, system).map_err(|e| format!("the model: {e}"))?),
    };
    let page: ControlGains = serde_json::from_str(gains).map_err(|e| format!("the gains: {e}"))?;
    // The page's swing-up and balance gains; the rig's safety limits and feedback compensation (as
    // `lab-native --device`), with the limit the user confirmed.
    let analytic = AnalyticModel::default_for(system);
    let amp = analytic.motor().voltage_limit_v;
    if !(voltage_limit_v.is_finite() && *voltage_limit_v > 0.0 && *voltage_limit_v <= amp) {
        return Err(format!("the voltage limit must be in (0, {amp}] V, got {voltage_limit_v}"));
    }
    let mut gains = page;
    gains.safety = SafetyConfig::for_model(&analytic);
    gains.safety.voltage_limit_v = *voltage_limit_v;
    let cutoff = SensorConfig::for_system(system).velocity_cutoff_rad_s;
    gains.feedback = FeedbackSettings::for_rig(Some(cutoff), CONTROL_PERIOD_S, true);
    gains.validate().map_err(|e| format!("the gains: {e}"))?;
    let policy = parse_policy(policy)?;
    if duration_s.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
        return Err("the duration must be a positive number of seconds".into());
    }
    let exploration = ExplorationSettings { seed: *seed, ..ExplorationSettings::for_system(system) };
    exploration.validate().map_err(|e| format!("exploration settings: {e}"))?;
    let mut link = LinkConfig::default();
    if let Some(ms) = state_timeout_ms {
        if !(ms.is_finite() && *ms >= 1.0 && *ms <= 5000.0) {
            return Err(format!("the state timeout must be in [1, 5000] ms, got {ms}"));
        }
        link.state_timeout_us = (*ms * 1000.0) as u64;
    }
    let (nan_at_s, panic_at_s) = match test_hook {
        Some(h) => parse_test_hook(h)?,
        None => (None, None),
    };
    Ok(StartPlan {
        settings: RunSettings {
            link,
            system,
            gains,
            policy,
            calibrate: *calibrate,
            duration_s: *duration_s,
            exploration,
            record: *record,
            nan_at_s,
        },
        model,
        model_name: model_name.clone(),
        transport: transport.clone(),
        panic_at_s,
    })
}

/// The loop of one run (module docs).
pub struct RigLoop<T: Transport> {
    host: RigHost,
    transport: T,
    model_name: String,
    out: Vec<u8>,
    last_status_us: u64,
    last_states_us: u64,
    states: Vec<f64>,
    last_step: Option<Step>,
    /// When the safe frames went out.
    stopped_at_us: Option<u64>,
    /// The page's words for a stop it asked for.
    page_reason: Option<String>,
    /// The port failed: nothing more can be written.
    gone: bool,
    /// Test suite only: when the shell should panic (s into the run).
    panic_at_s: Option<f64>,
    done: bool,
}

impl<T: Transport> RigLoop<T> {
    /// Start the run of `plan` on `transport` at `now_us` (the first Hello goes out now).
    pub fn start(plan: StartPlan, transport: T, nonce: u16, now_us: u64) -> (Self, Vec<RigResponse>) {
        let host = RigHost::new(plan.settings, plan.model, nonce, now_us);
        let mut lp = Self {
            host,
            transport,
            model_name: plan.model_name,
            out: Vec::new(),
            last_status_us: now_us,
            last_states_us: now_us,
            states: Vec::new(),
            last_step: None,
            stopped_at_us: None,
            page_reason: None,
            gone: false,
            panic_at_s: plan.panic_at_s,
            done: false,
        };
        let msgs = lp.tick(now_us);
        (lp, msgs)
    }

    /// The model's name.
    pub fn model_name(&self) -> &str {
        &self.model_name
    }

    /// The core's host (counters, latency, phase).
    pub fn host(&self) -> &RigHost {
        &self.host
    }

    /// Test suite only (`panic@S`): the run has reached the time at which the shell is to panic (the
    /// panic hook's safe frames and the page's handling of a dead worker are what the hook tests).
    pub fn panic_due(&self) -> bool {
        let run_s = self.host.session().map_or(0.0, |s| s.report().run_s);
        !self.done && self.host.stopped().is_none() && self.panic_at_s.is_some_and(|t| run_s >= t)
    }

    /// The run is over: stopped, confirmed (or given up waiting), reported; the transport is closed.
    pub fn is_done(&self) -> bool {
        self.done
    }

    fn flush(&mut self) {
        if self.out.is_empty() || self.gone {
            self.out.clear();
            return;
        }
        let r = self.transport.send(&self.out);
        self.out.clear();
        if r.is_err() {
            self.gone = true;
        }
    }

    /// Bytes from the bridge that arrived at `arrival_us`; `now_us` reads the clock after the write
    /// (the loop latency).
    pub fn on_bytes(&mut self, bytes: &[u8], arrival_us: u64, now_us: impl Fn() -> u64) -> Vec<RigResponse> {
        let mut msgs = Vec::new();
        if self.done {
            return msgs;
        }
        let report = self.host.on_bytes(bytes, arrival_us, &mut self.out);
        self.flush();
        if report.answered > 0 {
            let done_us = now_us();
            self.host.record_latency(done_us.saturating_sub(arrival_us) as f64);
        }
        if self.gone && !self.host.is_safe() {
            self.host.on_disconnect(arrival_us);
        }
        if let Some(info) = report.connected {
            msgs.push(RigResponse::Connected {
                firmware: info.firmware_id_str().to_string(),
                tick_hz: info.tick_hz,
                watchdog_periods: info.watchdog_periods,
                max_voltage_v: f64::from(info.max_voltage_mv) * 1e-3,
            });
        }
        if let Some(step) = report.last_step {
            if let Some(s) = step.state {
                let t = self.host.session().map_or(0.0, |s| s.report().run_s);
                self.states.extend_from_slice(&[t, s.q[0], s.q[1], s.dq[0], s.dq[1], step.voltage_v]);
            }
            self.last_step = Some(step);
        }
        if report.stopped.is_some() && self.stopped_at_us.is_none() {
            self.stopped_at_us = Some(arrival_us);
        }
        msgs
    }

    /// The page asks to stop (button, Space, hidden tab, closing): the safe frames at once.
    pub fn stop(&mut self, reason: &str, now_us: u64) -> Vec<RigResponse> {
        if self.done {
            return Vec::new();
        }
        let r = self.host.stop(HostStop::Interrupted, now_us, &mut self.out);
        self.flush();
        if r.stopped.is_some() {
            self.page_reason = Some(format!("stopped from the page ({reason})"));
        }
        if self.stopped_at_us.is_none() {
            self.stopped_at_us = Some(now_us);
        }
        self.tick(now_us)
    }

    /// Live gains from the page (`ControlGains` as JSON): the policy takes them at the next State
    /// frame, the run's safety limits kept. Gains it cannot use are refused with a notice; the run goes
    /// on with the last good ones.
    pub fn set_gains(&mut self, gains: &str) -> Vec<RigResponse> {
        if self.done {
            return Vec::new();
        }
        let refused = match serde_json::from_str::<ControlGains>(gains) {
            Ok(g) => self.host.set_gains(&g).err(),
            Err(e) => Some(e.to_string()),
        };
        match refused {
            Some(e) => vec![RigResponse::Notice { message: format!("the run kept its gains: {e}") }],
            None => Vec::new(),
        }
    }

    /// The port's readable side failed while its writable side may still work (Web Serial's
    /// recoverable read errors: a buffer overrun, a framing, parity or break error end the read stream,
    /// not the port): the safe command and Stop go out while they can, then the run ends as for a
    /// disconnect (nothing more can be read). Where the port is gone too, the write fails quietly and
    /// the bridge's watchdog makes it safe, as in [`on_disconnect`](Self::on_disconnect).
    pub fn on_read_failed(&mut self, now_us: u64) -> Vec<RigResponse> {
        if !self.done {
            self.host.stop(HostStop::Safety("the port's read failed"), now_us, &mut self.out);
            self.flush();
        }
        self.on_disconnect(now_us)
    }

    /// The port closed or failed: nothing can be written (the bridge's watchdog makes it safe).
    pub fn on_disconnect(&mut self, now_us: u64) -> Vec<RigResponse> {
        self.gone = true;
        self.host.on_disconnect(now_us);
        if self.stopped_at_us.is_none() {
            self.stopped_at_us = Some(now_us);
        }
        self.tick(now_us)
    }

    /// The timer (every few ms): the link's timeouts and Hello retries, the page's status and state
    /// batches, and the end of the run.
    pub fn tick(&mut self, now_us: u64) -> Vec<RigResponse> {
        let mut msgs = Vec::new();
        if self.done {
            return msgs;
        }
        let report = self.host.poll(now_us, &mut self.out);
        self.flush();
        if self.gone && !self.host.is_safe() {
            self.host.on_disconnect(now_us);
        }
        if (report.stopped.is_some() || self.host.is_safe()) && self.stopped_at_us.is_none() {
            self.stopped_at_us = Some(now_us);
        }
        if now_us.saturating_sub(self.last_states_us) >= STATES_EVERY_US && !self.states.is_empty() {
            self.last_states_us = now_us;
            msgs.push(RigResponse::States { rows: core::mem::take(&mut self.states) });
        }
        if now_us.saturating_sub(self.last_status_us) >= STATUS_EVERY_US {
            self.last_status_us = now_us;
            msgs.push(RigResponse::Status(self.status()));
        }
        if let Some(t) = self.stopped_at_us {
            let waited = now_us.saturating_sub(t);
            if self.gone || self.host.confirmed() || waited >= CONFIRM_WAIT_US {
                msgs.extend(self.finish());
            }
        }
        msgs
    }

    fn finish(&mut self) -> Vec<RigResponse> {
        self.done = true;
        self.transport.close();
        let mut msgs = Vec::new();
        if !self.states.is_empty() {
            msgs.push(RigResponse::States { rows: core::mem::take(&mut self.states) });
        }
        let source = format!("the page's rig worker (model {})", self.model_name);
        if let Some(d) = self.host.recording(&source) {
            msgs.push(RigResponse::Recording { rows: d.len(), csv: d.to_csv() });
        }
        let stop = self.host.stopped().cloned();
        let code = stop.as_ref().map_or("stopped", |s| s.code()).to_string();
        let reason = match (&self.page_reason, &stop) {
            (Some(r), _) => r.clone(),
            (None, Some(s)) => s.to_string(),
            (None, None) => "stopped".to_string(),
        };
        // `sent`: the safe frames reached the transport (after a disconnect nothing could be sent;
        // the bridge's watchdog made it safe).
        let sent = !self.gone || self.host.confirmed();
        msgs.push(RigResponse::Stopped { code, reason, sent, confirmed: self.host.confirmed(), status: self.status() });
        msgs
    }

    /// The run's state and timing now.
    pub fn status(&self) -> RigStatus {
        let c = self.host.counters();
        let lat = self.host.latency();
        let (phase, calibration_step, cal_name) = match self.host.phase() {
            RunPhase::Handshake => ("handshake", 0, ""),
            RunPhase::Calibrating(k, name) => ("calibrating", k, name),
            RunPhase::Running => ("running", 0, ""),
            RunPhase::Stopped => ("stopped", 0, ""),
        };
        let report = self.host.session().map(|s| s.report());
        let step = self.last_step.as_ref();
        let mode = if calibration_step > 0 { cal_name.to_string() } else { step.map_or("", |s| s.mode).to_string() };
        RigStatus {
            phase: phase.to_string(),
            calibration_step,
            mode,
            t_s: report.map_or(0.0, |r| r.run_s),
            q: step.and_then(|s| s.state).map_or([0.0; 2], |s| s.q),
            dq: step.and_then(|s| s.state).map_or([0.0; 2], |s| s.dq),
            voltage_v: step.map_or(0.0, |s| s.voltage_v),
            energy_j: step.and_then(|s| s.energy_j).map(|(e, t)| [e, t]),
            balancing: report.is_some_and(|r| r.balancing_at_end),
            balance_s: report.map_or(0.0, |r| r.balance_s),
            latency_p50_us: lat.quantile(0.5),
            latency_p99_us: lat.quantile(0.99),
            latency_max_us: lat.max_us(),
            deadline_misses: self.host.deadline_misses(),
            states: c.states,
            missed_periods: c.missed_periods,
            decode_errors: c.decode_errors,
            cmd_missing: c.device_cmd_missing,
            cmd_late: c.device_cmd_late,
            recorded: self.host.recorded_rows(),
            gains_updates: self.host.gains_updates(),
        }
    }
}

#[cfg(test)]
mod tests;
