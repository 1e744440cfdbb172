//! The DeLaN 4EC loss at one sample, forward and adjoint.
//!
//! With the model's `H`, `∂H/∂q_k`, `g = ∂V/∂q` and friction `τ_f` at a sample `(q, q̇, q̈, τ)`:
//!
//! * `Ḣ = Σ_k (∂H/∂q_k) q̇_k`, `c = Ḣ q̇ − ½ [q̇ᵀ (∂H/∂q_k) q̇]_k` (the same algebra as
//!   [`model::StateTerms`](crate::model::StateTerms), here in the network's precision and with its
//!   adjoint),
//! * inverse model `τ̂ = H q̈ + c + g − τ_f`, error `e_inv = τ̂ − τ` (the passive joint's `τ = 0`),
//! * forward model `q̈̂ = H⁻¹ (τ + τ_f − c − g)` (Cholesky), error `e_fwd = q̈̂ − q̈`,
//! * energy conservation `r_E = Ė − q̇ᵀ(τ + τ_f)` with `Ė = q̇ᵀ H q̈ + ½ q̇ᵀ Ḣ q̇ + q̇ᵀ g`,
//! * energy coherence for a consecutive pair `(t, t + δt)`: `r_T = T(t+δt) − T̃`, `r_V = V(t+δt) − Ṽ`
//!   with the bootstrapped targets `T̃ = T(t) + (q̇ᵀHq̈ + ½q̇ᵀḢq̇) δt`, `Ṽ = V(t) + q̇ᵀ g δt` held
//!   constant (no gradient through them).
//!
//! Each is normalised per joint (see [`data`](super::data)), squared, averaged over the batch and
//! weighted by [`LossWeights`].
//!
//! ## Adjoint
//!
//! Given `ē_inv`, `ē_fwd`, `r̄_E`, `r̄_T`, `r̄_V` (the loss's derivatives), with `r̄ = H⁻¹ ē_fwd` and
//! `c̄ = ē_inv − r̄`:
//! `H̄ = ē_inv q̈ᵀ − r̄ q̈̂ᵀ + r̄_E q̇ q̈ᵀ + ½ r̄_T q̇ q̇ᵀ`, `Ḡ_Ḣ = c̄ q̇ᵀ + ½ r̄_E q̇ q̇ᵀ`,
//! `H̄_k = q̇_k Ḡ_Ḣ − ½ c̄_k q̇ q̇ᵀ`, `ḡ = ē_inv − r̄ + r̄_E q̇`, `τ̄_f = −ē_inv + r̄ − r̄_E q̇`, `V̄ = r̄_V`.

use super::config::LossWeights;
use super::lanewise::{lanes, Lanewise};
use super::net::Structure;
use serde::{Deserialize, Serialize};

/// The loss terms of a batch or data set: each the unweighted mean of its normalised squared error,
/// and `total` the weighted sum (including weight decay).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LossTerms {
    /// Inverse-model term (mean over samples of `Σ_j (e_inv,j / σ_τ,j)²`).
    pub inverse: f64,
    /// Forward-model term (mean over samples of `Σ_j (e_fwd,j / σ_q̈,j)²`).
    pub forward: f64,
    /// Energy-conservation term (mean of `(r_E / σ_P)²`).
    pub energy_conservation: f64,
    /// Energy-coherence term (mean over pairs of `(r_T² + r_V²) / σ_E²`).
    pub energy_coherence: f64,
    /// `Σ θ²` over the network's weights and biases.
    pub weight_decay: f64,
    /// `Σ weight · term`.
    pub total: f64,
}

impl LossTerms {
    /// True if every term is a finite number (JSON cannot hold the others).
    pub fn is_finite(&self) -> bool {
        [self.inverse, self.forward, self.energy_conservation, self.energy_coherence, self.weight_decay, self.total]
            .iter()
            .all(|v| v.is_finite())
    }

