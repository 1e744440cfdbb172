//! The blocked matrix products, written once over a SIMD lane abstraction.
//!
//! [`Lanes`] is one SIMD register of `W` elements (or a single scalar for the portable fallback). The
//! products are instantiated inside `#[target_feature]` wrappers (x86) or with the crate-wide
//! `simd128` feature (wasm), where the `#[inline(always)]` bodies below, the lane operations and the
//! intrinsics they call all inline into one function compiled for that instruction set.

/// One SIMD register's worth of elements.
pub(crate) trait Lanes: Copy {
    /// Element type.
    type E: Copy + core::ops::Add<Output = Self::E> + core::ops::Mul<Output = Self::E> + Default;
    /// Elements per register.
    const W: usize;
    /// Vector registers the instruction set has (what a kernel may keep live without spilling).
    const REGS: usize = 16;
    /// All zeros.
    unsafe fn zero() -> Self;
    /// Broadcast the element at `p`.
    unsafe fn splat(p: *const Self::E) -> Self;
    /// Load `W` elements from `p` (unaligned).
    unsafe fn load(p: *const Self::E) -> Self;
    /// Store `W` elements to `p` (unaligned).
    unsafe fn store(p: *mut Self::E, v: Self);
    /// `a · b + c` (fused where the instruction set has it).
    unsafe fn mul_add(a: Self, b: Self, c: Self) -> Self;
    /// `a + b`.
    unsafe fn add(a: Self, b: Self) -> Self;
    /// Sum of the lanes.
    unsafe fn hsum(v: Self) -> Self::E;
    /// Whether [`gemm_nt`] takes four rows of four outputs at once (sixteen accumulators, four
    /// vectors of `B` and one of `A` live: for instruction sets with 32 registers).
    const NT_4X4: bool = false;
    /// `[hsum(acc[0]), …, hsum(acc[15])]` with the same bits; an instruction set may reduce the
    /// sixteen together (a transposing tree instead of sixteen separate ones).
    #[inline(always)]
    unsafe fn hsum_4x4(acc: &[Self; 16]) -> [Self::E; 16] {
        // SAFETY: forwarded from the caller.
        core::array::from_fn(|r| unsafe { Self::hsum(acc[r]) })
    }
    /// Whether [`gemm_nt`] takes two rows of four outputs at once (eight accumulators, four vectors of
    /// `B` and two of `A` live: for instruction sets with 16 registers, where [`NT_4X4`](Self::NT_4X4)
    /// does not fit).
    const NT_2X4: bool = false;
    /// `[hsum(acc[0]), …, hsum(acc[3])]` with the same bits (one transposing tree instead of four).
    #[inline(always)]
    unsafe fn hsum_4(acc: &[Self; 4]) -> [Self::E; 4] {
        // SAFETY: forwarded from the caller.
        core::array::from_fn(|r| unsafe { Self::hsum(acc[r]) })
    }
    /// `a · b` (rounded once).
    unsafe fn mul(a: Self, b: Self) -> Self;
    /// `a − b`.
    unsafe fn sub(a: Self, b: Self) -> Self;
    /// `a / b` (IEEE, correctly rounded).
    unsafe fn div(a: Self, b: Self) -> Self;
    /// `√a` (IEEE, correctly rounded).
    unsafe fn sqrt(a: Self) -> Self;
    /// `if a > b { a } else { b }` per lane (so `b` when either is NaN or both are zeros).
    unsafe fn max(a: Self, b: Self) -> Self;
}

/// The lane operations of the `f32` activation kernel ([`softplus3`]) beyond [`Lanes`].
#[cfg(target_arch = "x86_64")]
pub(crate) trait Lanes32: Lanes<E = f32> {
    /// `|a|` per lane.
    unsafe fn abs(a: Self) -> Self;
    /// `if x >= 0 { a } else { b }` per lane (`a` for `x = −0`, `b` for a NaN `x`).
    unsafe fn select_nonneg(x: Self, a: Self, b: Self) -> Self;
    /// `p · 2ⁿ` per lane, for lanes of `n` that hold integers in `[−126, 0]`.
    unsafe fn mul_pow2(p: Self, n: Self) -> Self;
}

/// `f32` constants of [`softplus3`]: `1.5 · 2²³` (adding it rounds to an integer), `ln 2` in two
/// parts (`n · LN2_HI` is exact for `|n| < 2⁹`).
#[cfg(target_arch = "x86_64")]
const MAGIC_32: f32 = 12_582_912.0;
#[cfg(target_arch = "x86_64")]
const LN2_HI_32: f32 = 0.693_145_75;
#[cfg(target_arch = "x86_64")]
const LN2_LO_32: f32 = 1.428_606_8e-6;
/// `e^f ≈ Σ EXP_POLY[i] fⁱ` on `|f| ≤ ln 2 / 2`: a near-minimax fit of the relative error (least squares
/// at 4000 Chebyshev nodes, reweighted towards equal ripple), coefficients rounded to `f32`; largest
/// relative error 1.7e-8 with those coefficients (Taylor to degree 7: 7e-9 with one term more).
#[cfg(target_arch = "x86_64")]
const EXP_POLY: [f32; 7] = [1.0, 1.0, 0.499_999_9, 0.166_664_2, 0.041_668_225, 0.008_374_816, 0.001_383_684_2];
/// `atanh(√z) / √z ≈ Σ ATANH_POLY[i] zⁱ` on `z ∈ [0, 1/9]`, fitted as [`EXP_POLY`]; largest relative
/// error 7.8e-9 (the series to `z⁶`: 1.5e-8 with two terms more).
#[cfg(target_arch = "x86_64")]
const ATANH_POLY: [f32; 5] = [1.0, 0.333_331_58, 0.200_124_55, 0.139_803_02, 0.140_891_63];

