//! `lab-native collect`: exploration data for learning, as in the paper (`lab_core::collect`).

use super::common::{load_config, parse_mode, parse_system, refuse_overwriting_inputs};
use crate::error::{CliError, CliResult};
use lab_core::collect::{ExplorationConfig, Explorer};
use lab_core::sim::PlantMode;
use lab_core::systems::System;
use std::path::PathBuf;

/// Arguments of `collect`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// System: furuta (QUBE-Servo 2) or cartpole (IP02 with the long pendulum).
    #[arg(long, default_value = "furuta", value_parser = parse_system)]
    system: System,
    /// Simulated duration (s); default 120 s for the Furuta pendulum, 240 s for the Cartpole (the paper's).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Seed of the plant noise, the command noise and the order of the energy levels.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Plant: ideal (exactly the analytic model), realistic (stiction, quantised encoders, cable
    /// torque, motor noise, hard stops, one-sample actuation delay) or rig (the realistic plant plus a physical unit's departures from the published model, docs/rig-plant.md).
    #[arg(long, default_value = "realistic", value_parser = parse_mode)]
    plant: PlantMode,
    /// Plant configuration JSON laid over the preset (as `params --json` prints it).
    #[arg(long, value_name = "FILE.json")]
    params: Option<PathBuf>,
    /// Standard deviation of the noise added to every command (V).
    #[arg(long, allow_negative_numbers = true)]
    noise: Option<f64>,
    /// Keep the online (causal) velocity and acceleration estimates instead of re-deriving them with
    /// the offline zero-phase filter.
    #[arg(long)]
    online_derivatives: bool,
    /// Output CSV file (dataset format; the truth is in the `true_*` columns).
    #[arg(long)]
    out: PathBuf,
}

/// Run `collect`.
pub fn run(args: Args) -> CliResult {
    refuse_overwriting_inputs(("--out", &args.out), &[("--params", args.params.as_deref())])?;
    let plant = load_config(args.system, args.plant, args.params.as_deref())?;
    let mut config = ExplorationConfig { seed: args.seed, ..ExplorationConfig::for_system(args.system) };
    if let Some(d) = args.duration {
        config.duration_s = d;
    }
    if let Some(n) = args.noise {
        config.voltage_noise_v = n;
    }
    if args.online_derivatives {
        config.derivative_cutoff_rad_s = None;
    }
    let mut explorer = Explorer::new(&plant, config).map_err(|e| CliError::Usage(format!("collect: {e}")))?;
    let bar = indicatif::ProgressBar::new(100);
    bar.set_style(
        indicatif::ProgressStyle::with_template("recording {bar:30} {percent:>3}% {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    loop {
        let p = explorer.run(5_000);
        bar.set_position((100.0 * p.fraction) as u64);
        bar.set_message(format!(
            "{:.0} / {:.0} s simulated, E level {:.2} E*",
            p.t_s,
            p.duration_s,
            explorer.energy_level()
        ));
        if p.done {
            break;
        }
    }
    bar.finish_and_clear();
    let data = explorer.dataset();
    crate::files::write_atomic(&args.out, data.to_csv().as_bytes())?;
    eprintln!(
        "wrote {} samples ({:.0} s of {} exploration on the {} plant) to {}",
        data.len(),
        explorer.progress().duration_s,
        args.system.id(),
        args.plant.id(),
        args.out.display()
    );
    Ok(())
}
