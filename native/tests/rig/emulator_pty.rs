//! The emulator over a real pseudo-terminal: `lab-native emulate` runs as a process, a test-side host
//! loop (the core codec and `HostLink`, the serialport crate) talks to it, and the emulator's JSON log
//! says what it received and did. Timing is never asserted (ptys on these VMs have ms-scale p99): the
//! checks are on sequence numbers and on what was applied, which the protocol makes deterministic.

use crate::common::lock;
use lab_core::protocol::frame::{status, Command, Frame};
use lab_core::protocol::host::{Fault, HostStop, LinkConfig, LinkEvent, Sample};
use lab_core::protocol::{Decoder, HostLink};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

const FULL_SCALE_MV: i32 = 24_000;

struct Emulator {
    child: Child,
    dir: PathBuf,
    link: PathBuf,
    log: PathBuf,
}

impl Emulator {
    fn start(name: &str, extra: &[&str]) -> Self {
        let dir = std::env::temp_dir().join(format!("lab-emu-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("bridge");
        let log = dir.join("log.jsonl");
        let mut cmd = Process::new(env!("CARGO_BIN_EXE_lab-native"));
        cmd.args(["emulate", "--once", "--duration", "60", "--link"]).arg(&link).arg("--log").arg(&log);
        if !extra.contains(&"--plant") {
            // These tests were written against the ideal plant (exact, no stops).
            cmd.args(["--plant", "ideal"]);
        }
        cmd.args(extra).stdout(Stdio::piped()).stderr(Stdio::piped());
        let child = cmd.spawn().expect("start lab-native emulate");
        let t0 = Instant::now();
        while !link.exists() {
            assert!(t0.elapsed() < Duration::from_secs(10), "emulator did not create {}", link.display());
            std::thread::sleep(Duration::from_millis(10));
        }
        Self { child, dir, link, log }
    }

    /// Wait for the emulator to exit; returns its stderr.
    fn finish(mut self) -> (std::process::ExitStatus, String, Vec<Value>) {
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if t0.elapsed() > Duration::from_secs(20) {
                let _ = self.child.kill();
                panic!("emulator did not exit");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut err = String::new();
        self.child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
        let log = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines = log.lines().map(|l| serde_json::from_str(l).expect("log line is JSON")).collect();
        let _ = std::fs::remove_dir_all(&self.dir);
        (status, err, lines)
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The test's host: the core link over the serialport crate.
struct Host {
    port: serialport::TTYPort,
    link: HostLink,
    decoder: Decoder,
    clock: Instant,
    sent: Vec<Command>,
    /// States the link accepted in the handshake's last read, after `Connected`: `read` returns them
    /// first, so a test sees every State the link counted (else a frame lost just after the
    /// handshake is a missed period the test cannot account for).
    pending: Vec<Input>,
}

enum Input {
    State(Sample),
    Stopped(Fault),
    Disconnected,
}

impl Host {
    fn connect(path: &Path, config: LinkConfig) -> Self {
        let port = serialport::new(path.to_string_lossy(), 1_000_000)
            .timeout(Duration::from_millis(2))
            .open_native()
            .expect("open the emulator's pty");
        let clock = Instant::now();
        let link = HostLink::new(config, 0x5A5A, 0);
        let mut host = Self { port, link, decoder: Decoder::new(), clock, sent: Vec::new(), pending: Vec::new() };
        let t0 = Instant::now();
        loop {
            assert!(t0.elapsed() < Duration::from_secs(10), "no handshake: {:?}", host.link.phase());
            let now = host.now();
            if let Some(f) = host.link.poll(now).send {
                host.port.write_all(f.encode().as_bytes()).unwrap();
            }
            let mut buf = [0u8; 512];
            let n = host.port.read(&mut buf).unwrap_or(0);
            let rs: Vec<_> = host.decoder.feed(&buf[..n]).collect();
            let mut connected = false;
            for f in rs.into_iter().flatten() {
                match host.link.on_frame(&f, now) {
                    LinkEvent::Connected(_) => connected = true,
                    LinkEvent::State(s) => host.pending.push(Input::State(s)),
                    LinkEvent::SafeStop(f) => host.pending.push(Input::Stopped(f)),
                    _ => {}
                }
            }
            if connected {
                return host;
            }
        }
    }

    fn now(&self) -> u64 {
        self.clock.elapsed().as_micros() as u64
    }

    /// Read what is there (up to the read timeout) and return what the link made of it.
    fn read(&mut self) -> Vec<Input> {
        let mut out = std::mem::take(&mut self.pending);
        if let Some(f) = self.link.poll(self.now()).stopped {
            out.push(Input::Stopped(f));
        }
        let mut buf = [0u8; 1024];
        let n = match self.port.read(&mut buf) {
            Ok(0) => {
                self.link.on_disconnect();
                out.push(Input::Disconnected);
                return out;
            }
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => 0,
            Err(_) => {
                self.link.on_disconnect();
                out.push(Input::Disconnected);
                return out;
            }
        };
        let rs: Vec<_> = self.decoder.feed(&buf[..n]).collect();
        for r in rs {
            let now = self.now();
            let ev = match r {
                Ok(f) => self.link.on_frame(&f, now),
                Err(e) => self.link.on_decode_error(&e, now),
            };
            match ev {
                LinkEvent::State(s) => out.push(Input::State(s)),
                LinkEvent::SafeStop(f) => out.push(Input::Stopped(f)),
                _ => {}
            }
        }
        out
    }

    fn answer(&mut self, seq: u32, volts: f64, enable: bool) {
        let f = self.link.command(seq, volts, enable, [0, 40, 0]);
        if let Frame::Command(c) = f {
            self.sent.push(c);
        }
        self.port.write_all(f.encode().as_bytes()).unwrap();
    }

    /// Safe command and Stop, then read until the bridge confirms the end of the stream.
    fn stop_and_confirm(&mut self) -> bool {
        for f in self.link.safe_stop_frames() {
            if let Frame::Command(c) = f {
                self.sent.push(c);
            }
            self.port.write_all(f.encode().as_bytes()).unwrap();
        }
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            for i in self.read() {
                match i {
                    Input::State(s) if s.state.has(status::STREAM_END) => return true,
                    Input::Disconnected => return false,
                    _ => {}
                }
            }
        }
        false
    }
}

fn slow_host_config() -> LinkConfig {
    // Generous timeouts: the machine is shared and ptys jitter by milliseconds.
    LinkConfig { state_timeout_us: 2_000_000, decode_error_streak: 50, ..LinkConfig::default() }
}

fn ticks(log: &[Value]) -> BTreeMap<u64, &Value> {
    log.iter().filter(|v| v.get("event").is_none()).map(|v| (v["seq"].as_u64().unwrap(), v)).collect()
}

fn end_event(log: &[Value]) -> &Value {
    log.iter().find(|v| v["event"] == "end").expect("end event in the log")
}

/// The bridge's duty for a millivolt command (round to nearest at the emulated QUBE's 24 V full scale; the 10 V clamp is
/// not reached by these tests).
fn duty_for(mv: i16) -> i64 {
    let mv = i32::from(mv);
    i64::from((mv * 1000 + if mv >= 0 { FULL_SCALE_MV / 2 } else { -FULL_SCALE_MV / 2 }) / FULL_SCALE_MV)
}

#[test]
fn emulator_applies_each_command_one_tick_later_and_trips_the_watchdog() {
    let _guard = lock();
    let watchdog = 50u64; // ticks; large so a slow test host cannot trip it by accident
    let emu = Emulator::start("delay", &["--system", "furuta", "--watchdog-periods", &watchdog.to_string()]);
    let mut host = Host::connect(&emu.link, slow_host_config());
    // Phase A: answer 300 State frames with a distinct small voltage each, amplifier on.
    let mut answered = 0;
    let mut last_answered = 0u32;
    while answered < 300 {
        for i in host.read() {
            if let Input::State(s) = i {
                let k = s.state.seq;
                let volts = 0.05 * f64::from(k % 20) - 0.5;
                host.answer(k, volts, true);
                answered += 1;
                last_answered = k;
            }
            if let Input::Stopped(f) = i {
                panic!("link stopped during phase A: {f}");
            }
        }
    }
    // Phase B: go quiet; the bridge must hold, then trip its watchdog; the link sees it and stops.
    let t0 = Instant::now();
    let watchdog_seen = loop {
        assert!(t0.elapsed() < Duration::from_secs(10), "no watchdog");
        let mut seen = None;
        for i in host.read() {
            if let Input::State(s) = i {
                if s.state.has(status::WATCHDOG) {
                    seen = Some(s.state);
                }
            }
        }
        if let Some(s) = seen {
            break s;
        }
    };
    assert!(!watchdog_seen.has(status::AMP_ENABLED));
    assert!(matches!(host.link.fault(), Some(Fault::DeviceFault { status, .. }) if status & status::WATCHDOG != 0));
    // Phase C: disarm and stop; the bridge confirms.
    assert!(host.stop_and_confirm(), "no STREAM_END");
    let sent = host.sent.clone();
    drop(host);
    let (exit, err, log) = emu.finish();
    assert!(exit.success(), "emulator failed: {err}");

    // The emulator received exactly the commands the host sent, in order.
    let received: Vec<(u64, i64, u64)> = log
        .iter()
        .filter(|v| v["event"] == "command")
        .map(|v| (v["seq"].as_u64().unwrap(), v["motor"].as_i64().unwrap(), v["flags"].as_u64().unwrap()))
        .collect();
    let expected: Vec<(u64, i64, u64)> =
        sent.iter().map(|c| (u64::from(c.seq), i64::from(c.motor), u64::from(c.flags))).collect();
    assert_eq!(received, expected);
    let sent_mv: BTreeMap<u64, i16> = sent.iter().map(|c| (u64::from(c.seq), c.motor)).collect();

    // Every tick drove exactly the command it reports, and commands act one tick after their State.
    let ticks = ticks(&log);
    let (mut on_time, mut late, mut missing) = (0, 0, 0);
    for (&seq, t) in &ticks {
        let st = t["status"].as_u64().unwrap() as u16;
        let applied = t["applied_seq"].as_u64().unwrap();
        if t["amp"].as_bool().unwrap() {
            assert_eq!(
                t["duty"].as_i64().unwrap(),
                duty_for(sent_mv[&applied]),
                "tick {seq}: duty of command {applied}"
            );
        }
        if st & status::CMD_MISSING != 0 || applied == u64::from(u32::MAX) || st & status::STREAM_END != 0 {
            missing += 1;
        } else if st & status::CMD_LATE != 0 {
            assert_eq!(applied, seq - 2, "tick {seq}: a late command answers the State before the latest");
            late += 1;
        } else {
            assert_eq!(applied, seq - 1, "tick {seq}: the command applied answers the previous State");
            on_time += 1;
        }
    }
    println!("{on_time} ticks with the command on time, {late} late, {missing} without a new command");
    assert!(on_time + late >= 250, "most of the 300 commands were applied ({on_time} + {late})");

    // Watchdog: the first WATCHDOG tick W follows exactly N ticks without a command, after a fresh one.
    let w = watchdog_seen.seq as u64;
    assert!(w > u64::from(last_answered), "tripped only after the host went quiet");
    for s in w - watchdog + 1..w {
        let t = ticks[&s];
        let st = t["status"].as_u64().unwrap() as u16;
        assert!(st & status::CMD_MISSING != 0 && t["amp"].as_bool().unwrap(), "tick {s} holds the last command");
        assert_eq!(st & status::WATCHDOG, 0);
    }
    let before = ticks[&(w - watchdog)];
    assert_eq!(before["status"].as_u64().unwrap() as u16 & status::CMD_MISSING, 0, "tick W − N applied a command");
    assert!(!ticks[&w]["amp"].as_bool().unwrap() && ticks[&w]["duty"] == 0, "tick W is safe");
    // After the trip everything is safe, and the stream ends safe.
    assert!(ticks.range(w..).all(|(_, t)| !t["amp"].as_bool().unwrap()));
    let last = ticks.values().last().unwrap();
    assert_ne!(last["status"].as_u64().unwrap() as u16 & status::STREAM_END, 0);
    let end = end_event(&log);
    assert_eq!(end["watchdog_trips"], 1);
    assert_eq!(end["reason"], "stream ended");
}

#[test]
fn injected_frame_faults_reach_the_host_exactly() {
    let _guard = lock();
    let emu = Emulator::start("faults", &["--system", "cartpole", "--faults", "drop=5%,corrupt=5%,late=3%,seed=3"]);
    let mut host = Host::connect(&emu.link, slow_host_config());
    let mut seen = BTreeSet::new();
    while seen.len() < 600 {
        for i in host.read() {
            match i {
                Input::State(s) => {
                    seen.insert(u64::from(s.state.seq));
                    host.answer(s.state.seq, 0.0, false);
                }
                Input::Stopped(f) => panic!("link stopped: {f}"),
                Input::Disconnected => panic!("disconnected"),
            }
        }
    }
    let counters = *host.link.counters();
    host.link.stop(HostStop::Finished);
    assert!(host.stop_and_confirm());
    drop(host);
    let (exit, err, log) = emu.finish();
    assert!(exit.success(), "{err}");
    let ticks = ticks(&log);
    let (first, last) = (*seen.first().unwrap(), *seen.last().unwrap());
    let mut lost = 0;
    let mut corrupted = 0;
    for (&seq, t) in ticks.range(first..=last) {
        let fate = t["fate"].as_str().unwrap();
        match fate {
            "sent" | "late" => assert!(seen.contains(&seq), "State {seq} ({fate}) did not reach the host"),
            "dropped" | "corrupted" => {
                assert!(!seen.contains(&seq), "State {seq} was {fate}, yet the host accepted it");
                lost += 1;
                corrupted += u64::from(fate == "corrupted");
            }
            other => panic!("unexpected fate {other}"),
        }
    }
    let end = end_event(&log);
    println!("host: {counters:?}; emulator fates: {}", end["fates"]);
    assert!(corrupted > 0 && end["fates"]["late"].as_u64().unwrap() > 0, "the faults were exercised");
    // The host counted every lost frame as a missed period, and nothing else.
    assert_eq!(counters.missed_periods, lost);
    // Each corrupted frame is at least one undecodable segment (two if a flipped byte became 0x00).
    assert!(counters.decode_errors >= corrupted && counters.decode_errors <= 2 * corrupted + 2, "{counters:?}");
    assert_eq!(counters.out_of_order, 0, "a late frame is delayed, not reordered");
}

#[test]
fn injected_amp_fault_makes_the_next_tick_safe_and_stops_the_host() {
    let _guard = lock();
    let emu =
        Emulator::start("ampfault", &["--system", "furuta", "--faults", "ampfault@0.3", "--watchdog-periods", "50"]);
    let mut host = Host::connect(&emu.link, slow_host_config());
    let t0 = Instant::now();
    let fault = loop {
        assert!(t0.elapsed() < Duration::from_secs(10), "no fault");
        let mut f = None;
        for i in host.read() {
            if let Input::State(s) = i {
                host.answer(s.state.seq, 1.0, true); // safe automatically once the link stopped
                f = f.or(s.fault);
            }
        }
        if let Some(f) = f {
            break f;
        }
    };
    assert!(matches!(fault, Fault::DeviceFault { status, .. } if status & status::AMP_FAULT != 0), "{fault}");
    assert!(fault.to_string().contains("amp-fault"), "{fault}");
    assert!(host.stop_and_confirm());
    drop(host);
    let (exit, err, log) = emu.finish();
    assert!(exit.success(), "{err}");
    let ticks = ticks(&log);
    let first = ticks.values().find(|t| t["status"].as_u64().unwrap() as u16 & status::AMP_FAULT != 0).unwrap();
    let f = first["seq"].as_u64().unwrap();
    assert!(ticks[&(f - 1)]["amp"].as_bool().unwrap(), "driving before the fault");
    assert!(ticks.range(f + 1..).all(|(_, t)| !t["amp"].as_bool().unwrap()), "safe from the tick after the fault");
    let end = end_event(&log);
    assert!(end["host_safe_after_fault_ticks"].as_u64().is_some(), "the host sent a safe command after the fault");
    println!("host answered the fault with a safe command after {} ticks", end["host_safe_after_fault_ticks"]);
}

#[test]
fn injected_disconnect_is_seen_as_the_port_going_away() {
    let _guard = lock();
    let emu = Emulator::start("disconnect", &["--system", "furuta", "--faults", "disconnect@0.2"]);
    let mut host = Host::connect(&emu.link, slow_host_config());
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(10), "no disconnect");
        let inputs = host.read();
        if inputs.iter().any(|i| matches!(i, Input::Disconnected)) {
            break;
        }
        for i in inputs {
            if let Input::State(s) = i {
                host.answer(s.state.seq, 0.0, false);
            }
        }
    }
    assert_eq!(host.link.fault(), Some(Fault::Disconnected));
    drop(host);
    let (exit, err, log) = emu.finish();
    assert!(exit.success(), "{err}");
    assert_eq!(end_event(&log)["reason"], "injected disconnect");
}

#[test]
fn probe_handshakes_streams_and_stops_an_emulated_bridge() {
    let _guard = lock();
    let emu = Emulator::start("probe", &["--system", "cartpole"]);
    let out = Process::new(env!("CARGO_BIN_EXE_lab-native"))
        .args(["probe", "--periods", "200", "--json", "--device"])
        .arg(&emu.link)
        .output()
        .unwrap();
    assert!(out.status.success(), "probe failed: {}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["device"], "cartpole");
    assert_eq!(v["answered"], 200);
    assert_eq!(v["stream_ended"], true);
    assert_eq!(v["fault_is_error"], false);
    let (exit, _, log) = emu.finish();
    assert!(exit.success());
    // The probe never drives: every tick's output was safe.
    assert!(ticks(&log).values().all(|t| !t["amp"].as_bool().unwrap()));
}

#[test]
fn probe_live_shows_the_encoders_counting_as_the_pendulum_swings() {
    let _guard = lock();
    // Powered up with the pendulum held at 2.6 rad and let go: it swings, the arm stays.
    let emu = Emulator::start("probe-live", &["--system", "furuta", "--initial", "0,2.6,0,0"]);
    let out = Process::new(env!("CARGO_BIN_EXE_lab-native"))
        .args(["probe", "--live", "--periods", "1200", "--device"])
        .arg(&emu.link)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "probe failed: {err}");
    // Not a terminal: one live line a second, each with both encoders in counts and degrees.
    let live: Vec<&str> = err.lines().filter(|l| l.starts_with("enc0 ")).collect();
    assert!(live.len() >= 2, "{err}");
    assert!(live.iter().all(|l| l.contains("enc1 ") && l.contains("°") && l.contains("status ")), "{err}");
    let range = err.lines().find(|l| l.starts_with("encoder ranges:")).expect("range line");
    // "encoder ranges: enc0 LO…HI, enc1 LO…HI counts"
    let enc1 = range.split("enc1 ").nth(1).and_then(|t| t.strip_suffix(" counts")).expect("enc1 range");
    let (lo1, hi1) = enc1.split_once('…').expect("LO…HI");
    let (lo1, hi1): (i64, i64) = (lo1.parse().unwrap(), hi1.parse().unwrap());
    assert!(hi1 - lo1 > 50, "the pendulum's counts moved: {range}");
    let (exit, _, log) = emu.finish();
    assert!(exit.success());
    assert!(ticks(&log).values().all(|t| !t["amp"].as_bool().unwrap()), "probe --live never drives");
}

#[test]
fn bad_arguments_fail_with_clear_messages() {
    let run = |args: &[&str]| {
        let out = Process::new(env!("CARGO_BIN_EXE_lab-native")).args(args).output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (code, err) = run(&["emulate", "--system", "furuta", "--faults", "drop=0.1,stall=2"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--faults: item 2 `stall=2`") && err.contains("takes a time"), "{err}");
    let (code, err) = run(&["emulate", "--system", "furuta", "--plant", "granite"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("unknown plant `granite`"), "{err}");
    let (code, err) = run(&["emulate", "--system", "pendulum"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("unknown system `pendulum`"), "{err}");
    let (code, err) = run(&["probe", "--device", "/nonexistent/ttyACM9", "--periods", "1"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("/nonexistent/ttyACM9") && err.contains("cannot open"), "{err}");
    let (code, out) = {
        let o = Process::new(env!("CARGO_BIN_EXE_lab-native")).arg("ports").output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stdout).into_owned())
    };
    assert_eq!(code, Some(0));
    assert!(out.contains("Serial ports:") && out.contains("ModemManager"), "{out}");
}