/// `(σ(x), σ'(x), σ''(x))` for softplus on `U` registers of `f32` lanes, written for instruction sets
/// with a fused multiply-add (the polynomials are Horner chains of [`Lanes::mul_add`]):
///
/// * `e = e^−|x|` by `2ⁿ e^f`, `n = round(−|x| log₂e)`, `|f| ≤ ln 2 / 2`, `e^f` by a polynomial of
///   degree 6 ([`EXP_POLY`]), `−|x|` clamped at `−87` (`2ⁿ` stays normal);
/// * `σ' = sigmoid(|x|) = 1 / (1 + e)` for `x ≥ 0` (else `e / (1 + e)`) and `ln(1 + e) = 2 atanh(s)`,
///   `s = e / (2 + e) ∈ [0, 1/3]`, from one division `1 / ((1 + e)(2 + e))`; `atanh(s) / s` by a
///   polynomial of degree 4 in `s²` ([`ATANH_POLY`]; relative accuracy, so small `e` too);
/// * `σ = max(x, 0) + ln(1 + e)`, `σ'' = e / (1 + e)²`.
///
/// About 35 operations a register against the ≈ 65 of the portable [`softplus3`](super::act::softplus3)
/// (which avoids fused multiply-adds and so needs twice the polynomial operations). NaN inputs behave as
/// there (`max` returns its second argument).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) unsafe fn softplus3<V: Lanes32, const U: usize>(x: [V; U]) -> [[V; U]; 3] {
    // Each stage over all `U` registers before the next: `U` independent chains in program order
    // (one register at a time, the Horner chains' latency was the bound).
    let each = |f: &dyn Fn(usize) -> V| -> [V; U] { core::array::from_fn(f) };
    // SAFETY: the caller guarantees the instruction set.
    unsafe {
        let c = |v: f32| V::splat(&v);
        let zero = V::zero();
        let one = c(1.0);
        let y = each(&|i| V::max(V::sub(zero, V::abs(x[i])), c(-87.0)));
        // `y log₂e + 1.5·2²³` rounded once: its last mantissa bits are `round(y log₂e)`.
        let k = each(&|i| V::mul_add(y[i], c(core::f32::consts::LOG2_E), c(MAGIC_32)));
        let n = each(&|i| V::sub(k[i], c(MAGIC_32)));
        let f = each(&|i| V::mul_add(n[i], c(-LN2_HI_32), y[i]));
        let f = each(&|i| V::mul_add(n[i], c(-LN2_LO_32), f[i]));
        let mut p = [c(EXP_POLY[6]); U];
        for &coef in EXP_POLY[..6].iter().rev() {
            p = each(&|i| V::mul_add(p[i], f[i], c(coef)));
        }
        let e = each(&|i| V::mul_pow2(p[i], n[i]));
        let a = each(&|i| V::add(one, e[i]));
        let b = each(&|i| V::add(c(2.0), e[i]));
        let inv = each(&|i| V::div(one, V::mul(a[i], b[i])));
        let r = each(&|i| V::mul(b[i], inv[i]));
        let s = each(&|i| V::mul(V::mul(e[i], a[i]), inv[i]));
        let z = each(&|i| V::mul(s[i], s[i]));
        // `2 atanh(s) / s`: the coefficients doubled (exactly), `ln(1 + e) = s · q`.
        let mut q = [c(2.0 * ATANH_POLY[4]); U];
        for &coef in ATANH_POLY[..4].iter().rev() {
            let coef = 2.0 * coef;
            q = each(&|i| V::mul_add(q[i], z[i], c(coef)));
        }
        let s0 = each(&|i| V::add(V::max(x[i], zero), V::mul(s[i], q[i])));
        let er = each(&|i| V::mul(e[i], r[i]));
        let s1 = each(&|i| V::select_nonneg(x[i], r[i], er[i]));
        let s2 = each(&|i| V::mul(er[i], r[i]));
        [s0, s1, s2]
    }
}

