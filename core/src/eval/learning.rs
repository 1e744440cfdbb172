//! The lab's learning loop, once for every shell: record exploration data, prepare it, train a DeLaN
//! with the lab's one configuration, judge it with the [quality gate](crate::delan::gate), and — in
//! the benchmark — swing up with it.
//!
//! The page's worker, `lab-native train` / `learn`, the Table I reproduction and the benchmark all
//! build their training configuration with [`train_config`] and their training data with
//! [`training_data`], so a default changed here changes everywhere.
//!
//! [`Learner`] is the whole loop as a stepwise state machine (no clock, no thread): each
//! [`Learner::step`] does a bounded amount of work and reports [`LearnProgress`] with the stage, the
//! fraction done and, at the end, the [`GateReport`].

use crate::collect::{ExplorationConfig, Explorer};
use crate::dataset::{columns, Dataset, DatasetError, ExtraColumn};
use crate::delan::config::{JointFeature, TrainConfig};
use crate::delan::data::Split;
use crate::delan::gate::{self, GateReport, GateThresholds};
use crate::delan::train::{Executor, Progress, Trainer};
use crate::delan::DelanModel;
use crate::eval::preprocess::apply_zero_phase;
use crate::sensor;
use crate::sim::PlantConfig;
use crate::systems::System;
use alloc::format;
use alloc::string::String;
use alloc::vec;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// Exploration the page records by default (s), for either system.
pub const DEFAULT_RECORD_S: f64 = 120.0;

pub use crate::delan::config::DEFAULT_STEPS;

/// How exploration data are prepared for DeLaN.
///
/// The exploration data's accelerations are double central differences of the (quantised) encoder
/// positions through a zero-phase low-pass; the motor force is computed from the applied voltage,
/// unfiltered. On the realistic plant the encoder quantisation, amplified by the double difference,
/// and the acceleration content the low-pass removes while the force keeps it, bias what the network
/// learns — in particular the ratio of the pendulum's kinetic to potential energy, which the energy
/// controller needs to within about a percent on the Cartpole (`docs/reproduction.md`). The remedy is
/// the one SysID's parallel filter applies: a lower derivative cutoff (less quantisation noise) and
/// the motor force passed through the same low-pass as the accelerations, so that both sides of
/// `τ = H q̈ + c + g − τ_f` carry the same frequency band.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DelanPreprocessing {
    /// Cutoff of the zero-phase derivative filter (rad/s).
    pub derivative_cutoff_rad_s: f64,
    /// Pass the motor force through the acceleration's low-pass (the zero-phase filter, twice).
    pub filter_torque: bool,
}

impl Default for DelanPreprocessing {
    fn default() -> Self {
        Self { derivative_cutoff_rad_s: 100.0, filter_torque: true }
    }
}

/// The lab's DeLaN training configuration for `system`: the defaults, `steps` and `seed`, the energy
/// clamp at `upright_energy_j` (the plant's `E*`), and for the Cartpole a prismatic first joint.
/// Every shell builds its configuration here (module docs).
pub fn train_config(system: System, upright_energy_j: f64, steps: u64, seed: u64) -> TrainConfig {
    let mut c = TrainConfig { steps, seed, ..TrainConfig::default() };
    c.energy_clamp.energy_j = upright_energy_j;
    if system == System::Cartpole {
        c.architecture.features = vec![JointFeature::Prismatic, JointFeature::Revolute];
    }
    c
}

/// A configuration a user gave (a `--config` file, Table I's settings) completed by the lab's rules:
/// what it leaves open comes from [`train_config`] — the energy clamp unless `clamp_set`, the joint
/// features if it lists none — and everything it sets stays. `lab-native train` and Table I both use
/// this, so a configuration means the same in each.
pub fn complete_train_config(
    mut c: TrainConfig,
    system: System,
    upright_energy_j: f64,
    clamp_set: bool,
) -> TrainConfig {
    let lab = train_config(system, upright_energy_j, c.steps, c.seed);
    if !clamp_set {
        c.energy_clamp = lab.energy_clamp;
    }
    if c.architecture.features.is_empty() {
        c.architecture.features = lab.architecture.features;
    }
    c
}

