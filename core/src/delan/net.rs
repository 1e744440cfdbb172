//! The DeLaN network: input features, the shared trunk, the heads for `L` and `V`, forward tangents
//! `∂/∂q`, the assembly of `H`, `∂H/∂q_k`, `V`, `∂V/∂q` — and its [`LagrangianModel`] implementation.
//!
//! ## Shapes and parameter layout
//!
//! Inputs `φ(q)` (`d0` values: `[cos q_j, sin q_j]` for revolute joints, `(q_j − μ_j)/σ_j` for
//! prismatic ones) feed hidden layers `a_l = h_{l−1} W_l + b_l`, `h_l = σ(a_l)`; the heads read the last
//! hidden layer: `z = W_head h + b_head` with `m = N + N(N−1)/2 + 1` outputs — the diagonal of `L`
//! (`L_ii = softplus(z_i) + offset`), its strictly lower part (row-major: `(1,0), (2,0), (2,1), …`) and
//! `v`. With `S = diag(mass_scale)`: `H = S (L Lᵀ + ε I) S`, `V = s_V (v(q) − v(q*)) + E*`.
//!
//! The flat parameter vector holds, in order: for each hidden layer its weight `[in][out]` (row-major,
//! "`x · W`") and bias `[out]`; the head weight `[m][last]` and bias `[m]`; then the `4·N` raw friction
//! parameters (see [`friction`]). L2 decay covers everything before the friction.
//!
//! ## Tangents
//!
//! For each `k`, `t_{0,k} = ∂φ/∂q_k`, `u_{l,k} = t_{l−1,k} W_l`, `t_{l,k} = σ'(a_l) ⊙ u_{l,k}` and
//! `∂z/∂q_k = W_head t_k`. A batch of `rows` configurations is `N + 1` row blocks (value, then each
//! tangent stream), so one matrix product per layer serves all streams.

use super::config::{Architecture, EnergyClamp, FrictionConfig, InitConfig, InitScheme, JointFeature};
use super::data::{feature_kinds, Normalisation};
use super::kernels::{self, act, Isa};
use super::lanewise::Lanewise;
use super::{friction, DelanError, Real};
use crate::linalg::Vector;
use crate::model::{ConfigTerms, LagrangianModel};
use crate::rng::Rng;
use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

/// Offsets of the tensors in the flat parameter vector.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layout {
    /// `[d0, hidden…]`.
    pub widths: Vec<usize>,
    /// Number of head outputs `m = N + N(N−1)/2 + 1`.
    pub heads: usize,
    /// Offset of each hidden layer's weight.
    pub weight: Vec<usize>,
    /// Offset of each hidden layer's bias.
    pub bias: Vec<usize>,
    /// Offset of the head weight.
    pub head_weight: usize,
    /// Offset of the head bias.
    pub head_bias: usize,
    /// Offset of the raw friction parameters (also the number of network parameters).
    pub friction: usize,
    /// Total number of parameters.
    pub len: usize,
}

/// Most hidden layers a network may have.
pub const MAX_DEPTH: usize = 16;
/// Widest hidden layer.
pub const MAX_WIDTH: usize = 4096;
/// Most parameters a network may have (2 M: 16 MB per `f64` copy; the paper's network has ≈ 9 k).
pub const MAX_PARAMETERS: usize = 2_000_000;

