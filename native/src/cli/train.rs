//! `lab-native train`: train a DeLaN model on a data set (2 DoF) and write the model file.

use super::common::{refuse_overwriting_inputs, same_file};
use super::delan_io::{read_config, read_dataset, read_text, system_of, write_text};
use crate::error::{CliError, CliResult};
use crate::threads::Threads;
use lab_core::delan::config::TrainConfig;
use lab_core::delan::file::{GateRecord, TrainingInfo};
use lab_core::delan::gate::{self, GateReport, GateThresholds};
use lab_core::delan::loss::LossTerms;
use lab_core::delan::metrics;
use lab_core::delan::train::{Checkpoint, Trainer};
use lab_core::eval::learning::LearnSettings;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `train`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Training data (CSV in the dataset format, 2 DoF).
    #[arg(long)]
    data: PathBuf,
    /// Separate test data (default: hold out segments of --data, see `split` in the config).
    #[arg(long)]
    test: Option<PathBuf>,
    /// Output model file (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Training steps (overrides the configuration's `steps`).
    #[arg(long)]
    steps: Option<u64>,
    /// Training configuration (JSON, every field optional). Without `energy_clamp` or
    /// `architecture.features`, a `# system=furuta|cartpole` comment in the data sets them.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed for initialisation, split and shuffling (overrides the configuration's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Threads computing each batch.
    #[arg(long, default_value_t = 2, value_parser = crate::cli::common::parse_threads)]
    threads: usize,
    /// Train in double precision (slower; default single).
    #[arg(long)]
    f64: bool,
    /// Write a checkpoint (the whole trainer state) here at the end.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Continue from a checkpoint made on the same data (its configuration is used).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Train on the data as they are: no zero-phase re-derivation of `q̇`, `q̈` and no matched
    /// low-pass of the motor force (which apply by default where the data carry `voltage_applied`).
    #[arg(long)]
    raw: bool,
    /// Run every step even after the quality gate has accepted the model (default: stop at the
    /// first accepted check, every 250 steps, as the page does).
    #[arg(long)]
    all_steps: bool,
}

fn fmt_terms(t: &LossTerms) -> String {
    format!(
        "loss {:.3e} (inv {:.2e}, fwd {:.2e}, cons {:.2e}, coh {:.2e})",
        t.total, t.inverse, t.forward, t.energy_conservation, t.energy_coherence
    )
}

/// Run `train`.
pub fn run(args: Args) -> CliResult {
    if args.f64 {
        run_in::<f64>(args)
    } else {
        run_in::<f32>(args)
    }
}

/// `--out` and `--checkpoint` must not overwrite an input of the same run, nor each other.
fn check_outputs(args: &Args) -> CliResult {
    let inputs = [
        ("--data", Some(args.data.as_path())),
        ("--test", args.test.as_deref()),
        ("--config", args.config.as_deref()),
        ("--resume", args.resume.as_deref()),
    ];
    refuse_overwriting_inputs(("--out", &args.out), &inputs)?;
    if let Some(cp) = &args.checkpoint {
        refuse_overwriting_inputs(("--checkpoint", cp), &inputs)?;
        if same_file(cp, &args.out) {
            return Err(CliError::Usage(format!("--checkpoint and --out are the same file ({})", cp.display())));
        }
    }
    Ok(())
}

