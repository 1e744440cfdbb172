//! `lab-native swingup`: swing-up-and-balance trials on the simulated rig (the paper's Table I).

use super::common::{load_config, parse_mode, parse_system, MAX_TRIALS};
use super::model_file::{load_model, parse_model_spec, ModelSpec, Rejected};
use crate::error::{CliError, CliResult};
use crate::plot::{Figure, Panel, Series, Style};
use lab_core::control::swingup;
use lab_core::control::ControlGains;
use lab_core::dataset::format_number;
use lab_core::eval::trials::{feedback_settings, run_trials, TrialConfig, TrialResult};
use lab_core::model::LagrangianModel;
use lab_core::sim::PlantMode;
use lab_core::systems::System;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Arguments of `swingup`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// System: furuta (QUBE-Servo 2) or cartpole (IP02 with the long pendulum).
    #[arg(long, default_value = "furuta", value_parser = parse_system)]
    system: System,
    /// The controller's model: `analytic` (the plant's analytic model) or a model file (JSON with a
    /// top-level `kind`: sysid as written by `lab-native sysid`, analytic with other parameters, delan
    /// as written by `lab-native train`).
    #[arg(long, default_value = "analytic", value_parser = parse_model_spec)]
    model: ModelSpec,
    /// Run a DeLaN model file even though the quality gate rejected it when it was trained (the file
    /// records the verdict; without this flag such a model is refused).
    #[arg(long)]
    allow_rejected_model: bool,
    /// Number of trials.
    #[arg(long, default_value_t = 30)]
    trials: u32,
    /// Seed of the run: trial i starts from Rng::stream(seed, TRIAL_STREAM + i) (α₀ = π + U(−0.3, 0.3),
    /// α̇₀ = U(−0.3, 0.3), active joint U(±0.1 rad | ±0.02 m), at rest) and draws its plant-noise seed
    /// there.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Plant: ideal (exactly the analytic model), realistic (stiction, quantised encoders, filtered
    /// velocities, cable torque, motor noise, hard stops, one-sample actuation delay) or rig (the realistic plant plus a physical unit's departures from the published model, docs/rig-plant.md).
    #[arg(long, default_value = "ideal", value_parser = parse_mode)]
    plant: PlantMode,
    /// Plant configuration JSON laid over the preset (as `simulate --params`).
    #[arg(long, value_name = "FILE.json")]
    params: Option<PathBuf>,
    /// Controller gains JSON laid over the system's defaults (partial files are fine; unknown fields
    /// are errors). `--print-gains` shows the complete document.
    #[arg(long, value_name = "FILE.json")]
    gains: Option<PathBuf>,
    /// Print the complete gains document in use (defaults, the rig's feedback compensation and
    /// `--gains`) as JSON and exit.
    #[arg(long)]
    print_gains: bool,
    /// Longest trial (s).
    #[arg(long, default_value_t = 20.0)]
    time_limit: f64,
    /// Success: the pendulum stays this close to upright (rad) ...
    #[arg(long, default_value_t = 0.2)]
    band: f64,
    /// ... for this long (s).
    #[arg(long, default_value_t = 3.0)]
    hold: f64,
    /// Write the orbit of one trial (`--orbit-trial`) as CSV: t, alpha, alpha_dot, energy,
    /// target_energy, mode, active, active_dot, voltage, controller_energy, safety.
    #[arg(long, value_name = "FILE.csv")]
    orbit: Option<PathBuf>,
    /// Draw the orbit of one trial (`--orbit-trial`) in the (α, α̇) plane with the dashed E* orbit.
    #[arg(long, value_name = "FILE.png")]
    orbit_png: Option<PathBuf>,
    /// Which trial `--orbit` and `--orbit-png` show.
    #[arg(long, default_value_t = 0)]
    orbit_trial: u32,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

fn read_input(path: &Path) -> CliResult<String> {
    crate::files::read_text(path, crate::files::DATA_FILE_LIMIT)
}