/// The softplus activation pass of [`super::act::forward`] for `f32`, `U` registers of `V` at a time
/// ([`softplus3`]; then single registers), the tangent products `t_k = σ' ⊙ u_k` from the registers of
/// `σ'`; a row's last `w mod W` elements one lane at a time ([`Scalar`]).
///
/// # Safety
/// The instruction set of `V`; the slices as [`super::act::forward`] asserts them.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn softplus_forward<V: Lanes32, const U: usize>(
    rows: usize,
    w: usize,
    pre: &[f32],
    bias: &[f32],
    h: &mut [f32],
    d1: &mut [f32],
    u: &[f32],
    t: &mut [f32],
) {
    let n = rows * w;
    assert!(pre.len() >= n && h.len() >= n && d1.len() >= n && bias.len() >= w);
    let n_tan = u.len().checked_div(n).unwrap_or(0);
    assert!(u.len() == n_tan * n && t.len() == n_tan * n);
    let (pp, bp, hp, ap, up, tp) =
        (pre.as_ptr(), bias.as_ptr(), h.as_mut_ptr(), d1.as_mut_ptr(), u.as_ptr(), t.as_mut_ptr());
    // `U` registers (or elements) at offset `o` of the value stream, `j` of the row.
    #[inline(always)]
    unsafe fn some<L: Lanes32, const U: usize>(
        o: usize,
        j: usize,
        n: usize,
        n_tan: usize,
        p: [*const f32; 3],
        q: [*mut f32; 3],
    ) {
        let [pp, bp, up] = p;
        let [hp, ap, tp] = q;
        // SAFETY: `o + U·W ≤ n` and `j + U·W ≤ w` (the caller), so every offset is inside its slice.
        unsafe {
            let x: [L; U] =
                core::array::from_fn(|i| L::add(L::load(pp.add(o + i * L::W)), L::load(bp.add(j + i * L::W))));
            let [s0, s1, _] = softplus3::<L, U>(x);
            for i in 0..U {
                let oi = o + i * L::W;
                L::store(hp.add(oi), s0[i]);
                L::store(ap.add(oi), s1[i]);
                for k in 0..n_tan {
                    L::store(tp.add(k * n + oi), L::mul(s1[i], L::load(up.add(k * n + oi))));
                }
            }
        }
    }
    let step = U * V::W;
    let (whole, vectors) = (w - w % step, w - w % V::W);
    for r in 0..rows {
        let r0 = r * w;
        let (p, q) = ([pp, bp, up], [hp, ap, tp]);
        // SAFETY: the lengths are asserted above; the instruction set is the caller's.
        unsafe {
            for j in (0..whole).step_by(step) {
                some::<V, U>(r0 + j, j, n, n_tan, p, q);
            }
            for j in (whole..vectors).step_by(V::W) {
                some::<V, 1>(r0 + j, j, n, n_tan, p, q);
            }
            for j in vectors..w {
                some::<Scalar<f32>, 1>(r0 + j, j, n, n_tan, p, q);
            }
        }
    }
}

/// [`super::act::backward`] a register at a time, in one pass (each register of `ā` is read and
/// written once, its tangents next to it, the bias gradient added from the register): the same
/// operations per element in the same order as the portable three passes (a multiply and an add, never
/// fused; for an empty `d2`, softplus's `σ'' = σ'(1 − σ')` as there), so the same bits on every
/// instruction set; the last `len mod W` elements of a row one at a time.
///
/// # Safety
/// The instruction set of `V`; `u` and `g` hold `n_tan + 1` blocks of `d1.len()`, `d2` as many as
/// `d1` or none, and `gbias` is empty or has a length that divides `d1.len()`.
#[cfg_attr(not(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128"))), allow(dead_code))]
#[inline(always)]
pub(crate) unsafe fn act_backward<V: Lanes>(
    n_tan: usize,
    u: &[V::E],
    d1: &[V::E],
    d2: &[V::E],
    g: &mut [V::E],
    gbias: &mut [V::E],
) where
    V::E: crate::delan::Real,
{
    // SAFETY: forwarded.
    unsafe {
        if d2.is_empty() {
            act_backward_with::<V, false>(n_tan, u, d1, d2, g, gbias)
        } else {
            act_backward_with::<V, true>(n_tan, u, d1, d2, g, gbias)
        }
    }
}

