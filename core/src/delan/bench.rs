//! The paper-sized workload (2 DoF, trunk 2 × 64 softplus, batch 512, `f32` training; `f64`
//! single-state evaluation) on synthetic data, for timing harnesses in every shell. The core has no
//! clock: a harness (`lab-native bench`, a wasm test page) times calls of [`TrainBench::run`] and
//! [`EvalBench::run`] itself.

use super::config::TrainConfig;
use super::train::{Executor, Serial, Trainer};
use super::{DelanError, DelanModel};
use crate::dataset::{Dataset, Sample};
use crate::model::{State, StateTerms};
use crate::rng::Rng;
use crate::sim;
use crate::systems::furuta::FurutaModel;
use alloc::vec::Vec;

/// Batch size of the paper-sized workload.
pub const BATCH: usize = 512;

/// The paper-sized configuration: two hidden layers of 64 softplus units, batch 512.
pub fn paper_config(seed: u64) -> TrainConfig {
    let mut c = TrainConfig { batch_size: BATCH, steps: 1_000_000, seed, ..TrainConfig::default() };
    c.split.test_fraction = 0.0;
    c
}

/// A synthetic but physical data set: the analytic Furuta pendulum driven by a random multi-sine
/// voltage, `samples` samples at 500 Hz, exact accelerations.
pub fn synthetic_furuta(samples: usize, seed: u64) -> Dataset<2> {
    let plant = FurutaModel::default();
    let p = plant.params;
    let mut rng = Rng::stream(seed, 11);
    let freqs: Vec<(f64, f64, f64)> = (0..4)
        .map(|_| (rng.uniform_range(0.2, 3.0), rng.uniform_range(0.5, 2.0), rng.uniform_range(0.0, 6.3)))
        .collect();
    let mut state = State::new([0.0, core::f64::consts::PI - 0.3], [0.0, 0.0]);
    let mut out = Dataset::default();
    for i in 0..samples {
        let t = i as f64 * sim::CONTROL_PERIOD_S;
        let v: f64 =
            freqs.iter().map(|(f, a, ph)| a * crate::math::sin(core::f64::consts::TAU * f * t + ph)).sum::<f64>()
                - 2.0 * state.q[0];
        let v = v.clamp(-5.0, 5.0);
        let tau = [p.motor_torque_nm(v, state.dq[0]), 0.0];
        let ddq = StateTerms::evaluate(&plant, &state.q, &state.dq).forward(&tau).unwrap_or([0.0; 2]);
        out.samples.push(Sample { t, q: state.q, dq: state.dq, ddq, tau });
        state = sim::advance_period(&state, sim::CONTROL_PERIOD_S, 2, |s| {
            let tau = [p.motor_torque_nm(v, s.dq[0]), 0.0];
            StateTerms::evaluate(&plant, &s.q, &s.dq).forward(&tau).unwrap_or([0.0; 2])
        });
    }
    out
}

/// Training steps of the paper-sized network.
#[derive(Clone, Debug)]
pub struct TrainBench {
    trainer: Trainer<f32, 2>,
}

impl TrainBench {
    /// Synthetic samples in the workload of [`new`](Self::new): their inputs (≈ 200 kB in `f32`) stay in
    /// a core's L2 cache, as the JAX anchor's batches do.
    pub const SAMPLES: usize = 4096;

    /// The workload on [`SAMPLES`](Self::SAMPLES) synthetic samples.
    pub fn new(seed: u64) -> Self {
        Self::with_samples(seed, Self::SAMPLES).expect("the paper configuration is valid")
    }

    /// The workload on `samples` synthetic samples: a data set of a real recording's size (60 000 for
    /// the page's 120 s at 500 Hz, ≈ 3 MB of inputs in `f32`) does not fit in L2, and its batches
    /// gather scattered rows from further away. An error if the trainer cannot train on them (fewer
    /// than two samples: no consecutive pair).
    pub fn with_samples(seed: u64, samples: usize) -> Result<Self, DelanError> {
        let data = synthetic_furuta(samples, seed);
        Ok(Self { trainer: Trainer::new(&paper_config(seed), &data, None)? })
    }

    /// Samples per training step ([`Trainer::batch_samples`]: fewer than [`BATCH`] only on a data set
    /// with fewer than `BATCH / 2` consecutive pairs).
    pub fn samples_per_step(&self) -> usize {
        self.trainer.batch_samples()
    }

    /// Floating-point operations of the matrix products per training sample (a multiply-add counts
    /// two): the value and `N` tangent streams forward through every layer and the heads, and
    /// backward the weight gradients of all of them and the input adjoints of all but the first
    /// layer (40 704 multiply-adds for the paper-sized network). The element-wise activation math and
    /// the per-sample mechanics are not counted: this is the roofline's numerator.
    pub fn product_flops_per_sample(&self) -> u64 {
        let lay = self.trainer.net().layout();
        let streams = 3u64; // value + ∂/∂q₁ + ∂/∂q₂
        let depth = lay.depth();
        let layer = |l: usize| (lay.widths[l] * lay.widths[l + 1]) as u64;
        let heads = (lay.last_width() * lay.heads) as u64;
        let trunk: u64 = (0..depth).map(layer).sum();
        let adjoints: u64 = (1..depth).map(layer).sum::<u64>() + heads;
        2 * streams * ((trunk + heads) * 2 + adjoints)
    }