fn run_in<R: lab_core::delan::Real>(args: Args) -> CliResult {
    check_outputs(&args)?;
    let recorded = read_dataset(&args.data)?;
    let data_has_voltage = recorded.extra(lab_core::dataset::columns::VOLTAGE_APPLIED).is_some();
    let system = system_of(&recorded);
    // The lab's preparation (zero-phase derivatives, matched torque low-pass) where it applies.
    let prepare = |d: lab_core::dataset::Dataset<2>, path: &std::path::Path| match system {
        Some(sys) if !args.raw => {
            let motor = lab_core::systems::AnalyticModel::default_for(sys).motor();
            let (prepared, how) = lab_core::eval::learning::prepare_or_keep(&d, &motor);
            if let (Some(note), false) = (how.note(), args.quiet) {
                eprintln!("{}: {note}", path.display());
            }
            prepared
        }
        _ => d,
    };
    let data = prepare(recorded, &args.data);
    let test = match &args.test {
        Some(p) => Some(prepare(read_dataset(p)?, p)),
        None => None,
    };
    let (mut config, keys) = match &args.config {
        Some(p) => read_config(p)?,
        None => (TrainConfig::default(), Vec::new()),
    };
    if let Some(sys) = system {
        // The lab's one configuration builder supplies what the file does not set.
        config = lab_core::eval::learning::complete_train_config(
            config,
            sys,
            lab_core::systems::AnalyticModel::default_for(sys).upright_energy_j(),
            keys.iter().any(|k| k == "energy_clamp"),
        );
    }
    // `{"energy_clamp": {}}` names the key but leaves the energy at 0: not an E*.
    let clamp_given = keys.iter().any(|k| k == "energy_clamp") && config.energy_clamp.energy_j > 0.0;
    if system.is_none() && args.resume.is_none() && !clamp_given {
        // Without E* the model's upright energy is 0 and the swing-up law has nothing to aim at.
        return Err(CliError::Usage(format!(
            "{}: the data do not say which system they are of (no `# system=furuta|cartpole` comment) and no \
             --config sets `energy_clamp.energy_j` above 0: a model for control needs its upright energy E*. Add \
             the comment to the data or `\"energy_clamp\": {{\"energy_j\": …}}` to a --config file",
            args.data.display()
        )));
    }
    if let Some(s) = args.steps {
        config.steps = s;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    // The trainer's errors about the data name the data file (`data: sample 5 column tau0: …` is about
    // `--data`, `test data: …` about `--test`); the rest are the configuration's.
    let cfg_err = |e: lab_core::delan::DelanError| {
        let about = |prefix: &str| {
            if e.field == prefix {
                Some(e.message.clone())
            } else {
                e.field.strip_prefix(prefix).and_then(|r| r.strip_prefix(": ")).map(|r| format!("{r}: {}", e.message))
            }
        };
        if let (Some(p), Some(message)) = (&args.test, about("test data")) {
            return CliError::BadFile { path: p.clone(), message };
        }
        if let Some(message) = about("data") {
            return CliError::BadFile { path: args.data.clone(), message };
        }
        match &args.config {
            Some(p) => CliError::BadFile { path: p.clone(), message: e.to_string() },
            None => CliError::Usage(e.to_string()),
        }
    };
    let mut trainer = match &args.resume {
        Some(p) => {
            let text = read_text(p)?;
            let cp: Checkpoint<R, 2> = serde_json::from_str(&text)
                .map_err(|e| CliError::BadFile { path: p.clone(), message: e.to_string() })?;
            Trainer::from_checkpoint(&cp, &data, test.as_ref())
                .map_err(|e| CliError::BadFile { path: p.clone(), message: e.to_string() })?
        }
        None => Trainer::<R, 2>::new(&config, &data, test.as_ref()).map_err(cfg_err)?,
    };
    let total = if args.resume.is_some() {
        args.steps.unwrap_or(trainer.config().steps.saturating_sub(trainer.steps_done()))
    } else {
        config.steps
    };
    let (n_train, n_test) = trainer.sizes();
    if !args.quiet {
        eprintln!(
            "training on {n_train} samples ({n_test} test), {} steps of {}, {} threads, {}",
            total,
            trainer.config().batch_size,
            args.threads,
            R::NAME
        );
    }
    let bar = if args.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(total) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps, {per_sec}, ETA {eta} | {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut exec = Threads::new(args.threads);
    let t0 = Instant::now();
    let chunk = 25;
    let mut done = 0;
    let mut test_msg = String::new();
    let held_out = match &test {
        Some(t) => lab_core::eval::learning::thin(t.samples.clone()),
        None => lab_core::eval::learning::held_out(&trainer, &data),
    };
    let thresholds = GateThresholds::default();
    let check_every = LearnSettings::default().check_every;
    let mut verdict: Option<GateReport> = None;
    let mut stopped_early = false;
    while done < total {
        let k = chunk.min(total - done);
        let p = trainer.run(k, &mut exec);
        done += k;
        bar.set_position(done);
        if n_test > 0 && (done % (chunk * 20) == 0 || done == total) {
            test_msg = format!(" | test {:.3e}", trainer.evaluate(true).total);
        }
        if done % check_every == 0 || done == total {
            let g = gate::assess(&trainer.model(), &held_out, &thresholds);
            test_msg.push_str(&format!(" | {}", g.message));
            let ready = g.is_ready();
            verdict = Some(g);
            if ready && !args.all_steps && done < total {
                stopped_early = true;
                bar.set_message(format!("{}{test_msg}", fmt_terms(&p.loss)));
                break;
            }
        }
        if p.diverged {
            bar.abandon();
            return Err(CliError::Failed(format!(
                "training diverged at step {done} after {} recoveries (try a lower optimizer.learning_rate or smaller \
                 loss weights)",
                p.recoveries
            )));
        }
        bar.set_message(format!("{}{test_msg}", fmt_terms(&p.loss)));
        if p.skipped > 0 && p.skipped * 10 > done {
            bar.abandon();
            return Err(CliError::Failed(format!(
                "training diverged: {} of {done} steps had a non-finite gradient (try a lower optimizer.learning_rate \
                 or smaller loss weights)",
                p.skipped
            )));
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    bar.set_length(done);
    bar.finish();
    let final_train = trainer.evaluate(false);
    let final_test = (n_test > 0).then(|| trainer.evaluate(true));
    // The verdict on the final weights (the loop's last check judged them), recorded in the file.
    let verdict = verdict.unwrap_or_else(|| gate::assess(&trainer.model(), &held_out, &thresholds));
    let info = TrainingInfo {
        steps: trainer.steps_done(),
        samples_seen: trainer.checkpoint().samples_seen,
        seed: trainer.config().seed,
        precision: R::NAME.to_string(),
        train_samples: n_train,
        test_samples: n_test,
        final_train: Some(final_train),
        final_test,
        data: Some(match &args.test {
            Some(t) => format!("{} (test: {})", args.data.display(), t.display()),
            None => args.data.display().to_string(),
        }),
        wall_time_s: Some(wall),
        config: Some(trainer.config().clone()),
        gate: Some(GateRecord::from(&verdict)),
    };
    let file = trainer.model_file(info);
    let json = file.to_json();
    // What `eval`, `swingup` and the rig read back: never write a file they would refuse.
    let readback = match system {
        Some(sys) => lab_core::any_model::load_model_file(&json, sys).map(|_| ()).map_err(|e| e.to_string()),
        None => lab_core::delan::file::load_model::<2>(&json).map(|_| ()).map_err(|e| e.to_string()),
    };
    if let Err(e) = readback {
        return Err(CliError::Failed(format!(
            "the trained model cannot be used ({e}); nothing was written to {} (try a lower optimizer.learning_rate, more data or more steps)",
            args.out.display()
        )));
    }
    write_text(&args.out, &json)?;
    if let Some(cp) = &args.checkpoint {
        let text = serde_json::to_string(&trainer.checkpoint()).map_err(|e| CliError::Failed(e.to_string()))?;
        write_text(cp, &text)?;
    }
    if !args.quiet {
        if stopped_early {
            eprintln!(
                "stopped at step {done} of {total}: the quality gate accepted the model (--all-steps trains them all)"
            );
        }
        eprintln!("quality gate: {}", verdict.message);
        if args.raw && verdict.verdict != gate::Verdict::Ready && data_has_voltage {
            // docs/reproduction.md, "Learning from what a rig records": causal estimates lag the force.
            eprintln!(
                "  note: trained on the recorded derivatives (--raw); a rig's online estimates lag the motor force — \
                 without --raw they are re-derived offline from the positions"
            );
        }
        eprintln!("train: {}", fmt_terms(&final_train));
        if let Some(t) = &final_test {
            eprintln!("test:  {}", fmt_terms(t));
        }
        let model = trainer.model();
        let eval_data = test.as_ref().unwrap_or(&data);
        eprintln!(
            "on {}: {}",
            if test.is_some() { "the test file" } else { "all data" },
            metrics::summary(&metrics::evaluate(&model, eval_data, 1e-3))
        );
        eprintln!(
            "wrote {} ({:.1} s, {:.0} samples/s)",
            args.out.display(),
            wall,
            (done as f64) * trainer.config().batch_size as f64 / wall
        );
    }
    Ok(())
}
