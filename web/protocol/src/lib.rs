//! Messages between the page and the training worker: the crate both `lab-web` and `lab-web-worker`
//! depend on, so both sides agree on the shape (each re-exports it as `worker_protocol`).
//!
//! A message to the worker is `{request: {type, …}, data?: Float64Array}`: bulk data travel as a
//! transferred array of `t,q0,q1,dq0,dq1,ddq0,ddq1,tau0,tau1` rows (9 numbers per sample), never as
//! text. Responses are plain objects `{type, …}`.

use serde::{Deserialize, Serialize};

/// Numbers per sample in the `data` array.
pub const FIELDS_PER_SAMPLE: usize = 9;

/// What the page asks the worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Request {
    /// Train a DeLaN on the samples in the message's `data` array.
    Train {
        /// `furuta` or `cartpole`.
        system: String,
        /// The training configuration as JSON (`delan::config::TrainConfig`).
        config: String,
        /// Data-parallel training: this worker is replica `index` of `count`, and the message carries
        /// a `port` (a `MessagePort`) to the other replica. `None`: train alone.
        #[serde(default)]
        replica: Option<Replica>,
    },
    /// Fit SysID to the samples in `data`.
    FitSysid {
        /// `furuta` or `cartpole`.
        system: String,
    },
    /// Pause training after the current chunk.
    Pause,
    /// Continue training.
    Resume,
    /// Stop training and send the model as it is.
    Stop,
    /// Change the learning rate (Adam's state is kept).
    SetLearningRate {
        /// New learning rate.
        learning_rate: f64,
    },
    /// Change the loss weights.
    SetLossWeights {
        /// Weight of the inverse-model error.
        inverse: f64,
        /// Weight of the forward-model error.
        forward: f64,
        /// Weight of energy conservation.
        energy_conservation: f64,
        /// Weight of energy coherence.
        energy_coherence: f64,
    },
    /// Send the current model now (to use it before training ends).
    Snapshot,
    /// Run the Table I trials of every given model on the ideal and the realistic plant.
    Trials {
        /// The lab's setup as JSON (`session::Setup`).
        setup: String,
        /// Trials per model and plant.
        trials: u32,
        /// Seed of the initial conditions.
        seed: u64,
        /// Model files (SysID, DeLaN) to install besides the analytic model.
        models: Vec<String>,
    },
}

/// A worker's place among the data-parallel replicas (two workers, one per core).
///
/// Both replicas build the same trainer from the same data and seed; each step each computes one
/// shard of the same batch, they swap shard gradients over their `MessagePort` (`{kind: "step",
/// grad: Float32Array, sums: Float64Array}`), and both apply the same update. Replica 0 leads: it
/// talks to the page, judges the model, and forwards control changes (learning rate, loss weights)
/// in its step messages so both apply them after the same step; it ends training with `{kind:
/// "stop"}`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Replica {
    /// This worker's replica (0 leads).
    pub index: u32,
    /// Replicas in all (2).
    pub count: u32,
}

/// The loss terms the worker reports.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct Losses {
    /// Inverse-model error.
    pub inverse: f64,
    /// Forward-model error.
    pub forward: f64,
    /// Energy conservation.
    pub energy_conservation: f64,
    /// Energy coherence.
    pub energy_coherence: f64,
    /// Weight decay.
    pub weight_decay: f64,
    /// Weighted total.
    pub total: f64,
}

/// What the worker tells the page.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Response {
    /// The worker's wasm is loaded.
    Ready,
    /// Training progress after a chunk of steps.
    Progress {
        /// Steps done.
        step: u64,
        /// Steps planned.
        steps: u64,
        /// Learning rate in use.
        learning_rate: f64,
        /// Loss terms averaged over the chunk.
        loss: Losses,
        /// Training steps per second (wall clock, this chunk).
        steps_per_s: f64,
        /// Training samples per second.
        samples_per_s: f64,
        /// Paused.
        paused: bool,
        /// The quality gate's verdict at its last check (`delan::gate`), if it has judged yet.
        #[serde(default)]
        gate: Option<String>,
        /// Divergences recovered from so far.
        #[serde(default)]
        recoveries: u32,
    },
    /// A model file (DeLaN JSON, the format `lab-native` loads).
    Model {
        /// The file.
        json: String,
        /// Training is over.
        done: bool,
        /// Steps done.
        step: u64,
        /// Wall time spent training (s).
        wall_s: f64,
        /// The quality gate's report on the held-out data (on the final model; `None` for a
        /// snapshot). A model the gate rejects is not installed.
        #[serde(default)]
        gate: Option<lab_core::delan::gate::GateReport>,
    },
    /// A SysID fit.
    Sysid {
        /// The model file.
        json: String,
        /// A one-paragraph report (rank, condition, flags).
        summary: String,
    },
    /// Table I progress (sent after each trial).
    Trials {
        /// The rows so far.
        progress: lab_core::eval::batch::TrialsProgress,
    },
    /// Something failed.
    Error {
        /// What, with the field or line where known.
        message: String,
    },
}

/// The required columns of a data set as rows of [`FIELDS_PER_SAMPLE`] numbers.
pub fn rows_from_dataset(data: &lab_core::dataset::Dataset<2>) -> Vec<f64> {
    let mut out = Vec::with_capacity(data.len() * FIELDS_PER_SAMPLE);
    for s in &data.samples {
        out.push(s.t);
        out.extend_from_slice(&s.q);
        out.extend_from_slice(&s.dq);
        out.extend_from_slice(&s.ddq);
        out.extend_from_slice(&s.tau);
    }
    out
}

/// A data set from rows written by [`rows_from_dataset`], with a `system=…` comment.
pub fn dataset_from_rows(system: &str, rows: &[f64]) -> Result<lab_core::dataset::Dataset<2>, String> {
    if rows.len() % FIELDS_PER_SAMPLE != 0 {
        return Err(format!("data: {} numbers is not a whole number of {FIELDS_PER_SAMPLE}-field rows", rows.len()));
    }
    let samples = rows
        .chunks_exact(FIELDS_PER_SAMPLE)
        .map(|r| lab_core::dataset::Sample {
            t: r[0],
            q: [r[1], r[2]],
            dq: [r[3], r[4]],
            ddq: [r[5], r[6]],
            tau: [r[7], r[8]],
        })
        .collect();
    Ok(lab_core::dataset::Dataset { samples, extras: Vec::new(), comments: vec![format!("system={system}")] })
}

pub mod rig;