    /// Run `steps` training steps serially; returns the last step's total loss.
    pub fn run(&mut self, steps: u64) -> f64 {
        self.run_with(steps, &mut Serial { shards: 1 })
    }

    /// Run `steps` training steps with an executor; returns the last step's total loss.
    pub fn run_with<E: Executor>(&mut self, steps: u64, exec: &mut E) -> f64 {
        self.trainer.run(steps, exec).last.total
    }
}

/// Single-state evaluations (what a controller calls at 500 Hz): `H`, `c`, `g`, `V`, `T`.
#[derive(Clone, Debug)]
pub struct EvalBench {
    model: DelanModel<2>,
    model64: super::Delan<f64, 2>,
    states: Vec<State<2>>,
}

impl EvalBench {
    /// An initialised paper-sized model and 256 states.
    pub fn new(seed: u64) -> Self {
        let t = TrainBench::new(seed);
        let mut rng = Rng::stream(seed, 12);
        let states = (0..256)
            .map(|_| {
                State::new(
                    [rng.uniform_range(-1.5, 1.5), rng.uniform_range(-3.1, 3.1)],
                    [rng.uniform_range(-5.0, 5.0), rng.uniform_range(-15.0, 15.0)],
                )
            })
            .collect();
        let model = t.trainer.model();
        Self { model64: model.cast(), model, states }
    }

    /// [`run`](Self::run) with the network evaluated in `f64` (for comparison: the controllers
    /// evaluate it in `f32`, the precision it is trained in, see [`DelanModel`]).
    pub fn run_f64(&self, m: usize) -> f64 {
        self.checksum(&self.model64, m)
    }

    /// Evaluate `m` states as the controllers do; returns a checksum (so the work cannot be
    /// optimised away).
    pub fn run(&self, m: usize) -> f64 {
        self.checksum(&self.model, m)
    }

    fn checksum<M: crate::model::LagrangianModel<2>>(&self, model: &M, m: usize) -> f64 {
        let mut acc = 0.0;
        for i in 0..m {
            let s = &self.states[i % self.states.len()];
            let st = StateTerms::evaluate(model, &s.q, &s.dq);
            acc += st.coriolis[0]
                + st.config.gravity[1]
                + st.kinetic_energy()
                + st.config.potential
                + st.config.mass[0][1];
        }
        acc
    }
}

/// One matrix product of a training step at its shape (`C (m × n) += A · B`, `A(i, p) = a[i·rsa +
/// p·csa]`, `B` row-major with `rsb = n`), for timing the products one at a time
/// (`lab-native bench --products`, `node tests/wasm-bench/delan.mjs --products`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProductShape {
    /// What the product is in the step.
    pub what: &'static str,
    /// Rows of `C`.
    pub m: usize,
    /// Columns of `C`.
    pub n: usize,
    /// Products summed per output.
    pub k: usize,
    /// Row stride of `A`.
    pub rsa: usize,
    /// Column stride of `A`.
    pub csa: usize,
    /// `C = A · Bᵀ` with `B` `n × k` row-major (`gemm_nt`, the heads' forward product) instead.
    pub nt: bool,
    /// Row stride of `C` (`C(i, j) = c[i·rsc + j·csc]`; at least `n` for `gemm`, which writes rows).
    pub rsc: usize,
    /// Column stride of `C` (`gemm_nt` only; `gemm`'s is 1).
    pub csc: usize,
    /// `C += A · B` (the weight gradients) rather than `C = A · B`.
    pub accumulate: bool,
}

/// The paper-sized network's products for `rows` rows of the three streams (one chunk of a shard has
/// `3 × (2·32 + 1) = 195`, the harnesses' default), with the strides and accumulation of the step
/// (`Delan::forward_batch`, `backward_batch`): the forward products of both layers and of the heads
/// (`gemm_nt`, written head by head), the heads' and second layer's weight gradients and input
/// adjoints, the first layer's weight gradient.
pub fn product_shapes(rows: usize) -> [ProductShape; 8] {
    // `C` row-major `m × n`.
    let s = |what, m, n, k, rsa, csa, accumulate| ProductShape {
        what,
        m,
        n,
        k,
        rsa,
        csa,
        nt: false,
        rsc: n,
        csc: 1,
        accumulate,
    };
    [
        s("forward layer 1 (k = 4)", rows, 64, 4, 4, 1, false),
        s("forward layer 2", rows, 64, 64, 64, 1, false),
        ProductShape {
            what: "forward heads (n = 4, gemm_nt)",
            m: rows,
            n: 4,
            k: 64,
            rsa: 64,
            csa: 1,
            nt: true,
            rsc: 1,
            csc: rows,
            accumulate: false,
        },
        s("backward head weights (m = 4)", 4, 64, rows, rows, 1, true),
        s("backward head input adjoint (k = 4)", rows, 64, 4, 1, rows, false),
        s("backward layer 2 weights", 64, 64, rows, 1, 64, true),
        s("backward layer 2 input adjoint", rows, 64, 64, 64, 1, false),
        s("backward layer 1 weights (m = 4)", 4, 64, rows, 1, 4, true),
    ]
}

