//! [`RigHost`] on recorded frame streams: the bridge firmware's logic ([`Runner`]) in front of a
//! simulated plant produces the bytes, a tick at a time, and a test may drop, corrupt or hold them back
//! or raise a device fault before they reach the host.

use core::convert::Infallible;
use lab_core::control::explore::ExplorationSettings;
use lab_core::control::safety::SafetyConfig;
use lab_core::control::ControlGains;
use lab_core::control::FeedbackSettings;
use lab_core::dataset::Dataset;
use lab_core::model::State;
use lab_core::protocol::bridge::{Output, Readings};
use lab_core::protocol::frame::features;
use lab_core::protocol::frame::{status, DeviceKind, Frame, Info};
use lab_core::protocol::host::{Fault, HostStop, LinkConfig};
use lab_core::protocol::Decoder;
use lab_core::protocol::{
    PlainDevice, Runner, RunnerEvent, RunnerHooks, DEFAULT_WATCHDOG_PERIODS, PROTOCOL_MINOR, PROTOCOL_VERSION, TICK_HZ,
};
use lab_core::rig::host_step::*;
use lab_core::rig::session::StopCause;
use lab_core::rig::PolicyKind;
use lab_core::sensor::Encoder;
use lab_core::sim::{Plant, PlantConfig, PlantMode, CONTROL_PERIOD_S};
use lab_core::systems::{AnalyticModel, System};

/// Collects the bridge's replies (Info) to send back to the host.
struct Replies(Vec<u8>);

impl RunnerHooks for Replies {
    type Error = Infallible;
    fn event(&mut self, event: RunnerEvent<'_>) -> Result<(), Infallible> {
        if let RunnerEvent::Handled { reply: Some(w), .. } = event {
            self.0.extend_from_slice(w.as_bytes());
        }
        Ok(())
    }
}

/// What a test does to one tick's State frame on its way to the host.
#[derive(Clone, Copy, PartialEq)]
enum Fate {
    Send,
    Drop,
    Corrupt,
}

struct Rig {
    plant: Plant,
    encoders: [Encoder; 2],
    origin: [i64; 2],
    runner: Runner<PlainDevice>,
    host: RigHost,
    now_us: u64,
    /// Every frame the host wrote, decoded.
    written: Vec<Frame>,
    written_decoder: Decoder,
    device_flags: u16,
}

fn info() -> Info {
    Info {
        version: PROTOCOL_VERSION,
        nonce: 0,
        minor: PROTOCOL_MINOR,
        device: DeviceKind::Furuta,
        features: features::EMULATED,
        counts_per_rev: [2048, 2048],
        travel_um_per_rev: 0,
        tick_hz: TICK_HZ,
        watchdog_periods: DEFAULT_WATCHDOG_PERIODS,
        max_voltage_mv: 10_000,
        full_scale_mv: 15_000,
        firmware_id_len: 0,
        firmware_id: [0; 32],
    }
}

fn settings(duration_s: Option<f64>, record: bool) -> RunSettings {
    let system = System::Furuta;
    let mut gains = ControlGains::for_system(system);
    gains.safety = SafetyConfig::for_model(&AnalyticModel::default_for(system));
    gains.feedback = FeedbackSettings::for_rig(Some(50.0), CONTROL_PERIOD_S, true);
    RunSettings {
        link: LinkConfig::default(),
        system,
        gains,
        policy: PolicyKind::SwingUp,
        calibrate: false,
        duration_s,
        exploration: ExplorationSettings::for_system(system),
        record,
        nan_at_s: None,
    }
}

impl Rig {
    fn new(settings: RunSettings) -> Self {
        let mut config = PlantConfig::new(System::Furuta, PlantMode::Ideal);
        config.actuation_delay = false;
        let initial = State::new([0.0, core::f64::consts::PI - 0.3], [0.0, 0.0]);
        let plant = Plant::new(config, initial, 3).expect("plant");
        let res = config.sensor.encoder_resolution;
        let encoders = [Encoder { resolution: res[0] }, Encoder { resolution: res[1] }];
        // The counters read 0 hanging at rest with the arm centred (what skipping calibration trusts).
        let origin = [encoders[0].counts(0.0), encoders[1].counts(core::f64::consts::PI)];
        let model = Box::new(AnalyticModel::default_for(System::Furuta));
        let host = RigHost::new(settings, model, 7, 0);
        Self {
            plant,
            encoders,
            origin,
            runner: Runner::new(info(), PlainDevice),
            host,
            now_us: 0,
            written: Vec::new(),
            written_decoder: Decoder::new(),
            device_flags: 0,
        }
    }