/// [`act_backward`] with `σ''` loaded from `d2` (`STORED`) or computed from `σ'`.
#[cfg_attr(not(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128"))), allow(dead_code))]
#[inline(always)]
unsafe fn act_backward_with<V: Lanes, const STORED: bool>(
    n_tan: usize,
    u: &[V::E],
    d1: &[V::E],
    d2: &[V::E],
    g: &mut [V::E],
    gbias: &mut [V::E],
) where
    V::E: crate::delan::Real,
{
    let n = d1.len();
    assert!((!STORED || d2.len() >= n) && u.len() >= (n_tan + 1) * n && g.len() >= (n_tan + 1) * n);
    let w = if gbias.is_empty() { n } else { gbias.len() };
    assert!(w == 0 || n % w == 0);
    let bias = !gbias.is_empty();
    let (up, ap, cp, gp, bp) = (u.as_ptr(), d1.as_ptr(), d2.as_ptr(), g.as_mut_ptr(), gbias.as_mut_ptr());
    let vectors = w - w % V::W;
    let one_e = <V::E as crate::delan::Real>::ONE;
    // SAFETY: every offset below is `< n` within a block (rows of `w`), or `< w` in `gbias`; `d2` is read
    // only when `STORED`.
    unsafe {
        let one = V::splat(&one_e);
        for r0 in (0..n).step_by(w.max(1)) {
            let mut j = 0;
            while j < vectors {
                let o = r0 + j;
                let s1 = V::load(ap.add(o));
                let s2 = if STORED { V::load(cp.add(o)) } else { V::mul(s1, V::sub(one, s1)) };
                let mut a = V::mul(V::load(gp.add(o)), s1);
                for k in 1..=n_tan {
                    let tk = gp.add(k * n + o);
                    let t = V::load(tk);
                    a = V::add(a, V::mul(s2, V::mul(V::load(up.add(k * n + o)), t)));
                    V::store(tk, V::mul(t, s1));
                }
                V::store(gp.add(o), a);
                if bias {
                    V::store(bp.add(j), V::add(V::load(bp.add(j)), a));
                }
                j += V::W;
            }
            for j in vectors..w {
                let o = r0 + j;
                let s1 = *ap.add(o);
                let s2 = if STORED { *cp.add(o) } else { super::act::softplus_second_from_first(s1) };
                let mut a = *gp.add(o) * s1;
                for k in 1..=n_tan {
                    let tk = gp.add(k * n + o);
                    a += s2 * (*up.add(k * n + o) * *tk);
                    *tk *= s1;
                }
                *gp.add(o) = a;
                if bias {
                    *bp.add(j) += a;
                }
            }
        }
    }
}

/// Rows of `B` consumed per pass (keeps a `KC × 64` panel of `B` in L1 for the long products).
const KC: usize = 128;

/// One `MR × (NR·W)` block of `C = A · B` over `kc` products. Per product, either the `NR` vectors of
/// `B` first and one broadcast of `A` at a time (`FEW = false`: `MR × NR` accumulators, `NR` vectors and
/// one broadcast live), or, for at most three rows, the `MR` broadcasts first and one vector of `B` at a
/// time (`FEW = true`: sixteen registers for `3 × 4` on AVX2, twelve chains of multiply-adds).
#[inline(always)]
unsafe fn block<V: Lanes, const MR: usize, const NR: usize, const FEW: bool>(
    kc: usize,
    a: *const V::E,
    rsa: usize,
    csa: usize,
    b: *const V::E,
    rsb: usize,
    c: *mut V::E,
    rsc: usize,
    accumulate: bool,
) {
    // SAFETY (whole function): the caller guarantees every address formed below is in bounds.
    unsafe {
        let mut acc = [[V::zero(); NR]; MR];
        for p in 0..kc {
            let bp = b.add(p * rsb);
            let ap = a.add(p * csa);
            if FEW {
                let mut av = [V::zero(); MR];
                for i in 0..MR {
                    av[i] = V::splat(ap.add(i * rsa));
                }
                for j in 0..NR {
                    let bv = V::load(bp.add(j * V::W));
                    for i in 0..MR {
                        acc[i][j] = V::mul_add(av[i], bv, acc[i][j]);
                    }
                }
            } else {
                let mut bv = [V::zero(); NR];
                for j in 0..NR {
                    bv[j] = V::load(bp.add(j * V::W));
                }
                for i in 0..MR {
                    let av = V::splat(ap.add(i * rsa));
                    for j in 0..NR {
                        acc[i][j] = V::mul_add(av, bv[j], acc[i][j]);
                    }
                }
            }
        }
        for i in 0..MR {
            for j in 0..NR {
                let cp = c.add(i * rsc + j * V::W);
                let v = if accumulate { V::add(V::load(cp), acc[i][j]) } else { acc[i][j] };
                V::store(cp, v);
            }
        }
    }
}

/// Rows `0..m` of one column strip of width `NR·W` for a short sum (`K = kc ≤ 4`, known at compile
/// time): the `K × NR` vectors of `B` are loaded once and stay in registers, and each row is `K`
/// broadcasts and `K · NR` multiply-adds (in [`block`]'s order: the same bits). [`block`] re-loads
/// `B` and re-starts its accumulators every few rows, which for four products per output cost half
/// the speed (the first layer's four inputs, the heads' four outputs on the way back).
#[inline(always)]
unsafe fn strip_short<V: Lanes, const NR: usize, const K: usize>(
    m: usize,
    a: *const V::E,
    rsa: usize,
    csa: usize,
    b: *const V::E,
    rsb: usize,
    c: *mut V::E,
    rsc: usize,
    accumulate: bool,
) {
    // SAFETY: forwarded from the caller; every offset stays inside the shapes.
    unsafe {
        let mut bv = [[V::zero(); NR]; K];
        for (p, row) in bv.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = V::load(b.add(p * rsb + j * V::W));
            }
        }
        for i in 0..m {
            let mut acc = [V::zero(); NR];
            for (p, row) in bv.iter().enumerate() {
                let av = V::splat(a.add(i * rsa + p * csa));
                for j in 0..NR {
                    acc[j] = V::mul_add(av, row[j], acc[j]);
                }
            }
            for (j, v) in acc.into_iter().enumerate() {
                let cp = c.add(i * rsc + j * V::W);
                V::store(cp, if accumulate { V::add(V::load(cp), v) } else { v });
            }
        }
    }
}

