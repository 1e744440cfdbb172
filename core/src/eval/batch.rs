//! A batch of swing-up trials over several (model, plant) cases, run in bounded chunks: the in-page
//! Table I.
//!
//! Each case is one model in the controller on the ideal or the realistic plant of one system; each
//! trial is [`trials::run_trial`] with the batch's seed, so a batch reproduces what
//! `lab-native swingup` gives for the same model, plant, gains and seed. The batch owns its models
//! (a copy taken at the start), so the shells can run it anywhere — the page's worker does — and step
//! it a few trials at a time to report progress.

use super::trials::{self, TrialConfig};
use crate::any_model::{AnyModel, ModelKind};
use crate::control::ControlGains;
use crate::sim::{PlantConfig, PlantMode};
use crate::systems::AnalyticModel;
use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// The most trials per case a batch runs (the page's input is clamped to `1..=MAX_TRIALS`).
pub const MAX_TRIALS: u32 = 200;

/// One row of the in-page Table I: a model on a plant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialsRow {
    /// The model the controller used.
    pub model: ModelKind,
    /// The plant.
    pub plant: PlantMode,
    /// Trials run so far.
    pub trials: u32,
    /// Successful swing-ups so far.
    pub successes: u32,
    /// Mean time to balance of the successes (s).
    pub mean_time_to_balance_s: Option<f64>,
    /// Trials that could not run (counted in `trials` as failures; the first error is in
    /// [`TrialsProgress::error`]).
    #[serde(default)]
    pub errors: u32,
}

/// Progress of a batch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialsProgress {
    /// Rows so far (complete or in progress).
    pub rows: Vec<TrialsRow>,
    /// Trials done of all.
    pub done_trials: u32,
    /// All trials of the job.
    pub total_trials: u32,
    /// Finished.
    pub done: bool,
    /// The first error of a trial that could not run, if any.
    #[serde(default)]
    pub error: Option<String>,
}

/// A running batch (module docs).
#[derive(Clone, Debug)]
pub struct TrialBatch {
    config: TrialConfig,
    truth: AnalyticModel,
    gains: ControlGains,
    models: Vec<AnyModel>,
    /// `(index into models, plant)` per case, in the order they run.
    cases: Vec<(usize, PlantMode)>,
    case: usize,
    index: u32,
    rows: Vec<TrialsRow>,
    error: Option<String>,
}

impl TrialBatch {
    /// `trials` trials (clamped to `1..=`[`MAX_TRIALS`]) with `seed` of every model in `models` on the
    /// ideal, then the realistic plant whose true parameters are `truth`; the controller runs `gains`
    /// with the feedback conditioning of each plant's sensors. No orbits are recorded.
    pub fn new(truth: AnalyticModel, gains: ControlGains, models: Vec<AnyModel>, trials: u32, seed: u64) -> Self {
        let mut config = TrialConfig::for_system(truth.system());
        config.trials = trials.clamp(1, MAX_TRIALS);
        config.seed = seed;
        config.orbit_stride = 0;
        let cases: Vec<(usize, PlantMode)> = [PlantMode::Ideal, PlantMode::Realistic]
            .into_iter()
            .flat_map(|plant| (0..models.len()).map(move |m| (m, plant)))
            .collect();
        let rows = cases
            .iter()
            .map(|&(m, plant)| TrialsRow {
                model: models[m].kind(),
                plant,
                trials: 0,
                successes: 0,
                mean_time_to_balance_s: None,
                errors: 0,
            })
            .collect();
        Self { config, truth, gains, models, cases, case: 0, index: 0, rows, error: None }
    }

    /// Run up to `max_trials` more trials (at least one) and report the progress.
    pub fn run(&mut self, max_trials: u32) -> TrialsProgress {
        let mut budget = max_trials.max(1);
        while budget > 0 && !self.is_done() {
            self.run_one();
            budget -= 1;
        }
        self.progress()
    }

    fn run_one(&mut self) {
        let (m, mode) = self.cases[self.case];
        let mut plant = PlantConfig::new(self.truth.system(), mode);
        plant.model = self.truth;
        let mut gains = self.gains;
        gains.feedback = trials::feedback_settings(&plant);
        let model = &self.models[m];
        let row = &mut self.rows[self.case];
        row.trials += 1;
        match trials::run_trial(&plant, model.as_dyn(), &gains, &self.config, self.index) {
            Ok(r) => {
                if let Some(t) = r.time_to_balance_s {
                    let prev = row.mean_time_to_balance_s.unwrap_or(0.0) * f64::from(row.successes);
                    row.successes += 1;
                    row.mean_time_to_balance_s = Some((prev + t) / f64::from(row.successes));
                }
            }
            Err(e) => {
                row.errors += 1;
                let kind = model.kind();
                self.error.get_or_insert_with(|| format!("{} on the {} plant: {e}", kind.display_name(), mode.id()));
            }
        }
        self.index += 1;
        if self.index >= self.config.trials {
            self.index = 0;
            self.case += 1;
        }
    }

    /// True when every trial has run.
    pub fn is_done(&self) -> bool {
        self.case >= self.cases.len()
    }

    /// The progress so far.
    pub fn progress(&self) -> TrialsProgress {
        TrialsProgress {
            rows: self.rows.clone(),
            done_trials: self.rows.iter().map(|r| r.trials).sum(),
            total_trials: self.config.trials * self.cases.len() as u32,
            done: self.is_done(),
            error: self.error.clone(),
        }
    }
}