/// Run `swingup`.
pub fn run(args: Args) -> CliResult {
    if args.trials == 0 || args.trials > MAX_TRIALS {
        return Err(CliError::Usage(format!("--trials must be 1…{MAX_TRIALS}, got {}", args.trials)));
    }
    for (name, v, max) in
        [("--time-limit", args.time_limit, 3600.0), ("--hold", args.hold, 3600.0), ("--band", args.band, 3.2)]
    {
        if !(v.is_finite() && v > 0.0 && v <= max) {
            return Err(CliError::Usage(format!("{name} must be a number in (0, {max}], got {v}")));
        }
    }
    if args.hold >= args.time_limit {
        return Err(CliError::Usage(format!(
            "--hold ({} s) must be shorter than --time-limit ({} s)",
            args.hold, args.time_limit
        )));
    }
    let wants_orbit = args.orbit.is_some() || args.orbit_png.is_some();
    if wants_orbit && args.orbit_trial >= args.trials {
        return Err(CliError::Usage(format!(
            "--orbit-trial {} does not exist (trials are 0…{})",
            args.orbit_trial,
            args.trials - 1
        )));
    }
    let config = load_config(args.system, args.plant, args.params.as_deref())?;
    let rejected = if args.allow_rejected_model { Rejected::AllowWithWarning } else { Rejected::Refuse };
    let loaded = load_model(&args.model, args.system, &config, rejected)?;

    // Defaults of the system, the safety limits of this plant, the rig's feedback compensation, then
    // the user's file on top.
    let mut gains = ControlGains::for_system(args.system);
    gains.safety = lab_core::control::safety::SafetyConfig::for_model(&config.model);
    gains.feedback = feedback_settings(&config);
    if let Some(path) = &args.gains {
        gains = ControlGains::from_json_patch(&gains, &read_input(path)?)
            .map_err(|e| CliError::BadFile { path: path.clone(), message: e.to_string() })?;
    }
    if args.print_gains {
        println!("{}", gains.to_json_pretty());
        return Ok(());
    }

    let tc = TrialConfig {
        trials: args.trials,
        seed: args.seed,
        time_limit_s: args.time_limit,
        hold_s: args.hold,
        band_rad: args.band,
        orbit_stride: 0,
        ..TrialConfig::for_system(args.system)
    };
    let model: &dyn LagrangianModel<2> = loaded.model.as_ref();
    let mut summary = run_trials(&config, model, &gains, &tc).map_err(|e| CliError::Usage(format!("plant: {e}")))?;
    // The orbit of the trial asked for: rerun it with recording on (trials are independent, so this
    // is the same trial bit for bit).
    let orbit_result = if wants_orbit {
        let tc1 = TrialConfig { orbit_stride: 1, ..tc };
        let r = lab_core::eval::run_trial(&config, model, &gains, &tc1, args.orbit_trial)
            .map_err(|e| CliError::Usage(format!("plant: {e}")))?;
        Some(r)
    } else {
        None
    };
    let target = swingup::target_energy(model, gains.swing_up.active_target);
    let model_name = loaded.name.clone();
    if let (Some(path), Some(r)) = (&args.orbit, &orbit_result) {
        write_orbit_csv(path, r, &args, &model_name)?;
    }
    if let (Some(path), Some(r)) = (&args.orbit_png, &orbit_result) {
        let fig = orbit_figure(r, model, gains.swing_up.active_target, args.system, args.plant, &model_name);
        crate::plot::write_png(&fig, path)?;
    }

    for r in &mut summary.results {
        r.orbit.clear();
    }
    let times: Vec<Option<f64>> = summary.results.iter().map(|r| r.time_to_balance_s).collect();
    let ok: Vec<f64> = times.iter().flatten().copied().collect();
    let mean = if ok.is_empty() { None } else { Some(ok.iter().sum::<f64>() / ok.len() as f64) };
    let max_t = ok.iter().copied().fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.max(t))));
    let max_excursion = summary.results.iter().map(|r| r.max_active_excursion).fold(0.0, f64::max);
    if args.json {
        let per_trial: Vec<serde_json::Value> = summary.results.iter().map(trial_json).collect();
        let out = json!({
            "system": args.system.id(),
            "model": model_name,
            "model_kind": loaded.kind,
            "plant": args.plant.id(),
            "trials": args.trials,
            "seed": args.seed,
            "successes": summary.successes,
            "success_rate": summary.success_rate,
            "time_to_balance_s": times,
            "mean_time_to_balance_s": mean,
            "max_time_to_balance_s": max_t,
            "max_active_excursion": max_excursion,
            "hard_limit": config.model.active_limits().hard,
            "target_energy_j": target,
            "success_criterion": { "band_rad": args.band, "hold_s": args.hold, "time_limit_s": args.time_limit },
            "initial_distribution": tc.initial,
            "gains": gains,
            "per_trial": per_trial,
        });
        println!("{}", serde_json::to_string_pretty(&out).map_err(|e| CliError::Failed(e.to_string()))?);
    } else {
        print_table(&summary.results, &args, &model_name, target, max_excursion, config.model.active_limits().hard);
        println!(
            "successes: {}/{} (success rate {:.3}); mean time to balance {}",
            summary.successes,
            args.trials,
            summary.success_rate,
            mean.map_or("—".to_string(), |m| format!("{m:.2} s"))
        );
    }
    Ok(())
}

