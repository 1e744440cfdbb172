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
        if MR > 3 {
            while i + 3 <= m {
                block::<V, 3, NR, false>(kc, a.add(i * rsa), rsa, csa, b, rsb, c.add(i * rsc), rsc, accumulate);
                i += 3;
            }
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
/// contiguous along the summed index), `C(i, j) = c[i·rsc + j]`. Suited to a narrow `n` (the heads).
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
    accumulate: bool,
) {
    // SAFETY: the caller guarantees the addresses; every offset below stays inside the shapes.
    unsafe {
        let kv = k - k % V::W;
        let mut i0 = 0;
        // The heads (four outputs, `C` rows contiguous): four rows at once share the loads of `B`,
        // and their sixteen sums are reduced together; each output sums the same products in the
        // same order as the row-by-row loop below, so the bits are the same.
        if V::NT_4X4 && n == 4 && rsc == 4 && kv == k {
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
                    *cp.add(q) = if accumulate { *cp.add(q) + v } else { v };
                }
                i0 += 4;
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
                    let cp = c.add(i * rsc + j + t);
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
                let cp = c.add(i * rsc + j);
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