/// Rows `0..m ≤ 3` (four with 32 registers) of one column strip of width `NR·W`, in one
/// broadcasts-first [`block`].
#[inline(always)]
unsafe fn strip_few<V: Lanes, const NR: usize>(
    m: usize,
    kc: usize,
    a: *const V::E,
    rsa: usize,
    csa: usize,
    b: *const V::E,
    rsb: usize,
    c: *mut V::E,
    rsc: usize,
    accumulate: bool,
) {
    // SAFETY: forwarded from the caller; row offsets stay below `m`.
    unsafe {
        match m {
            4 => block::<V, 4, NR, true>(kc, a, rsa, csa, b, rsb, c, rsc, accumulate),
            3 => block::<V, 3, NR, true>(kc, a, rsa, csa, b, rsb, c, rsc, accumulate),
            2 => block::<V, 2, NR, true>(kc, a, rsa, csa, b, rsb, c, rsc, accumulate),
            _ => block::<V, 1, NR, true>(kc, a, rsa, csa, b, rsb, c, rsc, accumulate),
        }
    }
}

/// Rows `0..m` of one column strip of width `NR·W`.
#[inline(always)]
unsafe fn strip<V: Lanes, const MR: usize, const NR: usize>(
    m: usize,
    kc: usize,
    a: *const V::E,
    rsa: usize,
    csa: usize,
    b: *const V::E,
    rsb: usize,
    c: *mut V::E,
    rsc: usize,
    accumulate: bool,
) {
    // SAFETY: forwarded from the caller; row offsets stay below `m`.
    unsafe {
        let mut i = 0;
        while i + MR <= m {
            block::<V, MR, NR, false>(kc, a.add(i * rsa), rsa, csa, b, rsb, c.add(i * rsc), rsc, accumulate);
            i += MR;
        }
        // The rows left over (fewer than `MR`) in as few blocks as fit the registers: a block of one
        // row has only `NR` chains of dependent multiply-adds (on AVX2 two, a quarter of the peak),
        // so four rows are one broadcasts-first block (the first layer's and the heads' weight
        // gradients, `m = 4`, on sixteen registers; 64 = 10 · 6 + 4, the second layer's) and two rows
        // one block, not three and one or one and one. Same sums, same order.
        if MR > 4 && i + 4 == m && 4 * NR + 4 < V::REGS {
            block::<V, 4, NR, true>(kc, a.add(i * rsa), rsa, csa, b, rsb, c.add(i * rsc), rsc, accumulate);
            i += 4;
        }
        if MR > 3 {
            while i + 3 <= m {
                block::<V, 3, NR, false>(kc, a.add(i * rsa), rsa, csa, b, rsb, c.add(i * rsc), rsc, accumulate);
                i += 3;
            }
        }
        if MR > 2 && i + 2 <= m {
            block::<V, 2, NR, false>(kc, a.add(i * rsa), rsa, csa, b, rsb, c.add(i * rsc), rsc, accumulate);
            i += 2;
        }
        while i < m {
            block::<V, 1, NR, false>(kc, a.add(i * rsa), rsa, csa, b, rsb, c.add(i * rsc), rsc, accumulate);
            i += 1;
        }
    }
}

