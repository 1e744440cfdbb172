//! `lab-native bench-rig` (hidden): the rig loop-timing benchmark of BENCHMARKS.md — the emulator in a
//! child process (`lab-native emulate`, its own 500 Hz timerfd clock) and the host in this process,
//! talking over a pty through the same serialport path as a real `/dev/ttyACM0`. The host swings up
//! and balances the QUBE (or the cart) with the analytic model for `--duration` seconds and prints its
//! timing report; the emulator's own missed ticks are printed after it.

use super::common::parse_system;
use super::model_file::ModelSpec;
use super::rig::{options, prepare, RigArgs, SystemChoice};
use crate::error::{CliError, CliResult};
use crate::port::serial::DEFAULT_BAUD;
use lab_core::rig::PolicyKind;
use lab_core::systems::System;
use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Arguments of `bench-rig`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Seconds of swing-up and balance to time.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// System to emulate.
    #[arg(long, default_value = "furuta", value_parser = parse_system)]
    system: System,
    /// Run both loops with SCHED_FIFO and locked memory (where permitted).
    #[arg(long)]
    realtime: bool,
    /// Print the host's report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// The emulator's watchdog (ticks). The protocol's 5 makes a stall of the host longer than 10 ms end
    /// the run; raise it to time a full run on a loaded machine.
    #[arg(long, default_value_t = lab_core::protocol::DEFAULT_WATCHDOG_PERIODS)]
    watchdog_periods: u8,
    /// The host's state timeout (ms; the protocol's 20).
    #[arg(long, default_value_t = 20.0)]
    state_timeout_ms: f64,
}

/// Run `bench-rig`.
pub fn run(args: Args) -> CliResult {
    if !(args.duration.is_finite() && args.duration > 0.0) {
        return Err(CliError::Usage(format!("--duration must be positive, got {}", args.duration)));
    }
    let exe = std::env::current_exe().map_err(|e| CliError::Failed(format!("cannot find lab-native itself: {e}")))?;
    let dir = std::env::temp_dir().join(format!("lab-bench-rig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| CliError::io(&dir, e))?;
    let link = dir.join("bridge");
    let mut cmd = Command::new(exe);
    cmd.args(["emulate", "--system", args.system.id(), "--plant", "ideal", "--once", "--duration"])
        .arg(format!("{}", args.duration + 30.0))
        .arg("--link")
        .arg(&link)
        .arg("--watchdog-periods")
        .arg(args.watchdog_periods.to_string());
    if args.realtime {
        cmd.arg("--realtime");
    }
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| CliError::Failed(format!("cannot start the emulator: {e}")))?;
    let t0 = Instant::now();
    while !link.exists() {
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            return Err(CliError::Failed("the emulator did not start".into()));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let rig_args = RigArgs {
        system: SystemChoice::Fixed(args.system),
        model: ModelSpec::Analytic,
        allow_rejected_model: false,
        gains: None,
        duration: Some(args.duration),
        voltage_limit: None,
        skip_calibration: true,
        force: false,
        json: args.json,
        baud: DEFAULT_BAUD,
        channels: None,
        realtime: args.realtime,
        state_timeout_ms: args.state_timeout_ms,
        test_hook: None,
    };
    let result = prepare(&rig_args).and_then(|c| {
        let mut opts = options(link.clone(), None, &rig_args, PolicyKind::SwingUp, 0);
        opts.status_line = false;
        crate::rig::run(&opts, c)
    });
    let t1 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().map_err(|e| CliError::Failed(e.to_string()))? {
            break Some(s);
        }
        if t1.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    for line in err.lines().filter(|l| l.contains("ticks") || l.contains("real-time")) {
        eprintln!("emulator: {line}");
    }
    if status.is_none() {
        eprintln!("emulator: did not exit after the host stopped (killed)");
    }
    let _ = std::fs::remove_dir_all(&dir);
    result
}