fn trial_json(r: &TrialResult) -> serde_json::Value {
    json!({
        "index": r.index,
        "success": r.success,
        "time_to_balance_s": r.time_to_balance_s,
        "failure": r.failure.map(|f| f.id()),
        "duration_s": r.duration_s,
        "initial": { "q": r.initial.q, "dq": r.initial.dq },
        "plant_seed": r.plant_seed,
        "mode_switches": r.mode_switches,
        "max_active_excursion": r.max_active_excursion,
        "wall_periods": r.wall_periods,
        "stopped_periods": r.stopped_periods,
    })
}

fn print_table(results: &[TrialResult], args: &Args, model: &str, target: f64, max_excursion: f64, hard: f64) {
    println!(
        "{} · model {} · {} plant · {} trials · seed {} · E* = {:.4} J",
        args.system.display_name(),
        model,
        args.plant.id(),
        args.trials,
        args.seed,
        target
    );
    println!(
        "{:>5}  {:>8}  {:>9}  {:>9}  {:>8}  {:>10}  result",
        "trial", "α₀ (rad)", "α̇₀", "q_a,0", "switches", "max |q_a|"
    );
    for r in results {
        let outcome = match (r.time_to_balance_s, r.failure) {
            (Some(t), _) => format!("balanced after {t:.2} s"),
            (None, Some(f)) => format!("failed: {} at {:.2} s", f.id(), r.duration_s),
            (None, None) => "failed".into(),
        };
        println!(
            "{:>5}  {:>8.3}  {:>9.3}  {:>9.3}  {:>8}  {:>10.3}  {outcome}",
            r.index,
            r.initial.q[1],
            r.initial.dq[1],
            r.initial.q[0],
            r.mode_switches.len(),
            r.max_active_excursion
        );
    }
    println!("largest active-joint excursion {max_excursion:.3} (hard stop / track end at ±{hard})");
}

fn write_orbit_csv(path: &Path, r: &TrialResult, args: &Args, model: &str) -> CliResult {
    let mut text = String::with_capacity(r.orbit.len() * 120 + 512);
    text.push_str(&format!("# system={}\n# plant={}\n# model={model}\n", args.system.id(), args.plant.id()));
    text.push_str(&format!("# seed={}\n# trial={}\n# plant_seed={}\n", args.seed, r.index, r.plant_seed));
    text.push_str(&format!(
        "# success={}\n# time_to_balance_s={}\n# failure={}\n",
        r.success,
        r.time_to_balance_s.map_or("none".into(), |t| t.to_string()),
        r.failure.map_or("none", |f| f.id())
    ));
    text.push_str("# mode: 1 swing-up, 2 balance; safety: 0 pass, 1 clamped, 2 wall, 3 non-finite (0 V)\n");
    text.push_str("t,alpha,alpha_dot,energy,target_energy,mode,active,active_dot,voltage,controller_energy,safety\n");
    for p in &r.orbit {
        let safety = match p.safety {
            lab_core::control::safety::SafetyAction::Pass => 0.0,
            lab_core::control::safety::SafetyAction::Clamped => 1.0,
            lab_core::control::safety::SafetyAction::Wall => 2.0,
            lab_core::control::safety::SafetyAction::NonFinite => 3.0,
        };
        let values = [
            p.t_s,
            p.alpha_rad,
            p.alpha_dot_rad_s,
            p.energy_j,
            r.target_energy_j,
            p.mode.code(),
            p.active,
            p.active_dot,
            p.voltage_v,
            p.controller_energy_j,
            safety,
        ];
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                text.push(',');
            }
            format_number(&mut text, *v);
        }
        text.push('\n');
    }
    crate::files::write_atomic(path, text.as_bytes())?;
    eprintln!("wrote the orbit of trial {} ({} samples) to {}", r.index, r.orbit.len(), path.display());
    Ok(())
}

