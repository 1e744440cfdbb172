//! [`RigLoop`] on frame streams from the bridge firmware's logic ([`Runner`]) with a device at rest:
//! the messages for the page, the stop paths, the transport failing.

use super::*;
use lab_core::protocol::bridge::Readings;
use lab_core::protocol::frame::{features, DeviceKind, Frame, Info};
use lab_core::protocol::{Decoder, PlainDevice, Runner, RunnerEvent, RunnerHooks};
use std::cell::RefCell;
use std::convert::Infallible;
use std::rc::Rc;

/// What the loop wrote, shared with the test.
#[derive(Clone, Default)]
struct Wire {
    bytes: Rc<RefCell<Vec<u8>>>,
    fail: Rc<RefCell<bool>>,
    closed: Rc<RefCell<bool>>,
}

impl Transport for Wire {
    fn send(&mut self, bytes: &[u8]) -> Result<(), String> {
        if *self.fail.borrow() {
            return Err("gone".into());
        }
        self.bytes.borrow_mut().extend_from_slice(bytes);
        Ok(())
    }
    fn close(&mut self) {
        *self.closed.borrow_mut() = true;
    }
}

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

fn info() -> Info {
    Info {
        version: 1,
        nonce: 0,
        minor: 0,
        device: DeviceKind::Furuta,
        features: features::EMULATED,
        counts_per_rev: [2048, 2048],
        travel_um_per_rev: 0,
        tick_hz: 500,
        watchdog_periods: 5,
        max_voltage_mv: 10_000,
        full_scale_mv: 15_000,
        firmware_id_len: 0,
        firmware_id: [0; 32],
    }
}

fn start_request() -> RigRequest {
    RigRequest::Start {
        transport: RigTransport::Relay { url: "ws://127.0.0.1:1".into() },
        system: "furuta".into(),
        model: None,
        model_name: "analytic".into(),
        gains: serde_json::to_string(&ControlGains::for_system(System::Furuta)).unwrap_or_default(),
        voltage_limit_v: 5.0,
        policy: "swingup".into(),
        calibrate: false,
        duration_s: None,
        record: true,
        seed: 1,
        state_timeout_ms: None,
        test_hook: None,
    }
}

struct Bench {
    lp: RigLoop<Wire>,
    wire: Wire,
    runner: Runner<PlainDevice>,
    now: u64,
    msgs: Vec<RigResponse>,
    seen: usize,
}

impl Bench {
    fn new() -> Self {
        let plan = plan(&start_request()).expect("plan");
        let wire = Wire::default();
        let (lp, msgs) = RigLoop::start(plan, wire.clone(), 3, 0);
        let mut b = Self { lp, wire, runner: Runner::new(info(), PlainDevice), now: 0, msgs, seen: 0 };
        b.pass_to_bridge();
        b
    }

    /// What the loop wrote since the last call goes to the bridge; its replies come back.
    fn pass_to_bridge(&mut self) {
        let bytes: Vec<u8> = self.wire.bytes.borrow()[self.seen..].to_vec();
        self.seen += bytes.len();
        let mut r = Replies(Vec::new());
        let _ = self.runner.feed(&bytes, &mut r);
        if !r.0.is_empty() {
            let now = self.now;
            let m = self.lp.on_bytes(&r.0, now, || now + 200);
            self.msgs.extend(m);
            self.pass_to_bridge();
        }
    }

    fn tick(&mut self, send_state: bool) {
        self.now += 2000;
        let m = self.lp.tick(self.now);
        self.msgs.extend(m);
        self.pass_to_bridge();
        self.runner.begin_tick();
        let readings = Readings::default();
        if let Some((_, wire)) = self.runner.end_tick(&readings, self.now as u32, false) {
            if send_state {
                let now = self.now;
                let m = self.lp.on_bytes(wire.as_bytes(), now, || now + 200);
                self.msgs.extend(m);
                self.pass_to_bridge();
            }
        }
    }

