//! The quality gate: is a learned model good enough for the energy controller?
//!
//! The swing-up drives the pendulum to the model's `E*` orbit, `E_p(q, q̇) = E*`. That orbit is right
//! only if the model's **ratio of kinetic to potential energy** is right: with a learned kinetic
//! energy `a·T` and potential `b·V` (about the hanging rest), the learned orbit passes through the
//! bottom `a/b` times too fast or slow in energy, and the controller pumps to the wrong level. On the
//! Cartpole a ratio off by about a percent already fails most swing-ups (`docs/reproduction.md`). A
//! small nMSE does not show this: the ratio is one direction among thousands of parameters.
//!
//! The gate measures the ratio **from held-out data**, without any true model: on the passive joint
//! (no motor, `τ_p = 0`) the Euler–Lagrange equation reads `k + g − τ_f = 0` with the kinetic part
//! `k = (H q̈ + c)_p` and the potential part `g = (∂V/∂q)_p`. A model whose kinetic energy is `a/b` too
//! large relative to its potential fits the data best with its kinetic part scaled by `s = b/a`:
//!
//! ```text
//! s = argmin_s Σ_i (s k_i + g_i − τ_f,i)²  =  −Σ k_i (g_i − τ_f,i) / Σ k_i²,     ratio = 1/s.
//! ```
//!
//! `ratio − 1` is the energy-scale error the orbit inherits (the learned `E*` orbit's error at the
//! bottom of the swing). The gate also reports the held-out nMSE of the forward and inverse models,
//! and accepts a model only when the ratio is within [`GateThresholds::max_ratio_error`] and the
//! forward model explains the held-out accelerations of the pendulum (`nMSE ≤ max_forward_nmse`) and
//! of the arm or cart (`≤ max_active_forward_nmse`): a right ratio with a wrong shape of `H(q)` or
//! `V(q)` still misses the orbit (measured: a Cartpole model with the ratio within 0.4 % but the cart's
//! forward nMSE at 0.59 had its true `E*` orbit 9 % off and swung up 0/30).

use super::metrics;
use crate::dataset::{Dataset, Sample};
use crate::model::{LagrangianModel, StateTerms};
use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// Index of the passive (pendulum) joint in the lab's 2-DoF systems.
pub const PASSIVE_JOINT: usize = 1;

/// What the gate requires of a model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateThresholds {
    /// Largest accepted `|ratio − 1|` of the kinetic/potential energy ratio (a fraction).
    pub max_ratio_error: f64,
    /// Largest accepted held-out forward-model nMSE of the passive joint (the pendulum).
    pub max_forward_nmse: f64,
    /// Largest accepted held-out forward-model nMSE of the active joint (arm or cart). Loose by
    /// design: on prepared exploration data the plant's own analytic model scores 0.08 (Furuta,
    /// ideal) to 0.17 (realistic: stiction, quantisation) here, since the matched low-pass and the
    /// unmodelled stiction are in the data; a learned model fits them and scores lower.
    pub max_active_forward_nmse: f64,
}

impl Default for GateThresholds {
    fn default() -> Self {
        Self { max_ratio_error: 0.005, max_forward_nmse: 0.02, max_active_forward_nmse: 0.25 }
    }
}

/// The gate's verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Good enough for the swing-up.
    Ready,
    /// The energy ratio is off: the swing-up would pump to the wrong orbit.
    EnergyScaleOff,
    /// The forward model does not explain the held-out data.
    PoorFit,
    /// Too few usable held-out samples to judge (the pendulum hardly moved, or no data).
    NotEnoughData,
}

/// What the gate measured and what it says.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GateReport {
    /// Held-out samples used.
    pub samples: usize,
    /// The model's kinetic/potential energy ratio relative to the data (`1/s`, module docs); 1 is
    /// right.
    pub energy_ratio: f64,
    /// Held-out nMSE of the forward model per joint.
    pub forward_nmse: Vec<f64>,
    /// Held-out nMSE of the inverse model per joint (the passive joint's is `MSE/δ²`).
    pub inverse_nmse: Vec<f64>,
    /// The verdict.
    pub verdict: Verdict,
    /// The verdict as a sentence for the user, with what to do.
    pub message: String,
}