/// The phase-plane figure of one trial: α in [0, 2π) (hanging at the centre, upright at both edges),
/// swing-up in blue, balance in red, the model's E* orbit dashed.
fn orbit_figure(
    r: &TrialResult,
    model: &dyn LagrangianModel<2>,
    active_target: f64,
    system: System,
    plant: PlantMode,
    model_name: &str,
) -> Figure {
    use core::f64::consts::TAU;
    let wrap = |a: f64| a.rem_euclid(TAU);
    let mut swing = Vec::new();
    let mut bal = Vec::new();
    let mut prev: Option<(f64, lab_core::control::ControlMode)> = None;
    for p in &r.orbit {
        let x = wrap(p.alpha_rad);
        let (this, other) = match p.mode {
            lab_core::control::ControlMode::SwingUp => (&mut swing, &mut bal),
            lab_core::control::ControlMode::Balance => (&mut bal, &mut swing),
        };
        if let Some((px, pm)) = prev {
            if (x - px).abs() > core::f64::consts::PI {
                this.push((f64::NAN, f64::NAN));
            }
            if pm != p.mode {
                other.push((f64::NAN, f64::NAN));
            }
        }
        this.push((x, p.alpha_dot_rad_s));
        prev = Some((x, p.mode));
    }
    let upper = swingup::energy_orbit(model, r.target_energy_j, active_target, 0.0, TAU, 721);
    let mut orbit: Vec<(f64, f64)> = upper.iter().map(|p| (p[0], p[1])).collect();
    orbit.push((f64::NAN, f64::NAN));
    orbit.extend(upper.iter().map(|p| (p[0], -p[1])));
    let vmax =
        r.orbit.iter().map(|p| p.alpha_dot_rad_s.abs()).chain(upper.iter().map(|p| p[1])).fold(0.0, f64::max).max(1e-3);
    let capture: Vec<(f64, f64)> = r
        .mode_switches
        .first()
        .and_then(|s| r.orbit.iter().find(|p| p.t_s >= s.t_s))
        .map(|p| vec![(wrap(p.alpha_rad), p.alpha_dot_rad_s)])
        .unwrap_or_default();
    let start = r.orbit.first().map(|p| vec![(wrap(p.alpha_rad), p.alpha_dot_rad_s)]).unwrap_or_default();
    let outcome = match r.time_to_balance_s {
        Some(t) => format!("balanced after {t:.2} s"),
        None => format!("failed ({})", r.failure.map_or("?", |f| f.id())),
    };
    let panel = Panel {
        title: format!(
            "{} · {} model · {} plant · trial {}: {}",
            system.display_name(),
            model_name,
            plant.id(),
            r.index,
            outcome
        ),
        x_label: "pendulum angle α mod 2π (rad): hanging at π, upright at 0 and 2π".into(),
        y_label: "pendulum velocity dα/dt (rad/s)".into(),
        x_range: Some((0.0, TAU)),
        y_range: Some((-1.1 * vmax, 1.1 * vmax)),
        series: vec![
            Series { points: swing, color: (31, 119, 180), style: Style::Line(2), label: Some("swing-up".into()) },
            Series { points: bal, color: (214, 39, 40), style: Style::Line(3), label: Some("balance".into()) },
            Series {
                points: orbit,
                color: (20, 20, 20),
                style: Style::Dashed(2),
                label: Some(format!("E* orbit ({:.4} J)", r.target_energy_j)),
            },
            Series { points: start, color: (44, 160, 44), style: Style::Points(6), label: Some("start".into()) },
            Series { points: capture, color: (255, 127, 14), style: Style::Points(6), label: Some("capture".into()) },
        ],
    };
    Figure { panels: vec![panel], columns: 1, panel_size: (1000, 640) }
}
