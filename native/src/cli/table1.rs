//! `lab-native table1`: the paper's comparison end to end — exploration data, SysID, DeLaN, the
//! nMSE of the three models and the swing-up trials on the ideal and the realistic plant of both
//! systems — printed as Table I (and the nMSE table), with `--json` as one object, and with
//! `--out-dir` the data behind Figs. 3–5 as CSV and PNG.
//!
//! The pipeline is `lab_core::eval::table1`; this shell adds the two training threads, the progress
//! bar, the clock, the files and the report (`report`: the JSON object and the markdown tables).

mod report;
mod seeds;

use super::common::{parse_mode, parse_system, MAX_SEEDS};
use crate::error::{CliError, CliResult};
use crate::plot::{BarFigure, BarPanel, BarSeries, Figure, Panel, Series, Style};
use crate::threads::Threads;
use lab_core::any_model::ModelKind;
use lab_core::dataset::format_number;
use lab_core::eval::table1::{
    paper_column, short_name, Balancer, CellFigures, DecompositionSeries, Signal, Stage, Table1Config, Table1Run,
};
use lab_core::eval::trials::TrialResult;
use lab_core::sim::rig::RigEffect;
use lab_core::sim::PlantMode;
use lab_core::sysid::file::{DataInfo, SysidFile};
use lab_core::systems::System;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `table1`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Swing-up trials per model, system and plant (the paper: 30).
    #[arg(long)]
    trials: Option<u32>,
    /// Seed of the exploration data, the test trajectory, the training and the trials.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object on stdout (Table I, the nMSE, SysID's rank, condition number and flags,
    /// DeLaN's training, the timings) instead of the markdown tables.
    #[arg(long)]
    json: bool,
    /// Also write the tables, the model files and the data behind Figs. 3–5 (CSV and PNG) here.
    #[arg(long, value_name = "DIR")]
    out_dir: Option<PathBuf>,
    /// A reduced run with the same structure (2 trials, 12 s / 24 s of exploration, 300 training
    /// steps): for tests and a first look.
    #[arg(long)]
    quick: bool,
    /// DeLaN training steps (default 30000; --quick 300).
    #[arg(long)]
    steps: Option<u64>,
    /// Cutoff of the zero-phase derivative filter of DeLaN's data (rad/s).
    #[arg(long, value_name = "RAD_S", allow_negative_numbers = true)]
    delan_cutoff: Option<f64>,
    /// Train DeLaN on the unfiltered motor force (the acceleration low-pass not applied to it).
    #[arg(long)]
    delan_raw_torque: bool,
    /// Only these systems (comma-separated; default both, as Table I).
    #[arg(long, value_delimiter = ',', value_parser = parse_system)]
    system: Vec<System>,
    /// Only these plants (comma-separated; default ideal and realistic).
    #[arg(long, value_delimiter = ',', value_parser = parse_mode)]
    plant: Vec<PlantMode>,
    /// Exploration duration of the Furuta pendulum (s; the Cartpole explores twice as long). Default:
    /// the paper's 120 s / 240 s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    explore_seconds: Option<f64>,
    /// Threads computing each training batch.
    #[arg(long, default_value_t = 2, value_parser = crate::cli::common::parse_threads)]
    threads: usize,
    /// Run seeds 0..N (on the `rig` plant each seed is another unit) and pool each cell into a rate
    /// with its 95 % Wilson interval (`rate`, `ci_low`, `ci_high`, `trials`, per-seed rates), with the
    /// paper-literal SysID as a fourth row. With `--plant rig` every model learns from the same
    /// prepared data (docs/reproduction.md, the rig protocol). `--seed` is then ignored.
    #[arg(long, value_name = "N", conflicts_with = "out_dir")]
    seeds: Option<u64>,
    /// The balance law after the swing-up: `lqr` (the lab's) or `pd` (the paper's kind; gains and their
    /// sources in docs/pd-balancer-sources.md). Both are fixed for every model.
    #[arg(long, default_value = "lqr", value_parser = parse_balancer)]
    balancer: Balancer,
    /// On the `rig` plant, switch on only these effects (comma-separated; the ablation table of
    /// docs/reproduction.md): inertia, tolerances, amplifier, asymmetric_coulomb, ripple, pre_sliding,
    /// tilt, encoder_offset, latency, nominal_labels — or `none` (the realistic plant under the rig's
    /// protocol). Default: every effect of the committed configuration.
    #[arg(long, value_name = "EFFECTS", value_parser = parse_rig_effects)]
    rig_only: Option<RigEffects>,
}