impl Layout {
    /// The layout of a network with `d0` inputs, `hidden` widths and `n` DoF, or why it is refused:
    /// depth, widths and the parameter count are bounded ([`MAX_DEPTH`], [`MAX_WIDTH`],
    /// [`MAX_PARAMETERS`]) with checked arithmetic, before anything is allocated (on every target:
    /// wasm32's `usize` is 32 bits).
    pub fn checked(d0: usize, hidden: &[usize], n: usize) -> Result<Self, DelanError> {
        if hidden.is_empty() {
            return Err(DelanError::new("architecture.hidden", "needs at least one hidden layer"));
        }
        if hidden.len() > MAX_DEPTH {
            return Err(DelanError::new(
                "architecture.hidden",
                format!("at most {MAX_DEPTH} hidden layers, found {}", hidden.len()),
            ));
        }
        for (l, w) in hidden.iter().enumerate() {
            if *w == 0 || *w > MAX_WIDTH {
                return Err(DelanError::new(
                    format!("architecture.hidden[{l}]"),
                    format!("width must be 1..={MAX_WIDTH}, found {w}"),
                ));
            }
        }
        let too_many = || {
            DelanError::new(
                "architecture.hidden",
                format!("the network would have more than {MAX_PARAMETERS} parameters (hidden {hidden:?})"),
            )
        };
        let heads = n
            .checked_mul(n.saturating_sub(1))
            .map(|x| x / 2)
            .and_then(|x| x.checked_add(n + 1))
            .ok_or_else(too_many)?;
        let mut widths = Vec::with_capacity(hidden.len() + 1);
        widths.push(d0);
        widths.extend_from_slice(hidden);
        let add = |off: usize, a: usize, b: usize| {
            a.checked_mul(b).and_then(|x| x.checked_add(off)).filter(|x| *x <= MAX_PARAMETERS)
        };
        let mut off = 0usize;
        let (mut weight, mut bias) = (Vec::with_capacity(hidden.len()), Vec::with_capacity(hidden.len()));
        for l in 0..hidden.len() {
            weight.push(off);
            off = add(off, widths[l], widths[l + 1]).ok_or_else(too_many)?;
            bias.push(off);
            off = add(off, widths[l + 1], 1).ok_or_else(too_many)?;
        }
        let last = *widths.last().unwrap_or(&d0);
        let head_weight = off;
        off = add(off, heads, last).ok_or_else(too_many)?;
        let head_bias = off;
        off = add(off, heads, 1).ok_or_else(too_many)?;
        let friction = off;
        off = add(off, 4, n).ok_or_else(too_many)?;
        Ok(Self { widths, heads, weight, bias, head_weight, head_bias, friction, len: off })
    }

    /// Number of hidden layers.
    pub fn depth(&self) -> usize {
        self.widths.len() - 1
    }

    /// Width of the last hidden layer.
    pub fn last_width(&self) -> usize {
        *self.widths.last().unwrap_or(&0)
    }
}

/// Per-model constants of the head assembly, in the network's precision.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Consts<R: Real, const N: usize> {
    pub s: [R; N],
    pub eps: R,
    pub offset: R,
    pub s_v: R,
    /// `v(q*)`, refreshed whenever the parameters change.
    pub v_star: R,
    pub e_star: R,
}

/// `L`, `H`, `V` and their derivatives at one configuration, with what the backward pass needs.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Structure<R: Copy, const N: usize> {
    pub l: [[R; N]; N],
    /// `lk[k] = ∂L/∂q_k`.
    pub lk: [[[R; N]; N]; N],
    pub h: [[R; N]; N],
    /// `hk[k] = ∂H/∂q_k`.
    pub hk: [[[R; N]; N]; N],
    /// `softplus'(z_d)` per diagonal entry.
    pub sig: [R; N],
    /// `softplus''(z_d)` per diagonal entry.
    pub sig2: [R; N],
    pub v: R,
    pub g: [R; N],
}

/// Index of the strictly-lower entry `(i, j)`, `i > j`, among the head outputs.
#[inline(always)]
pub(crate) const fn off_index<const N: usize>(i: usize, j: usize) -> usize {
    N + i * (i - 1) / 2 + j
}

/// Assemble `L`, `H`, `V` and derivatives from the head outputs; `z(s, j)` is output `j` of stream
/// `s` (0 = value, `k + 1` = `∂/∂q_k`).
#[inline(always)]
pub(crate) fn assemble<T: Lanewise, const N: usize>(
    c: &Consts<T::Elem, N>,
    z: impl Fn(usize, usize) -> T,
) -> Structure<T, N> {
    let z0 = T::lw_lit(0.0);
    let zero = [[z0; N]; N];
    let mut st =
        Structure { l: zero, lk: [zero; N], h: zero, hk: [zero; N], sig: [z0; N], sig2: [z0; N], v: z0, g: [z0; N] };
    for i in 0..N {
        let (sp, s1, s2) = act::softplus3(z(0, i));
        st.l[i][i] = sp + T::lw_splat(c.offset);
        st.sig[i] = s1;
        st.sig2[i] = s2;
        for k in 0..N {
            st.lk[k][i][i] = s1 * z(k + 1, i);
        }
        for j in 0..i {
            let idx = off_index::<N>(i, j);
            st.l[i][j] = z(0, idx);
            for k in 0..N {
                st.lk[k][i][j] = z(k + 1, idx);
            }
        }
    }
    for i in 0..N {
        for j in 0..=i {
            let mut m = T::lw_splat(if i == j { c.eps } else { T::Elem::ZERO });
            for p in 0..=j {
                m += st.l[i][p] * st.l[j][p];
            }
            let sij = T::lw_splat(c.s[i] * c.s[j]);
            let h = sij * m;
            st.h[i][j] = h;
            st.h[j][i] = h;
            for k in 0..N {
                let mut mk = z0;
                for p in 0..=i {
                    mk += st.lk[k][i][p] * st.l[j][p] + st.l[i][p] * st.lk[k][j][p];
                }
                let hk = sij * mk;
                st.hk[k][i][j] = hk;
                st.hk[k][j][i] = hk;
            }
        }
    }
    let mv = N + N * (N - 1) / 2;
    let s_v = T::lw_splat(c.s_v);
    st.v = s_v * (z(0, mv) - T::lw_splat(c.v_star)) + T::lw_splat(c.e_star);
    for k in 0..N {
        st.g[k] = s_v * z(k + 1, mv);
    }
    st
}