/// Buffers for timing one [`ProductShape`] (`f32`).
#[derive(Clone, Debug)]
pub struct ProductBench {
    shape: ProductShape,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl ProductBench {
    /// Buffers of the shape's sizes (constant values: the timing does not depend on them).
    pub fn new(shape: ProductShape) -> Self {
        let ProductShape { m, n, k, rsa, csa, rsc, csc, .. } = shape;
        let a = alloc::vec![0.5f32; (m.max(1) - 1) * rsa + (k.max(1) - 1) * csa + 1];
        let b = alloc::vec![0.25f32; k * n];
        let c = alloc::vec![0.0f32; (m.max(1) - 1) * rsc + (n.max(1) - 1) * csc + 1];
        Self { shape, a, b, c }
    }

    /// The product timed.
    pub fn shape(&self) -> ProductShape {
        self.shape
    }

    /// Floating-point operations of one product (a multiply-add counts two).
    pub fn flops(&self) -> f64 {
        2.0 * (self.shape.m * self.shape.n * self.shape.k) as f64
    }

    /// Run the product `reps` times on `isa`; returns a checksum (so the work cannot be optimised
    /// away).
    pub fn run(&mut self, isa: super::kernels::Isa, reps: usize) -> f32 {
        let ProductShape { m, n, k, rsa, csa, nt, rsc, csc, accumulate, .. } = self.shape;
        for _ in 0..reps {
            if nt {
                super::kernels::gemm_nt(isa, m, n, k, &self.a, rsa, &self.b, k, &mut self.c, rsc, csc, accumulate);
            } else {
                super::kernels::gemm(isa, m, n, k, &self.a, rsa, csa, &self.b, n, &mut self.c, rsc, accumulate);
            }
        }
        self.c[0]
    }
}

/// Buffers for timing the paper-sized network's activation forward pass alone (`f32` softplus over
/// `rows × 64` values with the step's two tangent streams: `lab-native bench --products`,
/// `node tests/wasm-bench/delan.mjs --products`), the largest part of a step that is not a product.
#[derive(Clone, Debug)]
pub struct ActivationBench {
    rows: usize,
    pre: Vec<f32>,
    bias: Vec<f32>,
    u: Vec<f32>,
    h: Vec<f32>,
    d1: Vec<f32>,
    t: Vec<f32>,
}

impl ActivationBench {
    /// Width of the layers timed.
    pub const WIDTH: usize = 64;
    /// Tangent streams (the systems' two degrees of freedom).
    pub const TANGENTS: usize = 2;

    /// Buffers for `rows` rows: pre-activations spread over `[−6, 6]` (both branches of the
    /// softplus, deterministic), tangents in `[0, 1)`.
    pub fn new(rows: usize) -> Self {
        let n = rows * Self::WIDTH;
        // In `u64`: `i · 104 729` leaves a 32-bit `usize` (wasm) from ≈ 41 000 elements on.
        let spread = |i: usize, mul: u64, m: u64| (i as u64 * mul % m) as f32;
        let pre = (0..n).map(|i| spread(i, 7919, 1201) / 100.0 - 6.0).collect();
        let bias = (0..Self::WIDTH).map(|j| j as f32 / Self::WIDTH as f32 - 0.5).collect();
        let u = (0..Self::TANGENTS * n).map(|i| spread(i, 104_729, 997) / 997.0).collect();
        let (h, d1, t) = (alloc::vec![0.0; n], alloc::vec![0.0; n], alloc::vec![0.0; Self::TANGENTS * n]);
        Self { rows, pre, bias, u, h, d1, t }
    }

    /// Activations per pass (`rows × 64`; each with its two tangent products).
    pub fn elements(&self) -> usize {
        self.rows * Self::WIDTH
    }

    /// Run the pass `reps` times on `isa`; returns a checksum (so the work cannot be optimised away).
    pub fn run(&mut self, isa: super::kernels::Isa, reps: usize) -> f32 {
        let act = super::config::Activation::Softplus;
        for _ in 0..reps {
            super::kernels::act_forward(
                isa,
                act,
                self.rows,
                Self::WIDTH,
                &self.pre,
                &self.bias,
                &mut self.h,
                &mut self.d1,
                &mut [],
                &self.u,
                &mut self.t,
            );
        }
        self.h[0] + self.d1[1] + self.t[2]
    }
}
