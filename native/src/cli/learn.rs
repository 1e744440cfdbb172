//! `lab-native learn`: the lab's whole learning loop on the simulated rig, as the page's "Learn"
//! does it — record exploration data, train a DeLaN with the lab's defaults, judge it with the
//! quality gate — and, with `--trials`, swing up with the learned model. `--seeds` repeats it over
//! seeds of data and initialisation and prints the spread (the benchmark of `cargo xtask bench`).

use super::common::{parse_mode, parse_system, MAX_SEEDS, MAX_TRIALS};
use super::delan_io::write_text;
use crate::error::{CliError, CliResult};
use crate::threads::Threads;
use lab_core::control::ControlGains;
use lab_core::delan::gate::GateReport;
use lab_core::eval::learning::{LearnSettings, LearnStage, Learner};
use lab_core::eval::table1::energy_diagnostic;
use lab_core::eval::trials::{feedback_settings, run_trials, TrialConfig};
use lab_core::sim::{PlantConfig, PlantMode};
use lab_core::systems::System;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `learn`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// System: furuta or cartpole.
    #[arg(long, value_parser = parse_system, default_value = "furuta")]
    system: System,
    /// Plant to record on and swing up: ideal, realistic or rig.
    #[arg(long, value_parser = parse_mode, default_value = "ideal")]
    plant: PlantMode,
    /// Seed of data and initialisation (one run).
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    seed: u64,
    /// Several runs: `A..B` (B excluded) or `a,b,c`.
    #[arg(long)]
    seeds: Option<String>,
    /// Exploration to record (s).
    #[arg(long, default_value_t = lab_core::eval::learning::DEFAULT_RECORD_S)]
    record_s: f64,
    /// Training steps at most (training stops earlier once the gate accepts the model).
    #[arg(long, default_value_t = lab_core::eval::learning::DEFAULT_STEPS)]
    steps: u64,
    /// Train every step even after the gate has accepted the model (default: stop at the first
    /// accepted check, as the page does).
    #[arg(long)]
    all_steps: bool,
    /// Judge the model every this many steps (0: only at the end).
    #[arg(long, default_value_t = 250)]
    check_every: u64,
    /// Train on the recording as it is (no zero-phase re-derivation or torque low-pass).
    #[arg(long)]
    raw: bool,
    /// A partial training configuration (JSON text) over the lab's defaults, e.g.
    /// `{"optimizer":{"learning_rate":0.01}}`.
    #[arg(long)]
    config: Option<String>,
    /// Swing-up trials with the learned model after training (0: none).
    #[arg(long, default_value_t = 0)]
    trials: u32,
    /// Threads computing each batch.
    #[arg(long, default_value_t = 2, value_parser = crate::cli::common::parse_threads)]
    threads: usize,
    /// Write the learned model here (one run only).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

/// One run's outcome.
#[derive(Debug, Serialize)]
pub struct RunReport {
    /// Seed of data and initialisation.
    pub seed: u64,
    /// Steps trained.
    pub steps: u64,
    /// Wall time of the whole loop (s).
    pub wall_s: f64,
    /// First step the gate accepted, and the wall time to it (s, from the start of recording).
    pub first_ready_step: Option<u64>,
    /// Wall time to the first accepted model (s).
    pub first_ready_s: Option<f64>,
    /// The gate at the end.
    pub gate: GateReport,
    /// Swing-up success rate with the final model (if trials ran).
    pub success_rate: Option<f64>,
    /// The true E* orbit error range of the final model, [min, max] (from the plant's analytic model).
    pub true_orbit_error: [f64; 2],
    /// Training steps per second.
    pub steps_per_s: f64,
}

fn parse_seeds(s: &str) -> Result<Vec<u64>, String> {
    if let Some((a, b)) = s.split_once("..") {
        let a: u64 = a.trim().parse().map_err(|_| format!("--seeds: bad start `{a}`"))?;
        let b: u64 = b.trim().parse().map_err(|_| format!("--seeds: bad end `{b}`"))?;
        if b <= a {
            return Err(format!("--seeds {s}: empty range"));
        }
        if b - a > MAX_SEEDS {
            return Err(format!("--seeds {s}: {} seeds, at most {MAX_SEEDS}", b - a));
        }
        return Ok((a..b).collect());
    }
    let seeds: Vec<u64> = s
        .split(',')
        .map(|x| x.trim().parse::<u64>().map_err(|_| format!("--seeds: bad seed `{x}`")))
        .collect::<Result<_, _>>()?;
    if seeds.len() as u64 > MAX_SEEDS {
        return Err(format!("--seeds: {} seeds, at most {MAX_SEEDS}", seeds.len()));
    }
    Ok(seeds)
}