    fn stopped(&self) -> Option<(String, String, bool)> {
        self.msgs.iter().find_map(|m| match m {
            RigResponse::Stopped { code, reason, confirmed, .. } => Some((code.clone(), reason.clone(), *confirmed)),
            _ => None,
        })
    }

    fn written(&self) -> Vec<Frame> {
        Decoder::new().feed(&self.wire.bytes.borrow()).flatten().collect()
    }

    /// `event` (a stop of some kind, now) writes the safe command and Stop in the same call.
    fn assert_safe_frames_from(&mut self, event: impl FnOnce(&mut RigLoop<Wire>, u64) -> Vec<RigResponse>) {
        let n_before = self.written().len();
        let m = event(&mut self.lp, self.now);
        self.msgs.extend(m);
        let frames = self.written();
        assert!(
            matches!(&frames[n_before..], [Frame::Command(c), Frame::Stop] if !c.amp_enable() && c.motor == 0),
            "the safe command and Stop in the same call: {:?}",
            &frames[n_before..]
        );
    }
}

#[test]
fn connects_answers_reports_and_stops_from_the_page_with_the_safe_frames() {
    let mut b = Bench::new();
    for _ in 0..300 {
        b.tick(true);
    }
    assert!(b.msgs.iter().any(|m| matches!(m, RigResponse::Connected { tick_hz: 500, .. })));
    let status = b.msgs.iter().rev().find_map(|m| match m {
        RigResponse::Status(s) => Some(s.clone()),
        _ => None,
    });
    let s = status.expect("a status");
    assert_eq!(s.phase, "running");
    assert!(s.states > 200 && s.latency_p50_us >= 200.0 && s.latency_p50_us <= 210.0, "{s:?}");
    assert!(b
        .msgs
        .iter()
        .any(|m| matches!(m, RigResponse::States { rows } if rows.len() % 6 == 0 && !rows.is_empty())));
    b.assert_safe_frames_from(|lp, now| lp.stop("button", now));
    b.pass_to_bridge();
    for _ in 0..5 {
        b.tick(true);
    }
    let (code, reason, confirmed) = b.stopped().expect("stopped");
    assert_eq!(code, "stopped");
    assert!(reason.contains("button"), "{reason}");
    assert!(confirmed, "the bridge's STREAM_END");
    assert!(b.lp.is_done() && *b.wire.closed.borrow());
    assert!(b.msgs.iter().any(|m| matches!(m, RigResponse::Recording { rows, .. } if *rows > 200)));
    assert!(!b.runner.last_output().amp_enable);
}

#[test]
fn silence_stops_at_the_state_timeout_and_reports_it() {
    let mut b = Bench::new();
    for k in 0..200 {
        b.tick(k < 100);
    }
    let (code, reason, _) = b.stopped().expect("stopped");
    assert_eq!(code, "timeout", "{reason}");
    assert!(b.written().iter().any(|f| matches!(f, Frame::Stop)));
}

#[test]
fn a_port_that_fails_ends_the_run_as_disconnected() {
    let mut b = Bench::new();
    for _ in 0..100 {
        b.tick(true);
    }
    *b.wire.fail.borrow_mut() = true;
    for _ in 0..10 {
        b.tick(true);
    }
    let (code, _, _) = b.stopped().expect("stopped");
    assert_eq!(code, "disconnected");
}

/// A rejected read (Web Serial's buffer overrun, framing, parity or break errors end the read
/// stream, not the port) was handled as a lost port: nothing was written, and the bridge held the last
/// command until its watchdog tripped. The safe command and Stop now go out first.
#[test]
fn regression_a_failed_read_sends_the_safe_frames_before_ending_the_run() {
    let mut b = Bench::new();
    for _ in 0..100 {
        b.tick(true);
    }
    assert!(b.runner.last_output().amp_enable, "running, the amplifier on");
    b.assert_safe_frames_from(RigLoop::on_read_failed);
    b.pass_to_bridge();
    b.tick(false); // the bridge applies a command at its next tick
    assert!(!b.runner.last_output().amp_enable, "the bridge switched the amplifier off");
    let (code, reason, _) = b.stopped().expect("stopped");
    assert!(reason.contains("read failed"), "{code}: {reason}");
    assert!(b.lp.is_done() && *b.wire.closed.borrow());
}

