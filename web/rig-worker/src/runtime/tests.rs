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
    let n_before = b.written().len();
    let m = b.lp.stop("button", b.now);
    b.msgs.extend(m);
    let frames = b.written();
    assert!(
        matches!(&frames[n_before..], [Frame::Command(c), Frame::Stop] if !c.amp_enable() && c.motor == 0),
        "the safe command and Stop in the same call: {:?}",
        &frames[n_before..]
    );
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