/// DeLaN's training data from exploration data ([`DelanPreprocessing`]): velocities and accelerations
/// recomputed from the positions by the zero-phase filter at the cutoff, the motor force from the
/// `voltage_applied` column with those velocities, and — with `filter_torque` — the motor force
/// through the low-pass the accelerations passed (the zero-phase filter twice: once for `q̇`, once
/// for `q̈`). The result keeps only the required columns and `voltage_applied`.
pub fn training_data(
    data: &Dataset<2>,
    motor: &crate::systems::MotorModel,
    pre: &DelanPreprocessing,
) -> Result<Dataset<2>, DatasetError> {
    let volts = data.extra(columns::VOLTAGE_APPLIED).ok_or_else(|| DatasetError {
        line: 0,
        column: Some(columns::VOLTAGE_APPLIED.into()),
        message: "column needed to recompute the motor force".into(),
    })?;
    let mut out = Dataset {
        samples: data.samples.clone(),
        extras: vec![ExtraColumn { name: columns::VOLTAGE_APPLIED.into(), values: volts.to_vec() }],
        comments: data.comments.iter().filter(|c| !c.starts_with("derivatives=")).cloned().collect(),
    };
    apply_zero_phase(&mut out, motor, pre.derivative_cutoff_rad_s)?;
    let mut note = format!("derivatives=zero-phase cutoff_rad_s={}", pre.derivative_cutoff_rad_s);
    if pre.filter_torque && out.samples.len() > 1 {
        // The data's own time step, as the derivatives had it (`apply_zero_phase` checked that it is
        // uniform): a recording at another rate than the lab's 500 Hz gets the same filter too.
        let dt = crate::eval::preprocess::uniform_step_s(&out.samples);
        for j in 0..2 {
            let tau: Vec<f64> = out.samples.iter().map(|s| s.tau[j]).collect();
            let once = sensor::zero_phase_lowpass(&tau, pre.derivative_cutoff_rad_s, dt);
            let twice = sensor::zero_phase_lowpass(&once, pre.derivative_cutoff_rad_s, dt);
            for (s, v) in out.samples.iter_mut().zip(twice) {
                s.tau[j] = v;
            }
        }
        note.push_str(" torque=low-pass (matched to the accelerations)");
    }
    out.comments.push(note);
    Ok(out)
}

/// What [`prepare_or_keep`] did with a data set.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Preparation {
    /// Prepared ([`training_data`] with the default [`DelanPreprocessing`]).
    Prepared,
    /// Kept as it is: it has no `voltage_applied` column (its motor forces are used as recorded).
    NoVoltage,
    /// Kept as it is: the preparation failed (the reason, e.g. an uneven time step).
    Failed(String),
}

impl Preparation {
    /// A sentence for the user when the data were not prepared.
    pub fn note(&self) -> Option<String> {
        match self {
            Self::Prepared => None,
            Self::NoVoltage => Some(format!(
                "training on the data as recorded: no `{}` column to re-derive the motor force from",
                columns::VOLTAGE_APPLIED
            )),
            Self::Failed(why) => Some(format!("training on the data as recorded: could not prepare them ({why})")),
        }
    }
}

/// Prepare `data` for training when it can be (it has `voltage_applied`); otherwise use it as it is
/// (a data set without the applied voltage, e.g. imported from elsewhere, already carries its motor
/// forces), and say which.
pub fn prepare_or_keep(data: &Dataset<2>, motor: &crate::systems::MotorModel) -> (Dataset<2>, Preparation) {
    if data.extra(columns::VOLTAGE_APPLIED).is_none() {
        return (data.clone(), Preparation::NoVoltage);
    }
    match training_data(data, motor, &DelanPreprocessing::default()) {
        Ok(d) => (d, Preparation::Prepared),
        Err(e) => (data.clone(), Preparation::Failed(format!("{e}"))),
    }
}

/// Most held-out samples the gate judges on: a longer held-out set is thinned evenly. At 500 Hz
/// neighbouring samples carry nearly the same information, and a check on 12 000 samples took about
/// a third of the page's training time (three checks of ≈ 0.5 s in wasm).
pub const GATE_MAX_SAMPLES: usize = 3_000;

/// The held-out samples of a trainer's split of `data` that the gate judges on (at most
/// [`GATE_MAX_SAMPLES`], evenly thinned).
pub fn held_out<R: crate::delan::Real>(trainer: &Trainer<R, 2>, data: &Dataset<2>) -> Vec<crate::dataset::Sample<2>> {
    thin(Split::samples(data, &trainer.split().test))
}

/// Every `⌈n / GATE_MAX_SAMPLES⌉`-th sample.
pub fn thin(samples: Vec<crate::dataset::Sample<2>>) -> Vec<crate::dataset::Sample<2>> {
    let stride = samples.len().div_ceil(GATE_MAX_SAMPLES).max(1);
    if stride == 1 {
        return samples;
    }
    samples.into_iter().step_by(stride).collect()
}