/// The adjoint of [`assemble`]: from `H̄`, `H̄_k`, `ḡ`, `V̄` to the head outputs' adjoints, written by
/// `zbar(s, j, value)` (each output once).
#[inline(always)]
pub(crate) fn assemble_backward<T: Lanewise, const N: usize>(
    c: &Consts<T::Elem, N>,
    st: &Structure<T, N>,
    z: impl Fn(usize, usize) -> T,
    hbar: &[[T; N]; N],
    hkbar: &[[[T; N]; N]; N],
    gbar: &[T; N],
    vbar: T,
    mut zbar: impl FnMut(usize, usize, T),
) {
    // With M = L Lᵀ + εI, H = S M S: M̄ = S H̄ S; L̄ = (M̄ + M̄ᵀ) L + Σ_k (M̄_k + M̄_kᵀ) L_k; L̄_k = (M̄_k + M̄_kᵀ) L.
    let z0 = T::lw_lit(0.0);
    let mut a = [[z0; N]; N];
    let mut ak = [[[z0; N]; N]; N];
    for i in 0..N {
        for j in 0..N {
            let ss = T::lw_splat(c.s[i] * c.s[j]);
            a[i][j] = ss * (hbar[i][j] + hbar[j][i]);
            for k in 0..N {
                ak[k][i][j] = ss * (hkbar[k][i][j] + hkbar[k][j][i]);
            }
        }
    }
    for i in 0..N {
        for p in 0..=i {
            let mut lbar = z0;
            for j in p..N {
                lbar += a[i][j] * st.l[j][p];
            }
            let mut lkbar = [z0; N];
            for k in 0..N {
                let mut s = z0;
                for j in p..N {
                    lbar += ak[k][i][j] * st.lk[k][j][p];
                    s += ak[k][i][j] * st.l[j][p];
                }
                lkbar[k] = s;
            }
            if p == i {
                let mut zb = lbar * st.sig[i];
                for k in 0..N {
                    zb += lkbar[k] * st.sig2[i] * z(k + 1, i);
                    zbar(k + 1, i, lkbar[k] * st.sig[i]);
                }
                zbar(0, i, zb);
            } else {
                let idx = off_index::<N>(i, p);
                zbar(0, idx, lbar);
                for k in 0..N {
                    zbar(k + 1, idx, lkbar[k]);
                }
            }
        }
    }
    let mv = N + N * (N - 1) / 2;
    let s_v = T::lw_splat(c.s_v);
    zbar(0, mv, s_v * vbar);
    for k in 0..N {
        zbar(k + 1, mv, s_v * gbar[k]);
    }
}

/// A Deep Lagrangian Network with its friction prior and normalisation, in precision `R`, for `N`
/// degrees of freedom.
#[derive(Clone, Debug)]
pub struct Delan<R: Real, const N: usize> {
    pub(crate) arch: Architecture,
    pub(crate) kinds: [JointFeature; N],
    pub(crate) norm: Normalisation<N>,
    pub(crate) clamp_q: [f64; N],
    pub(crate) clamp_e: f64,
    pub(crate) friction_cfg: FrictionConfig,
    pub(crate) layout: Layout,
    pub(crate) params: Vec<R>,
    /// Hidden weights `l ≥ 1` as `[out][in]` (for the input-adjoint product); index 0 unused.
    pub(crate) transposed: Vec<Vec<R>>,
    pub(crate) consts: Consts<R, N>,
    /// The friction coefficients, refreshed with the parameters.
    pub(crate) friction_coef: friction::Coefficients<N>,
}