    /// Hand what the host wrote to the bridge (and keep a decoded copy).
    fn deliver(&mut self, out: &[u8]) {
        self.written.extend(self.written_decoder.feed(out).flatten());
        let mut replies = Replies(Vec::new());
        let _ = self.runner.feed(out, &mut replies);
        if !replies.0.is_empty() {
            let mut back = Vec::new();
            let r = self.host.on_bytes(&replies.0, self.now_us, &mut back);
            assert!(r.connected.is_some() || r.stopped.is_some());
            self.deliver(&back);
        }
    }

    /// One tick of 2 ms: the bridge's tick, the State frame's fate, the host's answer.
    fn tick(&mut self, fate: Fate) -> StepReport {
        self.now_us += 2000;
        let mut out = Vec::new();
        let mut report = self.host.poll(self.now_us, &mut out);
        self.deliver(&out);
        let output: Output = self.runner.begin_tick();
        let s = *self.plant.state();
        let counts = |axis: usize| (self.encoders[axis].counts(s.q[axis]) - self.origin[axis]) as i32;
        let readings = Readings {
            encoder_counts: [counts(0), counts(1)],
            tach_counts_per_s: 0,
            current_ma: 0,
            flags: self.device_flags,
        };
        let v = if output.amp_enable {
            output.voltage_v(info().full_scale_mv)
        } else {
            self.plant.motor().voltage_for_force(0.0, s.dq[0])
        };
        self.plant.step(v);
        let t_us = self.now_us as u32;
        if let Some((_, wire)) = self.runner.end_tick(&readings, t_us, false) {
            let mut bytes = wire.as_bytes().to_vec();
            match fate {
                Fate::Send => {}
                Fate::Drop => bytes.clear(),
                Fate::Corrupt => bytes[5] ^= 0x5A,
            }
            let mut out = Vec::new();
            let r = self.host.on_bytes(&bytes, self.now_us + 150, &mut out);
            if r.answered > 0 {
                self.host.record_latency(150.0);
            }
            self.deliver(&out);
            if r.stopped.is_some() {
                report.stopped = r.stopped;
            }
            if r.last_step.is_some() {
                report.last_step = r.last_step;
            }
            report.answered += r.answered;
            report.connected = report.connected.or(r.connected);
        }
        report
    }

    fn run_until_stop(&mut self, max_ticks: u32, fate: impl Fn(u32) -> Fate) -> Option<RunStop> {
        for k in 0..max_ticks {
            if let Some(s) = self.tick(fate(k)).stopped {
                // A few more ticks: the bridge's STREAM_END reaches the host.
                for _ in 0..5 {
                    self.tick(Fate::Send);
                }
                return Some(s);
            }
        }
        None
    }

    /// The frames after the last amplifier-on command: the safe command, then Stop.
    fn ended_safely(&self) -> bool {
        let Some(stop_at) = self.written.iter().position(|f| matches!(f, Frame::Stop)) else { return false };
        let before = &self.written[..stop_at];
        let last_cmd = before.iter().rev().find_map(|f| match f {
            Frame::Command(c) => Some(*c),
            _ => None,
        });
        let after_on = self.written[stop_at..].iter().any(|f| matches!(f, Frame::Command(c) if c.amp_enable()));
        last_cmd.is_some_and(|c| !c.amp_enable() && c.motor == 0) && !after_on && !self.runner.last_output().amp_enable
    }
}