impl GateReport {
    /// True when the model may be installed for the swing-up.
    pub fn is_ready(&self) -> bool {
        self.verdict == Verdict::Ready
    }

    /// `ratio − 1` as a signed fraction.
    pub fn ratio_error(&self) -> f64 {
        self.energy_ratio - 1.0
    }
}

/// The energy ratio `1/s` of `model` on `samples` (module docs), and how many samples entered.
/// `None` when the kinetic part is (numerically) zero on every sample.
pub fn energy_ratio<M: LagrangianModel<2> + ?Sized>(model: &M, samples: &[Sample<2>]) -> Option<(f64, usize)> {
    let p = PASSIVE_JOINT;
    let (mut kk, mut kg, mut n) = (0.0, 0.0, 0usize);
    for s in samples {
        let st = StateTerms::evaluate(model, &s.q, &s.dq);
        let d = st.decompose(&s.ddq);
        let k = d.inertial[p] + d.coriolis[p];
        let g = d.gravity[p] - d.friction[p] - s.tau[p];
        if k.is_finite() && g.is_finite() {
            kk += k * k;
            kg += k * g;
            n += 1;
        }
    }
    if n == 0 || !(kk > 0.0) {
        return None;
    }
    let s = -kg / kk;
    (s.is_finite() && s > 0.0).then(|| (1.0 / s, n))
}

/// Fewest held-out samples the gate judges on (0.5 s at 500 Hz).
pub const MIN_SAMPLES: usize = 250;

/// Judge `model` on held-out `samples` (never the ones it was trained on).
pub fn assess<M: LagrangianModel<2> + ?Sized>(
    model: &M,
    samples: &[Sample<2>],
    thresholds: &GateThresholds,
) -> GateReport {
    let data = Dataset { samples: samples.to_vec(), extras: Vec::new(), comments: Vec::new() };
    let eval = metrics::evaluate(model, &data, 1e-3);
    let ratio = energy_ratio(model, samples);
    let forward_nmse = eval.forward.nmse.clone();
    let inverse_nmse = eval.inverse.nmse.clone();
    let (energy_ratio, used) = ratio.unwrap_or((f64::NAN, 0));
    let fwd = forward_nmse.get(PASSIVE_JOINT).copied().unwrap_or(f64::NAN);
    let active_fwd = forward_nmse.get(1 - PASSIVE_JOINT).copied().unwrap_or(f64::NAN);
    let pct = 100.0 * (energy_ratio - 1.0);
    let (verdict, message) = if samples.len() < MIN_SAMPLES || used < MIN_SAMPLES {
        (
            Verdict::NotEnoughData,
            format!(
                "not enough held-out data to judge the model ({} samples, {} needed): record longer",
                samples.len(),
                MIN_SAMPLES
            ),
        )
    } else if !(fwd.is_finite() && fwd <= thresholds.max_forward_nmse) {
        (
            Verdict::PoorFit,
            format!(
                "the model does not predict the pendulum: held-out forward nMSE {fwd:.3} (needs ≤ {}): train longer / record more",
                thresholds.max_forward_nmse
            ),
        )
    } else if !(active_fwd.is_finite() && active_fwd <= thresholds.max_active_forward_nmse) {
        (
            Verdict::PoorFit,
            format!(
                "the model does not predict the {}: held-out forward nMSE {active_fwd:.3} (needs ≤ {}): train longer / record more",
                "arm or cart",
                thresholds.max_active_forward_nmse
            ),
        )
    } else if !(energy_ratio - 1.0).abs().le(&thresholds.max_ratio_error) {
        (
            Verdict::EnergyScaleOff,
            format!(
                "energy scale off by {pct:+.1} % (kinetic/potential; needs within ±{:.1} %): train longer / record more",
                100.0 * thresholds.max_ratio_error
            ),
        )
    } else {
        (
            Verdict::Ready,
            format!(
                "ready for swing-up: energy scale {pct:+.2} %, held-out forward nMSE {fwd:.4} (pendulum), \
                 {active_fwd:.3} (arm or cart)"
            ),
        )
    };
    GateReport { samples: samples.len(), energy_ratio, forward_nmse, inverse_nmse, verdict, message }
}
