//! The learned friction prior of the paper (eq. 4), per joint:
//! `τ_f,i = −(τ_Cv,i + τ_Cs,i exp(−q̇_i² / ν_i)) sign(q̇_i) − d_i q̇_i`.
//!
//! The coefficients are trained as network weights and kept positive by a softplus: with raw
//! parameters `θ` (four blocks of `N`: Coulomb, Stribeck, Stribeck velocity, viscous),
//! `τ_Cv = σ_τ softplus(θ_Cv)`, `τ_Cs = σ_τ softplus(θ_Cs)`, `ν = σ_q̇² (softplus(θ_ν) + 10⁻⁶)`,
//! `d = σ_τ/σ_q̇ softplus(θ_d)` (per-joint data scales, [`Normalisation`]). A term switched off in
//! [`FrictionConfig`] is zero and gets no gradient.

use super::config::FrictionConfig;
use super::data::Normalisation;
use super::lanewise::Lanewise;
use super::Real;
use crate::model::serde_arrays;
use serde::{Deserialize, Serialize};

/// Floor on `ν` relative to `σ_q̇²` (keeps `exp(−q̇²/ν)` finite).
const NU_FLOOR: f64 = 1e-6;

/// Friction coefficients in physical units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Coefficients<const N: usize> {
    /// `τ_Cv` per joint (N·m or N).
    #[serde(with = "serde_arrays")]
    pub coulomb: [f64; N],
    /// `τ_Cs` per joint.
    #[serde(with = "serde_arrays")]
    pub stribeck: [f64; N],
    /// `ν` per joint ((rad/s)² or (m/s)²).
    #[serde(with = "serde_arrays")]
    pub stribeck_velocity_sq: [f64; N],
    /// `d` per joint (N·m·s/rad or N·s/m).
    #[serde(with = "serde_arrays")]
    pub viscous: [f64; N],
}

impl<const N: usize> Coefficients<N> {
    /// No friction.
    pub const fn zero() -> Self {
        Self { coulomb: [0.0; N], stribeck: [0.0; N], stribeck_velocity_sq: [1.0; N], viscous: [0.0; N] }
    }

    /// The friction force at velocity `q̇`.
    pub fn force(&self, dq: &[f64; N]) -> [f64; N] {
        core::array::from_fn(|i| {
            let v = dq[i];
            let e = if self.stribeck[i] != 0.0 { crate::math::exp(-v * v / self.stribeck_velocity_sq[i]) } else { 0.0 };
            -(self.coulomb[i] + self.stribeck[i] * e) * crate::math::sign(v) - self.viscous[i] * v
        })
    }
}

/// The coefficients of raw parameters `raw` (`4·N` values).
pub fn coefficients<R: Real, const N: usize>(
    raw: &[R],
    cfg: &FrictionConfig,
    norm: &Normalisation<N>,
) -> Coefficients<N> {
    let sp = |x: R| crate::math::softplus(x.to_f64());
    let mut c =
        Coefficients { coulomb: [0.0; N], stribeck: [0.0; N], stribeck_velocity_sq: [1.0; N], viscous: [0.0; N] };
    for i in 0..N {
        let (ts, vs) = (norm.torque_scale[i], norm.velocity_scale[i]);
        if cfg.coulomb {
            c.coulomb[i] = ts * sp(raw[i]);
        }
        if cfg.stribeck {
            c.stribeck[i] = ts * sp(raw[N + i]);
        }
        c.stribeck_velocity_sq[i] = vs * vs * (sp(raw[2 * N + i]) + NU_FLOOR);
        if cfg.viscous {
            c.viscous[i] = ts / vs * sp(raw[3 * N + i]);
        }
    }
    c
}

/// The coefficients of one set of raw parameters, prepared for many samples in precision `R`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Prepared<R: Real, const N: usize> {
    cv: [R; N],
    cs: [R; N],
    inv_nu: [R; N],
    d: [R; N],
    /// `∂coefficient/∂θ` for the four blocks.
    dcv: [R; N],
    dcs: [R; N],
    dnu: [R; N],
    dd: [R; N],
    stribeck: bool,
}

