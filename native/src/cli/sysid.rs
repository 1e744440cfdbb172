//! `lab-native sysid`: the paper's system-identification baseline — fit the inertial parameters and
//! friction of the known structure to a recorded data set, print the fit report and write the model
//! file.

use super::common::{parse_system, refuse_overwriting_inputs};
use crate::error::{CliError, CliResult};
use lab_core::dataset::Dataset;
use lab_core::sim::{PlantConfig, PlantMode};
use lab_core::sysid::file::{data_hash, DataInfo, SysidFile};
use lab_core::sysid::fit::{self, Derivatives, FitOptions, Severity};
use lab_core::sysid::Structure;
use lab_core::systems::{AnalyticModel, System};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `sysid`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// System: furuta (QUBE-Servo 2) or cartpole (IP02 with the long pendulum).
    #[arg(long, value_parser = parse_system)]
    system: System,
    /// Data set (CSV in the dataset format): states, accelerations and motor forces.
    #[arg(long, value_name = "FILE.csv")]
    data: PathBuf,
    /// Model file to write (JSON, `kind: "sysid"`).
    #[arg(long, value_name = "SYSID.json")]
    out: PathBuf,
    /// Print the model file's JSON (one object) instead of the readable report.
    #[arg(long)]
    json: bool,
    /// Also fit a Coulomb friction coefficient per joint (default: viscous only, as in the paper).
    #[arg(long)]
    coulomb: bool,
    /// Relative rank tolerance on the column-scaled regressor's singular values.
    #[arg(long, default_value_t = fit::DEFAULT_RCOND, allow_negative_numbers = true)]
    rcond: f64,
    /// Weights of the two joints' equations in the least squares, `W0,W1`.
    #[arg(long, value_name = "W0,W1", value_parser = parse_weights, default_value = "1,1")]
    joint_weights: [f64; 2],
    /// Leave out samples whose `contact` column is 1 (hard stop / track end).
    #[arg(long)]
    exclude_contact: bool,
    /// Velocities and accelerations to regress on: as recorded in the data, or recomputed offline
    /// from the positions by a zero-phase filter (no lag; see --derivative-cutoff).
    #[arg(long, value_enum, default_value = "recorded")]
    derivatives: DerivativeSource,
    /// Cutoff of the zero-phase derivative filter (rad/s), with --derivatives zero-phase.
    #[arg(long, default_value_t = 200.0, value_name = "RAD_S", allow_negative_numbers = true)]
    derivative_cutoff: f64,
    /// Parallel filter (rad/s; 0 = off): low-pass every regressor column and the motor forces alike
    /// (zero-phase) before the least squares.
    #[arg(long, default_value_t = 0.0, value_name = "RAD_S", allow_negative_numbers = true)]
    parallel_filter: f64,
}

/// Where the regressor's velocities and accelerations come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DerivativeSource {
    /// The data's `dq`, `ddq` columns.
    Recorded,
    /// Recomputed from the positions by a zero-phase filter.
    ZeroPhase,
}

fn parse_weights(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 2 {
        return Err(format!("expected two comma-separated weights W0,W1, found {} field(s)", parts.len()));
    }
    let mut w = [0.0; 2];
    for (i, p) in parts.iter().enumerate() {
        w[i] = p.parse().map_err(|_| format!("W{i}: `{p}` is not a number"))?;
    }
    Ok(w)
}

/// The plant that produced the data, from its `# config=` comment (what `simulate` writes), if any.
fn plant_of(path: &Path, data: &Dataset<2>, system: System) -> CliResult<Option<AnalyticModel>> {
    let bad = |message: String| CliError::BadFile { path: path.to_path_buf(), message };
    if let Some(s) = data.comment("system") {
        if System::from_id(s) != Some(system) {
            return Err(bad(format!(
                "comment `system={}`: the data are from another system than --system {}",
                s.trim(),
                system.id()
            )));
        }
    }
    let Some(json) = data.comment("config") else { return Ok(None) };
    let config = PlantConfig::from_json_patch(&PlantConfig::new(system, PlantMode::Ideal), json)
        .map_err(|e| bad(format!("comment `config=`: {e}")))?;
    if config.system() != system {
        return Err(bad(format!(
            "comment `config=`: model.system is `{}` but --system is `{}`",
            config.system().id(),
            system.id()
        )));
    }
    Ok(Some(config.model))
}