impl<R: Real, const N: usize> Delan<R, N> {
    /// A freshly initialised network (weights from `init` with a generator seeded by `seed`).
    pub fn new(
        arch: &Architecture,
        clamp: &EnergyClamp,
        friction_cfg: &FrictionConfig,
        norm: &Normalisation<N>,
        init: &InitConfig,
        seed: u64,
    ) -> Result<Self, DelanError> {
        let mut net = Self::from_parts(arch, clamp, friction_cfg, norm, None)?;
        let mut rng = Rng::stream(seed, super::train::STREAM_INIT);
        let lay = net.layout.clone();
        let draw = |rng: &mut Rng, fan_in: usize, fan_out: usize, gain: f64| -> f64 {
            match init.scheme {
                InitScheme::XavierNormal => gain * crate::math::sqrt(2.0 / (fan_in + fan_out) as f64) * rng.normal(),
                InitScheme::XavierUniform => {
                    gain * crate::math::sqrt(6.0 / (fan_in + fan_out) as f64) * rng.uniform_range(-1.0, 1.0)
                }
                InitScheme::HeNormal => gain * crate::math::sqrt(2.0 / fan_in as f64) * rng.normal(),
            }
        };
        for l in 0..lay.depth() {
            let (i, o) = (lay.widths[l], lay.widths[l + 1]);
            for e in 0..i * o {
                net.params[lay.weight[l] + e] = R::from_f64(draw(&mut rng, i, o, init.gain));
            }
            for e in 0..o {
                net.params[lay.bias[l] + e] = R::from_f64(init.bias);
            }
        }
        let last = lay.last_width();
        for e in 0..lay.heads * last {
            net.params[lay.head_weight + e] = R::from_f64(draw(&mut rng, last, lay.heads, init.head_gain));
        }
        // Diagonal biases so that L starts near the identity (H near S²); the rest start at zero.
        let diag_bias = inverse_softplus((1.0 - arch.diag_offset).max(1e-3));
        for i in 0..N {
            net.params[lay.head_bias + i] = R::from_f64(diag_bias);
        }
        let f0 = inverse_softplus(friction_cfg.init_fraction.max(1e-12));
        for e in 0..4 * N {
            net.params[lay.friction + e] = R::from_f64(f0);
        }
        net.refresh();
        Ok(net)
    }

    /// The parameter layout an architecture gives for `N` DoF, or why it is refused (nothing is
    /// allocated beyond the layout's offsets).
    pub fn layout_of(arch: &Architecture) -> Result<Layout, DelanError> {
        let kinds = feature_kinds::<N>(&arch.features)?;
        Layout::checked(kinds.iter().map(|k| k.width()).sum(), &arch.hidden, N)
    }

    /// A network from its parts; `params` `None` = all zeros. Validates every part.
    pub fn from_parts(
        arch: &Architecture,
        clamp: &EnergyClamp,
        friction_cfg: &FrictionConfig,
        norm: &Normalisation<N>,
        params: Option<Vec<R>>,
    ) -> Result<Self, DelanError> {
        if N == 0 {
            return Err(DelanError::new("dof", "a model needs at least one degree of freedom"));
        }
        let kinds = feature_kinds::<N>(&arch.features)?;
        let layout = Self::layout_of(arch)?;
        if !(arch.diag_offset.is_finite() && arch.diag_offset >= 0.0) {
            return Err(DelanError::new("architecture.diag_offset", "must be a finite number ≥ 0"));
        }
        if !(arch.epsilon.is_finite() && arch.epsilon > 0.0) {
            return Err(DelanError::new("architecture.epsilon", "must be a finite number > 0"));
        }
        if !(friction_cfg.init_fraction.is_finite() && friction_cfg.init_fraction > 0.0) {
            return Err(DelanError::new("friction.init_fraction", "must be a finite number > 0"));
        }
        norm.validate()?;
        let clamp_q: [f64; N] = if clamp.q.is_empty() {
            [0.0; N]
        } else if clamp.q.len() == N {
            core::array::from_fn(|j| clamp.q[j])
        } else {
            return Err(DelanError::new(
                "energy_clamp.q",
                format!("expected {N} values (one per joint), found {}", clamp.q.len()),
            ));
        };
        if !clamp_q.iter().all(|v| v.is_finite()) || !clamp.energy_j.is_finite() {
            return Err(DelanError::new("energy_clamp", "values must be finite"));
        }
        let params = match params {
            None => vec![R::ZERO; layout.len],
            Some(p) if p.len() == layout.len => p,
            Some(p) => {
                return Err(DelanError::new(
                    "weights",
                    format!("expected {} parameters for this architecture, found {}", layout.len, p.len()),
                ))
            }
        };
        if let Some(i) = params.iter().position(|v| !v.is_finite()) {
            return Err(DelanError::new("weights", format!("parameter {i} is not finite")));
        }
        let mut arch = arch.clone();
        arch.features = kinds.to_vec();
        let consts = Consts {
            s: norm.mass_scale.map(R::from_f64),
            eps: R::from_f64(arch.epsilon),
            offset: R::from_f64(arch.diag_offset),
            s_v: R::from_f64(norm.potential_scale),
            v_star: R::ZERO,
            e_star: R::from_f64(clamp.energy_j),
        };
        let mut net = Self {
            arch,
            kinds,
            norm: *norm,
            clamp_q,
            clamp_e: clamp.energy_j,
            friction_cfg: friction_cfg.clone(),
            layout,
            params,
            transposed: Vec::new(),
            consts,
            friction_coef: friction::Coefficients::zero(),
        };
        net.refresh();
        Ok(net)
    }