    /// The terms from sums over samples, and the weighted total.
    pub fn from_sums(s: &LossSums, w: &LossWeights, l2: f64) -> Self {
        let ns = (s.samples as f64).max(1.0);
        let np = (s.pairs as f64).max(1.0);
        let mut t = LossTerms {
            inverse: s.inverse / ns,
            forward: s.forward / ns,
            energy_conservation: s.energy_conservation / ns,
            energy_coherence: if s.pairs > 0 { s.energy_coherence / np } else { 0.0 },
            weight_decay: l2,
            total: 0.0,
        };
        t.total = w.inverse * t.inverse
            + w.forward * t.forward
            + w.energy_conservation * t.energy_conservation
            + w.energy_coherence * t.energy_coherence
            + w.weight_decay * t.weight_decay;
        t
    }

    /// The per-term mean of several results weighted equally (e.g. over the steps of one `run`).
    pub fn mean(items: &[LossTerms]) -> Self {
        let n = items.len().max(1) as f64;
        let mut m = LossTerms::default();
        for t in items {
            m.inverse += t.inverse / n;
            m.forward += t.forward / n;
            m.energy_conservation += t.energy_conservation / n;
            m.energy_coherence += t.energy_coherence / n;
            m.weight_decay += t.weight_decay / n;
            m.total += t.total / n;
        }
        m
    }
}

/// Sums of the normalised squared errors over samples (and pairs), before averaging.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossSums {
    /// `Σ_samples Σ_j (e_inv,j / σ_τ,j)²`.
    pub inverse: f64,
    /// `Σ_samples Σ_j (e_fwd,j / σ_q̈,j)²`.
    pub forward: f64,
    /// `Σ_samples (r_E / σ_P)²`.
    pub energy_conservation: f64,
    /// `Σ_pairs (r_T² + r_V²) / σ_E²`.
    pub energy_coherence: f64,
    /// Number of samples.
    pub samples: u64,
    /// Number of pairs.
    pub pairs: u64,
}

impl LossSums {
    /// Add another shard's sums.
    pub fn add(&mut self, o: &LossSums) {
        self.inverse += o.inverse;
        self.forward += o.forward;
        self.energy_conservation += o.energy_conservation;
        self.energy_coherence += o.energy_coherence;
        self.samples += o.samples;
        self.pairs += o.pairs;
    }
}

/// The per-sample forward quantities the loss and its adjoint need.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Fwd<R: Copy, const N: usize> {
    /// Cholesky factor of `H`.
    pub chol: [[R; N]; N],
    /// Forward-model acceleration `q̈̂`.
    pub qdd_hat: [R; N],
    /// `τ̂ − τ`.
    pub e_inv: [R; N],
    /// `q̈̂ − q̈`.
    pub e_fwd: [R; N],
    /// `Ė − q̇ᵀ(τ + τ_f)`.
    pub r_e: R,
    /// `T = ½ q̇ᵀ H q̇`.
    pub kinetic: R,
    /// `q̇ᵀ H q̈ + ½ q̇ᵀ Ḣ q̇` (the kinetic power).
    pub kinetic_power: R,
    /// `q̇ᵀ g` (the potential power).
    pub potential_power: R,
}

/// Cholesky factor of a symmetric positive definite matrix (pivots floored at the smallest positive
/// normal number so that a numerically singular `H` gives large but finite results).
#[inline(always)]
pub(crate) fn cholesky<R: Lanewise, const N: usize>(a: &[[R; N]; N]) -> [[R; N]; N] {
    let tiny = R::lw_lit(1e-30);
    let mut l = [[R::lw_lit(0.0); N]; N];
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        let djj = d.lw_max(tiny).lw_sqrt();
        l[j][j] = djj;
        let inv = R::lw_lit(1.0) / djj;
        for i in (j + 1)..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s * inv;
        }
    }
    l
}

/// Solve `L Lᵀ x = b`.
#[inline(always)]
pub(crate) fn cholesky_solve<R: Lanewise, const N: usize>(l: &[[R; N]; N], b: &[R; N]) -> [R; N] {
    let mut y = *b;
    for i in 0..N {
        for k in 0..i {
            let t = l[i][k] * y[k];
            y[i] -= t;
        }
        y[i] /= l[i][i];
    }
    for i in (0..N).rev() {
        for k in (i + 1)..N {
            let t = l[k][i] * y[k];
            y[i] -= t;
        }
        y[i] /= l[i][i];
    }
    y
}

