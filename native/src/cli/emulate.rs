//! `lab-native emulate`: a bridge on a pseudo-terminal, so the whole host path runs without hardware.

use super::common::{load_config, parse_init, parse_mode, parse_system};
use crate::emulator::faults::FaultSpec;
use crate::emulator::{self, EndReason, Options};
use crate::error::{CliError, CliResult};
use crate::port::pty::Pty;
use lab_core::model::State;
use lab_core::sim::PlantMode;
use lab_core::systems::System;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

const FAULTS_HELP: &str = "Fault injection, a comma-separated list (times are seconds since the stream started):
  drop=P           drop each State frame with probability P (0..1, or N%)
  corrupt=P        flip 1-3 bits in one byte of each State frame with probability P
  late=P[:N]       send each State frame N ticks late (default 1) with probability P
  drop-cmd=P       discard each received Command with probability P
  ...@T1[..T2]     a rated fault only from T1 (until T2)
  disconnect@T     close the pty and exit at T
  silence@T        stop sending frames at T (the bridge keeps running)
  stall@T          from T the arm (cart) is physically blocked and the device reports a stall
  ampfault@T       from T the amplifier delivers nothing and the device reports an amplifier fault
  deaf@T           from T for 2 s read nothing the host sends (its writes back up), then read again
  seed=N           seed of the random decisions (default 1)
Times take an optional unit: 2.5, 2.5s, 2500ms. Example: drop=2%,corrupt=0.01,late=0.5%:2,ampfault@3.5s";

/// Arguments of `emulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// System the emulated bridge drives: furuta (QUBE-Servo 2) or cartpole (IP02).
    #[arg(long, value_parser = parse_system)]
    system: System,
    /// Plant behind the bridge: realistic (the default: it stands in for the rig — stiction, cable
    /// torque, motor noise and the hard stops / track ends the host's calibration looks for), rig (the
    /// realistic plant plus what a physical unit has that the published model leaves out, one unit per
    /// `rig.unit_seed` in `--params`: docs/rig-plant.md) or ideal (exactly the analytic model, no stops:
    /// run the host with --skip-calibration; the encoders still count in whole counts). The bridge's
    /// one-tick delay is the only actuation delay: the plant's own is switched off.
    #[arg(long, default_value = "realistic", value_parser = parse_mode)]
    plant: PlantMode,
    /// Plant configuration JSON laid over the preset (as `simulate --params`).
    #[arg(long, value_name = "FILE.json")]
    params: Option<PathBuf>,
    /// True state at power-up `q0,q1,dq0,dq1` (α = π hanging); the encoders count from there, so the
    /// host must calibrate unless it is the centre with the pendulum hanging at rest.
    #[arg(long, value_parser = parse_init, default_value = "0,3.141592653589793,0,0")]
    initial: State<2>,
    /// Seed of the realistic plant's motor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Run the 500 Hz loop with real-time priority (SCHED_FIFO) and locked memory, where permitted.
    #[arg(long)]
    realtime: bool,
    /// Faults to inject (see --help for the grammar).
    #[arg(long, value_parser = check_faults, long_help = FAULTS_HELP)]
    faults: Option<String>,
    /// Also reach the pty at this path: a symbolic link, replaced if it is one already, removed on exit.
    #[arg(long)]
    link: Option<PathBuf>,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    duration: Option<f64>,
    /// Exit when the first stream ends (after the host's Stop).
    #[arg(long)]
    once: bool,
    /// Watchdog length announced and enforced, in ticks (raise it for slow test hosts).
    #[arg(long, default_value_t = lab_core::protocol::DEFAULT_WATCHDOG_PERIODS)]
    watchdog_periods: u8,
    /// Write a JSON-lines log of every tick and every frame received.
    #[arg(long)]
    log: Option<PathBuf>,
}

/// Check the specification while parsing the command line (so errors come with clap's usage line).
fn check_faults(s: &str) -> Result<String, String> {
    FaultSpec::parse(s).map(|_| s.to_string()).map_err(|e| e.to_string())
}