/// `C (=|+=) A · B` with `C` `m × n`: `A(i, p) = a[i·rsa + p·csa]`, `B(p, j) = b[p·rsb + j]`,
/// `C(i, j) = c[i·rsc + j]`.
///
/// # Safety
/// Every element address implied by the shapes and strides must be valid (`c` for writes).
#[inline(always)]
pub(crate) unsafe fn gemm<V: Lanes, const MR: usize, const NR: usize>(
    m: usize,
    n: usize,
    k: usize,
    a: *const V::E,
    rsa: usize,
    csa: usize,
    b: *const V::E,
    rsb: usize,
    c: *mut V::E,
    rsc: usize,
    accumulate: bool,
) {
    // SAFETY: the caller guarantees the addresses; every offset below stays inside the shapes.
    unsafe {
        if k == 0 {
            if !accumulate {
                for i in 0..m {
                    for j in 0..n {
                        *c.add(i * rsc + j) = V::E::default();
                    }
                }
            }
            return;
        }
        let mut p0 = 0;
        while p0 < k {
            let kc = if k - p0 < KC { k - p0 } else { KC };
            let acc = accumulate || p0 > 0;
            let ap = a.add(p0 * csa);
            let bp = b.add(p0 * rsb);
            let mut j = 0;
            // A few rows (one configuration's value and tangent streams at control time): the
            // `MR × NR` tiles would leave most of the accumulators idle and the chains of dependent
            // multiply-adds too few to hide their latency; `3 × 4` tiles keep twelve chains busy.
            // (Four rows with 32 registers: 16 accumulators, 4 broadcasts and a vector of `B`.)
            if m <= 3 || (m == 4 && V::REGS >= 32) {
                while j + 4 * V::W <= n {
                    strip_few::<V, 4>(m, kc, ap, rsa, csa, bp.add(j), rsb, c.add(j), rsc, acc);
                    j += 4 * V::W;
                }
            }
            // A short sum over many rows: `B`'s `kc × NR` vectors held in registers.
            if kc <= 4 && kc * NR + NR < V::REGS {
                while j + NR * V::W <= n {
                    let (bj, cj) = (bp.add(j), c.add(j));
                    match kc {
                        1 => strip_short::<V, NR, 1>(m, ap, rsa, csa, bj, rsb, cj, rsc, acc),
                        2 => strip_short::<V, NR, 2>(m, ap, rsa, csa, bj, rsb, cj, rsc, acc),
                        3 => strip_short::<V, NR, 3>(m, ap, rsa, csa, bj, rsb, cj, rsc, acc),
                        _ => strip_short::<V, NR, 4>(m, ap, rsa, csa, bj, rsb, cj, rsc, acc),
                    }
                    j += NR * V::W;
                }
            }
            // The same with strips of two vectors where `NR` of them do not fit (wasm: `NR = 4`,
            // sixteen registers): the general strip re-loads `B` for every pair of rows, and the
            // first layer's and the heads' four-term products ran at half the speed of the others.
            if m > 4 && kc <= 4 && kc * NR + NR >= V::REGS && NR > 2 && kc * 2 + 2 < V::REGS {
                while j + 2 * V::W <= n {
                    let (bj, cj) = (bp.add(j), c.add(j));
                    match kc {
                        1 => strip_short::<V, 2, 1>(m, ap, rsa, csa, bj, rsb, cj, rsc, acc),
                        2 => strip_short::<V, 2, 2>(m, ap, rsa, csa, bj, rsb, cj, rsc, acc),
                        3 => strip_short::<V, 2, 3>(m, ap, rsa, csa, bj, rsb, cj, rsc, acc),
                        _ => strip_short::<V, 2, 4>(m, ap, rsa, csa, bj, rsb, cj, rsc, acc),
                    }
                    j += 2 * V::W;
                }
            }
            while j + NR * V::W <= n {
                strip::<V, MR, NR>(m, kc, ap, rsa, csa, bp.add(j), rsb, c.add(j), rsc, acc);
                j += NR * V::W;
            }
            while j + V::W <= n {
                strip::<V, MR, 1>(m, kc, ap, rsa, csa, bp.add(j), rsb, c.add(j), rsc, acc);
                j += V::W;
            }
            if j < n {
                for i in 0..m {
                    for jj in j..n {
                        let mut s = V::E::default();
                        for p in 0..kc {
                            s = s + *ap.add(i * rsa + p * csa) * *bp.add(p * rsb + jj);
                        }
                        let cp = c.add(i * rsc + jj);
                        *cp = if acc { *cp + s } else { s };
                    }
                }
            }
            p0 += kc;
        }
    }
}

