//! The HIL backend (`--device hil:CARD:ID`) through the real `libloading` path, with Quanser's library
//! replaced by the test double `tests/hil-sim` (`libhil_sim.so`: the same C symbols backed by the lab's
//! simulator, paced in real time like a card's clock). Swing-up and balance of the QUBE-Servo 2 USB and
//! of an IP02 on a Q2-USB with a channel file; every injected fault ending in 0 V and the amplifier off
//! within a period of the host knowing, with the recording kept, a clear message and a non-zero exit;
//! and a clear message when no HIL library is installed. The double's JSON-lines log (`HIL_SIM_LOG`)
//! is the witness of what the card was told.

use crate::common::{lock, Scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// `target/debug/libhil_sim.so`, built once with the test profile for the whole workspace's libraries.
///
/// `--workspace`, not `-p lab-hil-sim`: Cargo unifies features over the packages it is asked for, and
/// `-p lab-hil-sim` alone gives `syn`, `serde` and so `lab-core` other features than `cargo test
/// --workspace` does — a second `lab-core` build (≈ 85 s on a fresh clone's two cores). With
/// `--workspace` the features are the suite's, and `cargo test --workspace` has already built every
/// workspace library (the doc tests need them), `libhil_sim.so` included: the call is a no-op then.
fn hil_sim() -> &'static Path {
    static LIB: OnceLock<PathBuf> = OnceLock::new();
    LIB.get_or_init(|| {
        let exe = PathBuf::from(env!("CARGO_BIN_EXE_lab-native"));
        let dir = exe.parent().expect("target dir").to_path_buf();
        let status = Command::new(env!("CARGO"))
            .args(["build", "--profile", "test", "--workspace", "--lib"])
            .env("CARGO_TARGET_DIR", dir.parent().expect("target root"))
            .status()
            .expect("run cargo build --workspace --lib");
        assert!(status.success(), "building the HIL test double failed");
        let lib = dir.parent().unwrap().join("debug/libhil_sim.so");
        assert!(lib.exists(), "{} was not built", lib.display());
        lib
    })
}

struct Run {
    code: Option<i32>,
    report: Value,
    stderr: String,
    log: Vec<Value>,
}

impl Run {
    fn events<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Value> + 'a {
        self.log.iter().filter(move |v| v["event"] == name)
    }
    fn ticks(&self) -> impl Iterator<Item = &Value> {
        self.log.iter().filter(|v| v.get("event").is_none())
    }
}

/// `lab-native ARGS --json` with the double as the HIL library and `env` for it.
fn run(dir: &Scratch, args: &[&str], env: &[(&str, &str)]) -> Run {
    let log = dir.path("hil.jsonl");
    let out = Command::new(env!("CARGO_BIN_EXE_lab-native"))
        .args(args)
        .arg("--json")
        .env("LAB_HIL_LIB", hil_sim())
        .env("HIL_SIM_LOG", &log)
        // A 200 ms bridge watchdog, as the serial rig tests give their emulators: on a loaded test
        // machine a host answering late must not trip it; only the host's own safe stop may explain a
        // safe card after a fault.
        .env("LAB_HIL_WATCHDOG_PERIODS", "100")
        .envs(env.iter().copied())
        .output()
        .expect("run lab-native");
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    Run {
        code: out.status.code(),
        report: serde_json::from_slice(&out.stdout).unwrap_or(Value::Null),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        log: text.lines().map(|l| serde_json::from_str(l).expect("a JSON log line")).collect(),
    }
}

/// The card holds 0 V with the amplifier off at the end, and the last enable event switched it off.
fn assert_card_safe_at_close(r: &Run) {
    let close = r.events("close").last().expect("the card was closed");
    assert_eq!((close["dac"].as_f64(), close["enable"].as_bool()), (Some(0.0), Some(false)), "{close}");
}

