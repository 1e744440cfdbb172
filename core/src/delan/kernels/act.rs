//! Element-wise activation kernels: `σ`, `σ'` and `σ''` in one pass, the tangent products and the
//! backward combination. Branch-free scalar code that the compiler vectorises for whichever
//! instruction set the calling wrapper is compiled for: the portable definitions, and the kernels of
//! every path without an explicit-lane version (x86's `f32` softplus forward and every SIMD backward
//! pass are in the private `lanes` module).

use crate::delan::config::Activation;
use crate::delan::lanewise::Lanewise;
use crate::delan::Real;

/// `(σ(x), σ'(x), σ''(x))` for softplus `σ(x) = ln(1 + e^x)`: `σ' = sigmoid`, `σ'' = σ'(1 − σ')`
/// (one sample or a [`Pack`](crate::delan::lanewise::Pack) of them).
#[inline(always)]
pub(crate) fn softplus3<T: Lanewise>(x: T) -> (T, T, T) {
    softplus3_given_exp(x, (-x.lw_abs()).lw_exp_nonpos())
}

/// [`softplus3`] from `x` and `e = e^−|x|` ∈ (0, 1]: `ln(1 + e) = [ln 2 +] 2 atanh(num / den)` (see
/// `Real::ln_1p_unit`), and `1 / (1 + e)`, from one division.
#[inline(always)]
fn softplus3_given_exp<T: Lanewise>(x: T, e: T) -> (T, T, T) {
    let (r, s) = softplus_quotients(e);
    let (s0, s1) = softplus_from_quotients(x, e, r, s);
    // σ'' = σ'(1 − σ') = e^−|x| / (1 + e^−|x|)² for either sign of x.
    let s2 = e * r * r;
    (s0, s1, s2)
}

/// The division of [`softplus3_given_exp`]: `(r, s)`, `r = 1 / (1 + e)` and `s = num / den`, the
/// argument of `2 atanh` (`num, den = e, e + 2`, or `e − 1, e + 3` above the split `e > √2 − 1`).
#[inline(always)]
fn softplus_quotients<T: Lanewise>(e: T) -> (T, T) {
    let one = T::lw_lit(1.0);
    let zero = T::lw_lit(0.0);
    let big = e.lw_gt(T::lw_lit(core::f64::consts::SQRT_2 - 1.0));
    // The range split as additions of a selected constant or zero (a select with zero is one `and`
    // where a vector select of two values costs three instructions in V8's SIMD128 code), with the
    // bits of selecting between the two results: `e + (−1)` is `e − 1`, `e + 0` is `e` (`e > 0`),
    // `(e + 2) + 1` is `e + 3` (for `e ∈ (0, 1]` both sums lie in `[2, 4]`, where adding 1 is
    // exact), and `l + 0` is `l` (`l > 0` where it is not shifted).
    let num = e + T::lw_select(big, T::lw_lit(-1.0), zero);
    let den = (e + T::lw_lit(2.0)) + T::lw_select(big, one, zero);
    let a = one + e;
    let inv = one / (a * den);
    (den * inv, num * a * inv)
}

/// The rest of [`softplus3_given_exp`] from [`softplus_quotients`]: `(σ, σ')`.
#[inline(always)]
fn softplus_from_quotients<T: Lanewise>(x: T, e: T, r: T, s: T) -> (T, T) {
    let zero = T::lw_lit(0.0);
    let big = e.lw_gt(T::lw_lit(core::f64::consts::SQRT_2 - 1.0));
    let l = s.lw_atanh2_small() + T::lw_select(big, T::lw_lit(core::f64::consts::LN_2), zero);
    (x.lw_max(zero) + l, T::lw_select(x.lw_ge(zero), r, e * r))
}

/// Elements per [`softplus3_block`]: a whole 64-unit row (eight AVX2 `f32` vectors in flight; the
/// activation pass took ≈ 15 % less time than with 32 in the training profile, and in wasm 32 took
/// ≈ 35 % more: BENCHMARKS.md).
const BLOCK: usize = 64;