/// `C (=|+=) A · Bᵀ` with `C` `m × n`: `A(i, p) = a[i·lda + p]`, `B(j, p) = b[j·ldb + p]` (both
/// contiguous along the summed index), `C(i, j) = c[i·rsc + j·csc]`. Suited to a narrow `n` (the
/// heads).
///
/// # Safety
/// Every element address implied by the shapes and strides must be valid (`c` for writes).
#[inline(always)]
pub(crate) unsafe fn gemm_nt<V: Lanes>(
    m: usize,
    n: usize,
    k: usize,
    a: *const V::E,
    lda: usize,
    b: *const V::E,
    ldb: usize,
    c: *mut V::E,
    rsc: usize,
    csc: usize,
    accumulate: bool,
) {
    // SAFETY: the caller guarantees the addresses; every offset below stays inside the shapes.
    unsafe {
        let kv = k - k % V::W;
        let mut i0 = 0;
        // The heads (four outputs): four rows at once share the loads of `B`, and their sixteen
        // sums are reduced together; each output sums the same products in the same order as the
        // row-by-row loop below, so the bits are the same.
        if V::NT_4X4 && n == 4 && kv == k {
            let bj = [b, b.add(ldb), b.add(2 * ldb), b.add(3 * ldb)];
            while i0 + 4 <= m {
                let mut s = [V::zero(); 16];
                let mut p = 0;
                while p < k {
                    let bv =
                        [V::load(bj[0].add(p)), V::load(bj[1].add(p)), V::load(bj[2].add(p)), V::load(bj[3].add(p))];
                    for r in 0..4 {
                        let av = V::load(a.add((i0 + r) * lda + p));
                        for j in 0..4 {
                            s[4 * r + j] = V::mul_add(av, bv[j], s[4 * r + j]);
                        }
                    }
                    p += V::W;
                }
                let sums = V::hsum_4x4(&s);
                let cp = c.add(i0 * rsc);
                for (q, v) in sums.into_iter().enumerate() {
                    let cq = cp.add((q / 4) * rsc + (q % 4) * csc);
                    *cq = if accumulate { *cq + v } else { v };
                }
                i0 += 4;
            }
        }
        // The same for two rows at a time where sixteen accumulators do not fit (AVX2, wasm): eight sums,
        // the loads of `B` shared by two rows, each row's four reduced in one tree.
        if V::NT_2X4 && !V::NT_4X4 && n == 4 && kv == k {
            let bj = [b, b.add(ldb), b.add(2 * ldb), b.add(3 * ldb)];
            while i0 + 2 <= m {
                let mut s = [[V::zero(); 4]; 2];
                let (a0, a1) = (a.add(i0 * lda), a.add((i0 + 1) * lda));
                let mut p = 0;
                while p < k {
                    let bv =
                        [V::load(bj[0].add(p)), V::load(bj[1].add(p)), V::load(bj[2].add(p)), V::load(bj[3].add(p))];
                    let av = [V::load(a0.add(p)), V::load(a1.add(p))];
                    for r in 0..2 {
                        for j in 0..4 {
                            s[r][j] = V::mul_add(av[r], bv[j], s[r][j]);
                        }
                    }
                    p += V::W;
                }
                for (r, sr) in s.iter().enumerate() {
                    let cp = c.add((i0 + r) * rsc);
                    for (j, v) in V::hsum_4(sr).into_iter().enumerate() {
                        let cq = cp.add(j * csc);
                        *cq = if accumulate { *cq + v } else { v };
                    }
                }
                i0 += 2;
            }
        }
        for i in i0..m {
            let ar = a.add(i * lda);
            let mut j = 0;
            while j + 4 <= n {
                let (b0, b1, b2, b3) =
                    (b.add(j * ldb), b.add((j + 1) * ldb), b.add((j + 2) * ldb), b.add((j + 3) * ldb));
                let (mut s0, mut s1, mut s2, mut s3) = (V::zero(), V::zero(), V::zero(), V::zero());
                let mut p = 0;
                while p < kv {
                    let av = V::load(ar.add(p));
                    s0 = V::mul_add(av, V::load(b0.add(p)), s0);
                    s1 = V::mul_add(av, V::load(b1.add(p)), s1);
                    s2 = V::mul_add(av, V::load(b2.add(p)), s2);
                    s3 = V::mul_add(av, V::load(b3.add(p)), s3);
                    p += V::W;
                }
                let mut r = [V::hsum(s0), V::hsum(s1), V::hsum(s2), V::hsum(s3)];
                for p in kv..k {
                    let x = *ar.add(p);
                    r[0] = r[0] + x * *b0.add(p);
                    r[1] = r[1] + x * *b1.add(p);
                    r[2] = r[2] + x * *b2.add(p);
                    r[3] = r[3] + x * *b3.add(p);
                }
                for (t, v) in r.into_iter().enumerate() {
                    let cp = c.add(i * rsc + (j + t) * csc);
                    *cp = if accumulate { *cp + v } else { v };
                }
                j += 4;
            }
            while j < n {
                let br = b.add(j * ldb);
                let mut s = V::zero();
                let mut p = 0;
                while p < kv {
                    s = V::mul_add(V::load(ar.add(p)), V::load(br.add(p)), s);
                    p += V::W;
                }
                let mut v = V::hsum(s);
                for p in kv..k {
                    v = v + *ar.add(p) * *br.add(p);
                }
                let cp = c.add(i * rsc + j * csc);
                *cp = if accumulate { *cp + v } else { v };
                j += 1;
            }
        }
    }
}

/// The portable fallback: one "lane" is one scalar.
#[derive(Clone, Copy)]
pub(crate) struct Scalar<T>(T);

macro_rules! scalar_lanes {
    ($t:ty) => {
        impl Lanes for Scalar<$t> {
            type E = $t;
            const W: usize = 1;
            #[inline(always)]
            unsafe fn zero() -> Self {
                Scalar(0.0)
            }
            #[inline(always)]
            unsafe fn splat(p: *const $t) -> Self {
                // SAFETY: the caller guarantees `p` is valid.
                Scalar(unsafe { *p })
            }
            #[inline(always)]
            unsafe fn load(p: *const $t) -> Self {
                // SAFETY: the caller guarantees `p` is valid.
                Scalar(unsafe { *p })
            }
            #[inline(always)]
            unsafe fn store(p: *mut $t, v: Self) {
                // SAFETY: the caller guarantees `p` is valid.
                unsafe { *p = v.0 }
            }
            #[inline(always)]
            unsafe fn mul_add(a: Self, b: Self, c: Self) -> Self {
                Scalar(a.0 * b.0 + c.0)
            }
            #[inline(always)]
            unsafe fn add(a: Self, b: Self) -> Self {
                Scalar(a.0 + b.0)
            }
            #[inline(always)]
            unsafe fn hsum(v: Self) -> $t {
                v.0
            }
            #[inline(always)]
            unsafe fn mul(a: Self, b: Self) -> Self {
                Scalar(a.0 * b.0)
            }
            #[inline(always)]
            unsafe fn sub(a: Self, b: Self) -> Self {
                Scalar(a.0 - b.0)
            }
            #[inline(always)]
            unsafe fn div(a: Self, b: Self) -> Self {
                Scalar(a.0 / b.0)
            }
            #[inline(always)]
            unsafe fn sqrt(a: Self) -> Self {
                Scalar(<$t as crate::delan::Real>::sqrt(a.0))
            }
            #[inline(always)]
            unsafe fn max(a: Self, b: Self) -> Self {
                Scalar(if a.0 > b.0 { a.0 } else { b.0 })
            }
        }
    };
}
scalar_lanes!(f32);
scalar_lanes!(f64);