    /// The same network in another precision.
    pub fn cast<S: Real>(&self) -> Delan<S, N> {
        let params = self.params.iter().map(|v| S::from_f64(v.to_f64())).collect();
        let clamp = self.energy_clamp();
        let mut out = Delan::<S, N>::from_parts(&self.arch, &clamp, &self.friction_cfg, &self.norm, Some(params))
            .expect("a valid network stays valid in another precision");
        out.refresh();
        out
    }

    /// Recompute what derives from the parameters (transposed weights, `v(q*)`); call after changing them.
    pub fn refresh(&mut self) {
        let lay = &self.layout;
        // The buffers are kept from one refresh (one training step) to the next.
        self.transposed.resize_with(lay.depth(), Vec::new);
        self.transposed[0].clear();
        for l in 1..lay.depth() {
            let (i, o) = (lay.widths[l], lay.widths[l + 1]);
            let w = &self.params[lay.weight[l]..lay.weight[l] + i * o];
            let t = &mut self.transposed[l];
            t.resize(i * o, R::ZERO);
            for (b, row) in t.chunks_exact_mut(i).enumerate() {
                for (a, v) in row.iter_mut().enumerate() {
                    *v = w[a * o + b];
                }
            }
        }
        self.consts.v_star = R::ZERO;
        let q = self.clamp_q;
        let mut z = vec![R::ZERO; (N + 1) * self.layout.heads];
        self.eval_heads(kernels::current(), &q, &mut z);
        self.consts.v_star = z[self.layout.heads - 1];
        self.friction_coef =
            friction::coefficients(&self.params[self.layout.friction..], &self.friction_cfg, &self.norm);
    }

    /// The architecture (with `features` filled in for every joint).
    pub fn architecture(&self) -> &Architecture {
        &self.arch
    }

    /// The normalisation.
    pub fn normalisation(&self) -> &Normalisation<N> {
        &self.norm
    }

    /// The friction-prior settings.
    pub fn friction_config(&self) -> &FrictionConfig {
        &self.friction_cfg
    }

    /// The energy clamp `E(q*, 0) = E*`.
    pub fn energy_clamp(&self) -> EnergyClamp {
        EnergyClamp { q: self.clamp_q.to_vec(), energy_j: self.clamp_e }
    }

    /// The parameter layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// All parameters (see the module docs for the layout).
    pub fn params(&self) -> &[R] {
        &self.params
    }

    /// Mutable parameters; call [`refresh`](Self::refresh) after changing them.
    pub fn params_mut(&mut self) -> &mut [R] {
        &mut self.params
    }

    /// Number of network inputs `d0`.
    pub fn input_width(&self) -> usize {
        self.layout.widths[0]
    }

    /// The learned friction coefficients (physical units).
    pub fn friction_coefficients(&self) -> friction::Coefficients<N> {
        self.friction_coef
    }

    /// Input features `φ(q)` and `∂φ/∂q_k` (`dphi[k·d0 + i]`).
    pub fn features(&self, q: &[f64; N], phi: &mut [R], dphi: &mut [R]) {
        let d0 = self.input_width();
        for v in dphi[..N * d0].iter_mut() {
            *v = R::ZERO;
        }
        let mut c = 0;
        for (j, kind) in self.kinds.iter().enumerate() {
            match kind {
                JointFeature::Revolute => {
                    let (s, co) = crate::math::sin_cos(q[j]);
                    phi[c] = R::from_f64(co);
                    phi[c + 1] = R::from_f64(s);
                    dphi[j * d0 + c] = R::from_f64(-s);
                    dphi[j * d0 + c + 1] = R::from_f64(co);
                    c += 2;
                }
                JointFeature::Prismatic => {
                    let sc = self.norm.input_scale[j];
                    phi[c] = R::from_f64((q[j] - self.norm.input_offset[j]) / sc);
                    dphi[j * d0 + c] = R::from_f64(1.0 / sc);
                    c += 1;
                }
            }
        }
    }