#[test]
fn swings_up_and_balances_then_finishes_with_the_safe_stop_confirmed() {
    let mut rig = Rig::new(settings(Some(10.0), false));
    let stop = rig.run_until_stop(6000, |_| Fate::Send);
    let balanced_s = rig.host.session().and_then(|s| s.report().first_balance_s);
    assert_eq!(stop, Some(RunStop::Session(StopCause::Finished)));
    assert!(balanced_s.is_some_and(|t| t < 8.0), "balance engaged at {balanced_s:?}");
    assert!(rig.host.session().is_some_and(|s| s.report().balancing_at_end), "still balancing at the end");
    assert!(rig.ended_safely(), "the run ended with the safe command and Stop");
    assert!(rig.host.confirmed(), "the bridge's STREAM_END was seen");
    assert_eq!(rig.host.counters().device_cmd_missing, 0, "every command arrived in time");
    assert_eq!(rig.host.latency().count(), 5001, "one latency per answered State frame (the last one the safe answer)");
    assert_eq!(rig.host.latency().quantile(0.5), 150.0);
    assert_eq!(rig.host.deadline_misses(), 0);
    assert_eq!(rig.host.phase(), RunPhase::Stopped);
    assert_eq!(RunStop::Session(StopCause::Finished).code(), "finished");
}

#[test]
fn a_streak_of_bad_frames_stops_with_the_amplifier_off() {
    let mut rig = Rig::new(settings(None, false));
    // 1 s running, then five corrupted State frames in a row.
    let stop = rig.run_until_stop(2000, |k| if (500..505).contains(&k) { Fate::Corrupt } else { Fate::Send });
    let Some(RunStop::Link(Fault::DecodeErrorStreak { count, .. })) = stop else { panic!("stopped by {stop:?}") };
    assert_eq!(count, 5);
    assert_eq!(stop.as_ref().map(RunStop::code), Some("bad-frames"));
    assert!(rig.ended_safely());
    assert!(rig.written.iter().take(400).any(|f| matches!(f, Frame::Command(c) if c.amp_enable())), "it drove before");
}

#[test]
fn gaps_are_counted_and_the_run_goes_on() {
    let mut rig = Rig::new(settings(Some(4.0), false));
    let stop = rig.run_until_stop(3000, |k| if k % 10 == 9 { Fate::Drop } else { Fate::Send });
    assert_eq!(stop, Some(RunStop::Session(StopCause::Finished)));
    let c = rig.host.counters();
    assert!(c.missed_periods >= 190, "missed periods {}", c.missed_periods);
    assert!(rig.ended_safely());
}

#[test]
fn silence_stops_at_the_state_timeout() {
    let mut rig = Rig::new(settings(None, false));
    let stop = rig.run_until_stop(2000, |k| if k >= 600 { Fate::Drop } else { Fate::Send });
    assert!(matches!(stop, Some(RunStop::Link(Fault::StateTimeout { .. }))), "{stop:?}");
    assert!(rig.ended_safely());
}

#[test]
fn a_device_fault_stops_on_the_frame_that_reports_it() {
    let mut rig = Rig::new(settings(None, false));
    for _ in 0..500 {
        assert!(rig.tick(Fate::Send).stopped.is_none());
    }
    rig.device_flags = status::AMP_FAULT;
    let stop = rig.run_until_stop(10, |_| Fate::Send);
    assert!(matches!(stop, Some(RunStop::Link(Fault::DeviceFault { .. }))), "{stop:?}");
    let text = stop.as_ref().map(ToString::to_string).unwrap_or_default();
    assert!(text.contains("amp-fault"), "{text}");
    assert!(rig.ended_safely());
}

#[test]
fn a_nan_in_the_state_stops_with_the_safe_command() {
    let mut s = settings(None, false);
    s.nan_at_s = Some(1.0);
    let mut rig = Rig::new(s);
    let stop = rig.run_until_stop(2000, |_| Fate::Send);
    assert_eq!(stop, Some(RunStop::Session(StopCause::NonFinite)));
    assert!(rig.ended_safely());
}