/// Settings of one pass of the learning loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnSettings {
    /// Exploration to record (s).
    pub record_s: f64,
    /// Training steps.
    pub steps: u64,
    /// Seed of the exploration and of the training.
    pub seed: u64,
    /// The gate's thresholds.
    pub gate: GateThresholds,
    /// Judge the model every this many steps while training (0: only at the end).
    pub check_every: u64,
    /// Stop training as soon as the gate accepts the model (at a check); otherwise run every step.
    pub stop_when_ready: bool,
    /// Prepare the recording ([`prepare_or_keep`]); `false`: train on it as it is.
    pub prepare: bool,
    /// A partial training configuration (JSON) laid over [`train_config`]'s (`None`: the lab's).
    pub config_patch: Option<String>,
}

impl Default for LearnSettings {
    fn default() -> Self {
        Self {
            record_s: DEFAULT_RECORD_S,
            steps: DEFAULT_STEPS,
            seed: 0,
            gate: GateThresholds::default(),
            check_every: 250,
            stop_when_ready: true,
            prepare: true,
            config_patch: None,
        }
    }
}

/// Where the learning loop is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnStage {
    /// Recording exploration data.
    Recording,
    /// Training.
    Training,
    /// Done: the gate has judged.
    Done,
}

/// What [`Learner::step`] reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnProgress {
    /// The stage.
    pub stage: LearnStage,
    /// Overall fraction done, 0..1 (recording and training weighted by their typical cost).
    pub fraction: f64,
    /// Training progress, once training runs.
    pub training: Option<Progress>,
    /// The gate's report, when done.
    pub gate: Option<GateReport>,
    /// The gate's report at the last check during training.
    pub last_check: Option<GateReport>,
    /// The first step at which the gate accepted the model, if it has.
    pub first_ready_step: Option<u64>,
}

/// Share of the loop's cost the recording takes (measured: 120 s of exploration ≈ 0.3 s; 4000 steps
/// ≈ 20–50 s).
const RECORD_SHARE: f64 = 0.02;

/// The learning loop as a state machine (module docs).
#[derive(Debug)]
pub struct Learner {
    plant: PlantConfig,
    settings: LearnSettings,
    explorer: Option<Explorer>,
    data: Option<Dataset<2>>,
    trainer: Option<Trainer<f32, 2>>,
    gate: Option<GateReport>,
    last: Option<Progress>,
    last_check: Option<GateReport>,
    first_ready_step: Option<u64>,
    held_out: Vec<crate::dataset::Sample<2>>,
}

impl Learner {
    /// A loop on `plant` (the simulated rig it records on).
    pub fn new(plant: &PlantConfig, settings: LearnSettings) -> Result<Self, String> {
        let config = ExplorationConfig {
            duration_s: settings.record_s,
            seed: settings.seed,
            ..ExplorationConfig::for_system(plant.system())
        };
        let explorer = Explorer::new(plant, config).map_err(|e| format!("{e}"))?;
        let mut l = Self::empty(plant, settings);
        l.explorer = Some(explorer);
        Ok(l)
    }

    /// A loop that skips the recording and trains on `data` (already recorded).
    pub fn from_data(plant: &PlantConfig, settings: LearnSettings, data: &Dataset<2>) -> Result<Self, String> {
        let mut l = Self::empty(plant, settings);
        l.start_training(data)?;
        Ok(l)
    }

    fn empty(plant: &PlantConfig, settings: LearnSettings) -> Self {
        Self {
            plant: *plant,
            settings,
            explorer: None,
            data: None,
            trainer: None,
            gate: None,
            last: None,
            last_check: None,
            first_ready_step: None,
            held_out: Vec::new(),
        }
    }

    fn start_training(&mut self, raw: &Dataset<2>) -> Result<(), String> {
        let data = if self.settings.prepare { prepare_or_keep(raw, &self.plant.model.motor()).0 } else { raw.clone() };
        let system = self.plant.system();
        let mut config =
            train_config(system, self.plant.model.upright_energy_j(), self.settings.steps, self.settings.seed);
        if let Some(patch) = &self.settings.config_patch {
            config = crate::patch::load_over(&config, patch).map_err(|e| format!("training settings: {e}"))?;
            config.steps = self.settings.steps;
        }
        let trainer = Trainer::<f32, 2>::new(&config, &data, None).map_err(|e| format!("{e}"))?;
        self.held_out = held_out(&trainer, &data);
        self.trainer = Some(trainer);
        self.data = Some(data);
        Ok(())
    }