    /// Head outputs of one configuration: `z[s·m + j]`, stream `s` (0 value, `k+1` = `∂/∂q_k`).
    pub(crate) fn eval_heads(&self, isa: Isa, q: &[f64; N], z: &mut [R]) {
        let lay = &self.layout;
        let s = N + 1;
        let d0 = lay.widths[0];
        let wmax = lay.widths[1..].iter().copied().max().unwrap_or(1);
        let need = s * d0 + 2 * s * wmax + 2 * wmax;
        // Room for the paper's 64-wide layers with two tangents (3·4 + 2·3·64 + 2·64 = 524).
        let mut stack = [R::ZERO; 528];
        let mut heap = Vec::new();
        let buf: &mut [R] = if need <= stack.len() {
            &mut stack[..need]
        } else {
            heap.resize(need, R::ZERO);
            &mut heap
        };
        let (x0, rest) = buf.split_at_mut(s * d0);
        let (x, rest) = rest.split_at_mut(s * wmax);
        let (p, rest) = rest.split_at_mut(s * wmax);
        let (d1, d2) = rest.split_at_mut(wmax);
        {
            let (phi, dphi) = x0.split_at_mut(d0);
            self.features(q, phi, dphi);
        }
        for l in 0..lay.depth() {
            let (wi, wo) = (lay.widths[l], lay.widths[l + 1]);
            let w = &self.params[lay.weight[l]..lay.weight[l] + wi * wo];
            let bias = &self.params[lay.bias[l]..lay.bias[l] + wo];
            let input: &[R] = if l == 0 { x0 } else { x };
            kernels::gemm(isa, s, wo, wi, input, wi, 1, w, wo, p, wo, false);
            let (pv, pt) = p[..s * wo].split_at(wo);
            let (xv, xt) = x[..s * wo].split_at_mut(wo);
            let d2 = if act::stores_second(self.arch.activation) { &mut d2[..wo] } else { &mut [][..] };
            kernels::act_forward(isa, self.arch.activation, 1, wo, pv, bias, xv, &mut d1[..wo], d2, pt, xt);
        }
        let last = lay.last_width();
        let m = lay.heads;
        let hw = &self.params[lay.head_weight..lay.head_weight + m * last];
        kernels::gemm_nt(isa, s, m, last, x, last, hw, last, z, m, 1, false);
        for j in 0..m {
            z[j] += self.params[lay.head_bias + j];
        }
    }

    /// `L`, `H`, `∂H/∂q_k`, `V`, `g` at one configuration, in precision `R`.
    pub(crate) fn structure(&self, q: &[f64; N]) -> Structure<R, N> {
        let m = self.layout.heads;
        let mut zs = [R::ZERO; 64];
        let mut zh = Vec::new();
        let z: &mut [R] = if (N + 1) * m <= zs.len() {
            &mut zs[..(N + 1) * m]
        } else {
            zh.resize((N + 1) * m, R::ZERO);
            &mut zh
        };
        self.eval_heads(kernels::current(), q, z);
        let z: &[R] = z;
        assemble(&self.consts, |s, j| z[s * m + j])
    }

    /// The Cholesky-style factor `L(q)` of the normalised mass matrix (for inspection and plots).
    pub fn factor(&self, q: &[f64; N]) -> [[f64; N]; N] {
        self.structure(q).l.map(|r| r.map(|v| v.to_f64()))
    }

