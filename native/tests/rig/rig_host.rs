//! The host (`lab-native --device …`) against the emulator over a real pseudo-terminal, each in its own
//! process: swing-up and balance of both systems with the analytic model (the QUBE with calibration),
//! every fault ending in the safe state with the recording kept, a clear message and the documented
//! exit code, and a recording that survives `kill -9`. The emulator's JSON-lines log is the witness of
//! what the bridge received and drove.
//!
//! Timing is never asserted beyond slack bounds in periods: these VMs have two shared cores and
//! millisecond-scale pty jitter. The emulators run with a 100-tick (200 ms) watchdog so that only the host's own
//! safe stop can explain a safe bridge shortly after a fault.

use crate::common::{lock, Scratch};
use lab_core::dataset::Dataset;
use lab_core::protocol::frame::status;
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Ticks the host may take to react after it can know of a fault (pty and scheduling slack).
const SLACK_TICKS: u64 = 25;

const AMP_ENABLE: u64 = 1;

fn send_signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a child process id this test spawned and has not reaped.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

struct Emulator {
    child: Child,
    link: PathBuf,
    log: PathBuf,
}

impl Emulator {
    fn start(scratch: &Scratch, extra: &[&str]) -> Self {
        Self::spawn(scratch, extra, true)
    }

    /// The emulator as a newcomer starts it: no `--plant` (the default, realistic plant).
    fn start_with_defaults(scratch: &Scratch, extra: &[&str]) -> Self {
        Self::spawn(scratch, extra, false)
    }

    fn spawn(scratch: &Scratch, extra: &[&str], ideal_unless_told: bool) -> Self {
        let dir = scratch.0.clone();
        let link = dir.join("bridge");
        let log = dir.join("emulator.jsonl");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_lab-native"));
        cmd.args(["emulate", "--once", "--duration", "90", "--watchdog-periods", "100", "--link"])
            .arg(&link)
            .arg("--log")
            .arg(&log);
        if ideal_unless_told && !extra.contains(&"--plant") {
            // These tests were written against the ideal plant (exact, no stops).
            cmd.args(["--plant", "ideal"]);
        }
        cmd.args(extra).stdout(Stdio::null()).stderr(Stdio::piped());
        let child = cmd.spawn().expect("start lab-native emulate");
        let t0 = Instant::now();
        while !link.exists() {
            assert!(t0.elapsed() < Duration::from_secs(10), "emulator did not create {}", link.display());
            std::thread::sleep(Duration::from_millis(10));
        }
        Self { child, link, log }
    }