/// `σ` and `σ'` of [`softplus3`] over one block of [`BLOCK`] elements, in four stages — the range
/// reduction of `e^−|x|` (`Real::exp_neg_reduce`: no negation), its polynomial, the division
/// ([`softplus_quotients`]), the rest ([`softplus_from_quotients`]), which hands each `σ'` to `tail`
/// (the tangent products, while it is in a register). Each stage is a short loop of independent
/// vectors with few constants, so the out-of-order core overlaps many more of the polynomial chains
/// than one long loop body allows, and V8's register allocator spills less. The stages keep their
/// values where the last stage reads and writes: `x = pre + bias` and `e = e^−|x|` in the scratch
/// `x` and `e` (the two tangent blocks, which `tail` then overwrites, when there are two), the
/// exponential's integer part in `d1` and then the quotients in `d1` and `h`: no stack arrays to
/// clear or address (wasm: 1.9 → 1.4 ns an element with two tangent streams, BENCHMARKS.md). Same
/// operations per element as [`softplus3`], same bits.
#[inline(always)]
fn softplus3_block<R: Real>(
    p: &[R],
    bias: &[R],
    h: &mut [R],
    d1: &mut [R],
    x: &mut [R],
    e: &mut [R],
    mut tail: impl FnMut(usize, R, &mut [R], &mut [R]),
) {
    let (p, bias) = (&p[..BLOCK], &bias[..BLOCK]);
    let (h, d1, x, e) = (&mut h[..BLOCK], &mut d1[..BLOCK], &mut x[..BLOCK], &mut e[..BLOCK]);
    for i in 0..BLOCK {
        x[i] = p[i] + bias[i];
        (e[i], d1[i]) = R::exp_neg_reduce(x[i].abs());
    }
    for i in 0..BLOCK {
        e[i] = R::exp_neg_finish(e[i], d1[i]);
    }
    // The quotients in the outputs' places (`r` in `d1`, `s` in `h`): each is read where the last
    // stage then writes.
    for i in 0..BLOCK {
        (d1[i], h[i]) = softplus_quotients(e[i]);
    }
    for i in 0..BLOCK {
        let s1;
        (h[i], s1) = softplus_from_quotients(x[i], e[i], d1[i], h[i]);
        d1[i] = s1;
        tail(i, s1, x, e);
    }
}

/// Whether the backward pass of `act` needs `σ''` stored by the forward pass (see
/// [`super::stores_second`]).
#[inline(always)]
pub(crate) fn stores_second(act: Activation) -> bool {
    act == Activation::Tanh
}

/// `σ''` of softplus from `σ'`: `σ'(1 − σ')` (the subtraction exact where `σ'` is near 1; the absolute
/// error stays below an ulp of 1, as `σ'`'s own).
#[inline(always)]
pub(crate) fn softplus_second_from_first<R: Real>(s1: R) -> R {
    s1 * (R::ONE - s1)
}

/// `(σ(x), σ'(x), σ''(x))` for `σ = tanh`: `σ' = 1 − t²`, `σ'' = −2 t (1 − t²)`.
#[inline(always)]
pub(crate) fn tanh3<R: Real>(x: R) -> (R, R, R) {
    let ax = x.abs();
    let m = R::expm1_nonpos(-(ax + ax)); // e^−2|x| − 1 ∈ (−1, 0]
    let ta = -m / (R::from_f64(2.0) + m);
    let t = if x >= R::ZERO { ta } else { -ta };
    let s1 = R::ONE - t * t;
    let s2 = -(t + t) * s1;
    (t, s1, s2)
}