/// `--rig-only`'s list (a newtype: clap would otherwise split a `Vec` per occurrence).
#[derive(Clone, Debug)]
struct RigEffects(Vec<RigEffect>);

fn parse_rig_effects(s: &str) -> Result<RigEffects, String> {
    if s.trim() == "none" {
        return Ok(RigEffects(Vec::new()));
    }
    let mut out = Vec::new();
    for id in s.split(',').map(str::trim) {
        let effect = RigEffect::from_id(id).ok_or_else(|| {
            let ids: Vec<&str> = RigEffect::ALL.iter().map(|e| e.id()).collect();
            format!("unknown rig effect `{id}` (expected `none` or a comma-separated list of {})", ids.join(", "))
        })?;
        if !out.contains(&effect) {
            out.push(effect);
        }
    }
    Ok(RigEffects(out))
}

fn parse_balancer(s: &str) -> Result<Balancer, String> {
    Balancer::from_id(s).ok_or_else(|| format!("unknown balancer `{s}` (expected lqr or pd)"))
}

const MODEL_COLORS: [(u8, u8, u8); 3] = [(31, 119, 180), (255, 127, 14), (44, 160, 44)];
const TRUTH_COLOR: (u8, u8, u8) = (20, 20, 20);
const MEASURED_COLOR: (u8, u8, u8) = (170, 170, 170);

fn model_color(kind: ModelKind) -> (u8, u8, u8) {
    MODEL_COLORS[ModelKind::ALL.iter().position(|k| *k == kind).unwrap_or(0)]
}

/// Run `table1`.
pub fn run(args: Args) -> CliResult {
    if args.rig_only.is_some() && !args.plant.contains(&PlantMode::Rig) {
        return Err(CliError::Usage("--rig-only needs --plant rig".into()));
    }
    if let Some(n) = args.seeds {
        if n == 0 || n > MAX_SEEDS {
            return Err(CliError::Usage(format!("--seeds must be 1…{MAX_SEEDS}, got {n}")));
        }
        return seeds::run(n, args.threads, args.json, |seed| config_of(&args, seed));
    }
    let config = config_of(&args, args.seed);
    run_one(&args, config)
}

/// The run's configuration for `seed` from the arguments.
fn config_of(args: &Args, seed: u64) -> Table1Config {
    let mut config = if args.quick { Table1Config::quick(seed) } else { Table1Config::paper(seed) };
    if let Some(t) = args.trials {
        config.trials = t;
    }
    if let Some(s) = args.steps {
        config.train.steps = s;
    }
    if let Some(c) = args.delan_cutoff {
        config.delan_data.derivative_cutoff_rad_s = c;
    }
    if args.delan_raw_torque {
        config.delan_data.filter_torque = false;
    }
    if !args.system.is_empty() {
        config.systems = args.system.clone();
    }
    if !args.plant.is_empty() {
        config.plants = args.plant.clone();
    }
    if let Some(s) = args.explore_seconds {
        config.exploration_s = Some(s);
    }
    config.balancer = args.balancer;
    config.rig_only = args.rig_only.as_ref().map(|r| r.0.clone());
    // The rig protocol: one preprocessing for every model.
    config.shared_preprocessing = config.plants.contains(&PlantMode::Rig);
    config
}