#[test]
fn the_shells_stop_writes_the_safe_frames_once() {
    let mut rig = Rig::new(settings(None, false));
    for _ in 0..300 {
        rig.tick(Fate::Send);
    }
    let mut out = Vec::new();
    let r = rig.host.stop(HostStop::Interrupted, rig.now_us, &mut out);
    assert_eq!(r.stopped.as_ref().map(RunStop::code), Some("stopped"));
    let frames: Vec<Frame> = Decoder::new().feed(&out).flatten().collect();
    assert!(matches!(frames.as_slice(), [Frame::Command(c), Frame::Stop] if !c.amp_enable() && c.motor == 0));
    rig.deliver(&out);
    let mut again = Vec::new();
    assert!(rig.host.stop(HostStop::Interrupted, rig.now_us, &mut again).stopped.is_none());
    assert!(again.is_empty(), "nothing written twice");
    for _ in 0..5 {
        rig.tick(Fate::Send);
    }
    assert!(rig.host.confirmed() && rig.ended_safely());
}

#[test]
fn records_a_data_set_the_lab_reads_back() {
    let mut rig = Rig::new(settings(Some(2.0), true));
    rig.run_until_stop(2000, |_| Fate::Send);
    let d = rig.host.recording("test").expect("rows");
    assert!((995..=1001).contains(&d.len()), "{} rows", d.len());
    let back = Dataset::<2>::from_csv(&d.to_csv()).expect("parses");
    assert_eq!(back.len(), d.len());
    assert!(back.comments.iter().any(|c| c == "system=furuta"));
    assert!(d.samples.iter().skip(10).any(|s| s.tau[0].abs() > 1e-4), "motor force recorded");
}

#[test]
fn a_disconnect_stops_without_writing() {
    let mut rig = Rig::new(settings(None, false));
    for _ in 0..100 {
        rig.tick(Fate::Send);
    }
    let r = rig.host.on_disconnect(rig.now_us);
    assert_eq!(r.stopped.as_ref().map(RunStop::code), Some("disconnected"));
    let mut out = Vec::new();
    rig.host.poll(rig.now_us + 100_000, &mut out);
    assert!(out.is_empty() && rig.host.is_safe());
}

#[test]
fn the_latency_histogram_gives_nearest_rank_quantiles() {
    let mut h = LatencyHistogram::default();
    for us in 1..=100 {
        h.record(f64::from(us) * 10.0);
    }
    h.record(f64::NAN);
    assert_eq!(h.count(), 101);
    assert!((h.quantile(0.5) - 500.0).abs() <= 10.0, "{}", h.quantile(0.5));
    assert!((h.quantile(0.99) - 1000.0).abs() <= 10.0, "{}", h.quantile(0.99));
    h.record(5e6);
    assert_eq!(h.quantile(1.0), 5e6);
}

#[test]
fn live_gains_reach_the_policy_and_keep_the_runs_safety_limits() {
    let mut rig = Rig::new(settings(Some(8.0), false));
    for _ in 0..200 {
        rig.tick(Fate::Send);
    }
    let limit = rig.host.session().map(|s| s.gains().safety.voltage_limit_v);
    // The page's gains: no capture (balance never engages), and a safety block that must not count.
    let mut page = ControlGains::for_system(System::Furuta);
    page.capture.enter_angle_rad = 0.0;
    page.capture.exit_angle_rad = 0.0;
    page.safety.voltage_limit_v = 1e3;
    assert_eq!(rig.host.set_gains(&page), Ok(()));
    assert_eq!(rig.host.gains_updates(), 1);
    let g = rig.host.session().map(|s| *s.gains());
    assert_eq!(g.map(|g| g.safety.voltage_limit_v), limit, "the confirmed limit stays");
    assert_eq!(g.map(|g| g.capture.enter_angle_rad), Some(0.0));
    // Gains that do not validate are refused; the run keeps the last good ones.
    let mut bad = page;
    bad.balance.k[0] = f64::NAN;
    assert!(rig.host.set_gains(&bad).is_err_and(|e| e.contains("balance.k[0]")));
    assert_eq!(rig.host.gains_updates(), 1);
    let stop = rig.run_until_stop(5000, |_| Fate::Send);
    assert_eq!(stop, Some(RunStop::Session(StopCause::Finished)));
    let report = rig.host.session().map(|s| s.report());
    assert_eq!(report.and_then(|r| r.first_balance_s), None, "balance never engaged: {report:?}");
    assert!(rig.ended_safely());
    assert!(rig.host.set_gains(&page).is_err(), "nothing changes after the stop");
}