#[test]
fn the_plan_refuses_what_it_cannot_run() {
    let mut r = start_request();
    if let RigRequest::Start { voltage_limit_v, .. } = &mut r {
        *voltage_limit_v = 12.0;
    }
    assert!(plan(&r).err().is_some_and(|e| e.contains("voltage limit")));
    let mut r = start_request();
    if let RigRequest::Start { model, .. } = &mut r {
        *model = Some("{\"format\": \"nonsense\"}".into());
    }
    assert!(plan(&r).err().is_some_and(|e| e.contains("model")));
    let mut r = start_request();
    if let RigRequest::Start { system, .. } = &mut r {
        *system = "robot".into();
    }
    assert!(plan(&r).is_err());
    assert!(plan(&RigRequest::Stop { reason: "x".into() }).is_err());
}

#[test]
fn live_gains_are_taken_and_bad_ones_refused_with_a_notice() {
    let mut b = Bench::new();
    for _ in 0..100 {
        b.tick(true);
    }
    let mut g = ControlGains::for_system(System::Furuta);
    g.swing_up.energy_gain *= 2.0;
    g.safety.voltage_limit_v = 100.0;
    let json = serde_json::to_string(&g).unwrap_or_default();
    assert!(b.lp.set_gains(&json).is_empty());
    let run = b.lp.host().session().map(|s| *s.gains());
    assert_eq!(run.map(|r| r.swing_up.energy_gain), Some(g.swing_up.energy_gain));
    assert_eq!(run.map(|r| r.safety.voltage_limit_v), Some(5.0), "the confirmed limit stays");
    let refused = b.lp.set_gains("{\"swing_up\": 3}");
    assert!(matches!(refused.as_slice(), [RigResponse::Notice { message }] if message.contains("kept its gains")));
    for _ in 0..60 {
        b.tick(true);
    }
    assert_eq!(b.lp.status().gains_updates, 1);
    assert!(b.stopped().is_none(), "the run goes on");
}