/// One seed's run: the tables, the figures, the files.
fn run_one(args: &Args, config: Table1Config) -> CliResult {
    let orbit_max = config.orbit_trials.iter().copied().max().unwrap_or(0);
    if args.out_dir.is_some() && config.trials <= orbit_max {
        return Err(CliError::Usage(format!(
            "--out-dir needs at least {} trials (Fig. 5 shows trials {:?})",
            orbit_max + 1,
            config.orbit_trials
        )));
    }
    let mut job = Table1Run::new(config).map_err(|e| CliError::Usage(format!("table1: {e}")))?;
    if let Some(dir) = &args.out_dir {
        std::fs::create_dir_all(dir.join("models")).map_err(|e| CliError::io(dir, e))?;
    }

    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} {bar:30} {percent:>3}% ETA {eta} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut exec = Threads::new(args.threads);
    let t0 = Instant::now();
    let cells = job.cell_count();
    let mut timings: Vec<Vec<(Stage, f64)>> = vec![Vec::new(); cells];
    let mut stage_started = Instant::now();
    let mut current: Option<(usize, Stage)> = None;
    let mut reported = vec![false; cells];
    while !job.is_done() {
        let step_start = Instant::now();
        let p = job.step(&mut exec).map_err(|e| CliError::Failed(format!("table1: {e}")))?;
        // The step that completes the run reports `Done`: it ran the last cell's last trial.
        let key = (p.cell.min(cells - 1), if p.stage == Stage::Done { Stage::Trials } else { p.stage });
        if current != Some(key) {
            stage_started = step_start;
            current = Some(key);
        }
        let spent = stage_started.elapsed().as_secs_f64();
        let row = &mut timings[key.0];
        match row.iter_mut().find(|(s, _)| *s == key.1) {
            Some(entry) => entry.1 = spent,
            None => row.push((key.1, spent)),
        }
        let (system, plant) = job.cell_id(key.0).expect("cell exists");
        bar.set_position((1000.0 * p.fraction) as u64);
        bar.set_message(format!("[{}/{cells}] {}/{} {}: {}", key.0 + 1, system.id(), plant.id(), key.1.id(), p.detail));
        if p.stage_fraction >= 1.0 && key.1 != Stage::Trials {
            bar.suspend(|| eprintln!("{}/{} {}: {} ({spent:.1} s)", system.id(), plant.id(), key.1.id(), p.detail));
        }
        if let (Some(r), false) = (job.cell_result_of(key.0), reported[key.0]) {
            reported[key.0] = true;
            let rates: Vec<String> =
                r.models.iter().map(|m| format!("{} {:.2}", m.model.id(), m.success_rate)).collect();
            bar.suspend(|| eprintln!("{}/{} trials: {} ({spent:.1} s)", system.id(), plant.id(), rates.join(", ")));
        }
    }
    let total_s = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let result = job.result().ok_or_else(|| CliError::Failed("table1: the run ended without a result".into()))?;

    let report = report::json_report(&result, &job, &timings, total_s, args.threads, args.quick);
    let markdown = report::render_markdown(&result, total_s);
    if let Some(dir) = &args.out_dir {
        write_outputs(dir, &job, &report, &markdown)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| CliError::Failed(e.to_string()))?);
    } else {
        print!("{markdown}");
    }
    Ok(())
}

fn write_text(path: &Path, text: &str) -> CliResult {
    crate::files::write_atomic(path, text.as_bytes())
}

fn push_row(out: &mut String, values: &[f64]) {
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        format_number(out, *v);
    }
    out.push('\n');
}

