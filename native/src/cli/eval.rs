//! `lab-native eval`: a model's quality on a data set — the paper's nMSE of the inverse and forward
//! models per joint, and where the data carry true decomposition columns, the errors of each force
//! component and energy.

use super::delan_io::{read_dataset, system_of};
use super::model_file::{load_model, parse_model_spec, Rejected};
use crate::error::{CliError, CliResult};
use lab_core::delan::metrics::{self, Evaluation};
use lab_core::sim::{PlantConfig, PlantMode};
use lab_core::systems::System;
use std::path::PathBuf;

/// Arguments of `eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// `analytic` (the plant's manufacturer model) or a model file (JSON with a top-level `kind`:
    /// `delan` from `train`, `sysid` from `sysid`, or `analytic` with other parameters).
    #[arg(long)]
    model: String,
    /// System of the analytic model (default: the data's `# system=` comment, else furuta).
    #[arg(long, value_parser = parse_system)]
    system: Option<System>,
    /// Data (CSV in the dataset format, 2 DoF).
    #[arg(long)]
    data: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// `δ` in the nMSE `Σ (x − x̂)² / Σ (x + δ)²`.
    #[arg(long, default_value_t = 1e-3)]
    delta: f64,
}

fn parse_system(s: &str) -> Result<System, String> {
    System::from_id(s).ok_or_else(|| format!("unknown system `{s}` (expected furuta or cartpole)"))
}

/// Run `eval`.
pub fn run(args: Args) -> CliResult {
    let data = read_dataset(&args.data)?;
    if !(args.delta.is_finite() && args.delta >= 0.0) {
        return Err(CliError::Usage(format!("--delta must be a number ≥ 0, got {}", args.delta)));
    }
    let system = args.system.or_else(|| system_of(&data)).unwrap_or(System::Furuta);
    let spec = parse_model_spec(&args.model).map_err(CliError::Usage)?;
    // Analysis measures any model, the ones the quality gate rejected included.
    let loaded = load_model(&spec, system, &PlantConfig::new(system, PlantMode::Ideal), Rejected::Allow)?;
    let e = metrics::evaluate(loaded.model.as_ref(), &data, args.delta);
    if args.json {
        println!("{}", to_json(&args, &e));
    } else {
        println!("{} on {} ({} samples)", args.model, args.data.display(), e.samples);
        println!("  nMSE inverse {:?}", e.inverse.nmse);
        println!("  nMSE forward {:?}", e.forward.nmse);
        println!("  MSE  inverse {:?}", e.inverse.mse);
        println!("  MSE  forward {:?}", e.forward.mse);
        let d = &e.decomposition;
        for (name, j) in
            [("inertial", &d.inertial), ("coriolis", &d.coriolis), ("gravity", &d.gravity), ("friction", &d.friction)]
        {
            if let Some(j) = j {
                println!("  {name:<9} nMSE {:?}", j.nmse);
            }
        }
        for (name, s) in
            [("kinetic", &d.kinetic), ("potential", &d.potential), ("potential (centred)", &d.potential_centered)]
        {
            if let Some(s) = s {
                println!("  {name} energy nMSE {:.3e}", s.nmse);
            }
        }
    }
    Ok(())
}

fn to_json(args: &Args, e: &Evaluation) -> serde_json::Value {
    serde_json::json!({
        "model": args.model,
        "data": args.data.display().to_string(),
        "samples": e.samples,
        "delta": e.delta,
        "nmse": { "inverse": e.inverse.nmse, "forward": e.forward.nmse },
        "mse": { "inverse": e.inverse.mse, "forward": e.forward.mse },
        "singular": e.singular,
        "decomposition": e.decomposition,
    })
}
