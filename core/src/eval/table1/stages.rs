//! The work of each stage of a cell, one function per stage: each does one bounded chunk (module
//! docs of [`table1`](super)), records what the stage produced in the [`Cell`], sets the cell's next
//! stage and returns the stage's fraction done and a status line.

use super::cell::{Cell, CellStage};
use super::preprocess::trim_edges;
use super::summary::{cell_result, summarize_data, sysid_summary};
use super::{
    delan_training_data, energy_diagnostic, DelanSummary, Stage, Table1Config, Table1Error, Table1Run, NMSE_DELTA,
    TEST_EDGE_SAMPLES,
};
use crate::any_model::ModelKind;
use crate::collect::Explorer;
use crate::delan::file::TrainingInfo;
use crate::delan::metrics;
use crate::delan::train::{Executor, Trainer};
use crate::eval::trials::{run_trial, TrialConfig};
use crate::sysid::fit::{Derivatives, FitOptions};
use crate::sysid::{fit, Structure};
use alloc::boxed::Box;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;

/// What a stage's chunk did: the stage's fraction done (0..1) and a short status line.
pub(super) type Worked = Result<(f64, String), Table1Error>;

/// The error of a stage of `cell`, naming its system and plant.
fn errors(cell: &Cell) -> impl Fn(Stage, &dyn fmt::Display) -> Table1Error {
    let (system, plant) = (cell.system, cell.plant);
    move |stage, e| super::config::stage_error(system, plant, stage, e)
}

/// Record a chunk of the exploration data; at its end, summarise them and start the test trajectory.
pub(super) fn exploration(cell: &mut Cell, config: &Table1Config, mut explorer: Box<Explorer>) -> Worked {
    let err = errors(cell);
    let p = explorer.run(config.chunks.explore_periods);
    let detail = format!("{:.0} / {:.0} s simulated", p.t_s, p.duration_s);
    if p.done {
        let data = explorer.dataset();
        cell.exploration_summary = Some(summarize_data(&data, &cell.plant_config, config.seed));
        cell.exploration = Some(data);
        let test = Explorer::new(&cell.plant_config, Table1Run::test_config(config, cell.system))
            .map_err(|e| err(Stage::TestTrajectory, &e))?;
        cell.stage = CellStage::TestTrajectory(Box::new(test));
    } else {
        cell.stage = CellStage::Exploration(explorer);
    }
    Ok((p.fraction, detail))
}

/// Record a chunk of the test trajectory; at its end, trim its filter edges and summarise it.
pub(super) fn test_trajectory(cell: &mut Cell, config: &Table1Config, mut explorer: Box<Explorer>) -> Worked {
    let p = explorer.run(config.chunks.explore_periods);
    let detail = format!("{:.0} / {:.0} s simulated", p.t_s, p.duration_s);
    if p.done {
        let data = trim_edges(explorer.dataset(), TEST_EDGE_SAMPLES);
        let seed = Table1Run::test_config(config, cell.system).seed;
        cell.test_summary = Some(summarize_data(&data, &cell.plant_config, seed));
        cell.test = Some(data);
        cell.stage = CellStage::Sysid;
    } else {
        cell.stage = CellStage::TestTrajectory(explorer);
    }
    Ok((p.fraction, detail))
}

/// Fit SysID on the exploration data (a failed fit is recorded, not an error: SysID then has no model).
pub(super) fn sysid(cell: &mut Cell, config: &Table1Config) -> Worked {
    let err = errors(cell);
    let raw = cell.exploration.as_ref().ok_or_else(|| err(Stage::Sysid, &"no exploration data"))?;
    let structure = Structure::from_analytic(&cell.plant_config.model);
    let shared;
    let (data, options) = if config.shared_preprocessing {
        shared = delan_training_data(raw, &cell.plant_config.model.motor(), &config.delan_data)
            .map_err(|e| err(Stage::Sysid, &format!("exploration data: {e}")))?;
        let options = FitOptions { derivatives: Derivatives::Recorded, parallel_filter_rad_s: 0.0, ..config.sysid };
        (&shared, options)
    } else {
        (raw, config.sysid)
    };
    let fitted = fit(&structure, data, &options, Some(&cell.plant_config.model));
    let detail = match &fitted {
        Ok(f) => format!(
            "rank {}/{}, base condition number {}",
            f.report.base.rank,
            f.report.base.columns,
            f.report.base.condition_number.map_or("∞".into(), |c| format!("{c:.1}"))
        ),
        Err(e) => format!("fit failed: {e}"),
    };
    match fitted {
        Ok(f) => {
            cell.sysid_summary = Some(sysid_summary(&options, Ok(&f)));
            cell.sysid = Some(f);
        }
        Err(e) => cell.sysid_summary = Some(sysid_summary(&options, Err(&e.to_string()))),
    }
    cell.stage = CellStage::DelanSetup;
    Ok((1.0, detail))
}

/// Prepare DeLaN's training and test data (the exploration data are dropped) and its trainer.
pub(super) fn delan_setup(cell: &mut Cell, config: &Table1Config) -> Worked {
    let err = errors(cell);
    let motor = cell.plant_config.model.motor();
    let data = cell.exploration.take().ok_or_else(|| err(Stage::DelanSetup, &"no exploration data"))?;
    let train = delan_training_data(&data, &motor, &config.delan_data)
        .map_err(|e| err(Stage::DelanSetup, &format!("exploration data: {e}")))?;
    drop(data);
    let test_raw = cell.test.as_ref().ok_or_else(|| err(Stage::DelanSetup, &"no test trajectory"))?;
    let test = delan_training_data(test_raw, &motor, &config.delan_data)
        .map_err(|e| err(Stage::DelanSetup, &format!("test trajectory: {e}")))?;
    let tc = Table1Run::train_config(config, &cell.plant_config);
    let trainer = Trainer::<f32, 2>::new(&tc, &train, Some(&test)).map_err(|e| err(Stage::DelanSetup, &e))?;
    let (n_train, n_test) = trainer.sizes();
    cell.trainer = Some(Box::new(trainer));
    cell.stage = CellStage::Training;
    Ok((1.0, format!("{n_train} training samples, {n_test} test samples")))
}