fn write_outputs(dir: &Path, job: &Table1Run, report: &Value, markdown: &str) -> CliResult {
    write_text(
        &dir.join("table1.json"),
        &(serde_json::to_string_pretty(report).map_err(|e| CliError::Failed(e.to_string()))? + "\n"),
    )?;
    write_text(&dir.join("table1.md"), markdown)?;
    let mut nmse_csv = String::from("system,plant,model,direction,joint,nmse,mse\n");
    let mut fig4 = Vec::new();
    for i in 0..job.cell_count() {
        let Some(fig) = job.figures(i) else { continue };
        let tag = format!("{}-{}", fig.system.id(), fig.plant.id());
        if let Some(f) = job.sysid_fit(i) {
            let file = SysidFile::from_fit(
                f,
                DataInfo { file: None, hash: None, samples: f.report.samples, samples_used: f.report.samples_used },
            );
            write_text(&dir.join("models").join(format!("{tag}-sysid.json")), &(file.to_json() + "\n"))?;
        }
        if let Some(f) = job.delan_file(i) {
            write_text(&dir.join("models").join(format!("{tag}-delan.json")), &(f.to_json() + "\n"))?;
        }
        for (kind, e) in &fig.nmse {
            for (direction, errs) in [("forward", &e.forward), ("inverse", &e.inverse)] {
                for j in 0..errs.nmse.len() {
                    let _ = write!(nmse_csv, "{},{},{},{direction},{j},", fig.system.id(), fig.plant.id(), kind.id());
                    push_row(&mut nmse_csv, &[errs.nmse[j], errs.mse[j]]);
                }
            }
        }
        fig4.push(nmse_panel(&fig));
        write_fig3(dir, &tag, &fig)?;
        write_fig5(dir, &tag, &fig)?;
    }
    write_text(&dir.join("fig4-nmse.csv"), &nmse_csv)?;
    crate::plot::write_bars_png(
        &BarFigure { panels: fig4, columns: 2, panel_size: (640, 420) },
        &dir.join("fig4-nmse.png"),
    )?;
    eprintln!("wrote the tables, models and figures to {}", dir.display());
    Ok(())
}

fn nmse_panel(fig: &CellFigures<'_>) -> BarPanel {
    let groups =
        vec!["forward, active".into(), "forward, passive".into(), "inverse, active".into(), "inverse, passive".into()];
    let series = fig
        .nmse
        .iter()
        .map(|(kind, e)| BarSeries {
            label: kind.paper_name().into(),
            color: model_color(*kind),
            values: vec![e.forward.nmse[0], e.forward.nmse[1], e.inverse.nmse[0], e.inverse.nmse[1]],
        })
        .collect();
    BarPanel {
        title: format!(
            "{} {} ({} plant): nMSE on the test swing-up",
            short_name(fig.system),
            paper_column(fig.plant),
            fig.plant.id()
        ),
        y_label: "nMSE (log scale)".into(),
        groups,
        series,
        log_y: true,
    }
}