/// A recorded stream (the bridge's bytes of a run) replayed into a fresh loop, cut into chunks of
/// every size Web Serial may deliver, with damaged bytes spliced in: the loop answers every State frame
/// it can decode, once, and a damaged streak ends the run with the safe frames.
#[test]
fn a_recorded_stream_replays_in_any_chunking_and_damage_stops_it_safely() {
    // Record: the bridge's Info and 400 State frames, as they came off the wire.
    let mut b = Bench::new();
    let mut recorded: Vec<Vec<u8>> = Vec::new();
    for _ in 0..400 {
        b.now += 2000;
        b.pass_to_bridge();
        b.runner.begin_tick();
        if let Some((_, wire)) = b.runner.end_tick(&Readings::default(), b.now as u32, false) {
            let bytes = wire.as_bytes().to_vec();
            let now = b.now;
            let m = b.lp.on_bytes(&bytes, now, || now + 200);
            b.msgs.extend(m);
            recorded.push(bytes);
        }
    }
    assert_eq!(recorded.len(), 400);
    let hello_reply = {
        let mut fresh = Runner::new(info(), PlainDevice);
        let mut r = Replies(Vec::new());
        let hello: Vec<u8> = {
            let wire = Wire::default();
            let (_lp, _) = RigLoop::start(plan(&start_request()).expect("plan"), wire.clone(), 3, 0);
            let bytes = wire.bytes.borrow().clone();
            bytes
        };
        let _ = fresh.feed(&hello, &mut r);
        r.0
    };
    assert!(!hello_reply.is_empty(), "the bridge answered the Hello");
    let stream: Vec<u8> = recorded.concat();
    for chunk in [1usize, 3, 7, 64, 4096] {
        let wire = Wire::default();
        let (mut lp, _) = RigLoop::start(plan(&start_request()).expect("plan"), wire.clone(), 3, 0);
        lp.on_bytes(&hello_reply, 1000, || 1200);
        for (k, c) in stream.chunks(chunk).enumerate() {
            let t = 2000 + k as u64 * 10;
            lp.on_bytes(c, t, || t + 100);
        }
        let s = lp.status();
        assert_eq!(s.states, 400, "chunks of {chunk}: {s:?}");
        assert_eq!(s.decode_errors, 0, "chunks of {chunk}");
        let commands =
            Decoder::new().feed(&wire.bytes.borrow()).flatten().filter(|f| matches!(f, Frame::Command(_))).count();
        assert_eq!(commands, 400, "one command per State frame, chunks of {chunk}");
        assert!(lp.host().stopped().is_none());
    }
    // Damage: from frame 200 on, every State frame's bytes flipped; the bad-frame streak stops it.
    let wire = Wire::default();
    let (mut lp, _) = RigLoop::start(plan(&start_request()).expect("plan"), wire.clone(), 3, 0);
    lp.on_bytes(&hello_reply, 1000, || 1200);
    let mut msgs = Vec::new();
    for (k, f) in recorded.iter().enumerate() {
        let mut f = f.clone();
        if k >= 200 {
            let i = f.len() / 2;
            f[i] ^= 0x5A;
        }
        let t = 2000 + k as u64 * 2000;
        msgs.extend(lp.on_bytes(&f, t, || t + 100));
        msgs.extend(lp.tick(t + 1000));
    }
    for k in 0..100u64 {
        msgs.extend(lp.tick(900_000 + k * 5000));
    }
    let stopped = msgs.iter().find_map(|m| match m {
        RigResponse::Stopped { code, .. } => Some(code.clone()),
        _ => None,
    });
    assert_eq!(stopped.as_deref(), Some("bad-frames"));
    let frames: Vec<Frame> = Decoder::new().feed(&wire.bytes.borrow()).flatten().collect();
    let stop_at = frames.iter().position(|f| matches!(f, Frame::Stop)).expect("a Stop");
    assert!(
        matches!(frames[stop_at - 1], Frame::Command(c) if !c.amp_enable() && c.motor == 0),
        "the safe command, then Stop"
    );
    assert!(!frames[stop_at..].iter().any(|f| matches!(f, Frame::Command(c) if c.amp_enable())));
}

#[test]
fn the_test_hooks_provoke_a_nan_stop_and_a_due_panic() {
    let mut r = start_request();
    if let RigRequest::Start { test_hook, .. } = &mut r {
        *test_hook = Some("nan@0.2".into());
    }
    let p = plan(&r).expect("plan");
    assert_eq!(p.settings.nan_at_s, Some(0.2));
    let wire = Wire::default();
    let (lp, msgs) = RigLoop::start(p, wire.clone(), 3, 0);
    let mut b = Bench { lp, wire, runner: Runner::new(info(), PlainDevice), now: 0, msgs, seen: 0 };
    b.pass_to_bridge();
    for _ in 0..300 {
        b.tick(true);
    }
    let (code, reason, confirmed) = b.stopped().expect("stopped");
    assert_eq!(code, "non-finite", "{reason}");
    assert!(reason.contains("NaN") && confirmed, "{reason}");
    let mut r = start_request();
    if let RigRequest::Start { test_hook, .. } = &mut r {
        *test_hook = Some("panic@0.1".into());
    }
    let wire = Wire::default();
    let (lp, msgs) = RigLoop::start(plan(&r).expect("plan"), wire.clone(), 3, 0);
    let mut b = Bench { lp, wire, runner: Runner::new(info(), PlainDevice), now: 0, msgs, seen: 0 };
    b.pass_to_bridge();
    assert!(!b.lp.panic_due());
    for _ in 0..80 {
        b.tick(true);
    }
    assert!(b.lp.panic_due(), "0.16 s into the run");
    for hook in ["nan", "boom@1", "nan@-1", "panic@x"] {
        let mut r = start_request();
        if let RigRequest::Start { test_hook, .. } = &mut r {
            *test_hook = Some(hook.into());
        }
        assert!(plan(&r).err().is_some_and(|e| e.contains("test hook")), "{hook}");
    }
}
