//! The training engine: Adam / AMSGrad over mini-batches of consecutive pairs, seeded
//! initialisation and shuffling, a train/test split by trajectory segment, and a **stepwise** API:
//! [`Trainer::run`]`(k, executor)` runs `k` steps and returns [`Progress`] with every loss term.
//!
//! There are no threads or clocks here. Pausing is not calling `run`; the learning rate can be changed
//! between calls without touching the optimiser's moments; [`Trainer::checkpoint`] captures the whole
//! state (parameters, moments, generator, epoch order and position) as serde data, and
//! [`Trainer::from_checkpoint`] continues bit-identically on the same data with the same shard count.
//! A shell with threads implements [`Executor`] to compute the shards of each batch in parallel
//! (`lab-native` uses `std::thread::scope` with two threads); [`Serial`] computes them in turn.

use super::config::{LossWeights, TrainConfig};
use super::data::{Normalisation, Split, TrainSet};
use super::file::{DelanFile, TrainingInfo};
use super::grad::{shard_gradient, ShardInput, ShardOutput};
use super::kernels;
use super::loss::{LossSums, LossTerms};
use super::net::Delan;
use super::{DelanError, DelanModel, Real};
use crate::dataset::Dataset;
use crate::rng::Rng;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// Sub-stream of the user's seed that orders the train/test split.
pub const STREAM_SPLIT: u64 = 1;
/// Sub-stream of the user's seed that initialises the weights.
pub const STREAM_INIT: u64 = 2;
/// Sub-stream of the user's seed that shuffles the mini-batches.
pub const STREAM_SHUFFLE: u64 = 3;