    /// The stage.
    pub fn stage(&self) -> LearnStage {
        if self.explorer.is_some() {
            LearnStage::Recording
        } else if self.gate.is_none() {
            LearnStage::Training
        } else {
            LearnStage::Done
        }
    }

    /// Do a bounded amount of work: `periods` simulated periods of recording, or `steps` training
    /// steps (on `exec`), or the gate.
    pub fn step<E: Executor>(&mut self, periods: u64, steps: u64, exec: &mut E) -> Result<LearnProgress, String> {
        if let Some(e) = self.explorer.as_mut() {
            let p = e.run(periods);
            if p.done {
                let raw = e.dataset();
                self.explorer = None;
                self.start_training(&raw)?;
            }
            return Ok(LearnProgress {
                stage: LearnStage::Recording,
                fraction: RECORD_SHARE * p.fraction,
                training: None,
                gate: None,
                last_check: None,
                first_ready_step: None,
            });
        }
        if self.gate.is_none() {
            let trainer = self.trainer.as_mut().ok_or("no training data")?;
            let left = self.settings.steps.saturating_sub(trainer.steps_done());
            if left > 0 {
                let every = self.settings.check_every;
                let until_check = if every > 0 { every - trainer.steps_done() % every } else { left };
                self.last = Some(trainer.run(steps.min(left).min(until_check).max(1), exec));
            }
            let done = trainer.steps_done();
            let check_now = self.settings.check_every > 0 && done % self.settings.check_every == 0;
            if check_now || done >= self.settings.steps {
                let report = gate::assess(&trainer.model(), &self.held_out, &self.settings.gate);
                if report.is_ready() && self.first_ready_step.is_none() {
                    self.first_ready_step = Some(done);
                }
                let stop = done >= self.settings.steps || (self.settings.stop_when_ready && report.is_ready());
                if stop {
                    self.gate = Some(report.clone());
                }
                self.last_check = Some(report);
            }
        }
        let done = if self.gate.is_some() { 1.0 } else { trainer_fraction(self.trainer.as_ref(), self.settings.steps) };
        Ok(LearnProgress {
            stage: self.stage(),
            fraction: RECORD_SHARE + (1.0 - RECORD_SHARE) * done,
            training: self.last,
            gate: self.gate.clone(),
            last_check: self.last_check.clone(),
            first_ready_step: self.first_ready_step,
        })
    }

    /// The trainer (once training has started).
    pub fn trainer(&self) -> Option<&Trainer<f32, 2>> {
        self.trainer.as_ref()
    }

    /// The prepared training data (once recorded).
    pub fn data(&self) -> Option<&Dataset<2>> {
        self.data.as_ref()
    }

    /// The learned model (once training has started).
    pub fn model(&self) -> Option<DelanModel<2>> {
        self.trainer.as_ref().map(Trainer::model)
    }

    /// The held-out samples the gate judges on.
    pub fn held_out_samples(&self) -> &[crate::dataset::Sample<2>] {
        &self.held_out
    }

    /// The model file of the current network, with the training metadata.
    pub fn model_file(&self, wall_time_s: Option<f64>) -> Option<crate::delan::file::DelanFile> {
        let t = self.trainer.as_ref()?;
        let (train_samples, test_samples) = t.sizes();
        let info = crate::delan::file::TrainingInfo {
            steps: t.steps_done(),
            samples_seen: t.steps_done() * t.config().batch_size as u64,
            seed: t.config().seed,
            precision: "f32".into(),
            train_samples,
            test_samples,
            final_train: None,
            final_test: Some(t.evaluate(true)),
            data: Some(format!("{} s of exploration, seed {}", self.settings.record_s, self.settings.seed)),
            wall_time_s,
            config: Some(t.config().clone()),
            gate: self.gate.as_ref().map(crate::delan::file::GateRecord::from),
        };
        Some(t.model_file(info))
    }

    /// The gate's report (when done).
    pub fn gate(&self) -> Option<&GateReport> {
        self.gate.as_ref()
    }
}

fn trainer_fraction(t: Option<&Trainer<f32, 2>>, steps: u64) -> f64 {
    match t {
        Some(t) if steps > 0 => (t.steps_done() as f64 / steps as f64).min(1.0),
        Some(_) => 1.0,
        None => 0.0,
    }
}