/// Run `sysid`.
pub fn run(args: Args) -> CliResult {
    refuse_overwriting_inputs(("--out", &args.out), &[("--data", Some(args.data.as_path()))])?;
    let text = crate::files::read_text(&args.data, crate::files::DATA_FILE_LIMIT)?;
    let data = Dataset::<2>::from_csv(&text)
        .map_err(|e| CliError::BadFile { path: args.data.clone(), message: e.to_string() })?;
    if data.is_empty() {
        return Err(CliError::BadFile { path: args.data.clone(), message: "no samples".into() });
    }
    let truth = plant_of(&args.data, &data, args.system)?;
    let structure = truth.as_ref().map_or_else(|| Structure::default_for(args.system), Structure::from_analytic);
    let options = FitOptions {
        coulomb: args.coulomb,
        rcond: args.rcond,
        joint_weights: args.joint_weights,
        exclude_contact: args.exclude_contact,
        derivatives: match args.derivatives {
            DerivativeSource::Recorded => Derivatives::Recorded,
            DerivativeSource::ZeroPhase => Derivatives::ZeroPhase { cutoff_rad_s: args.derivative_cutoff },
        },
        parallel_filter_rad_s: args.parallel_filter,
        ..FitOptions::default()
    };
    let fitted = fit::fit(&structure, &data, &options, truth.as_ref()).map_err(|e| {
        if let Some(rest) = e.field.strip_prefix("data") {
            let message = match rest.strip_prefix('.') {
                Some(column) => format!("column `{column}`: {}", e.message),
                None => e.message,
            };
            CliError::BadFile { path: args.data.clone(), message }
        } else {
            // Option fields map to the flags that set them (`options.rcond` → `--rcond`).
            let flag = match e.field.as_str() {
                "options.derivatives.zero_phase.cutoff_rad_s" => "derivative-cutoff".to_string(),
                "options.parallel_filter_rad_s" => "parallel-filter".to_string(),
                f => f.trim_start_matches("options.").split('[').next().unwrap_or(f).replace('_', "-"),
            };
            CliError::Usage(format!("--{flag}: {}", e.message))
        }
    })?;
    let file = SysidFile::from_fit(
        &fitted,
        DataInfo {
            file: args.data.file_name().map(|n| n.to_string_lossy().into_owned()),
            hash: Some(data_hash(text.as_bytes())),
            samples: fitted.report.samples,
            samples_used: fitted.report.samples_used,
        },
    );
    let json = file.to_json();
    crate::files::write_atomic(&args.out, format!("{json}\n").as_bytes())?;
    if args.json {
        println!("{json}");
    } else {
        print!("{}", render(&args, &structure, &fitted, truth.is_some()));
    }
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

fn sci(x: f64) -> String {
    format!("{x:>11.4e}")
}

fn render(args: &Args, structure: &Structure, f: &fit::SysidFit, known_truth: bool) -> String {
    let r = &f.report;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "SysID fit: {} — {} samples ({} used) from {}",
        structure.system().display_name(),
        r.samples,
        r.samples_used,
        args.data.display()
    );
    let geometry = match structure {
        Structure::Furuta(g) => {
            format!("L_r = {} m, l = {} m, g = {} m/s²", g.arm_length_m, g.pendulum_com_m, g.g_m_s2)
        }
        Structure::Cartpole(g) => format!("l = {} m, g = {} m/s²", g.pendulum_com_m, g.g_m_s2),
    };
    let _ = writeln!(
        o,
        "known structure: {geometry} ({})",
        if known_truth { "from the data's config comment" } else { "the lab's default plant" }
    );
    let _ = writeln!(o, "friction: viscous{}", if r.coulomb { " + Coulomb" } else { "" });
    let _ = writeln!(
        o,
        "signals: {}; parallel filter {}",
        match r.derivatives {
            Derivatives::Recorded => "q̇, q̈ as recorded".to_string(),
            Derivatives::ZeroPhase { cutoff_rad_s } =>
                format!("q̇, q̈ recomputed from q (zero-phase, {cutoff_rad_s} rad/s)"),
        },
        if r.parallel_filter_rad_s > 0.0 { format!("{} rad/s", r.parallel_filter_rad_s) } else { "off".into() }
    );
    let _ = writeln!(o);
    let _ = writeln!(o, "Base parameters (what the data can identify):");
    if known_truth {
        let _ = writeln!(o, "  {:<9} {:<10} {:>11} {:>11} {:>9}", "name", "unit", "identified", "true", "error");
    } else {
        let _ = writeln!(o, "  {:<9} {:<10} {:>11}", "name", "unit", "identified");
    }
    for b in &r.base_parameters {
        let _ = write!(o, "  {:<9} {:<10} {}", b.name, b.unit, sci(b.value));
        if let Some(t) = b.true_value {
            let rel =
                if t != 0.0 { format!("{:>+8.2}%", 100.0 * (b.value - t) / t) } else { format!("{:>9}", "(true 0)") };
            let _ = write!(o, " {} {rel}", sci(t));
        }
        let _ = writeln!(o, "   {}", b.meaning);
    }
    let pm = r.pendulum_mass;
    let _ = writeln!(
        o,
        "Pendulum mass: from gravity (m_V) {:.4e} kg; from the coupling with the known geometry {:.4e} kg; \
         link standard parameter (minimum-norm, not identifiable) {:.4e} kg",
        pm.potential_kg, pm.coupling_kg, pm.link_min_norm_kg
    );
    let _ = writeln!(o);
    let _ =
        writeln!(o, "Standard parameters (minimum-norm solution; only the base combinations above are determined):");
    let layout = f.layout;
    let names = layout.names(structure);
    let units = layout.units(structure);
    let pi = f.model.params.to_vector(layout);
    for chunk in [0..10, 10..20, 20..layout.len()] {
        let line: Vec<String> = chunk.map(|i| format!("{} = {:.4e} {}", names[i], pi[i], units[i])).collect();
        let _ = writeln!(o, "  {}", line.join(", "));
    }
    let _ = writeln!(o);
    let svs = |v: &[f64]| v.iter().map(|s| format!("{s:.3e}")).collect::<Vec<_>>().join(" ");
    let cond = |c: Option<f64>| c.map_or("∞".to_string(), |c| format!("{c:.4e}"));
    let _ =
        writeln!(o, "Regressor ({} rows, columns scaled to unit norm, rank tolerance {:.0e}·σ_max):", r.rows, r.rcond);
    let _ = writeln!(
        o,
        "  full standard-parameter regressor: {} columns, rank {}, condition number {} (over the {} retained: {})",
        r.full.columns,
        r.full.rank,
        cond(r.full.condition_number),
        r.full.rank,
        cond(r.full.condition_number_retained)
    );
    let _ = writeln!(o, "    singular values: {}", svs(&r.full.singular_values));
    let _ = writeln!(
        o,
        "  base-parameter regressor: {} columns (structural rank {}), rank {}, condition number {}",
        r.base.columns,
        r.structural_rank,
        r.base.rank,
        cond(r.base.condition_number)
    );
    let _ = writeln!(o, "    singular values: {}", svs(&r.base.singular_values));
    let _ = writeln!(o);
    let fu = structure.force_units();
    let nmse = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.4e}"));
    let _ = writeln!(
        o,
        "Inverse model on the data: nMSE [{}, {}] (δ = {:e}); RMS residual [{:.4e} {}, {:.4e} {}] vs RMS torque [{:.4e}, {:.4e}]",
        nmse(r.nmse_inverse[0]),
        nmse(r.nmse_inverse[1]),
        r.nmse_delta,
        r.rms_residual[0],
        fu[0],
        r.rms_residual[1],
        fu[1],
        r.rms_torque[0],
        r.rms_torque[1]
    );
    let _ = writeln!(
        o,
        "Mass matrix: smallest eigenvalue {:.4e} on the data, {:.4e} over {} pendulum angles",
        r.min_mass_eigenvalue_data,
        r.min_mass_eigenvalue_grid,
        fit::GRID_POINTS
    );
    let _ = writeln!(o, "Model upright energy E* = 2 m_V g l = {:.4e} J", f.model.upright_energy_j());
    let _ = writeln!(o);
    let warnings = r.warnings().count();
    let _ = writeln!(o, "Plausibility: {} warning(s)", warnings);
    for fl in &r.flags {
        let tag = match fl.severity {
            Severity::Warning => "WARNING",
            Severity::Info => "info",
        };
        let _ = writeln!(o, "  {tag} [{}] {}", fl.code, fl.message);
    }
    o
}