#[cfg(target_arch = "x86_64")]
impl Lanes32 for Scalar<f32> {
    #[inline(always)]
    unsafe fn abs(a: Self) -> Self {
        Scalar(a.0.abs())
    }
    #[inline(always)]
    unsafe fn select_nonneg(x: Self, a: Self, b: Self) -> Self {
        if x.0 >= 0.0 {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    unsafe fn mul_pow2(p: Self, n: Self) -> Self {
        Scalar(p.0 * f32::from_bits(((n.0 as i32 + 127) as u32) << 23))
    }
}

/// Independent multiply-add chains per [`peak`] loop: enough to cover the latency of every
/// supported instruction set's FMA pipes (Zen 3: 2 pipes × 4 cycles; Skylake-SP: 2 × 4).
const PEAK_CHAINS: usize = 12;

/// The machine's multiply-add peak for `V`: [`PEAK_CHAINS`] independent chains `a ← a·b + c`, `iters`
/// times, nothing else (no loads or stores in the loop). Returns the lanes' sum (so the work stays).
///
/// # Safety
/// The caller guarantees the instruction set of `V`.
#[inline(always)]
pub(crate) unsafe fn peak<V: Lanes>(iters: usize, x: &[V::E; 3]) -> V::E {
    // SAFETY: the pointers are to `x`'s elements; the instruction set is the caller's guarantee.
    unsafe {
        let (b, c) = (V::splat(&x[0]), V::splat(&x[1]));
        let mut acc = [V::splat(&x[2]); PEAK_CHAINS];
        for _ in 0..iters {
            for a in acc.iter_mut() {
                *a = V::mul_add(*a, b, c);
            }
        }
        let mut s = acc[0];
        for a in &acc[1..] {
            s = V::add(s, *a);
        }
        V::hsum(s)
    }
}

/// Floating-point operations of one [`peak`] loop iteration for `V` (a multiply-add counts two).
pub(crate) const fn peak_flops_per_iter<V: Lanes>() -> u64 {
    (PEAK_CHAINS * V::W * 2) as u64
}

/// The constants of one Adam / AMSGrad step, in the element type.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AdamStep<T> {
    pub b1: T,
    pub one_minus_b1: T,
    pub b2: T,
    pub one_minus_b2: T,
    pub c1: T,
    pub c2: T,
    pub lr: T,
    pub eps: T,
}

/// One Adam / AMSGrad step over the first `n − n % W` elements; returns how many it did. Element by
/// element, with the scalar formula's operations in its order (no fused multiply-add):
/// `m ← b₁m + (1−b₁)g`, `v ← b₂v + ((1−b₂)g)g`, `v̂ ← max(v̂, v)` (AMSGrad: `vmax` non-null),
/// `p ← p − (lr·(m·c₁)) / (√(v̂·c₂) + ε)` — so every instruction set gives the same bits.
///
/// # Safety
/// `g`, `m`, `v`, `p` (and `vmax` unless null) hold `n` valid elements; the instruction set of `V`.
#[inline(always)]
pub(crate) unsafe fn adam<V: Lanes>(
    n: usize,
    k: &AdamStep<V::E>,
    g: *const V::E,
    m: *mut V::E,
    v: *mut V::E,
    vmax: *mut V::E,
    p: *mut V::E,
) -> usize {
    // SAFETY (whole function): every offset stays below `n`; the caller guarantees the rest.
    unsafe {
        let (b1, ob1, b2, ob2) =
            (V::splat(&k.b1), V::splat(&k.one_minus_b1), V::splat(&k.b2), V::splat(&k.one_minus_b2));
        let (c1, c2, lr, eps) = (V::splat(&k.c1), V::splat(&k.c2), V::splat(&k.lr), V::splat(&k.eps));
        let mut i = 0;
        while i + V::W <= n {
            let gi = V::load(g.add(i));
            let mi = V::add(V::mul(b1, V::load(m.add(i))), V::mul(ob1, gi));
            let vi = V::add(V::mul(b2, V::load(v.add(i))), V::mul(V::mul(ob2, gi), gi));
            V::store(m.add(i), mi);
            V::store(v.add(i), vi);
            let vv = if vmax.is_null() {
                vi
            } else {
                let vm = V::max(V::load(vmax.add(i)), vi);
                V::store(vmax.add(i), vm);
                vm
            };
            let step = V::div(V::mul(lr, V::mul(mi, c1)), V::add(V::sqrt(V::mul(vv, c2)), eps));
            V::store(p.add(i), V::sub(V::load(p.add(i)), step));
            i += V::W;
        }
        i
    }
}
