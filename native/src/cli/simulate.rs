//! `lab-native simulate`: write a simulated trajectory in the dataset format.

use super::common::{load_config, parse_init, parse_mode, parse_system, refuse_overwriting_inputs};
use crate::error::{CliError, CliResult};
use lab_core::control::safety::SafetyConfig;
use lab_core::control::{ControlGains, SafeController};
use lab_core::dataset::{columns, CsvRowWriter, Dataset, ExtraColumn};
use lab_core::eval::preprocess::apply_zero_phase;
use lab_core::model::State;
use lab_core::sim::plant::Columns;
use lab_core::sim::{Plant, PlantMode, PlantSample};
use lab_core::systems::System;
use std::io::Write;
use std::path::PathBuf;

/// Longest simulation `simulate` accepts (s).
const MAX_DURATION_S: f64 = 3600.0;

/// Which controller drives the plant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Controller {
    /// Open loop: the constant `--voltage` (0 V by default).
    None,
    /// Energy-based swing-up with balance capture and the safety layer (`control::SafeController`,
    /// the system's default gains), acting on the true state on the ideal plant and on the sensor
    /// readings on the realistic plant (with their lag compensated).
    Swingup,
}

/// How `--sensor` velocities and accelerations are filtered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SensorFilter {
    /// Causal filters as the rig records live (Quanser's 50 rad/s filtered difference).
    Online,
    /// Offline zero-phase filter over the whole recording (no lag); the motor force is recomputed
    /// from `voltage_applied` with the re-filtered velocity.
    ZeroPhase,
}

/// Arguments of `simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// System: furuta (QUBE-Servo 2) or cartpole (IP02 with the long pendulum).
    #[arg(long, default_value = "furuta", value_parser = parse_system)]
    system: System,
    /// Controller.
    #[arg(long, value_enum, default_value = "none")]
    controller: Controller,
    /// Constant open-loop voltage (V), with `--controller none` only; the amplifier clamps it.
    #[arg(long, allow_negative_numbers = true)]
    voltage: Option<f64>,
    /// Simulated duration (s); samples every 2 ms from t = 0 to t = duration inclusive.
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    duration: f64,
    /// Seed of the realistic plant's noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Initial true state `q0,q1,dq0,dq1` (rad or m; rad/s or m/s; α = q1 = 0 upright, π hanging).
    /// Default: `0,π−0.05,0,0`.
    #[arg(long, value_name = "Q0,Q1,DQ0,DQ1", value_parser = parse_init, allow_hyphen_values = true)]
    init: Option<State<2>>,
    /// Plant: ideal (exactly the analytic model), realistic (stiction, quantised encoders, cable
    /// torque, motor noise, hard stops, one-sample actuation delay) or rig (the realistic plant plus a physical unit's departures from the published model, docs/rig-plant.md).
    #[arg(long, default_value = "ideal", value_parser = parse_mode)]
    plant: PlantMode,
    /// Plant configuration JSON laid over the preset (the shape `params --json` prints; partial
    /// files are fine, unknown fields are an error).
    #[arg(long, value_name = "FILE.json")]
    params: Option<PathBuf>,
    /// Override the actuation delay of the preset (true/false).
    #[arg(long, value_name = "BOOL")]
    actuation_delay: Option<bool>,
    /// Write what the rig's sensor pipeline reads (encoders, filtered velocities and accelerations,
    /// motor force from the measured velocity) instead of the true values; the truth goes to
    /// `true_q*`, `true_dq*`, `true_ddq*`, `true_tau*` columns.
    #[arg(long)]
    sensor: bool,
    /// Filtering of the `--sensor` velocities and accelerations.
    #[arg(long, value_enum, default_value = "online", requires = "sensor")]
    filter: SensorFilter,
    /// Output CSV file (dataset format, see docs/formats.md).
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
}