/// Fig. 3: the force decomposition per joint and the energies along the test swing-up, true vs
/// each model (CSV: one column per source and signal; PNG: 2 rows (joints) × 6 panels).
fn write_fig3(dir: &Path, tag: &str, fig: &CellFigures<'_>) -> CliResult {
    let data = fig.test;
    let t: Vec<f64> = data.samples.iter().map(|s| s.t).collect();
    let mut sources: Vec<(String, (u8, u8, u8), &DecompositionSeries)> = Vec::new();
    if let Some(truth) = &fig.truth {
        sources.push(("true".into(), TRUTH_COLOR, truth));
    }
    for (kind, s) in &fig.models {
        sources.push((kind.id().into(), model_color(*kind), s));
    }
    let mut header = vec!["t".to_string(), "q0".into(), "q1".into(), "dq0".into(), "dq1".into(), "ddq0".into()];
    header.extend(["ddq1".to_string(), "measured_motor0".into(), "measured_motor1".into()]);
    for (name, _, s) in &sources {
        for (signal, joint, _) in s.signals() {
            header.push(match joint {
                Some(j) => format!("{name}_{signal}{j}"),
                None => format!("{name}_{signal}"),
            });
        }
    }
    let mut csv = format!(
        "# system={}\n# plant={}\n# figure=3 (force decomposition and energies along the held-out swing-up)\n\
         # model columns: inverse dynamics and components from the measured q, dq, ddq; true_*: the simulator's\n",
        fig.system.id(),
        fig.plant.id()
    );
    csv.push_str(&header.join(","));
    csv.push('\n');
    let signals: Vec<Vec<Signal<'_>>> = sources.iter().map(|(_, _, s)| s.signals()).collect();
    for (i, s) in data.samples.iter().enumerate() {
        let mut row = vec![s.t, s.q[0], s.q[1], s.dq[0], s.dq[1], s.ddq[0], s.ddq[1], s.tau[0], s.tau[1]];
        for sig in &signals {
            row.extend(sig.iter().map(|(_, _, v)| v.get(i).copied().unwrap_or(f64::NAN)));
        }
        push_row(&mut csv, &row);
    }
    write_text(&dir.join(format!("fig3-{tag}.csv")), &csv)?;

    let units = match fig.system {
        System::Furuta => ["N·m", "N·m"],
        System::Cartpole => ["N", "N·m"],
    };
    let joint_names = match fig.system {
        System::Furuta => ["arm θ", "pendulum α"],
        System::Cartpole => ["cart x", "pendulum α"],
    };
    // At most ≈ 2500 points per line: a panel is 430 px wide, and the PNG stays small.
    let stride = t.len().div_ceil(2500).max(1);
    let line =
        |values: &[f64]| -> Vec<(f64, f64)> { t.iter().copied().zip(values.iter().copied()).step_by(stride).collect() };
    let mut panels = Vec::new();
    for j in 0..2 {
        for (k, (signal, title)) in [
            ("motor", "motor τ_M"),
            ("inertial", "inertial H q̈"),
            ("coriolis", "Coriolis/centrifugal c"),
            ("gravity", "gravitational g"),
            ("friction", "friction τ_f"),
        ]
        .iter()
        .enumerate()
        {
            let mut series = Vec::new();
            if *signal == "motor" {
                let measured: Vec<f64> = data.samples.iter().map(|s| s.tau[j]).collect();
                series.push(Series {
                    points: line(&measured),
                    color: MEASURED_COLOR,
                    style: Style::Line(1),
                    label: Some("measured".into()),
                });
            }
            for (name, color, s) in &sources {
                let values = s.signals().into_iter().find(|(n, jj, _)| n == signal && *jj == Some(j)).map(|x| x.2);
                let Some(values) = values else { continue };
                series.push(Series {
                    points: line(values),
                    color: *color,
                    style: Style::Line(if name == "true" { 2 } else { 1 }),
                    label: (j == 0 && k == 0).then(|| name.clone()),
                });
            }
            panels.push(Panel {
                title: format!("{title} — {}", joint_names[j]),
                x_label: "t (s)".into(),
                y_label: units[j].into(),
                x_range: None,
                y_range: None,
                series,
            });
        }
        let title = if j == 0 { "kinetic energy T" } else { "potential energy V" };
        let mut series = Vec::new();
        for (name, color, s) in &sources {
            let values = if j == 0 { &s.kinetic } else { &s.potential };
            series.push(Series {
                points: line(values),
                color: *color,
                style: Style::Line(if name == "true" { 2 } else { 1 }),
                label: None,
            });
        }
        panels.push(Panel {
            title: title.into(),
            x_label: "t (s)".into(),
            y_label: "J".into(),
            x_range: None,
            y_range: None,
            series,
        });
    }
    let figure = Figure { panels, columns: 6, panel_size: (430, 300) };
    crate::plot::write_png(&figure, &dir.join(format!("fig3-{tag}.png")))
}

/// `(α mod 2π, α̇)` of an orbit, broken where the angle wraps.
fn phase_points(r: &TrialResult) -> Vec<(f64, f64)> {
    use core::f64::consts::{PI, TAU};
    let mut out = Vec::with_capacity(r.orbit.len());
    let mut prev: Option<f64> = None;
    for p in &r.orbit {
        let x = p.alpha_rad.rem_euclid(TAU);
        if prev.is_some_and(|px| (x - px).abs() > PI) {
            out.push((f64::NAN, f64::NAN));
        }
        out.push((x, p.alpha_dot_rad_s));
        prev = Some(x);
    }
    out
}