/// Run a chunk of DeLaN's training steps on `exec`; at the end, keep the model, its file and a summary.
pub(super) fn training<E: Executor>(cell: &mut Cell, config: &Table1Config, exec: &mut E) -> Worked {
    let err = errors(cell);
    let (system, plant) = (cell.system, cell.plant);
    let trainer = cell.trainer.as_mut().ok_or_else(|| err(Stage::Training, &"no trainer"))?;
    let total = trainer.config().steps;
    let k = config.chunks.train_steps.min(total.saturating_sub(trainer.steps_done()));
    let p = trainer.run(k.max(1), exec);
    let detail = format!(
        "step {}/{total}, loss {:.3e} (inv {:.2e}, fwd {:.2e})",
        p.step, p.loss.total, p.loss.inverse, p.loss.forward
    );
    let done = trainer.steps_done() >= total;
    let fraction = trainer.steps_done() as f64 / total.max(1) as f64;
    if done {
        let final_train = trainer.evaluate(false);
        let final_test = trainer.evaluate(true);
        let (n_train, n_test) = trainer.sizes();
        let info = TrainingInfo {
            steps: trainer.steps_done(),
            samples_seen: trainer.checkpoint().samples_seen,
            seed: trainer.config().seed,
            precision: "f32".into(),
            train_samples: n_train,
            test_samples: n_test,
            final_train: Some(final_train),
            final_test: Some(final_test),
            data: Some(format!("table1 exploration, {} {} plant, seed {}", system.id(), plant.id(), config.seed)),
            wall_time_s: None,
            config: Some(trainer.config().clone()),
            // Table I runs every model it trains, as the paper does; its cells are not gated.
            gate: None,
        };
        cell.delan_summary = Some(DelanSummary {
            preprocessing: config.delan_data,
            steps: trainer.steps_done(),
            batch_size: trainer.config().batch_size,
            train_samples: n_train,
            test_samples: n_test,
            skipped_steps: p.skipped,
            final_train: Some(final_train),
            final_test: Some(final_test),
        });
        cell.delan_file = Some(trainer.model_file(info));
        cell.delan = Some(trainer.model());
        cell.trainer = None;
        cell.stage = CellStage::Evaluation;
    } else {
        cell.stage = CellStage::Training;
    }
    Ok((fraction, detail))
}

/// The nMSE of every model on the test trajectory and its energy diagnostic.
pub(super) fn evaluation(cell: &mut Cell) -> Worked {
    let err = errors(cell);
    let test = cell.test.as_ref().ok_or_else(|| err(Stage::Evaluation, &"no test trajectory"))?;
    let soft = cell.plant_config.model.active_limits().soft;
    let positions = [-0.4 * soft, 0.0, 0.4 * soft];
    for kind in ModelKind::ALL {
        if let Some(m) = cell.model(kind) {
            let e = metrics::evaluate(m, test, NMSE_DELTA);
            let d = energy_diagnostic(m, &cell.plant_config.model, &positions);
            cell.evaluations[kind.index()] = Some(e);
            cell.energy[kind.index()] = Some(d);
        }
    }
    cell.stage = CellStage::Trials { model: 0, next: 0 };
    Ok((1.0, "nMSE and energy diagnostics".into()))
}

/// A chunk of the trials of model number `model` from trial `next` on (a model the cell lacks runs
/// none); after the last model's last trial the cell's result is complete and the cell is done.
pub(super) fn trials(cell: &mut Cell, config: &Table1Config, model: usize, next: u32) -> Worked {
    let err = errors(cell);
    let kind = ModelKind::ALL[model];
    let n = config.trials;
    let mut i = next;
    let mut done = Vec::new();
    if let Some(m) = cell.model(kind) {
        let end = (next + config.chunks.trials).min(n);
        while i < end {
            let keep = config.orbit_trials.contains(&i);
            let stride = if keep { config.orbit_stride } else { 0 };
            let tc = TrialConfig { orbit_stride: stride, ..cell.trial_config };
            let r = run_trial(&cell.plant_config, m, &cell.gains, &tc, i).map_err(|e| err(Stage::Trials, &e))?;
            done.push((keep, r));
            i += 1;
        }
    } else {
        i = n;
    }
    for (keep, mut r) in done {
        if keep {
            cell.orbits[model].push(r.clone());
            r.orbit = Vec::new();
        }
        cell.trials[model].push(r);
    }
    let successes = cell.trials[model].iter().filter(|r| r.success).count();
    let detail = format!("{} trial {i}/{n}: {successes} balanced", kind.id());
    let fraction = (model as f64 * f64::from(n) + f64::from(i)) / (3.0 * f64::from(n));
    cell.stage = if i < n {
        CellStage::Trials { model, next: i }
    } else if model + 1 < ModelKind::ALL.len() {
        CellStage::Trials { model: model + 1, next: 0 }
    } else {
        cell.result = Some(cell_result(cell));
        CellStage::Done
    };
    Ok((fraction, detail))
}