/// A symbolic link at `link` to `target`, removed when dropped (if it still points there).
struct Link {
    link: PathBuf,
    target: PathBuf,
}

impl Link {
    fn create(link: &Path, target: &Path) -> CliResult<Self> {
        match std::fs::symlink_metadata(link) {
            Ok(m) if m.file_type().is_symlink() => std::fs::remove_file(link).map_err(|e| CliError::io(link, e))?,
            Ok(_) => {
                return Err(CliError::Usage(format!(
                    "--link {}: exists and is not a symbolic link; refusing to replace it",
                    link.display()
                )))
            }
            Err(_) => {}
        }
        std::os::unix::fs::symlink(target, link).map_err(|e| CliError::io(link, e))?;
        Ok(Self { link: link.to_path_buf(), target: target.to_path_buf() })
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        if std::fs::read_link(&self.link).is_ok_and(|t| t == self.target) {
            let _ = std::fs::remove_file(&self.link);
        }
    }
}

/// Run `emulate`.
pub fn run(args: Args) -> CliResult {
    let duration = match args.duration {
        // `try_from_secs_f64` refuses what a `Duration` cannot hold (above ≈ 5.8e11 years) instead of panicking.
        Some(d) => match Duration::try_from_secs_f64(d) {
            Ok(t) if d > 0.0 => Some(t),
            _ => return Err(CliError::Usage(format!("--duration must be a positive number of seconds, got {d}"))),
        },
        None => None,
    };
    if args.watchdog_periods == 0 {
        return Err(CliError::Usage("--watchdog-periods must be at least 1".into()));
    }
    let config = load_config(args.system, args.plant, args.params.as_deref())?;
    // The plant's own actuation delay is switched off by the device: the bridge's hold is that delay.
    let physics = emulator::physics_for(config, args.initial, args.seed)?;
    if args.realtime {
        eprintln!(
            "lab-native emulate: {}",
            crate::rig::realtime::make_realtime(crate::rig::realtime::EMULATOR_PRIORITY)
        );
    }
    let pty = Pty::open().map_err(|e| CliError::Failed(format!("cannot open a pseudo-terminal: {e}")))?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| CliError::Failed(format!("cannot install the signal handler: {e}")))?;
    }
    let _link = match &args.link {
        Some(l) => Some(Link::create(l, pty.path())?),
        None => None,
    };
    // The path alone on stdout's first line, for scripts; the rest on stderr.
    let mut stdout = std::io::stdout();
    let _ = writeln!(stdout, "{}", pty.path().display()).and_then(|()| stdout.flush());
    let faults = match &args.faults {
        Some(text) => FaultSpec::parse(text).map_err(|e| CliError::Usage(e.to_string()))?,
        None => FaultSpec::none(),
    };
    eprintln!(
        "lab-native emulate: {} bridge ({} plant{}) on {}{}; Ctrl-C to stop",
        args.system.id(),
        args.plant.id(),
        args.faults.as_deref().filter(|_| !faults.is_empty()).map(|f| format!(", faults `{f}`")).unwrap_or_default(),
        pty.path().display(),
        args.link.as_ref().map(|l| format!(", linked at {}", l.display())).unwrap_or_default(),
    );
    let opts = Options {
        faults,
        duration,
        once: args.once,
        watchdog_periods: args.watchdog_periods,
        log: args.log,
        label: args.system.id().to_string(),
    };
    let report = emulator::run(physics, pty, &opts, &stop)?;
    let b = &report.bridge;
    eprintln!(
        "lab-native emulate: {} after {} ticks ({} deadlines missed): {} states sent, {} commands applied ({} late), \
         {} rejected, {} bad frames, {} ticks without command, {} watchdog trips",
        report.reason_text(),
        report.ticks,
        report.missed_deadlines,
        b.states_sent,
        b.commands_applied,
        b.commands_late,
        b.rejected,
        b.bad_frames,
        b.missing_ticks,
        b.watchdog_trips
    );
    if report.reason == EndReason::Disconnected {
        eprintln!("lab-native emulate: the injected disconnect closed the pty");
    }
    Ok(())
}