/// Computes the shards of a batch. Every job is independent; an implementation may run them in any
/// order and on any thread, and must run each exactly once.
pub trait Executor {
    /// Into how many shards the trainer should cut each batch.
    fn shards(&self) -> usize;
    /// Run every job (`shard_gradient(&job.0, job.1)`).
    fn execute<R: Real, const N: usize>(&mut self, jobs: &mut [(ShardInput<'_, R, N>, &mut ShardOutput<R>)]);
}

/// Computes the shards one after the other on the calling thread.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial {
    /// Shards per batch (results depend on the count in the last bits only; 1 is fastest serially).
    pub shards: usize,
}

impl Executor for Serial {
    fn shards(&self) -> usize {
        self.shards.max(1)
    }
    fn execute<R: Real, const N: usize>(&mut self, jobs: &mut [(ShardInput<'_, R, N>, &mut ShardOutput<R>)]) {
        for (inp, out) in jobs.iter_mut() {
            shard_gradient(inp, out);
        }
    }
}

/// Adam's state: first and second moments (and their running maximum for AMSGrad), step count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "", deserialize = ""))]
pub struct AdamState<R: Real> {
    /// First moments.
    pub m: Vec<R>,
    /// Second moments.
    pub v: Vec<R>,
    /// Running maximum of the second moments (AMSGrad only; empty otherwise).
    pub v_max: Vec<R>,
    /// Updates applied.
    pub t: u64,
}

/// What a call of [`Trainer::run`] reports.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Steps done in total.
    pub step: u64,
    /// Completed passes over the training pairs.
    pub epoch: u64,
    /// Samples processed in total.
    pub samples_seen: u64,
    /// Learning rate of the last step.
    pub learning_rate: f64,
    /// Loss terms averaged over the steps of this call.
    pub loss: LossTerms,
    /// Loss terms of the last step.
    pub last: LossTerms,
    /// Steps whose gradient was not finite and whose update was skipped (in total).
    pub skipped: u64,
    /// Divergences recovered from so far (snapshot restored, learning rate backed off).
    #[serde(default)]
    pub recoveries: u32,
    /// The run diverged more often than `recovery.max_recoveries` and no longer updates.
    #[serde(default)]
    pub diverged: bool,
}

/// The whole state of a training run, as serde data (see [`Trainer::checkpoint`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "", deserialize = ""))]
pub struct Checkpoint<R: Real, const N: usize> {
    /// `"delan-lab-checkpoint"`.
    pub format: String,
    /// Format version.
    pub version: u32,
    /// `"f32"` or `"f64"`.
    pub precision: String,
    /// The configuration.
    pub config: TrainConfig,
    /// The normalisation (fixed at the start of training).
    pub normalisation: Normalisation<N>,
    /// The split.
    pub split: Split,
    /// Parameters.
    pub params: Vec<R>,
    /// Optimiser state.
    pub adam: AdamState<R>,
    /// Current learning rate.
    pub learning_rate: f64,
    /// True once the learning rate was set by hand (the schedule no longer applies).
    pub learning_rate_fixed: bool,
    /// Loss weights in use.
    pub loss_weights: LossWeights,
    /// Shuffling generator.
    pub rng: Rng,
    /// Current epoch's order of training pairs.
    pub order: Vec<u32>,
    /// Position in `order`.
    pub position: usize,
    /// Completed epochs.
    pub epoch: u64,
    /// Steps done.
    pub step: u64,
    /// Samples processed.
    pub samples_seen: u64,
    /// Fingerprint of the training samples.
    pub train_fingerprint: u64,
    /// Fingerprint of the test samples.
    pub test_fingerprint: u64,
    /// Factor on the learning rate from recoveries (1 without).
    #[serde(default = "one")]
    pub learning_rate_factor: f64,
    /// Recoveries so far.
    #[serde(default)]
    pub recoveries: u32,
}

fn one() -> f64 {
    1.0
}

/// The divergence guard's state (not in checkpoints except the factor and count: after a resume the
/// first snapshot is taken afresh).
#[derive(Clone, Debug)]
struct Guard<R: Real> {
    /// Smoothed step loss.
    ema: f64,
    /// Smallest smoothed loss seen.
    best_ema: f64,
    /// Steps observed (for the smoothing's warm-up).
    seen: u64,
    /// Non-finite gradients in a row.
    skipped_in_row: u32,
    /// Parameters and moments of the last healthy snapshot, and the smoothed loss then.
    snapshot: Option<(Vec<R>, AdamState<R>, f64)>,
    /// Learning-rate factor.
    factor: f64,
    /// Recoveries so far.
    recoveries: u32,
    /// Gave up.
    diverged: bool,
}

impl<R: Real> Guard<R> {
    fn new(factor: f64, recoveries: u32) -> Self {
        Self {
            ema: f64::NAN,
            best_ema: f64::INFINITY,
            seen: 0,
            skipped_in_row: 0,
            snapshot: None,
            factor,
            recoveries,
            diverged: false,
        }
    }
}

/// Steps of smoothing before the guard judges a loss against the best.
const GUARD_WARMUP: u64 = 20;

/// The checkpoint format name.
pub const CHECKPOINT_FORMAT: &str = "delan-lab-checkpoint";
/// The checkpoint format version.
pub const CHECKPOINT_VERSION: u32 = 1;

/// A DeLaN training run in precision `R` for `N` degrees of freedom.
#[derive(Clone, Debug)]
pub struct Trainer<R: Real, const N: usize> {
    config: TrainConfig,
    weights: LossWeights,
    split: Split,
    net: Delan<R, N>,
    train: TrainSet<R, N>,
    test: TrainSet<R, N>,
    adam: AdamState<R>,
    lr: f64,
    lr_fixed: bool,
    rng: Rng,
    order: Vec<u32>,
    position: usize,
    epoch: u64,
    step: u64,
    samples_seen: u64,
    outputs: Vec<ShardOutput<R>>,
    batch: Vec<u32>,
    eval_pairs_train: Vec<u32>,
    eval_pairs_test: Vec<u32>,
    skipped: u64,
    guard: Guard<R>,
}

fn check_config(c: &TrainConfig) -> Result<(), DelanError> {
    if c.steps == 0 {
        return Err(DelanError::new("steps", "must be at least 1 (a model of 0 steps is untrained)"));
    }
    let i = &c.init;
    for (name, v, max) in
        [("init.gain", i.gain, 100.0), ("init.head_gain", i.head_gain, 100.0), ("init.bias", i.bias, 1e3)]
    {
        if !(v.is_finite() && v.abs() <= max) || (name != "init.bias" && v <= 0.0) {
            let range = if name == "init.bias" { format!("in [−{max}, {max}]") } else { format!("in (0, {max}]") };
            return Err(DelanError::new(name, format!("must be a number {range}, found {v}")));
        }
    }
    if c.batch_size < 2 || c.batch_size % 2 != 0 {
        return Err(DelanError::new(
            "batch_size",
            format!("must be an even number ≥ 2 (consecutive pairs), found {}", c.batch_size),
        ));
    }
    let o = &c.optimizer;
    if !(o.learning_rate.is_finite() && o.learning_rate > 0.0) {
        return Err(DelanError::new("optimizer.learning_rate", "must be a positive number"));
    }
    if let Some(f) = o.final_learning_rate {
        if !(f.is_finite() && f > 0.0) {
            return Err(DelanError::new("optimizer.final_learning_rate", "must be a positive number"));
        }
    }
    if !(0.0..1.0).contains(&o.beta1) || !(0.0..1.0).contains(&o.beta2) {
        return Err(DelanError::new("optimizer.beta1", "beta1 and beta2 must be in [0, 1)"));
    }
    if !(o.epsilon.is_finite() && o.epsilon > 0.0) {
        return Err(DelanError::new("optimizer.epsilon", "must be a positive number"));
    }
    check_weights(&c.loss_weights)?;
    if !(c.split.segment_s.is_finite() && c.split.segment_s > 0.0) {
        return Err(DelanError::new("split.segment_s", "must be a positive number of seconds"));
    }
    if !(0.0..=0.9).contains(&c.split.test_fraction) {
        return Err(DelanError::new("split.test_fraction", "must be in [0, 0.9]"));
    }
    // A factor of 1 or less calls every step after the warm-up a divergence; a back-off of 0 freezes
    // the run and a negative one turns the learning rate round (the loss then climbs).
    let r = &c.recovery;
    if !(r.blowup_factor.is_finite() && r.blowup_factor > 1.0) {
        return Err(DelanError::new(
            "recovery.blowup_factor",
            format!("must be a number above 1, found {}", r.blowup_factor),
        ));
    }
    if !(r.backoff > 0.0 && r.backoff <= 1.0) {
        return Err(DelanError::new("recovery.backoff", format!("must be in (0, 1], found {}", r.backoff)));
    }
    Ok(())
}

/// Largest magnitude a training value may have in precision `R`: far inside its range, so that
/// squares and sums of the normalised data stay finite (`f32`: 1e18; `f64`: 1e150).
fn value_limit<R: Real>() -> f64 {
    if kernels::is_f32::<R>() {
        1e18
    } else {
        1e150
    }
}

/// Every value of `data` finite and within [`value_limit`] for precision `R`, or the sample and
/// column that is not (1-based sample number, as a spreadsheet shows rows).
fn check_range<R: Real, const N: usize>(what: &str, data: &Dataset<N>) -> Result<(), DelanError> {
    let lim = value_limit::<R>();
    for (i, s) in data.samples.iter().enumerate() {
        let cols = [("t", &[s.t][..]), ("q", &s.q[..]), ("dq", &s.dq[..]), ("ddq", &s.ddq[..]), ("tau", &s.tau[..])];
        for (name, vals) in cols {
            for (j, v) in vals.iter().enumerate() {
                if !(v.is_finite() && v.abs() <= lim) {
                    let col = if name == "t" { "t".into() } else { format!("{name}{j}") };
                    return Err(DelanError::new(
                        format!("{what}: sample {} column {col}", i + 1),
                        format!("{v} is outside what {} training handles (|x| ≤ {lim:e})", R::NAME),
                    ));
                }
            }
        }
    }
    Ok(())
}

fn check_weights(w: &LossWeights) -> Result<(), DelanError> {
    for (name, v) in [
        ("inverse", w.inverse),
        ("forward", w.forward),
        ("energy_conservation", w.energy_conservation),
        ("energy_coherence", w.energy_coherence),
        ("weight_decay", w.weight_decay),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(DelanError::new(format!("loss_weights.{name}"), format!("must be a number ≥ 0, found {v}")));
        }
    }
    Ok(())
}

/// Non-overlapping pairs `(i, i+1), (i+2, i+3), …` for evaluating every sample once.
fn eval_pairs<R: Real, const N: usize>(set: &TrainSet<R, N>) -> Vec<u32> {
    let mut out = Vec::new();
    let mut last_used: Option<u32> = None;
    for &a in &set.pairs {
        if last_used.is_none_or(|l| a > l) {
            out.push(a);
            last_used = Some(a + 1);
        }
    }
    out
}

impl<R: Real, const N: usize> Trainer<R, N> {
    /// Start a run on `data`: split it by segment (or use all of it when `test` is given), compute
    /// the normalisation from the training samples, initialise the network.
    pub fn new(config: &TrainConfig, data: &Dataset<N>, test: Option<&Dataset<N>>) -> Result<Self, DelanError> {
        check_config(config)?;
        check_range::<R, N>("data", data)?;
        if let Some(t) = test {
            check_range::<R, N>("test data", t)?;
        }
        let split = match test {
            Some(_) => Split::all(data),
            None => Split::by_segment(data, &config.split, config.seed),
        };
        let train_samples = Split::samples(data, &split.train);
        let energy = (config.energy_clamp.energy_j > 0.0).then_some(config.energy_clamp.energy_j);
        let norm = Normalisation::from_samples_with_energy(&train_samples, energy)
            .ok_or_else(|| DelanError::new("data", "needs at least two training samples"))?;
        let net = Delan::<R, N>::new(
            &config.architecture,
            &config.energy_clamp,
            &config.friction,
            &norm,
            &config.init,
            config.seed,
        )?;
        let len = net.layout().len;
        let adam = AdamState {
            m: vec![R::ZERO; len],
            v: vec![R::ZERO; len],
            v_max: if config.optimizer.amsgrad { vec![R::ZERO; len] } else { Vec::new() },
            t: 0,
        };
        let rng = Rng::stream(config.seed, STREAM_SHUFFLE);
        Self::assemble(
            config.clone(),
            config.loss_weights,
            split,
            net,
            data,
            test,
            adam,
            config.optimizer.learning_rate,
            false,
            rng,
            None,
            0,
            0,
            0,
        )
    }

    fn assemble(
        config: TrainConfig,
        weights: LossWeights,
        split: Split,
        net: Delan<R, N>,
        data: &Dataset<N>,
        test: Option<&Dataset<N>>,
        adam: AdamState<R>,
        lr: f64,
        lr_fixed: bool,
        rng: Rng,
        order: Option<(Vec<u32>, usize)>,
        epoch: u64,
        step: u64,
        samples_seen: u64,
    ) -> Result<Self, DelanError> {
        let train = TrainSet::new(&net, data, &split.train);
        let test_set = match test {
            Some(t) => TrainSet::new(&net, t, &Split::all(t).train),
            None => TrainSet::new(&net, data, &split.test),
        };
        if train.pair_count() == 0 {
            return Err(DelanError::new("data", "the training set has no consecutive samples"));
        }
        let eval_pairs_train = eval_pairs(&train);
        let eval_pairs_test = eval_pairs(&test_set);
        let mut t = Self {
            config,
            weights,
            split,
            net,
            train,
            test: test_set,
            adam,
            lr,
            lr_fixed,
            rng,
            order: Vec::new(),
            position: 0,
            epoch,
            step,
            samples_seen,
            outputs: Vec::new(),
            batch: Vec::new(),
            eval_pairs_train,
            eval_pairs_test,
            skipped: 0,
            guard: Guard::new(1.0, 0),
        };
        match order {
            Some((o, p)) => {
                if o.len() != t.train.pair_count() || o.iter().any(|&i| i as usize >= t.train.pair_count()) {
                    return Err(DelanError::new("order", "does not match the training data"));
                }
                t.order = o;
                t.position = p.min(t.order.len());
            }
            None => t.new_epoch_order(),
        }
        Ok(t)
    }

    fn new_epoch_order(&mut self) {
        self.order = (0..self.train.pair_count() as u32).collect();
        self.rng.shuffle(&mut self.order);
        self.position = 0;
    }

    /// Continue a run from a checkpoint, on the same data it was made on.
    pub fn from_checkpoint(
        cp: &Checkpoint<R, N>,
        data: &Dataset<N>,
        test: Option<&Dataset<N>>,
    ) -> Result<Self, DelanError> {
        if cp.format != CHECKPOINT_FORMAT {
            return Err(DelanError::new("format", format!("expected `{CHECKPOINT_FORMAT}`, found `{}`", cp.format)));
        }
        if cp.version != CHECKPOINT_VERSION {
            return Err(DelanError::new(
                "version",
                format!("this build reads checkpoint version {CHECKPOINT_VERSION}, found {}", cp.version),
            ));
        }
        if cp.precision != R::NAME {
            return Err(DelanError::new(
                "precision",
                format!("checkpoint was made in {}, resuming in {}", cp.precision, R::NAME),
            ));
        }
        check_config(&cp.config)?;
        let c = &cp.config;
        let net = Delan::<R, N>::from_parts(
            &c.architecture,
            &c.energy_clamp,
            &c.friction,
            &cp.normalisation,
            Some(cp.params.clone()),
        )?;
        let len = net.layout().len;
        if cp.adam.m.len() != len || cp.adam.v.len() != len || !(cp.adam.v_max.is_empty() || cp.adam.v_max.len() == len)
        {
            return Err(DelanError::new("adam", format!("moment vectors must have {len} entries")));
        }
        let t = Self::assemble(
            cp.config.clone(),
            cp.loss_weights,
            cp.split.clone(),
            net,
            data,
            test,
            cp.adam.clone(),
            cp.learning_rate,
            cp.learning_rate_fixed,
            cp.rng.clone(),
            Some((cp.order.clone(), cp.position)),
            cp.epoch,
            cp.step,
            cp.samples_seen,
        )?;
        if t.train.fingerprint() != cp.train_fingerprint || t.test.fingerprint() != cp.test_fingerprint {
            return Err(DelanError::new("data", "the data differ from the data the checkpoint was made on"));
        }
        let mut t = t;
        if !(cp.learning_rate_factor.is_finite() && cp.learning_rate_factor > 0.0) {
            return Err(DelanError::new("learning_rate_factor", "must be a positive number"));
        }
        t.guard = Guard::new(cp.learning_rate_factor, cp.recoveries);
        Ok(t)
    }

    /// The whole state as serde data.
    pub fn checkpoint(&self) -> Checkpoint<R, N> {
        Checkpoint {
            format: CHECKPOINT_FORMAT.to_string(),
            version: CHECKPOINT_VERSION,
            precision: R::NAME.to_string(),
            config: self.config.clone(),
            normalisation: *self.net.normalisation(),
            split: self.split.clone(),
            params: self.net.params().to_vec(),
            adam: self.adam.clone(),
            learning_rate: self.lr,
            learning_rate_fixed: self.lr_fixed,
            loss_weights: self.weights,
            rng: self.rng.clone(),
            order: self.order.clone(),
            position: self.position,
            epoch: self.epoch,
            step: self.step,
            samples_seen: self.samples_seen,
            train_fingerprint: self.train.fingerprint(),
            test_fingerprint: self.test.fingerprint(),
            learning_rate_factor: self.guard.factor,
            recoveries: self.guard.recoveries,
        }
    }

    /// The learning rate of the next step (the cosine schedule from `optimizer.learning_rate` to
    /// `optimizer.final_learning_rate` over `steps`, unless set by hand), times the recoveries'
    /// back-off factor.
    pub fn learning_rate(&self) -> f64 {
        let o = &self.config.optimizer;
        let base = match (self.lr_fixed, o.final_learning_rate) {
            (false, Some(fin)) if self.config.steps > 0 => {
                let x = (self.step as f64 / self.config.steps as f64).min(1.0);
                fin + (o.learning_rate - fin) * 0.5 * (1.0 + crate::math::cos(core::f64::consts::PI * x))
            }
            _ => self.lr,
        };
        base * self.guard.factor
    }

    /// True when every parameter is finite.
    pub fn params_finite(&self) -> bool {
        self.net.params().iter().all(|p| p.is_finite())
    }

    /// Divergences recovered from so far.
    pub fn recoveries(&self) -> u32 {
        self.guard.recoveries
    }

    /// True once the run diverged beyond recovery (it no longer updates).
    pub fn diverged(&self) -> bool {
        self.guard.diverged
    }

    /// Set the learning rate from now on (the schedule stops and the recoveries' back-off is reset;
    /// Adam's moments are kept).
    pub fn set_learning_rate(&mut self, lr: f64) -> Result<(), DelanError> {
        if !(lr.is_finite() && lr > 0.0) {
            return Err(DelanError::new("learning_rate", format!("must be a positive number, found {lr}")));
        }
        self.lr = lr;
        self.lr_fixed = true;
        self.guard.factor = 1.0;
        Ok(())
    }

    /// The loss weights in use.
    pub fn loss_weights(&self) -> &LossWeights {
        &self.weights
    }

    /// Change the loss weights from the next step on.
    pub fn set_loss_weights(&mut self, w: LossWeights) -> Result<(), DelanError> {
        check_weights(&w)?;
        self.weights = w;
        Ok(())
    }

    /// The configuration the run started with.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The network being trained.
    pub fn net(&self) -> &Delan<R, N> {
        &self.net
    }

    /// The current model in the controllers' precision ([`DelanModel`]).
    pub fn model(&self) -> DelanModel<N> {
        self.net.cast()
    }

    /// The split of the data.
    pub fn split(&self) -> &Split {
        &self.split
    }

    /// Number of training / test samples.
    pub fn sizes(&self) -> (usize, usize) {
        (self.train.len(), self.test.len())
    }

    /// Steps done.
    pub fn steps_done(&self) -> u64 {
        self.step
    }

    /// Run `k` training steps.
    pub fn run<E: Executor>(&mut self, k: u64, exec: &mut E) -> Progress {
        let mut sum = LossTerms::default();
        let mut last = LossTerms::default();
        for _ in 0..k {
            last = self.one_step(exec);
            sum.inverse += last.inverse;
            sum.forward += last.forward;
            sum.energy_conservation += last.energy_conservation;
            sum.energy_coherence += last.energy_coherence;
            sum.weight_decay += last.weight_decay;
            sum.total += last.total;
        }
        let n = k.max(1) as f64;
        let loss = LossTerms {
            inverse: sum.inverse / n,
            forward: sum.forward / n,
            energy_conservation: sum.energy_conservation / n,
            energy_coherence: sum.energy_coherence / n,
            weight_decay: sum.weight_decay / n,
            total: sum.total / n,
        };
        self.progress(loss, last)
    }

    /// The progress report after the steps just run (`loss` their mean, `last` the last one's).
    fn progress(&self, loss: LossTerms, last: LossTerms) -> Progress {
        Progress {
            step: self.step,
            epoch: self.epoch,
            samples_seen: self.samples_seen,
            learning_rate: self.learning_rate(),
            loss,
            last,
            skipped: self.skipped,
            recoveries: self.guard.recoveries,
            diverged: self.guard.diverged,
        }
    }

    /// Samples in each step's batch, counted as the loss counts them (two per consecutive pair): the
    /// configuration's `batch_size`, or twice the training pairs when the data have fewer.
    pub fn batch_samples(&self) -> usize {
        2 * self.batch_pairs()
    }

    fn batch_pairs(&self) -> usize {
        (self.config.batch_size / 2).min(self.train.pair_count()).max(1)
    }

    fn next_batch(&mut self) {
        let want = self.batch_pairs();
        self.batch.clear();
        while self.batch.len() < want {
            if self.position >= self.order.len() {
                self.epoch += 1;
                self.new_epoch_order();
            }
            let take = (want - self.batch.len()).min(self.order.len() - self.position);
            for &o in &self.order[self.position..self.position + take] {
                self.batch.push(self.train.pairs[o as usize]);
            }
            self.position += take;
        }
    }

    fn one_step<E: Executor>(&mut self, exec: &mut E) -> LossTerms {
        self.next_batch();
        let shards = exec.shards().clamp(1, self.batch.len());
        self.ensure_outputs(shards);
        let isa = kernels::current();
        {
            let mut jobs: Vec<(ShardInput<'_, R, N>, &mut ShardOutput<R>)> = Vec::with_capacity(shards);
            let npairs = self.batch.len();
            let per = npairs.div_ceil(shards);
            for (s, out) in self.outputs.iter_mut().take(shards).enumerate() {
                let inp = shard_input(&self.net, &self.train, &self.batch, &self.weights, s, per, isa);
                jobs.push((inp, out));
            }
            exec.execute(&mut jobs);
        }
        self.finish_step(shards)
    }

    fn ensure_outputs(&mut self, shards: usize) {
        if self.outputs.len() < shards {
            self.outputs.resize_with(shards, ShardOutput::default);
        }
    }

    /// Sum the first `shards` outputs in shard order, run the guard and Adam, count the step.
    fn finish_step(&mut self, shards: usize) -> LossTerms {
        let lr = self.learning_rate();
        let npairs = self.batch.len();
        let (first, rest) = self.outputs.split_at_mut(1);
        let rest = &rest[..shards - 1];
        let grad = &mut first[0].grad;
        let mut sums = first[0].sums;
        for o in rest {
            sums.add(&o.sums);
        }
        let (l2, finite) =
            super::grad::reduce_shards(kernels::current(), &self.net, self.weights.weight_decay, grad, rest);
        let terms = LossTerms::from_sums(&sums, &self.weights, l2);
        if !guard_allows(
            &mut self.guard,
            &self.config.recovery,
            &mut self.net,
            &mut self.adam,
            self.step,
            terms.total,
            finite,
        ) {
            // Restored a snapshot (or gave up): this step's gradient belongs to the diverged weights.
        } else if finite {
            adam_update(&mut self.adam, &self.config.optimizer, lr, grad, &mut self.net.params);
            self.net.refresh();
        } else {
            // A non-finite gradient would poison the weights and the moments: skip the update.
            self.skipped += 1;
        }
        self.step += 1;
        self.samples_seen += 2 * npairs as u64;
        terms
    }

    // ---- data-parallel replicas ---------------------------------------------------------------
    //
    // Replicas are trainers built from the same configuration and data (so with identical weights,
    // moments and batch order) in separate workers. Each step every replica computes one shard of the
    // same batch, the replicas exchange their shards' gradients and loss sums, and each finishes the
    // step with all of them in shard order: the sums, and so the updates, are bit-identical on every
    // replica, and equal to one trainer's with `Serial { shards }` (test `replicas_train_bit_identically_to_one_sharded_trainer`).

    /// Replica step, part 1: draw the next batch. Returns the number of shards it can be cut into
    /// (`shards`, fewer only for a tiny batch).
    pub fn replica_begin(&mut self, shards: usize) -> usize {
        self.next_batch();
        let shards = shards.clamp(1, self.batch.len());
        self.ensure_outputs(shards);
        shards
    }

    /// Replica step, part 2: compute shard `s` of `shards` of the current batch; returns its gradient
    /// and loss sums (to send to the other replicas).
    pub fn replica_shard(&mut self, s: usize, shards: usize) -> (&[R], LossSums) {
        let isa = kernels::current();
        let per = self.batch.len().div_ceil(shards);
        let inp = shard_input(&self.net, &self.train, &self.batch, &self.weights, s, per, isa);
        shard_gradient(&inp, &mut self.outputs[s]);
        (&self.outputs[s].grad, self.outputs[s].sums)
    }

    /// Replica step, part 2′: store another replica's shard `s` (its gradient and loss sums).
    pub fn replica_receive(&mut self, s: usize, grad: &[R], sums: LossSums) -> Result<(), DelanError> {
        let len = self.net.layout().len;
        if grad.len() != len || s >= self.outputs.len() {
            return Err(DelanError::new(
                "replica",
                format!("shard {s}: expected {len} gradient values, got {}", grad.len()),
            ));
        }
        let out = &mut self.outputs[s];
        out.grad.clear();
        out.grad.extend_from_slice(grad);
        out.sums = sums;
        Ok(())
    }

    /// Replica step, part 3: with every shard computed or received, update (module docs).
    pub fn replica_finish(&mut self, shards: usize) -> Progress {
        let last = self.finish_step(shards);
        self.progress(last, last)
    }

    /// The loss terms on the whole training (`test = false`) or test set, every sample once.
    pub fn evaluate(&self, test: bool) -> LossTerms {
        let (set, pairs) =
            if test { (&self.test, &self.eval_pairs_test) } else { (&self.train, &self.eval_pairs_train) };
        let sums = evaluate_pairs(&self.net, set, pairs, &self.weights);
        let l2 = super::grad::sum_of_squares(&self.net.params()[..self.net.layout().friction]);
        LossTerms::from_sums(&sums, &self.weights, l2)
    }

    /// The model file of the current network, with training metadata.
    pub fn model_file(&self, info: TrainingInfo) -> DelanFile {
        DelanFile::from_model(&self.net.cast::<f64>(), Some(self.weights), Some(info))
    }
}

/// The divergence guard ([`RecoveryConfig`](super::config::RecoveryConfig)): judge this step's
/// loss, snapshot a healthy run, restore and back off on a divergence. `false` when the step must
/// not update (restored, or given up).
fn guard_allows<R: Real, const N: usize>(
    g: &mut Guard<R>,
    rc: &super::config::RecoveryConfig,
    net: &mut Delan<R, N>,
    adam: &mut AdamState<R>,
    step: u64,
    loss: f64,
    grad_finite: bool,
) -> bool {
    if g.diverged {
        return false;
    }
    if !rc.enabled {
        return true;
    }
    g.skipped_in_row = if grad_finite { 0 } else { g.skipped_in_row + 1 };
    let blown = loss.is_finite() && g.seen >= GUARD_WARMUP && loss > rc.blowup_factor * g.best_ema;
    let diverging = !loss.is_finite() || blown || g.skipped_in_row >= rc.max_skipped_in_row.max(1);
    if diverging {
        if g.recoveries >= rc.max_recoveries {
            g.diverged = true;
            return false;
        }
        g.recoveries += 1;
        g.factor *= rc.backoff;
        g.skipped_in_row = 0;
        if let Some((params, saved, ema)) = &g.snapshot {
            net.params.copy_from_slice(params);
            adam.clone_from(saved);
            g.ema = *ema;
            net.refresh();
        } else {
            // Diverged before the first snapshot: start the moments afresh at the lower rate.
            for v in adam.m.iter_mut().chain(adam.v.iter_mut()).chain(adam.v_max.iter_mut()) {
                *v = R::ZERO;
            }
            adam.t = 0;
            g.ema = f64::NAN;
            g.seen = 0;
        }
        return false;
    }
    g.ema = if g.ema.is_finite() { 0.9 * g.ema + 0.1 * loss } else { loss };
    g.seen += 1;
    if g.seen >= GUARD_WARMUP {
        g.best_ema = g.best_ema.min(g.ema);
    }
    let every = rc.snapshot_every.max(1);
    if grad_finite && step % every == 0 && g.ema <= 2.0 * g.best_ema.min(g.ema) {
        match &mut g.snapshot {
            Some((p, a, e)) => {
                p.copy_from_slice(&net.params);
                a.clone_from(adam);
                *e = g.ema;
            }
            None => g.snapshot = Some((net.params.clone(), adam.clone(), g.ema)),
        }
    }
    true
}

/// The input of shard `s` (pairs `s·per .. (s+1)·per` of `batch`).
fn shard_input<'a, R: Real, const N: usize>(
    net: &'a Delan<R, N>,
    data: &'a TrainSet<R, N>,
    batch: &'a [u32],
    weights: &'a LossWeights,
    s: usize,
    per: usize,
    isa: kernels::Isa,
) -> ShardInput<'a, R, N> {
    let npairs = batch.len();
    let lo = (s * per).min(npairs);
    let hi = ((s + 1) * per).min(npairs);
    ShardInput {
        net,
        data,
        pairs: &batch[lo..hi],
        weights,
        batch_samples: 2 * npairs,
        batch_pairs: npairs,
        frozen_targets: None,
        want_grad: true,
        isa,
        packed: true,
    }
}

/// Loss sums of `net` on the given (non-overlapping) pairs of `set`, in chunks, without gradient.
pub fn evaluate_pairs<R: Real, const N: usize>(
    net: &Delan<R, N>,
    set: &TrainSet<R, N>,
    pairs: &[u32],
    weights: &LossWeights,
) -> LossSums {
    let mut total = LossSums::default();
    let mut out = ShardOutput::default();
    for chunk in pairs.chunks(256) {
        let mut inp = ShardInput::new(net, set, chunk, weights);
        inp.want_grad = false;
        shard_gradient(&inp, &mut out);
        total.add(&out.sums);
    }
    total
}

/// One Adam / AMSGrad update of `params` with gradient `grad` (vectorised: [`kernels::adam_step`],
/// the same bits on every instruction set).
pub fn adam_update<R: Real>(
    st: &mut AdamState<R>,
    o: &super::config::OptimizerConfig,
    lr: f64,
    grad: &[R],
    params: &mut [R],
) {
    st.t += 1;
    let t = st.t as i32;
    let c1 = 1.0 / (1.0 - crate::math::powf(o.beta1, f64::from(t)));
    let c2 = 1.0 / (1.0 - crate::math::powf(o.beta2, f64::from(t)));
    let AdamState { m, v, v_max, .. } = st;
    kernels::adam_step(kernels::current(), [o.beta1, o.beta2, c1, c2, lr, o.epsilon], grad, m, v, v_max, params);
}
