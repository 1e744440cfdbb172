//! `lab-native --device PATH …` (no subcommand): swing-up and balance on the real rig, or on the
//! emulator's pty — handshake, calibration, the controller with the model in use, the safe stop, the
//! timing report. The loop itself is `crate::rig`; this module turns the command line into its options
//! and prepares the models and gains before anything is sent to the device.

use super::model_file::{load_model, parse_model_spec, ModelSpec, Rejected};
use crate::error::{CliError, CliResult};
use crate::port::serial::DEFAULT_BAUD;
use crate::rig::{parse_test_hook, Candidate, RigOptions, TestHook};
use lab_core::control::safety::SafetyConfig;
use lab_core::control::{ControlGains, FeedbackSettings};
use lab_core::rig::PolicyKind;
use lab_core::sensor::SensorConfig;
use lab_core::sim::{PlantConfig, CONTROL_PERIOD_S};
use lab_core::systems::{AnalyticModel, System};
use std::path::PathBuf;

/// `--system auto|furuta|cartpole`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SystemChoice {
    /// From the bridge's Info (or the model file's system).
    Auto,
    /// This system; a bridge of another kind is refused.
    Fixed(System),
}

fn parse_system_choice(s: &str) -> Result<SystemChoice, String> {
    match s {
        "auto" => Ok(SystemChoice::Auto),
        _ => System::from_id(s)
            .map(SystemChoice::Fixed)
            .ok_or_else(|| format!("unknown system `{s}` (expected auto, furuta or cartpole)")),
    }
}

/// The top-level options: run on a rig.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run on the bridge at this serial port (e.g. /dev/ttyACM0, or the emulator's pty or --link path),
    /// or on a Quanser HIL card (`hil:qube_servo2_usb:0`, `hil:q2_usb:0`): handshake, calibration,
    /// swing-up and balance. See README "Running on the real rig".
    #[arg(long, value_name = "PATH")]
    pub device: Option<PathBuf>,
    /// Record every period in the data-set format (plus voltage, voltage_applied, mode, seq, status,
    /// enc0, enc1), one complete line written per period: a crash loses at most the last one.
    #[arg(long, value_name = "FILE.csv")]
    pub record: Option<PathBuf>,
    /// Options shared with `record`.
    #[command(flatten)]
    pub common: RigArgs,
}

/// Options of a run on the rig (top level and `record`).
#[derive(Debug, clap::Args)]
pub struct RigArgs {
    /// System: auto (from the bridge's Info, or the model file), furuta or cartpole (a bridge of the
    /// other kind is refused).
    #[arg(long, default_value = "auto", value_parser = parse_system_choice)]
    pub system: SystemChoice,
    /// The controller's model: `analytic` (the rig's nominal parameters) or a model file (kind sysid,
    /// delan or analytic, as `swingup --model`).
    #[arg(long, default_value = "analytic", value_parser = parse_model_spec)]
    pub model: ModelSpec,
    /// Run a DeLaN model file on the device even though the quality gate rejected it when it was
    /// trained (without this flag such a model is refused before the link opens).
    #[arg(long)]
    pub allow_rejected_model: bool,
    /// Controller gains JSON laid over the system's defaults (as `swingup --gains`; `swingup
    /// --print-gains` shows the document). The rig's velocity-filter lag and one-tick delay
    /// compensation are the defaults here.
    #[arg(long, value_name = "FILE.json")]
    pub gains: Option<PathBuf>,
    /// Run the policy this long after calibration (s). Default: until Ctrl-C (exit code 130); for
    /// `record`, 60 s.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Voltage limit of the safety layer (V), at most the amplifier's 10 V (and the bridge's clamp).
    #[arg(long, value_name = "V")]
    pub voltage_limit: Option<f64>,
    /// Do not calibrate: trust the counters (counts 0 = arm/cart centred, pendulum hanging at rest, as
    /// when the rig was powered up that way).
    #[arg(long)]
    pub skip_calibration: bool,
    /// Print the report as one JSON object on stdout (and no status line).
    #[arg(long)]
    pub json: bool,
    /// Replace an existing recording file (`--record`, `record --out`); without it an existing file
    /// is refused before the port is opened.
    #[arg(long)]
    pub force: bool,
    /// Baud rate (ignored by native-USB boards; UART-bridged boards need ≥ 500000).
    #[arg(long, default_value_t = DEFAULT_BAUD)]
    pub baud: u32,
    /// With `--device hil:CARD:ID`: the card's channel map (JSON; the QUBE-Servo 2 USB and an IP02 on
    /// a Q2-/Q8-USB have defaults, docs/rig-setup.md §8).
    #[arg(long, value_name = "FILE.json")]
    pub channels: Option<PathBuf>,
    /// Run the loop with real-time priority (SCHED_FIFO) and locked memory, where permitted.
    #[arg(long)]
    pub realtime: bool,
    /// No valid State frame for this long stops the run (ms; the protocol's 20 ms — raise only on a
    /// loaded test machine).
    #[arg(long, default_value_t = 20.0, hide = true)]
    pub state_timeout_ms: f64,
    /// Test suite only: provoke a fault (`nan@S`: a NaN in the state S seconds into the run;
    /// `panic@S`: a panic).
    #[arg(long, hide = true, value_parser = parse_test_hook)]
    pub test_hook: Option<TestHook>,
}