impl<R: Real, const N: usize> Prepared<R, N> {
    pub(crate) fn new(raw: &[R], cfg: &FrictionConfig, sc: &Scales<R, N>) -> Self {
        let z = [R::ZERO; N];
        let mut p = Prepared { cv: z, cs: z, inv_nu: z, d: z, dcv: z, dcs: z, dnu: z, dd: z, stribeck: cfg.stribeck };
        for i in 0..N {
            let (th_c, th_s, th_n, th_d) = (raw[i], raw[N + i], raw[2 * N + i], raw[3 * N + i]);
            if cfg.coulomb {
                p.cv[i] = sc.torque[i] * th_c.softplus();
                p.dcv[i] = sc.torque[i] * th_c.sigmoid();
            }
            if cfg.stribeck {
                p.cs[i] = sc.torque[i] * th_s.softplus();
                p.dcs[i] = sc.torque[i] * th_s.sigmoid();
                p.inv_nu[i] = R::ONE / (sc.velocity_sq[i] * (th_n.softplus() + R::from_f64(NU_FLOOR)));
                p.dnu[i] = sc.velocity_sq[i] * th_n.sigmoid();
            }
            if cfg.viscous {
                p.d[i] = sc.viscous[i] * th_d.softplus();
                p.dd[i] = sc.viscous[i] * th_d.sigmoid();
            }
        }
        p
    }

    /// The friction force at `q̇`, and the Stribeck factors `exp(−q̇²/ν)` the gradient reuses (one
    /// sample or a pack of them).
    #[inline(always)]
    pub(crate) fn force<T: Lanewise<Elem = R>>(&self, dq: &[T; N]) -> ([T; N], [T; N]) {
        let z0 = T::lw_lit(0.0);
        let mut tf = [z0; N];
        let mut e = [z0; N];
        for i in 0..N {
            let v = dq[i];
            let sgn = sign(v);
            if self.stribeck {
                e[i] = (-(v * v) * T::lw_splat(self.inv_nu[i])).lw_exp_nonpos();
            }
            tf[i] = -(T::lw_splat(self.cv[i]) + T::lw_splat(self.cs[i]) * e[i]) * sgn - T::lw_splat(self.d[i]) * v;
        }
        (tf, e)
    }

    /// `τ̄_f,i ∂τ_f,i/∂θ` of one sample (or pack) per raw parameter (blocks: Coulomb, Stribeck,
    /// Stribeck velocity, viscous): the gradient takes minus their sum over samples.
    #[inline(always)]
    pub(crate) fn grad_terms<T: Lanewise<Elem = R>>(&self, dq: &[T; N], e: &[T; N], tbar: &[T; N]) -> [[T; N]; 4] {
        let mut g = [[T::lw_lit(0.0); N]; 4];
        for i in 0..N {
            let (v, tb) = (dq[i], tbar[i]);
            let sgn = sign(v);
            g[0][i] = tb * sgn * T::lw_splat(self.dcv[i]);
            g[1][i] = tb * e[i] * sgn * T::lw_splat(self.dcs[i]);
            // ∂e/∂ν = e q̇² / ν²
            let inv_nu = T::lw_splat(self.inv_nu[i]);
            let de_dnu = e[i] * v * v * inv_nu * inv_nu;
            g[2][i] = tb * T::lw_splat(self.cs[i]) * sgn * de_dnu * T::lw_splat(self.dnu[i]);
            g[3][i] = tb * v * T::lw_splat(self.dd[i]);
        }
        g
    }
}

#[inline(always)]
fn sign<T: Lanewise>(v: T) -> T {
    let z0 = T::lw_lit(0.0);
    T::lw_select(v.lw_gt(z0), T::lw_lit(1.0), T::lw_select(v.lw_lt(z0), T::lw_lit(-1.0), z0))
}

/// The coefficient scales in precision `R`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Scales<R: Real, const N: usize> {
    pub torque: [R; N],
    pub velocity_sq: [R; N],
    pub viscous: [R; N],
}

impl<R: Real, const N: usize> Scales<R, N> {
    pub(crate) fn new(norm: &Normalisation<N>) -> Self {
        Self {
            torque: norm.torque_scale.map(R::from_f64),
            velocity_sq: norm.velocity_scale.map(|v| R::from_f64(v * v)),
            viscous: core::array::from_fn(|i| R::from_f64(norm.torque_scale[i] / norm.velocity_scale[i])),
        }
    }
}