    /// End the emulator (SIGTERM unless it already ended) and read its log.
    fn finish(mut self, terminate: bool) -> Log {
        if terminate {
            send_signal(self.child.id(), libc::SIGTERM);
        }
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
        assert!(status.success(), "emulator failed: {err}");
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        Log { lines: text.lines().map(|l| serde_json::from_str(l).expect("log line is JSON")).collect() }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The emulator's log.
struct Log {
    lines: Vec<Value>,
}

impl Log {
    fn ticks(&self) -> BTreeMap<u64, &Value> {
        self.lines.iter().filter(|v| v.get("event").is_none()).map(|v| (v["tick"].as_u64().unwrap(), v)).collect()
    }
    fn events<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Value> + 'a {
        self.lines.iter().filter(move |v| v["event"] == name)
    }
    fn commands(&self) -> Vec<&Value> {
        self.events("command").collect()
    }
    fn stop_tick(&self) -> Option<u64> {
        self.events("stop").next().map(|v| v["tick"].as_u64().unwrap())
    }
    fn end(&self) -> &Value {
        self.events("end").next().expect("end event")
    }
    fn first_tick_with_fate(&self, fate: &str) -> Option<u64> {
        self.ticks().values().find(|t| t["fate"] == fate).map(|t| t["tick"].as_u64().unwrap())
    }
}

struct HostRun {
    code: Option<i32>,
    report: Value,
    stderr: String,
}

fn spawn_host(link: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_lab-native"))
        .arg("--device")
        .arg(link)
        .arg("--json")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the host")
}

fn wait_host(mut child: Child, limit: Duration) -> HostRun {
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("host did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let (mut out, mut err) = (String::new(), String::new());
    child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    let report = serde_json::from_str(out.trim()).unwrap_or(Value::Null);
    HostRun { code: status.code(), report, stderr: err }
}

fn run_host(link: &Path, args: &[&str], limit: Duration) -> HostRun {
    wait_host(spawn_host(link, args), limit)
}

fn read_dataset(path: &Path) -> Dataset<2> {
    let text = std::fs::read_to_string(path).unwrap();
    Dataset::from_csv(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The recording's rows match what the emulator received: each row's (seq, voltage) is a command the
/// bridge got, in order.
fn rows_match_received_commands(data: &Dataset<2>, log: &Log) {
    let received: BTreeMap<u64, (i64, u64)> = log
        .commands()
        .iter()
        .rev() // the first command for a seq wins (the safe stop repeats the last seq)
        .map(|c| (c["seq"].as_u64().unwrap(), (c["motor"].as_i64().unwrap(), c["flags"].as_u64().unwrap())))
        .collect();
    let seqs = data.extra("seq").unwrap();
    let volts = data.extra("voltage").unwrap();
    // A command written just before the port vanished may never have been read by the bridge.
    let last_received = *received.keys().last().unwrap();
    let unread = seqs.iter().filter(|s| **s as u64 > last_received).count();
    assert!(unread <= 1, "{unread} recorded commands never reached the bridge");
    for (s, v) in seqs.iter().zip(volts).filter(|(s, _)| **s as u64 <= last_received) {
        let (mv, flags) = received[&(*s as u64)];
        let sent_v = if flags & AMP_ENABLE != 0 { mv as f64 * 1e-3 } else { 0.0 };
        assert!((sent_v - v).abs() < 1e-9, "row seq {s}: recorded {v} V, the bridge received {sent_v} V");
    }
}

/// After the host's safe command the bridge received no driving command, and it got a Stop; every tick
/// from the Stop on is safe. Returns (tick of the first safe command after `from_tick`, tick of the Stop).
fn assert_safe_end(log: &Log, from_tick: u64) -> (u64, u64) {
    let cmds = log.commands();
    let first_safe = cmds
        .iter()
        .find(|c| c["tick"].as_u64().unwrap() >= from_tick && c["flags"].as_u64().unwrap() & AMP_ENABLE == 0)
        .unwrap_or_else(|| panic!("no safe command after tick {from_tick}"));
    let t_safe = first_safe["tick"].as_u64().unwrap();
    assert_eq!(first_safe["motor"], 0);
    for c in &cmds {
        if c["tick"].as_u64().unwrap() > t_safe {
            assert_eq!(c["flags"].as_u64().unwrap() & AMP_ENABLE, 0, "a driving command after the safe one: {c}");
        }
    }
    let t_stop = log.stop_tick().expect("the bridge received Stop");
    assert!(t_stop >= t_safe && t_stop <= t_safe + 2, "Stop at tick {t_stop}, safe command at {t_safe}");
    for (t, v) in log.ticks().range(t_stop + 1..) {
        assert!(!v["amp"].as_bool().unwrap(), "tick {t} drove after the Stop");
    }
    (t_safe, t_stop)
}

#[test]
fn qube_calibrates_swings_up_and_balances_over_the_pty() {
    let _g = lock();
    // Powered up 0.6 rad off centre with the pendulum displaced 0.16 rad: nothing is zero where it should.
    // The emulator's defaults (regression: its default plant had no stops, so the host's default
    // calibration failed for a newcomer typing `emulate --system furuta` then `--device`).
    let dir = Scratch::new("lab-rig", "qube");
    let emu = Emulator::start_with_defaults(&dir, &["--system", "furuta", "--initial", "0.6,3.3,0,0"]);
    let rec = dir.path("qube.csv");
    let host = run_host(
        &emu.link,
        &["--system", "auto", "--duration", "6", "--state-timeout-ms", "300", "--record", rec.to_str().unwrap()],
        Duration::from_secs(80),
    );
    let r = &host.report;
    assert_eq!(host.code, Some(0), "{}\n{r}", host.stderr);
    assert_eq!(r["info"]["device"], "furuta");
    assert_eq!(r["exit"]["reason"], "finished");
    assert_eq!(r["safe_stop"]["confirmed"], true);
    // Calibration against the truth: the centre is 0.6 rad = 196 counts below the power-up reading, the
    // hanging pendulum 0.158 rad = 52 counts below.
    let cal = &r["calibration"];
    let res = std::f64::consts::TAU / 2048.0;
    let want_centre = -(0.6 / res).round() + 0.0;
    let want_hang = (std::f64::consts::PI / res).round() - (3.3 / res).round();
    assert!((cal["active_zero_counts"].as_f64().unwrap() - want_centre).abs() <= 3.0, "{cal}");
    assert!((cal["pendulum_hanging_counts"].as_f64().unwrap() - want_hang).abs() <= 1.0, "{cal}");
    assert!(r["balance_s"].as_f64().unwrap() > 2.0 && r["balancing_at_end"] == true, "{r}");
    let lat = &r["loop_latency_us"];
    println!("QUBE: calibration {cal}; balanced {} s; loop latency {lat}; link {}", r["balance_s"], r["link"]);
    let log = emu.finish(false);
    let data = read_dataset(&rec);
    assert_eq!(data.len() as u64, r["rows"].as_u64().unwrap());
    assert!(data.len() > 2500);
    // Every recorded position is the emulator's true position to within a count and a half.
    let truth: BTreeMap<u64, [f64; 2]> = log
        .ticks()
        .values()
        .map(|t| (t["seq"].as_u64().unwrap(), [t["true_q"][0].as_f64().unwrap(), t["true_q"][1].as_f64().unwrap()]))
        .collect();
    for (s, seq) in data.samples.iter().zip(data.extra("seq").unwrap()) {
        let q = truth[&(*seq as u64)];
        for i in 0..2 {
            assert!((s.q[i] - q[i]).abs() <= 1.5 * res, "seq {seq} axis {i}: recorded {} vs true {}", s.q[i], q[i]);
        }
    }
    let last = data.samples.last().unwrap();
    assert!(lab_core::math::wrap_angle(last.q[1]).abs() < 0.2, "upright at the end: {last:?}");
    rows_match_received_commands(&data, &log);
    // Normal exit: the last command is safe and the bridge got Stop.
    let last_cmd = log.commands().last().copied().unwrap().clone();
    assert_eq!((last_cmd["motor"].as_i64(), last_cmd["flags"].as_u64().map(|f| f & AMP_ENABLE)), (Some(0), Some(0)));
    assert!(log.stop_tick().is_some());
    assert_eq!(log.end()["watchdog_trips"], 0);
}

#[test]
fn cartpole_swings_up_and_balances_with_trusted_counts_over_the_pty() {
    let _g = lock();
    let dir = Scratch::new("lab-rig", "cart");
    let emu = Emulator::start(&dir, &["--system", "cartpole"]);
    let rec = dir.path("cart.csv");
    let host = run_host(
        &emu.link,
        &[
            "--system",
            "cartpole",
            "--skip-calibration",
            "--duration",
            "12",
            "--state-timeout-ms",
            "300",
            "--record",
            rec.to_str().unwrap(),
        ],
        Duration::from_secs(40),
    );
    let r = &host.report;
    assert_eq!(host.code, Some(0), "{}\n{r}", host.stderr);
    assert_eq!(r["calibration"]["skipped"], true);
    assert!(r["balance_s"].as_f64().unwrap() > 2.0 && r["balancing_at_end"] == true, "{r}");
    println!(
        "cart: balanced {} s after {} s; loop latency {}",
        r["balance_s"], r["first_balance_s"], r["loop_latency_us"]
    );
    let log = emu.finish(false);
    let data = read_dataset(&rec);
    rows_match_received_commands(&data, &log);
    let last = data.samples.last().unwrap();
    assert!(lab_core::math::wrap_angle(last.q[1]).abs() < 0.2 && last.q[0].abs() < 0.35, "{last:?}");
    // Balance rows are recorded as mode 2.
    assert!(data.extra("mode").unwrap().contains(&2.0));
}

/// A fault injected into a QUBE run at 0.6 s of the stream: the host's exit code, report and message,
/// the recording, and the emulator's log.
struct FaultRun {
    host: HostRun,
    log: Log,
    data: Dataset<2>,
}

fn fault_run(name: &str, emulator_faults: Option<&str>, host_args: &[&str]) -> FaultRun {
    let mut emu_args = vec!["--system", "furuta"];
    if let Some(f) = emulator_faults {
        emu_args.extend(["--faults", f]);
    }
    let dir = Scratch::new("lab-rig", name);
    let emu = Emulator::start(&dir, &emu_args);
    let rec = dir.path("rec.csv");
    let mut args =
        vec!["--system", "furuta", "--skip-calibration", "--duration", "10", "--record", rec.to_str().unwrap()];
    if !host_args.contains(&"--state-timeout-ms") {
        // Only the silence test exercises the state timeout; elsewhere a stalled VM must not trip it.
        args.extend(["--state-timeout-ms", "300"]);
    }
    args.extend_from_slice(host_args);
    let host = run_host(&emu.link, &args, Duration::from_secs(30));
    let disconnected = emulator_faults.is_some_and(|f| f.contains("disconnect"));
    let log = emu.finish(!disconnected && !host.report["safe_stop"]["confirmed"].as_bool().unwrap_or(false));
    let data = read_dataset(&rec);
    FaultRun { host, log, data }
}

fn assert_exit(run: &FaultRun, code: i32, reason: &str, message: &str) {
    let h = &run.host;
    assert_eq!(h.code, Some(code), "{}\n{}", h.stderr, h.report);
    assert_eq!(h.report["exit"]["reason"], reason, "{}", h.report);
    assert!(h.stderr.contains(message), "stderr lacks `{message}`: {}", h.stderr);
    assert_eq!(h.report["rows"].as_u64().unwrap(), run.data.len() as u64, "the recording was kept");
    assert!(run.data.len() > 100, "rows before the fault");
}

#[test]
fn device_faults_stall_and_amp_fault_are_answered_with_the_safe_command_at_once() {
    let _g = lock();
    for (fault, name) in [("stall@0.6", "stall"), ("ampfault@0.6", "amp-fault")] {
        let run = fault_run(name, Some(fault), &[]);
        assert_exit(&run, 4, "device_fault", name);
        let log = &run.log;
        // The first State frame carrying the fault bit …
        let bit = if name == "stall" { status::STALL } else { status::AMP_FAULT };
        let faulty = log.ticks().values().find(|t| t["status"].as_u64().unwrap() as u16 & bit != 0).copied().unwrap();
        let seq = faulty["seq"].as_u64().unwrap();
        // … was answered with 0 V and the amplifier off: the host was safe within that very period.
        let answer = log.commands().into_iter().find(|c| c["seq"].as_u64() == Some(seq)).expect("answered");
        assert_eq!((answer["motor"].as_i64(), answer["flags"].as_u64()), (Some(0), Some(0)), "{answer}");
        let (t_safe, _) = assert_safe_end(log, faulty["tick"].as_u64().unwrap());
        assert!(t_safe <= faulty["tick"].as_u64().unwrap() + SLACK_TICKS);
        assert!(log.end()["host_safe_after_fault_ticks"].as_u64().unwrap() <= SLACK_TICKS);
        // The last row is the faulty sample, recorded as stopped with 0 V.
        assert_eq!(*run.data.extra("seq").unwrap().last().unwrap() as u64, seq);
        assert_eq!(*run.data.extra("mode").unwrap().last().unwrap(), 3.0);
        assert_eq!(*run.data.extra("voltage").unwrap().last().unwrap(), 0.0);
        println!("{name}: safe command for seq {seq} at tick {t_safe}, fault at tick {}", faulty["tick"]);
    }
}

#[test]
fn a_streak_of_corrupted_frames_stops_the_host_safely() {
    let _g = lock();
    let run = fault_run("corrupt", Some("corrupt=100%@0.6"), &[]);
    assert_exit(&run, 5, "bad_frame_streak", "consecutive bad frames");
    let first = run.log.first_tick_with_fate("corrupted").unwrap();
    // The host can know at the 5th bad frame; the safe command follows at once.
    let (t_safe, t_stop) = assert_safe_end(&run.log, first);
    assert!(t_safe <= first + 5 + SLACK_TICKS, "safe at {t_safe}, corruption from {first}");
    assert_eq!(run.log.end()["watchdog_trips"], 0, "the host, not the watchdog, made it safe");
    assert!(run.host.report["link"]["decode_errors"].as_u64().unwrap() >= 5);
    println!("corrupt: from tick {first}, safe command at {t_safe}, Stop at {t_stop}");
}

#[test]
fn silence_from_the_bridge_times_out_and_stops_the_host_safely() {
    let _g = lock();
    // Every State frame dropped from 0.6 s: after 50 ms without one the host stops (the same rule as the
    // protocol's 20 ms, with room for this VM's scheduling stalls). If the VM stalled that long before
    // the fault even started, the run proves nothing: try again (at most three times).
    let (run, first) = (0..3)
        .find_map(|_| {
            let run = fault_run("drop", Some("drop=100%@0.6"), &["--state-timeout-ms", "50"]);
            let first = run.log.first_tick_with_fate("dropped");
            first.map(|f| (run, f))
        })
        .expect("the host timed out before the injected silence three times: the machine is too loaded");
    assert_exit(&run, 5, "state_timeout", "no valid state frame");
    let (t_safe, _) = assert_safe_end(&run.log, first);
    assert!(t_safe <= first + 25 + SLACK_TICKS, "safe at {t_safe}, silence from {first}");
    assert_eq!(run.log.end()["watchdog_trips"], 0);
}

#[test]
fn a_disconnect_stops_cleanly_and_keeps_the_recording() {
    let _g = lock();
    let run = fault_run("disconnect", Some("disconnect@0.6"), &[]);
    assert_exit(&run, 6, "disconnected", "went away");
    assert_eq!(run.host.report["safe_stop"]["sent"], false, "nothing can be sent to a vanished port");
    assert_eq!(run.log.end()["reason"], "injected disconnect");
    let t_end = run.data.samples.last().unwrap().t;
    assert!((0.4..0.7).contains(&t_end), "recorded up to the disconnect: {t_end}");
    rows_match_received_commands(&run.data, &run.log);
}

#[test]
fn a_nan_reaching_the_controller_stops_with_zero_volts_at_once() {
    let _g = lock();
    let run = fault_run("nan", None, &["--test-hook", "nan@0.6"]);
    assert_exit(&run, 7, "non_finite", "non-finite");
    let seq = *run.data.extra("seq").unwrap().last().unwrap() as u64;
    assert_eq!(*run.data.extra("mode").unwrap().last().unwrap(), 3.0);
    let answer = run.log.commands().into_iter().find(|c| c["seq"].as_u64() == Some(seq)).expect("answered");
    assert_eq!((answer["motor"].as_i64(), answer["flags"].as_u64()), (Some(0), Some(0)), "{answer}");
    assert_safe_end(&run.log, answer["tick"].as_u64().unwrap());
    // Every period before it drove.
    let t = run.data.samples.last().unwrap().t;
    assert!((0.6..0.603).contains(&t), "{t}");
}

#[test]
fn a_panic_ends_in_the_safe_stop_before_the_panic_message() {
    let _g = lock();
    let run = fault_run("panic", None, &["--test-hook", "panic@0.6"]);
    let h = &run.host;
    assert_eq!(h.code, Some(101), "{}", h.stderr);
    assert!(h.stderr.contains("deliberate panic"), "{}", h.stderr);
    let last_row_seq = *run.data.extra("seq").unwrap().last().unwrap() as u64;
    // The panic struck while handling the State after the last recorded row: the guard's safe command
    // and Stop followed.
    let cmds = run.log.commands();
    let after: Vec<_> = cmds.iter().filter(|c| c["seq"].as_u64().unwrap() > last_row_seq).collect();
    assert!(!after.is_empty() && after.iter().all(|c| c["flags"].as_u64().unwrap() & AMP_ENABLE == 0), "{after:?}");
    let from = cmds.iter().find(|c| c["seq"].as_u64().unwrap() == last_row_seq).unwrap()["tick"].as_u64().unwrap();
    let (t_safe, _) = assert_safe_end(&run.log, from);
    assert!(t_safe <= from + SLACK_TICKS, "safe at tick {t_safe}, last answer at {from}");
    println!("panic: last answer at tick {from}, safe command at {t_safe}");
}

#[test]
fn ctrl_c_stops_safely_with_exit_code_130() {
    let _g = lock();
    let dir = Scratch::new("lab-rig", "sigint");
    let emu = Emulator::start(&dir, &["--system", "furuta"]);
    let rec = dir.path("rec.csv");
    let child =
        spawn_host(&emu.link, &["--skip-calibration", "--state-timeout-ms", "300", "--record", rec.to_str().unwrap()]);
    let pid = child.id();
    let t0 = Instant::now();
    while read_rows(&rec) < 300 {
        assert!(t0.elapsed() < Duration::from_secs(20), "no rows");
        std::thread::sleep(Duration::from_millis(20));
    }
    send_signal(pid, libc::SIGINT);
    let host = wait_host(child, Duration::from_secs(10));
    assert_eq!(host.code, Some(130), "{}", host.stderr);
    assert_eq!(host.report["exit"]["reason"], "interrupted");
    assert!(host.stderr.contains("interrupted"), "{}", host.stderr);
    let log = emu.finish(false);
    let data = read_dataset(&rec);
    let last_seq = *data.extra("seq").unwrap().last().unwrap() as u64;
    let from = log.commands().iter().find(|c| c["seq"].as_u64() == Some(last_seq)).unwrap()["tick"].as_u64().unwrap();
    assert_safe_end(&log, from);
    assert!(data.extra("mode").unwrap().iter().any(|m| *m == 1.0 || *m == 2.0));
}

fn read_rows(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .map(|t| t.lines().filter(|l| !l.starts_with('#')).count().saturating_sub(1))
        .unwrap_or(0)
}

#[test]
fn a_recording_survives_kill_9_as_a_prefix_of_what_was_sent() {
    let _g = lock();
    let dir = Scratch::new("lab-rig", "kill");
    let emu = Emulator::start(&dir, &["--system", "furuta"]);
    let rec = dir.path("rec.csv");
    let mut child =
        spawn_host(&emu.link, &["--skip-calibration", "--state-timeout-ms", "300", "--record", rec.to_str().unwrap()]);
    let t0 = Instant::now();
    while read_rows(&rec) < 700 {
        assert!(t0.elapsed() < Duration::from_secs(20), "no rows");
        std::thread::sleep(Duration::from_millis(7));
    }
    child.kill().unwrap(); // SIGKILL: no handler, no drop guard, no flush
    let _ = child.wait();
    // The bridge's watchdog is the only thing that makes it safe now.
    std::thread::sleep(Duration::from_millis(600));
    let log = emu.finish(true);
    let data = read_dataset(&rec);
    assert!(data.len() >= 700);
    // The rows are exactly the first commands the bridge received, in order, with at most the period
    // in flight lost.
    let received: Vec<(u64, i64)> =
        log.commands().iter().map(|c| (c["seq"].as_u64().unwrap(), c["motor"].as_i64().unwrap())).collect();
    let rows: Vec<(u64, i64)> = data
        .extra("seq")
        .unwrap()
        .iter()
        .zip(data.extra("voltage").unwrap())
        .map(|(s, v)| (*s as u64, (v * 1000.0).round() as i64))
        .collect();
    assert!(
        rows.len() <= received.len() && received.len() - rows.len() <= 2,
        "{} rows, {} commands",
        rows.len(),
        received.len()
    );
    assert_eq!(rows[..], received[..rows.len()]);
    assert_eq!(log.end()["watchdog_trips"], 1, "the watchdog made the bridge safe after the host died");
    assert!(log.stop_tick().is_none(), "a killed host sends nothing");
}

#[test]
fn record_excite_writes_a_training_data_set() {
    let _g = lock();
    let dir = Scratch::new("lab-rig", "record");
    let emu = Emulator::start(&dir, &["--system", "furuta", "--plant", "realistic"]);
    let out = dir.path("excite.csv");
    let child = Command::new(env!("CARGO_BIN_EXE_lab-native"))
        .args(["record", "--policy", "excite", "--seed", "3", "--skip-calibration", "--duration", "3", "--json"])
        .arg("--device")
        .arg(&emu.link)
        .arg("--out")
        .arg(&out)
        .args(["--state-timeout-ms", "300"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let host = wait_host(child, Duration::from_secs(20));
    assert_eq!(host.code, Some(0), "{}\n{}", host.stderr, host.report);
    assert_eq!(host.report["policy"], "excite");
    let log = emu.finish(false);
    let data = read_dataset(&out);
    assert!(data.len() >= 1400, "{} rows", data.len());
    assert!(data.comments.iter().any(|c| c == "policy=excite") && data.comments.iter().any(|c| c == "system=furuta"));
    rows_match_received_commands(&data, &log);
    // The exploration moved both joints and stayed inside the soft wall.
    let max_arm = data.samples.iter().map(|s| s.q[0].abs()).fold(0.0, f64::max);
    let max_swing = data.samples.iter().map(|s| (s.q[1] - std::f64::consts::PI).abs()).fold(0.0, f64::max);
    assert!(max_arm > 0.05 && max_arm < 1.5 && max_swing > 0.3, "arm {max_arm}, swing {max_swing}");
    // The motor force column follows the voltage in force: τ = a V − b q̇ while the amplifier is on.
    let motor = lab_core::systems::AnalyticModel::default_for(lab_core::systems::System::Furuta).motor();
    let applied = data.extra("voltage_applied").unwrap();
    for (s, v) in data.samples.iter().zip(applied).skip(1) {
        assert!((s.tau[0] - motor.force(*v, s.dq[0])).abs() < 1e-12, "{s:?} {v}");
    }
}

#[test]
fn input_errors_a_missing_port_and_a_wrong_device_get_their_exit_codes() {
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_lab-native")).args(args).output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    // Input errors: exit 2, nothing opened.
    let (code, err) = run(&["--device", "/nonexistent/ttyACM7", "--voltage-limit", "20"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--voltage-limit must be in (0, 10] V"), "{err}");
    // Nor through the gains file (the host clamps to the bridge's announced limit only, which a
    // third-party bridge may set above the amplifier's 10 V).
    let gains_dir = Scratch::new("lab-rig", "gains-limit");
    let gains = gains_dir.path("gains.json");
    std::fs::write(&gains, r#"{"safety": {"voltage_limit_v": 24}}"#).unwrap();
    let (code, err) =
        run(&["--device", "/nonexistent/ttyACM7", "--system", "furuta", "--gains", gains.to_str().unwrap()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("gains.json") && err.contains("safety.voltage_limit_v: 24 V is above"), "{err}");
    let (code, err) = run(&["--device", "/nonexistent/ttyACM7", "--model", "/nonexistent/model.json"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("/nonexistent/model.json"), "{err}");
    let (code, err) = run(&["--json"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--device"), "{err}");
    let (code, err) = run(&["record", "--device", "/x", "--policy", "dance", "--out", "/tmp/x.csv"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("unknown policy `dance`"), "{err}");
    // No port: exit 3, and no empty recording left behind.
    let dir = Scratch::new("lab-rig", "inputs");
    let rec = dir.path("never.csv");
    let (code, err) = run(&["--device", "/nonexistent/ttyACM7", "--record", rec.to_str().unwrap()]);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("/nonexistent/ttyACM7") && err.contains("cannot open"), "{err}");
    assert!(!rec.exists());
    // A bridge of the other kind: refused at the handshake (exit 3), never driven.
    let _g = lock();
    let emu = Emulator::start(&dir, &["--system", "cartpole"]);
    let host = run_host(&emu.link, &["--system", "furuta"], Duration::from_secs(20));
    assert_eq!(host.code, Some(3), "{}", host.stderr);
    assert_eq!(host.report["exit"]["reason"], "wrong_device");
    assert!(host.stderr.contains("drives a cartpole but furuta was asked for"), "{}", host.stderr);
    let log = emu.finish(!host.report["safe_stop"]["confirmed"].as_bool().unwrap_or(false));
    assert!(log.ticks().values().all(|t| !t["amp"].as_bool().unwrap()));
}