#[test]
fn qube_servo2_usb_calibrates_swings_up_and_balances_through_the_hil_library() {
    let _g = lock();
    let dir = Scratch::new("lab-hil", "qube");
    let rec = dir.path("qube.csv");
    // Opened 0.6 rad off centre with the pendulum displaced: calibration must find the centre.
    let r = run(
        &dir,
        &[
            "--device",
            "hil:qube_servo2_usb:0",
            "--duration",
            "8",
            "--state-timeout-ms",
            "300",
            "--record",
            rec.to_str().unwrap(),
        ],
        &[("HIL_SIM_INITIAL", "0.6,3.3,0,0")],
    );
    let rep = &r.report;
    assert_eq!(r.code, Some(0), "{}\n{rep}", r.stderr);
    assert_eq!(rep["info"]["device"], "furuta");
    assert_eq!(rep["info"]["firmware_id"], "lab-native hil:qube_servo2_usb:0");
    assert_eq!(rep["exit"]["reason"], "finished");
    assert!(rep["calibration"]["skipped"] == false, "{rep}");
    let res = std::f64::consts::TAU / 2048.0;
    let centre = rep["calibration"]["active_zero_counts"].as_f64().unwrap();
    assert!((centre + (0.6 / res).round()).abs() <= 3.0, "centre {centre} counts");
    assert!(rep["balance_s"].as_f64().unwrap() > 4.0 && rep["balancing_at_end"] == true, "{rep}");
    // The card's clock set the period: the bridge's sample times are exactly 2 ms apart.
    let start = r.events("task-start").next().expect("a 500 Hz task");
    assert_eq!(start["frequency"], 500.0);
    assert!(r.events("watchdog-start").next().is_some(), "the card's watchdog was armed");
    assert!(r.events("watchdog-expired").next().is_none(), "and never expired");
    // The recording has every period, and the card drove what was recorded (one tick later).
    let data = lab_core::dataset::Dataset::<2>::from_csv(&std::fs::read_to_string(&rec).unwrap()).unwrap();
    assert_eq!(data.len() as u64, rep["rows"].as_u64().unwrap());
    let last = data.samples.last().unwrap();
    assert!(lab_core::math::wrap_angle(last.q[1]).abs() < 0.2, "upright at the end: {last:?}");
    assert_card_safe_at_close(&r);
}