    /// Batched forward pass: `ws.x0` holds the inputs of `ws.rows` configurations in `N + 1` stream
    /// blocks; fills every layer's buffers and the head outputs `ws.z` (bias on the value rows), head
    /// by head: output `j` of row `r` (of all streams) at `z[j · (N + 1) · rows + r]`, so that the
    /// per-sample mechanics read a pack of consecutive rows with one load.
    pub(crate) fn forward_batch(&self, isa: Isa, ws: &mut Workspace<R>) {
        let lay = &self.layout;
        let rows = ws.rows;
        let all = (N + 1) * rows;
        for l in 0..lay.depth() {
            let (wi, wo) = (lay.widths[l], lay.widths[l + 1]);
            let w = &self.params[lay.weight[l]..lay.weight[l] + wi * wo];
            let bias = &self.params[lay.bias[l]..lay.bias[l] + wo];
            let (before, after) = ws.out.split_at_mut(l);
            let input: &[R] = if l == 0 { &ws.x0[..all * wi] } else { &before[l - 1][..all * wi] };
            let pre = &mut ws.pre[l][..all * wo];
            kernels::gemm(isa, all, wo, wi, input, wi, 1, w, wo, pre, wo, false);
            let out = &mut after[0][..all * wo];
            let (pv, pt) = pre.split_at(rows * wo);
            let (ov, ot) = out.split_at_mut(rows * wo);
            let second = if act::stores_second(self.arch.activation) { rows * wo } else { 0 };
            let (d1, d2) = (&mut ws.d1[l][..rows * wo], &mut ws.d2[l][..second]);
            kernels::act_forward(isa, self.arch.activation, rows, wo, pv, bias, ov, d1, d2, pt, ot);
        }
        let last = lay.last_width();
        let m = lay.heads;
        let hw = &self.params[lay.head_weight..lay.head_weight + m * last];
        let h = &ws.out[lay.depth() - 1][..all * last];
        kernels::gemm_nt(isa, all, m, last, h, last, hw, last, &mut ws.z[..all * m], 1, all, false);
        let hb = &self.params[lay.head_bias..lay.head_bias + m];
        for (j, zj) in ws.z.chunks_exact_mut(all).take(m).enumerate() {
            for v in &mut zj[..rows] {
                *v += hb[j];
            }
        }
    }

    /// Batched backward pass: from the head adjoints `ws.zbar` (same layout as `ws.z`) to the
    /// network parameters' gradient, **added** to `grad[..layout.friction]`.
    pub(crate) fn backward_batch(&self, isa: Isa, ws: &mut Workspace<R>, grad: &mut [R]) {
        let lay = &self.layout;
        let rows = ws.rows;
        let all = (N + 1) * rows;
        let depth = lay.depth();
        let last = lay.last_width();
        let m = lay.heads;
        let Workspace { x0, pre, out, d1, d2, zbar, ga, gb, .. } = ws;
        // Heads: W̄_head += Z̄ᵀ · H (all streams), b̄_head += Σ_value-rows Z̄, H̄ = Z̄ · W_head.
        let h = &out[depth - 1][..all * last];
        let zbar = &zbar[..all * m];
        {
            let gw = &mut grad[lay.head_weight..lay.head_weight + m * last];
            kernels::gemm(isa, m, last, all, zbar, all, 1, h, last, gw, last, true);
        }
        for (j, zj) in zbar.chunks_exact(all).enumerate() {
            for v in &zj[..rows] {
                grad[lay.head_bias + j] += *v;
            }
        }
        let hw = &self.params[lay.head_weight..lay.head_weight + m * last];
        kernels::gemm(isa, all, last, m, zbar, 1, all, hw, last, ga, last, false);
        for l in (0..depth).rev() {
            let (wi, wo) = (lay.widths[l], lay.widths[l + 1]);
            let g = &mut ga[..all * wo];
            // Empty for softplus: its backward recomputes `σ''` from `σ'`.
            let second = if act::stores_second(self.arch.activation) { rows * wo } else { 0 };
            let (d1, d2) = (&d1[l][..rows * wo], &d2[l][..second]);
            let gbias = &mut grad[lay.bias[l]..lay.bias[l] + wo];
            kernels::act_backward(isa, self.arch.activation, N, &pre[l][..all * wo], d1, d2, g, gbias);
            let input: &[R] = if l == 0 { &x0[..all * wi] } else { &out[l - 1][..all * wi] };
            {
                let gw = &mut grad[lay.weight[l]..lay.weight[l] + wi * wo];
                kernels::gemm(isa, wi, wo, all, input, 1, wi, g, wo, gw, wo, true);
            }
            if l > 0 {
                kernels::gemm(isa, all, wi, wo, g, wo, 1, &self.transposed[l], wi, &mut gb[..all * wi], wi, false);
                core::mem::swap(ga, gb);
            }
        }
    }
}

/// `softplus⁻¹(y) = ln(e^y − 1)` for `y > 0`.
pub(crate) fn inverse_softplus(y: f64) -> f64 {
    if y > 30.0 {
        y
    } else {
        crate::math::ln(crate::math::exp_m1(y))
    }
}