/// Run the loop once.
fn run_once(args: &Args, plant: &PlantConfig, seed: u64, exec: &mut Threads) -> CliResult<(RunReport, Learner)> {
    let settings = LearnSettings {
        record_s: args.record_s,
        steps: args.steps,
        seed,
        check_every: args.check_every,
        stop_when_ready: !args.all_steps,
        prepare: !args.raw,
        config_patch: args.config.clone(),
        ..LearnSettings::default()
    };
    let t0 = Instant::now();
    let mut learner = Learner::new(plant, settings).map_err(CliError::Usage)?;
    let mut first_ready_s = None;
    let mut train_start = None;
    let progress = loop {
        let p = learner.step(10_000, 50, exec).map_err(CliError::Usage)?;
        if p.stage != LearnStage::Recording && train_start.is_none() {
            train_start = Some(Instant::now());
        }
        if p.first_ready_step.is_some() && first_ready_s.is_none() {
            first_ready_s = Some(t0.elapsed().as_secs_f64());
        }
        if !args.json {
            if let (Some(c), Some(t)) = (&p.last_check, &p.training) {
                if args.check_every > 0 && t.step % args.check_every == 0 {
                    eprintln!(
                        "  seed {seed} step {:>6}: loss {:.3e} (inv {:.2e}, fwd {:.2e}, cons {:.2e}), lr {:.1e}, ratio {:.4} | {}",
                        t.step,
                        t.loss.total,
                        t.loss.inverse,
                        t.loss.forward,
                        t.loss.energy_conservation,
                        t.learning_rate,
                        c.energy_ratio,
                        c.message
                    );
                }
            }
        }
        if p.stage == LearnStage::Done {
            break p;
        }
    };
    let wall_s = t0.elapsed().as_secs_f64();
    let train_s = train_start.map_or(wall_s, |t| t.elapsed().as_secs_f64());
    let gate = progress.gate.clone().ok_or_else(|| CliError::Usage("the gate did not judge".into()))?;
    let model = learner.model().ok_or_else(|| CliError::Usage("no model".into()))?;
    let steps = learner.trainer().map_or(0, |t| t.steps_done());
    let success_rate = if args.trials > 0 {
        let mut gains = ControlGains::for_system(args.system);
        gains.safety = lab_core::control::safety::SafetyConfig::for_model(&plant.model);
        gains.feedback = feedback_settings(plant);
        let tc = TrialConfig { trials: args.trials, seed, ..TrialConfig::for_system(args.system) };
        let s = run_trials(plant, &model, &gains, &tc).map_err(|e| CliError::Usage(format!("plant: {e}")))?;
        Some(s.success_rate)
    } else {
        None
    };
    let soft = plant.model.active_limits().soft;
    let d = energy_diagnostic(&model, &plant.model, &[-0.4 * soft, 0.0, 0.4 * soft]);
    Ok((
        RunReport {
            seed,
            steps,
            wall_s,
            first_ready_step: progress.first_ready_step,
            first_ready_s,
            gate,
            success_rate,
            true_orbit_error: [d.orbit_error_min, d.orbit_error_max],
            steps_per_s: steps as f64 / train_s.max(1e-9),
        },
        learner,
    ))
}

/// Summary over seeds.
#[derive(Debug, Serialize)]
struct Summary {
    system: &'static str,
    plant: &'static str,
    record_s: f64,
    max_steps: u64,
    runs: Vec<RunReport>,
    gate_accepted: usize,
    success_min: Option<f64>,
    success_mean: Option<f64>,
}

/// Run `learn`.
pub fn run(args: Args) -> CliResult {
    if !(args.record_s.is_finite() && args.record_s >= 2.0) {
        return Err(CliError::Usage(format!("--record-s must be at least 2 s, got {}", args.record_s)));
    }
    if args.trials > MAX_TRIALS {
        return Err(CliError::Usage(format!("--trials must be 0…{MAX_TRIALS}, got {}", args.trials)));
    }
    let seeds = match &args.seeds {
        Some(s) => parse_seeds(s).map_err(CliError::Usage)?,
        None => vec![args.seed],
    };
    if args.out.is_some() && seeds.len() != 1 {
        return Err(CliError::Usage("--out writes one model: use --seed, not --seeds".into()));
    }
    let plant = PlantConfig::new(args.system, args.plant);
    let mut exec = Threads::new(args.threads);
    let mut runs = Vec::new();
    for &seed in &seeds {
        let (r, learner) = run_once(&args, &plant, seed, &mut exec)?;
        if !args.json {
            println!(
                "seed {seed}: {} steps, {:.1} s{}{} | {}",
                r.steps,
                r.wall_s,
                r.first_ready_s.map_or(String::new(), |t| format!(", gate first accepted after {t:.1} s")),
                r.success_rate.map_or(String::new(), |s| format!(", swing-up {s:.2}")),
                r.gate.message
            );
        }
        if let (Some(path), Some(file)) = (&args.out, learner.model_file(Some(r.wall_s))) {
            write_text(path, &file.to_json())?;
        }
        runs.push(r);
    }
    let rates: Vec<f64> = runs.iter().filter_map(|r| r.success_rate).collect();
    let summary = Summary {
        system: args.system.id(),
        plant: if args.plant == PlantMode::Realistic { "realistic" } else { "ideal" },
        record_s: args.record_s,
        max_steps: args.steps,
        gate_accepted: runs.iter().filter(|r| r.gate.is_ready()).count(),
        success_min: rates.iter().copied().reduce(f64::min),
        success_mean: (!rates.is_empty()).then(|| rates.iter().sum::<f64>() / rates.len() as f64),
        runs,
    };
    if args.json {
        println!("{}", serde_json::to_string(&summary).map_err(|e| CliError::Usage(e.to_string()))?);
    } else if seeds.len() > 1 {
        println!(
            "{} / {}: gate accepted {}/{}{}",
            summary.system,
            summary.plant,
            summary.gate_accepted,
            summary.runs.len(),
            match (summary.success_min, summary.success_mean) {
                (Some(a), Some(m)) => format!(", swing-up success min {a:.2}, mean {m:.3}"),
                _ => String::new(),
            }
        );
    }
    Ok(())
}