/// Run `simulate`.
pub fn run(args: Args) -> CliResult {
    refuse_overwriting_inputs(("--out", &args.out), &[("--params", args.params.as_deref())])?;
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= MAX_DURATION_S) {
        return Err(CliError::Usage(format!(
            "--duration must be a number of seconds in (0, {MAX_DURATION_S}], got {}",
            args.duration
        )));
    }
    if let Some(v) = args.voltage {
        if args.controller != Controller::None {
            return Err(CliError::Usage("--voltage is the open-loop command; it needs --controller none".into()));
        }
        if !v.is_finite() {
            return Err(CliError::Usage(format!("--voltage must be a finite number of volts, got {v}")));
        }
    }
    let mut config = load_config(args.system, args.plant, args.params.as_deref())?;
    if let Some(d) = args.actuation_delay {
        config.actuation_delay = d;
    }
    let initial = args.init.unwrap_or(State::new([0.0, core::f64::consts::PI - 0.05], [0.0, 0.0]));
    let limits = config.model.active_limits();
    if config.is_realistic() && config.realism.hard_stops && initial.q[0].abs() > limits.hard {
        return Err(CliError::Usage(format!(
            "--init: q0 = {} lies beyond the hard stop at ±{} of the realistic plant",
            initial.q[0], limits.hard
        )));
    }
    let mut plant = Plant::new(config, initial, args.seed).map_err(|e| CliError::Usage(e.to_string()))?;

    let which = if args.sensor { Columns::Sensor } else { Columns::Truth };
    let mut extra_names = PlantSample::extra_column_names(which);
    extra_names.push(columns::MODE.into());
    let mut gains = ControlGains::for_system(args.system);
    gains.safety = SafetyConfig::for_model(&config.model);
    gains.feedback = lab_core::eval::trials::feedback_settings(&config);
    let mut controller = SafeController::new(config.model.motor(), gains);
    let model = config.model;
    let voltage = args.voltage.unwrap_or(0.0);
    let steps = (args.duration * lab_core::sim::CONTROL_RATE_HZ).round() as u64;

    let mut comments = vec![
        format!("system={}", args.system.id()),
        format!("plant={}", config.mode.id()),
        format!("controller={}", if args.controller == Controller::None { "none" } else { "swingup" }),
        format!("seed={}", args.seed),
        format!(
            "columns={}",
            match (args.sensor, args.filter) {
                (false, _) => "truth",
                (true, SensorFilter::Online) => "sensor-online",
                (true, SensorFilter::ZeroPhase) => "sensor-zero-phase",
            }
        ),
        "source=lab-native simulate".to_string(),
    ];
    comments.push(format!("config={}", serde_json::to_string(&config).map_err(|e| CliError::Failed(e.to_string()))?));

    // The output replaces an existing file only once it is complete (`files::Output`).
    let mut out = std::io::BufWriter::new(crate::files::Output::create(&args.out)?);
    let names: Vec<&str> = extra_names.iter().map(String::as_str).collect();
    let writer = CsvRowWriter::<2>::new(&names);
    let mut text = String::with_capacity(1 << 17);
    for c in &comments {
        text.push_str("# ");
        text.push_str(c);
        text.push('\n');
    }
    text.push_str(&writer.header());
    let zero_phase = args.sensor && args.filter == SensorFilter::ZeroPhase;
    // The zero-phase filter needs the whole recording; otherwise rows stream to the file.
    let mut recording = Dataset::<2>::default();
    let mut recorded_extras: Vec<Vec<f64>> = Vec::new();
    if zero_phase {
        recorded_extras = vec![Vec::with_capacity(steps as usize + 1); names.len()];
    }
    for _ in 0..=steps {
        let (command, mode_code) = match args.controller {
            Controller::None => (voltage, columns::MODE_OPEN_LOOP),
            Controller::Swingup => {
                let cmd = controller.command(&model, &plant.feedback_state());
                (cmd.voltage_v, cmd.mode_code())
            }
        };
        let sample = plant.step(command);
        let (row, mut extras) = sample.to_dataset(which);
        // An initial state far outside the plant's range (`--init 0,0,1e200,0`) overflows within a
        // step or two: refused, with nothing written (the output is committed only at the end).
        let finite = [row.t].iter().chain(&row.q).chain(&row.dq).chain(&row.ddq).chain(&row.tau).all(|v| v.is_finite());
        if !finite {
            return Err(CliError::Usage(format!(
                "the simulation left the finite numbers at t = {:.3} s (q {:?}, q̇ {:?}): --init is far outside \
                 what the plant can simulate",
                row.t, row.q, row.dq
            )));
        }
        extras.push(mode_code);
        if zero_phase {
            recording.samples.push(row);
            for (col, v) in recorded_extras.iter_mut().zip(extras) {
                col.push(v);
            }
            continue;
        }
        text.push_str(&writer.row(&row, &extras));
        if text.len() > 1 << 16 {
            out.write_all(text.as_bytes()).map_err(|e| CliError::io(&args.out, e))?;
            text.clear();
        }
    }
    if zero_phase {
        recording.extras = extra_names
            .iter()
            .zip(recorded_extras)
            .map(|(name, values)| ExtraColumn { name: name.clone(), values })
            .collect();
        apply_zero_phase(&mut recording, plant.motor(), config.sensor.offline_cutoff_rad_s)
            .map_err(|e| CliError::Failed(format!("zero-phase filter: {e}")))?;
        let mut ex = Vec::with_capacity(names.len());
        for (i, s) in recording.samples.iter().enumerate() {
            ex.clear();
            ex.extend(recording.extras.iter().map(|c| c.values[i]));
            text.push_str(&writer.row(s, &ex));
            if text.len() > 1 << 16 {
                out.write_all(text.as_bytes()).map_err(|e| CliError::io(&args.out, e))?;
                text.clear();
            }
        }
    }
    out.write_all(text.as_bytes()).and_then(|()| out.flush()).map_err(|e| CliError::io(&args.out, e))?;
    out.into_inner().map_err(|e| CliError::io(&args.out, e.into_error()))?.commit()?;
    eprintln!("wrote {} samples ({} s) to {}", steps + 1, args.duration, args.out.display());
    Ok(())
}
