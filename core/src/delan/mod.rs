//! Deep Lagrangian Networks for energy control (paper §3, DESIGN §5): the learning engine.
//!
//! A DeLaN model is "a Lagrangian model whose `H` and `V` come from a network": [`Delan`] implements
//! [`LagrangianModel`](crate::model::LagrangianModel), so controllers, evaluation and plots use it like
//! the analytic plant.
//!
//! | module | paper concept |
//! |---|---|
//! | [`config`] | architecture, loss weights, friction prior, clamp, optimiser, split — serde data |
//! | [`net`] | trunk + heads: `L` (softplus diagonal + offset, free lower part), `V`; `H = S(LLᵀ+εI)S`; `∂/∂q` propagated forward |
//! | [`friction`] | the learned friction prior (eq. 4) with softplus-positive coefficients |
//! | [`loss`] | forward/inverse model errors, energy conservation and coherence, per-joint normalisation |
//! | [`grad`] | the batched reverse pass through all of it (hand-derived adjoints) and the per-shard gradient |
//! | [`data`] | data statistics, normalisation, trajectory segments, train/test split |
//! | [`train`] | Adam/AMSGrad, mini-batches of consecutive pairs, the stepwise trainer, checkpoints |
//! | [`file`](mod@file) | the model file (JSON, versioned, `kind: "delan"`) |
//! | [`gate`] | the quality gate: the kinetic/potential energy ratio and held-out nMSE a controller needs |
//! | [`metrics`] | the paper's nMSE and force/energy decomposition errors for any model |
//! | [`kernels`] | GEMM and activation kernels: AVX-512, AVX2+FMA, SIMD128, scalar |
//! | [`bench`](mod@bench) | the paper-sized synthetic workload, for timing harnesses in every shell |
//!
//! ## Choices (documented here once)
//!
//! * **DoF**: a const generic `N` everywhere (`Delan<R, N>`), matching
//!   [`LagrangianModel<N>`](crate::model::LagrangianModel); the model file records `dof` and loading
//!   into the wrong `N` is an error.
//! * **Precision**: the network is generic over [`Real`] (`f32` / `f64`). Gradient checks run in `f64`;
//!   training usually runs in `f32`; the model file stores `f64` numbers and loads in either.
//! * **Derivatives w.r.t. `q`**: forward tangents, `J_l = σ'(a_l) ⊙ (W_l J_{l−1})`, carried as `N`
//!   extra row blocks of every batched product (value + `N` tangent streams).
//! * **Gradients w.r.t. the weights**: hand-derived adjoints over the batched matrix products (no tape):
//!   the backward pass needs `σ''` for the tangent streams (`ā = σ' ⊙ h̄ + σ'' ⊙ Σ_k u_k ⊙ t̄_k`). Every
//!   loss term is checked against central finite differences in `f64` (tests `delan_grad_*`).
//! * **Normalisation**: `H = S (L Lᵀ + ε I) S` with `S = diag(√(σ_τ,i / σ_q̈,i))` and
//!   `V = s_V (v(q) − v(q*)) + E*` with `s_V = max_i σ_τ,i`, so the network works in `O(1)` units for any
//!   plant; loss errors are divided per joint by the data's RMS torque `σ_τ,j`, RMS acceleration
//!   `σ_q̈,j`, RMS power `σ_P` and `σ_E = σ_P · δt` (see [`data::Normalisation`]).
//! * **No threads or clocks**: the trainer is stepwise; a shell that has threads computes the shards of
//!   a batch in parallel through [`train::Executor`].

pub mod bench;
pub mod config;
pub mod data;
pub mod file;
pub mod friction;
pub mod gate;
pub mod grad;
pub mod kernels;
pub(crate) mod lanewise;
pub mod loss;
pub mod metrics;
pub mod net;
pub mod real;
pub mod train;

pub use net::Delan;
pub use real::Real;

/// The DeLaN model the controllers use: the network (and `H`, `∂H/∂q`, `V`, `g` assembled from its
/// outputs) evaluated in `f32`, the precision it is trained in (and the JAX anchor's); what is built
/// on those (Coriolis terms, energies, the controllers) runs in `f64`. `Delan<f64, N>` stays for the
/// finite-difference and gradient checks.
pub type DelanModel<const N: usize> = Delan<f32, N>;

/// Something about a DeLaN configuration, data set, model file or checkpoint is wrong: the field
/// (`architecture.hidden[1]`, `weights.layers[0].bias`) and what.
pub type DelanError = crate::error::FieldError;