#[inline(always)]
fn dot<R: Lanewise, const N: usize>(a: &[R; N], b: &[R; N]) -> R {
    let mut s = R::lw_lit(0.0);
    for i in 0..N {
        s += a[i] * b[i];
    }
    s
}

#[inline(always)]
fn mat_vec<R: Lanewise, const N: usize>(m: &[[R; N]; N], v: &[R; N]) -> [R; N] {
    lanes!(|i| dot(&m[i], v))
}

/// The forward quantities at one sample.
#[inline(always)]
pub(crate) fn sample_forward<R: Lanewise, const N: usize>(
    st: &Structure<R, N>,
    tf: &[R; N],
    dq: &[R; N],
    ddq: &[R; N],
    tau: &[R; N],
) -> Fwd<R, N> {
    let half = R::lw_lit(0.5);
    let mut hdot = [[R::lw_lit(0.0); N]; N];
    for k in 0..N {
        for i in 0..N {
            for j in 0..N {
                hdot[i][j] += st.hk[k][i][j] * dq[k];
            }
        }
    }
    let hdot_dq = mat_vec(&hdot, dq);
    let c: [R; N] = lanes!(|k| hdot_dq[k] - half * dot(dq, &mat_vec(&st.hk[k], dq)));
    let h_ddq = mat_vec(&st.h, ddq);
    let e_inv: [R; N] = lanes!(|i| h_ddq[i] + c[i] + st.g[i] - tf[i] - tau[i]);
    let rhs: [R; N] = lanes!(|i| tau[i] + tf[i] - c[i] - st.g[i]);
    let chol = cholesky(&st.h);
    let qdd_hat = cholesky_solve(&chol, &rhs);
    let e_fwd: [R; N] = lanes!(|i| qdd_hat[i] - ddq[i]);
    let kinetic_power = dot(dq, &h_ddq) + half * dot(dq, &hdot_dq);
    let potential_power = dot(dq, &st.g);
    let work: [R; N] = lanes!(|i| tau[i] + tf[i]);
    let r_e = kinetic_power + potential_power - dot(dq, &work);
    let kinetic = half * dot(dq, &mat_vec(&st.h, dq));
    Fwd { chol, qdd_hat, e_inv, e_fwd, r_e, kinetic, kinetic_power, potential_power }
}

/// The adjoints of one sample's structure and friction force.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bar<R: Copy, const N: usize> {
    pub h: [[R; N]; N],
    pub hk: [[[R; N]; N]; N],
    pub g: [R; N],
    pub v: R,
    pub tf: [R; N],
}

/// The adjoint at one sample (see the module docs).
#[inline(always)]
pub(crate) fn sample_backward<R: Lanewise, const N: usize>(
    f: &Fwd<R, N>,
    dq: &[R; N],
    ddq: &[R; N],
    eb_inv: &[R; N],
    eb_fwd: &[R; N],
    rb_e: R,
    rb_t: R,
    rb_v: R,
) -> Bar<R, N> {
    let half = R::lw_lit(0.5);
    let rbar = cholesky_solve(&f.chol, eb_fwd);
    let cbar: [R; N] = lanes!(|i| eb_inv[i] - rbar[i]);
    let g: [R; N] = lanes!(|i| cbar[i] + rb_e * dq[i]);
    let tf: [R; N] = lanes!(|i| -g[i]);
    let z0 = R::lw_lit(0.0);
    let mut h = [[z0; N]; N];
    let mut hdot = [[z0; N]; N];
    for i in 0..N {
        for j in 0..N {
            h[i][j] = eb_inv[i] * ddq[j] - rbar[i] * f.qdd_hat[j] + rb_e * dq[i] * ddq[j] + half * rb_t * dq[i] * dq[j];
            hdot[i][j] = cbar[i] * dq[j] + half * rb_e * dq[i] * dq[j];
        }
    }
    let mut hk = [[[z0; N]; N]; N];
    for k in 0..N {
        for i in 0..N {
            for j in 0..N {
                hk[k][i][j] = dq[k] * hdot[i][j] - half * cbar[k] * dq[i] * dq[j];
            }
        }
    }
    Bar { h, hk, g, v: rb_v, tf }
}