/// Fig. 5: the `(α, α̇)` orbits of two trials per model with the model's dashed `E*` orbit
/// (CSV: the orbits and the `E*` curves; PNG: one panel per model).
fn write_fig5(dir: &Path, tag: &str, fig: &CellFigures<'_>) -> CliResult {
    let mut csv = format!(
        "# system={}\n# plant={}\n# figure=5 (pendulum orbits of two trials per model; kind=orbit rows are trial \
         samples, kind=e_star rows the model's E* orbit, upper half)\n",
        fig.system.id(),
        fig.plant.id()
    );
    csv.push_str("model,kind,trial,t,alpha,alpha_dot,energy,mode,active\n");
    let truth_curve = fig.orbits.iter().find(|o| o.model == ModelKind::Analytic).map(|o| o.e_star_orbit.clone());
    let mut panels = Vec::new();
    let mut vmax: f64 = 1e-3;
    for o in &fig.orbits {
        let (kind, curve) = (o.model, &o.e_star_orbit);
        for r in o.trials {
            for p in &r.orbit {
                let _ = write!(csv, "{},orbit,{},", kind.id(), r.index);
                push_row(&mut csv, &[p.t_s, p.alpha_rad, p.alpha_dot_rad_s, p.energy_j, p.mode.code(), p.active]);
                vmax = vmax.max(p.alpha_dot_rad_s.abs());
            }
        }
        for c in curve {
            let _ = write!(csv, "{},e_star,,", kind.id());
            push_row(&mut csv, &[f64::NAN, c[0], c[1], f64::NAN, f64::NAN, f64::NAN]);
            vmax = vmax.max(c[1]);
        }
    }
    write_text(&dir.join(format!("fig5-{tag}.csv")), &csv)?;
    let trial_colors = [(31, 119, 180), (214, 39, 40)];
    for o in &fig.orbits {
        let (kind, curve) = (o.model, &o.e_star_orbit);
        let mut series = Vec::new();
        for (k, r) in o.trials.iter().enumerate() {
            let outcome = match r.time_to_balance_s {
                Some(t) => format!("balanced after {t:.1} s"),
                None => format!("failed ({})", r.failure.map_or("?", |f| f.id())),
            };
            series.push(Series {
                points: phase_points(r),
                color: trial_colors[k % 2],
                style: Style::Line(1),
                label: Some(format!("trial {}: {outcome}", r.index)),
            });
        }
        let mirrored = |c: &[[f64; 2]]| {
            let mut pts: Vec<(f64, f64)> = c.iter().map(|p| (p[0], p[1])).collect();
            pts.push((f64::NAN, f64::NAN));
            pts.extend(c.iter().map(|p| (p[0], -p[1])));
            pts
        };
        if kind != ModelKind::Analytic {
            if let Some(tc) = &truth_curve {
                series.push(Series {
                    points: mirrored(tc),
                    color: MEASURED_COLOR,
                    style: Style::Dashed(2),
                    label: Some("true E* orbit".into()),
                });
            }
        }
        series.push(Series {
            points: mirrored(curve),
            color: TRUTH_COLOR,
            style: Style::Dashed(2),
            label: Some(format!("{} E* orbit", kind.paper_name())),
        });
        panels.push(Panel {
            title: format!("{} {}: {}", short_name(fig.system), paper_column(fig.plant), kind.paper_name()),
            x_label: "α mod 2π (rad): hanging at π, upright at 0 and 2π".into(),
            y_label: "dα/dt (rad/s)".into(),
            x_range: Some((0.0, core::f64::consts::TAU)),
            y_range: Some((-1.15 * vmax, 1.15 * vmax)),
            series,
        });
    }
    let figure = Figure { panels, columns: 3, panel_size: (560, 460) };
    crate::plot::write_png(&figure, &dir.join(format!("fig5-{tag}.png")))
}