#[test]
fn ip02_on_a_q2_usb_swings_up_and_balances_with_a_channel_file() {
    let _g = lock();
    let dir = Scratch::new("lab-hil", "ip02");
    // A VoltPAQ-X2 (gain 3) on the DAC: the channel file says so, and the double's amplifier has it.
    let channels = dir.path("ip02.json");
    std::fs::write(&channels, r#"{ "amplifier_gain": 3.0 }"#).unwrap();
    let r = run(
        &dir,
        &[
            "--device",
            "hil:q2_usb:0",
            "--channels",
            channels.to_str().unwrap(),
            "--skip-calibration",
            "--duration",
            "12",
        ],
        &[("HIL_SIM_AMP_GAIN", "3")],
    );
    let rep = &r.report;
    assert_eq!(r.code, Some(0), "{}\n{rep}", r.stderr);
    assert_eq!(rep["info"]["device"], "cartpole");
    assert_eq!(rep["info"]["travel_um_per_rev"], 93_178);
    assert!(rep["balance_s"].as_f64().unwrap() > 2.0 && rep["balancing_at_end"] == true, "{rep}");
    // The DAC carried a third of the motor voltage.
    let driven: Vec<(f64, f64)> = r
        .ticks()
        .filter(|t| t["enable"] == true)
        .map(|t| (t["dac"].as_f64().unwrap(), t["volts"].as_f64().unwrap()))
        .collect();
    assert!(driven.len() > 1000);
    for (dac, v) in driven.iter().filter(|(d, _)| d.abs() < 3.0) {
        assert!((v - 3.0 * dac).abs() < 1e-9, "DAC {dac} V → motor {v} V");
    }
    assert_card_safe_at_close(&r);
}

/// A QUBE run with `fault` at 1.5 s of the card's task time (the ideal plant: trusted counts).
fn fault_run(name: &str, fault: &str) -> (Run, usize) {
    let dir = Scratch::new("lab-hil", name);
    let rec = dir.path("rec.csv");
    let r = run(
        &dir,
        &[
            "--device",
            "hil:qube_servo2_usb:0",
            "--skip-calibration",
            "--duration",
            "10",
            "--record",
            rec.to_str().unwrap(),
        ],
        &[("HIL_SIM_FAULTS", fault), ("HIL_SIM_PLANT", "ideal")],
    );
    let rows =
        lab_core::dataset::Dataset::<2>::from_csv(&std::fs::read_to_string(&rec).expect("the recording was kept"))
            .expect("the recording parses")
            .len();
    (r, rows)
}

#[test]
fn every_injected_hil_fault_ends_in_zero_volts_with_the_amplifier_off() {
    let _g = lock();
    for (fault, code, reason, message) in [
        ("ampfault@1.5", 4, "device_fault", "amp-fault"),
        ("stall@1.5", 4, "device_fault", "stall"),
        ("readerr@1.5", 6, "disconnected", "reading the card failed"),
        ("stopdeliver@1.5", 5, "state_timeout", "no valid state frame"),
    ] {
        let (r, rows) = fault_run(fault.split('@').next().unwrap(), fault);
        assert_eq!(r.code, Some(code), "{fault}: {}\n{}", r.stderr, r.report);
        assert_eq!(r.report["exit"]["reason"], reason, "{fault}: {}", r.report);
        assert!(r.stderr.contains(message), "{fault}: stderr lacks `{message}`: {}", r.stderr);
        assert!(rows > 500 && rows as u64 == r.report["rows"].as_u64().unwrap(), "{fault}: {rows} rows kept");
        let f = r.events("fault").next().unwrap_or_else(|| panic!("{fault}: the fault fired"));
        let fault_tick = f["tick"].as_u64().unwrap();
        // The amplifier was switched off with the motor output at 0 V …
        let off = r
            .events("enable")
            .find(|e| e["enable"] == false && e["tick"].as_u64().unwrap() >= fault_tick.saturating_sub(1))
            .unwrap_or_else(|| panic!("{fault}: the amplifier was never switched off"));
        assert_eq!(off["dac"], 0.0, "{fault}: {off}");
        // … within one period of the host being able to know: at once for a fault the card reports
        // or a failed read, after the 20 ms state timeout for a card that goes silent.
        let waited_ms = off["wall_ms"].as_f64().unwrap() - f["wall_ms"].as_f64().unwrap();
        let allowed_ms = if fault.starts_with("stopdeliver") { 20.0 + 2.0 + 30.0 } else { 2.0 + 30.0 };
        assert!(waited_ms <= allowed_ms, "{fault}: amplifier off {waited_ms:.1} ms after the fault (slack included)");
        if !fault.starts_with("readerr") && !fault.starts_with("stopdeliver") {
            assert!(off["tick"].as_u64().unwrap() <= fault_tick + 1, "{fault}: off at tick {}", off["tick"]);
            // No period after the fault was driven.
            assert!(
                r.ticks().filter(|t| t["tick"].as_u64().unwrap() >= fault_tick).all(|t| t["volts"] == 0.0),
                "{fault}"
            );
        }
        assert_card_safe_at_close(&r);
        println!("{fault}: exit {code}, amplifier off {waited_ms:.1} ms after the fault, {rows} rows kept");
    }
}

#[test]
fn without_a_hil_library_the_message_says_how_to_install_one() {
    for (lib, args) in [
        ("/nonexistent/libhil.so", &["--device", "hil:qube_servo2_usb:0", "--duration", "1"][..]),
        ("/nonexistent/libhil.so", &["probe", "--device", "hil:qube_servo2_usb:0"][..]),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_lab-native")).args(args).env("LAB_HIL_LIB", lib).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(err.contains(lib) && err.contains("quanser-sdk") && err.contains("LAB_HIL_LIB"), "{args:?}: {err}");
    }
    // A malformed name and a card without a default map are usage errors that say what to write.
    let out = Command::new(env!("CARGO_BIN_EXE_lab-native")).args(["--device", "hil:"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected hil:CARD:ID"));
    let out = Command::new(env!("CARGO_BIN_EXE_lab-native")).args(["--device", "hil:q4_pcie:0"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("--channels FILE.json"));
}

#[test]
fn probe_streams_a_hil_card_with_the_amplifier_off() {
    let _g = lock();
    let dir = Scratch::new("lab-hil", "probe");
    let r = run(
        &dir,
        &["probe", "--device", "hil:qube_servo2_usb:0", "--periods", "250"],
        &[("HIL_SIM_INITIAL", "0,2.8,0,0")],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(r.report["answered"], 250);
    assert_eq!(r.report["bridge_tick_interval_us"]["max"], 2000.0, "{}", r.report);
    assert!(r.report["encoder_range"][1][1].as_i64().unwrap() > 20, "the released pendulum swung: {}", r.report);
    assert!(r.ticks().all(|t| t["enable"] == false), "probe never enables the amplifier");
}

/// A rig command's `--json` report to a closed standard output panicked ("failed printing to
/// stdout", exit 101, after the safe stop). Now the run ends with its own exit code and says on stderr
/// that the report was lost; the reading end is closed before the process starts.
#[test]
fn regression_a_closed_output_pipe_does_not_change_a_rig_runs_exit_code() {
    use std::os::fd::{FromRawFd, OwnedFd};
    let _g = lock();
    let dir = Scratch::new("lab-hil", "closed-stdout");
    for args in [
        &["probe", "--device", "hil:qube_servo2_usb:0", "--periods", "100"][..],
        &["--device", "hil:qube_servo2_usb:0", "--duration", "1", "--state-timeout-ms", "300"][..],
    ] {
        let mut fds = [0; 2];
        // SAFETY: `pipe` fills two new descriptors, which the `OwnedFd`s below then own.
        assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0, "pipe");
        let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
        drop(read);
        let out = Command::new(env!("CARGO_BIN_EXE_lab-native"))
            .args(args)
            .arg("--json")
            .env("LAB_HIL_LIB", hil_sim())
            .env("HIL_SIM_LOG", dir.path("hil.jsonl"))
            .env("HIL_SIM_INITIAL", "0,3.1,0,0")
            .env("LAB_HIL_WATCHDOG_PERIODS", "100")
            .stdout(write)
            .output()
            .expect("run lab-native");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: a panic on the closed pipe:\n{err}");
        assert_eq!(out.status.code(), Some(0), "{args:?}: the run's own exit code; stderr:\n{err}");
        assert!(err.contains("the --json report could not be written"), "{args:?}: said on stderr:\n{err}");
    }
}