fn read_input(path: &std::path::Path) -> CliResult<String> {
    crate::files::read_text(path, crate::files::DATA_FILE_LIMIT)
}

/// The gains of a run on the rig of `system`: defaults, the rig's feedback compensation (Quanser's
/// 50 rad/s velocity filter, the bridge's one-tick delay), `--gains`, `--voltage-limit`.
fn rig_gains(system: System, args: &RigArgs, gains_text: Option<&str>) -> CliResult<ControlGains> {
    let mut gains = ControlGains::for_system(system);
    gains.safety = SafetyConfig::for_model(&AnalyticModel::default_for(system));
    let cutoff = SensorConfig::for_system(system).velocity_cutoff_rad_s;
    gains.feedback = FeedbackSettings::for_rig(Some(cutoff), CONTROL_PERIOD_S, true);
    let amp = AnalyticModel::default_for(system).motor().voltage_limit_v;
    if let (Some(path), Some(text)) = (&args.gains, gains_text) {
        gains = ControlGains::from_json_patch(&gains, text)
            .map_err(|e| CliError::BadFile { path: path.clone(), message: e.to_string() })?;
        // The gains file may lower the limit, never raise it above the amplifier's (as `--voltage-limit`):
        // the host clamps to the bridge's announced limit only, which a third-party bridge may set higher.
        let v = gains.safety.voltage_limit_v;
        if v > amp {
            return Err(CliError::BadFile {
                path: path.clone(),
                message: format!("safety.voltage_limit_v: {v} V is above the {} amplifier's {amp} V", system.id()),
            });
        }
    }
    if let Some(v) = args.voltage_limit {
        if !(v.is_finite() && v > 0.0 && v <= amp) {
            return Err(CliError::Usage(format!("--voltage-limit must be in (0, {amp}] V, got {v}")));
        }
        gains.safety.voltage_limit_v = v;
    }
    Ok(gains)
}

/// Models and gains for every system the run may meet (module docs of `crate::rig`): one when
/// `--system` is given or the model file fits only one system, both otherwise.
pub fn prepare(args: &RigArgs) -> CliResult<Vec<Candidate>> {
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(CliError::Usage(format!("--duration must be a positive number of seconds, got {d}")));
        }
    }
    if !(args.state_timeout_ms.is_finite() && args.state_timeout_ms > 0.0) {
        return Err(CliError::Usage("--state-timeout-ms must be positive".into()));
    }
    let gains_text = match &args.gains {
        Some(p) => Some(read_input(p)?),
        None => None,
    };
    let systems: Vec<System> = match args.system {
        SystemChoice::Fixed(s) => vec![s],
        SystemChoice::Auto => System::ALL.to_vec(),
    };
    let mut out = Vec::new();
    let mut errors = Vec::new();
    for s in systems {
        let rejected = if args.allow_rejected_model { Rejected::AllowWithWarning } else { Rejected::Refuse };
        match load_model(&args.model, s, &PlantConfig::ideal(s), rejected) {
            Ok(m) => out.push(Candidate {
                system: s,
                model: m.model,
                model_name: m.name,
                model_kind: m.kind,
                gains: rig_gains(s, args, gains_text.as_deref())?,
            }),
            Err(e) => errors.push((s, e)),
        }
    }
    if out.is_empty() {
        // Every system refused the model: one error if they agree, else both.
        let mut msgs: Vec<String> = errors.iter().map(|(_, e)| e.to_string()).collect();
        msgs.dedup();
        if msgs.len() == 1 {
            return Err(errors.remove(0).1);
        }
        let text = errors.iter().map(|(s, e)| format!("as {}: {e}", s.id())).collect::<Vec<_>>().join("; ");
        return Err(CliError::Usage(format!("--model fits neither system: {text}")));
    }
    Ok(out)
}

/// The options of a run.
pub fn options(device: PathBuf, record: Option<PathBuf>, args: &RigArgs, policy: PolicyKind, seed: u64) -> RigOptions {
    RigOptions {
        device,
        baud: args.baud,
        channels: args.channels.clone(),
        duration_s: args.duration,
        record,
        force: args.force,
        skip_calibration: args.skip_calibration,
        json: args.json,
        realtime: args.realtime,
        state_timeout_us: (args.state_timeout_ms * 1000.0).round() as u64,
        policy,
        seed,
        test_hook: args.test_hook,
        status_line: true,
    }
}

/// Run on the rig (no subcommand).
pub fn run(args: Args) -> CliResult {
    let Some(device) = args.device.clone() else {
        return Err(CliError::Usage(
            "nothing to do: give --device PATH to run on a rig (or a subcommand; --help lists them)".into(),
        ));
    };
    let candidates = prepare(&args.common)?;
    let opts = options(device, args.record.clone(), &args.common, PolicyKind::SwingUp, 0);
    crate::rig::run(&opts, candidates)
}