/// One layer's activation: for each of `rows` rows of width `w` of the value stream, `a = pre + bias`,
/// `h = σ(a)`, `d1 = σ'(a)`, `d2 = σ''(a)` where [`stores_second`] (else `d2` is not touched and may be
/// empty), and the tangent streams `t_k = d1 ⊙ u_k` (`u`, `t`: whole blocks of `rows · w` each, any
/// number of them) right after each row's `d1`, while it is in registers and L1 (one pass instead of
/// two). `pre`, `h`, `d1` (and a stored `d2`) hold `rows · w` elements (`bias`: `w`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn forward<R: Real>(
    act: Activation,
    rows: usize,
    w: usize,
    pre: &[R],
    bias: &[R],
    h: &mut [R],
    d1: &mut [R],
    d2: &mut [R],
    u: &[R],
    t: &mut [R],
) {
    let n = rows * w;
    let (pre, h, d1) = (&pre[..n], &mut h[..n], &mut d1[..n]);
    let bias = &bias[..w];
    let n_tan = u.len().checked_div(n).unwrap_or(0);
    let (u, t) = (&u[..n_tan * n], &mut t[..n_tan * n]);
    // `t_k = d1 ⊙ u_k` on elements `o..o + len` of every block.
    let tangents = |d1: &[R], t: &mut [R], o: usize, len: usize| {
        for k in 0..n_tan {
            let (uk, tk) = (&u[k * n + o..k * n + o + len], &mut t[k * n + o..k * n + o + len]);
            for e in 0..len {
                tk[e] = d1[e] * uk[e];
            }
        }
    };
    match act {
        Activation::Softplus => {
            for r in 0..rows {
                let o = r * w;
                let (p, hh, a) = (&pre[o..o + w], &mut h[o..o + w], &mut d1[o..o + w]);
                let whole = w - w % BLOCK;
                for j0 in (0..whole).step_by(BLOCK) {
                    if n_tan == 2 {
                        // The two tangent streams of a two-degree-of-freedom system in the block's
                        // last stage, from the register of `σ'`, their blocks the stages' scratch for
                        // `x` and `e` (wasm: ≈ 4 % less time for the pass each); the same
                        // multiplications.
                        let (t0, t1) = t.split_at_mut(n);
                        let (t0, t1) = (&mut t0[o + j0..o + j0 + BLOCK], &mut t1[o + j0..o + j0 + BLOCK]);
                        let (u0, u1) = (&u[o + j0..o + j0 + BLOCK], &u[n + o + j0..n + o + j0 + BLOCK]);
                        softplus3_block(
                            &p[j0..j0 + BLOCK],
                            &bias[j0..j0 + BLOCK],
                            &mut hh[j0..j0 + BLOCK],
                            &mut a[j0..j0 + BLOCK],
                            t0,
                            t1,
                            |i, s1, t0, t1| {
                                t0[i] = s1 * u0[i];
                                t1[i] = s1 * u1[i];
                            },
                        );
                    } else {
                        softplus3_block(
                            &p[j0..j0 + BLOCK],
                            &bias[j0..j0 + BLOCK],
                            &mut hh[j0..j0 + BLOCK],
                            &mut a[j0..j0 + BLOCK],
                            &mut [R::ZERO; BLOCK],
                            &mut [R::ZERO; BLOCK],
                            |_, _, _, _| {},
                        );
                        tangents(&a[j0..j0 + BLOCK], t, o + j0, BLOCK);
                    }
                }
                for j in whole..w {
                    let (s0, s1, _) = softplus3(p[j] + bias[j]);
                    hh[j] = s0;
                    a[j] = s1;
                }
                tangents(&a[whole..w], t, o + whole, w - whole);
            }
        }
        Activation::Tanh => {
            let d2 = &mut d2[..n];
            for r in 0..rows {
                let o = r * w;
                let (p, hh, a, b) = (&pre[o..o + w], &mut h[o..o + w], &mut d1[o..o + w], &mut d2[o..o + w]);
                for j in 0..w {
                    let (s0, s1, s2) = tanh3(p[j] + bias[j]);
                    hh[j] = s0;
                    a[j] = s1;
                    b[j] = s2;
                }
                tangents(a, t, o, w);
            }
        }
    }
}

/// Backward through one layer's activation, in place. On entry `g = [h̄ ; t̄_1 … t̄_n_tan]` (blocks of
/// `len(d1)`), `u = [· ; u_1 … u_n_tan]` (the tangent pre-activations, same layout); on exit
/// `g = [ā ; ū_1 …]` with `ā = σ' ⊙ h̄ + σ'' ⊙ Σ_k u_k ⊙ t̄_k` and `ū_k = σ' ⊙ t̄_k`; and the layer's
/// bias gradient `gbias[j] += Σ_r ā[r·w + j]` over the rows of width `w = len(gbias)`, in row order
/// (nothing for an empty `gbias`). `σ''` is `d2`, or for an empty `d2` softplus's `σ'(1 − σ')`
/// ([`softplus_second_from_first`]).
#[inline(always)]
pub(crate) fn backward<R: Real>(n_tan: usize, u: &[R], d1: &[R], d2: &[R], g: &mut [R], gbias: &mut [R]) {
    let n = d1.len();
    let stored = !d2.is_empty();
    let d2 = &d2[..if stored { n } else { 0 }];
    let (gv, gt) = g.split_at_mut(n);
    for e in 0..n {
        gv[e] *= d1[e];
    }
    for k in 0..n_tan {
        let uk = &u[(k + 1) * n..(k + 2) * n];
        let tk = &mut gt[k * n..(k + 1) * n];
        if stored {
            for e in 0..n {
                gv[e] += d2[e] * (uk[e] * tk[e]);
                tk[e] *= d1[e];
            }
        } else {
            for e in 0..n {
                gv[e] += softplus_second_from_first(d1[e]) * (uk[e] * tk[e]);
                tk[e] *= d1[e];
            }
        }
    }
    let w = gbias.len();
    if w > 0 {
        for row in gv.chunks_exact(w) {
            for j in 0..w {
                gbias[j] += row[j];
            }
        }
    }
}