/// Buffers of one batched forward/backward pass over `rows` configurations (reused across steps and
/// chunks: sized for `capacity` rows, any `rows ≤ capacity` use them without reallocating).
#[derive(Clone, Debug, Default)]
pub struct Workspace<R: Real> {
    pub(crate) rows: usize,
    pub(crate) capacity: usize,
    pub(crate) x0: Vec<R>,
    pub(crate) pre: Vec<Vec<R>>,
    pub(crate) out: Vec<Vec<R>>,
    pub(crate) d1: Vec<Vec<R>>,
    pub(crate) d2: Vec<Vec<R>>,
    pub(crate) z: Vec<R>,
    pub(crate) zbar: Vec<R>,
    pub(crate) ga: Vec<R>,
    pub(crate) gb: Vec<R>,
}

impl<R: Real> Workspace<R> {
    /// Size the buffers for `rows` configurations of `net` (no reallocation if they hold that many).
    pub fn ensure<const N: usize>(&mut self, net: &Delan<R, N>, rows: usize) {
        let lay = &net.layout;
        let s = N + 1;
        let depth = lay.depth();
        let wmax = lay.widths.iter().copied().max().unwrap_or(1);
        let cap = self.capacity;
        let stores_second = act::stores_second(net.arch.activation);
        if cap >= rows && self.pre.len() == depth && self.x0.len() == s * cap * lay.widths[0] && self.d2.len() == depth
        {
            let same = (0..depth).all(|l| {
                self.pre[l].len() == s * cap * lay.widths[l + 1]
                    && self.d2[l].len() == if stores_second { cap * lay.widths[l + 1] } else { 0 }
            });
            if same && self.z.len() == s * cap * lay.heads && self.ga.len() == s * cap * wmax {
                self.rows = rows;
                return;
            }
        }
        self.rows = rows;
        self.capacity = rows;
        self.x0 = vec![R::ZERO; s * rows * lay.widths[0]];
        self.pre = (0..depth).map(|l| vec![R::ZERO; s * rows * lay.widths[l + 1]]).collect();
        self.out = self.pre.clone();
        self.d1 = (0..depth).map(|l| vec![R::ZERO; rows * lay.widths[l + 1]]).collect();
        // `σ''` only where the activation's backward does not recompute it (tanh).
        self.d2 = if stores_second { self.d1.clone() } else { vec![Vec::new(); depth] };
        self.z = vec![R::ZERO; s * rows * lay.heads];
        self.zbar = self.z.clone();
        self.ga = vec![R::ZERO; s * rows * wmax];
        self.gb = self.ga.clone();
    }

    /// Write the features of configuration `row` (of `rows`): value block and the `N` tangent blocks.
    pub(crate) fn set_input<const N: usize>(&mut self, d0: usize, row: usize, phi: &[R], dphi: &[R]) {
        let rows = self.rows;
        copy_short(&mut self.x0[row * d0..(row + 1) * d0], &phi[..d0]);
        for k in 0..N {
            let o = ((k + 1) * rows + row) * d0;
            copy_short(&mut self.x0[o..o + d0], &dphi[k * d0..(k + 1) * d0]);
        }
    }
}

/// `dst.copy_from_slice(src)` for the few features of one configuration: `copy_from_slice` of a length
/// unknown at compile time is a call of `memmove`, which costs more than the copy here (three per row
/// of every batch); the common lengths get fixed-size copies, which compile to a move or two.
#[inline(always)]
fn copy_short<R: Real>(dst: &mut [R], src: &[R]) {
    match src.len() {
        2 => dst[..2].copy_from_slice(&src[..2]),
        4 => dst[..4].copy_from_slice(&src[..4]),
        6 => dst[..6].copy_from_slice(&src[..6]),
        8 => dst[..8].copy_from_slice(&src[..8]),
        _ => dst.copy_from_slice(src),
    }
}

impl<R: Real, const N: usize> LagrangianModel<N> for Delan<R, N> {
    fn config_terms(&self, q: &Vector<N>) -> ConfigTerms<N> {
        let st = self.structure(q);
        ConfigTerms {
            mass: st.h.map(|r| r.map(|v| v.to_f64())),
            mass_dq: st.hk.map(|m| m.map(|r| r.map(|v| v.to_f64()))),
            potential: st.v.to_f64(),
            gravity: st.g.map(|v| v.to_f64()),
        }
    }

    fn friction(&self, _q: &Vector<N>, dq: &Vector<N>) -> Vector<N> {
        self.friction_coef.force(dq)
    }
}
