//! Batched kernels of the DeLaN network: matrix products and activation passes, with explicit SIMD.
//!
//! The training workload is dominated by `(3·B × 64) · (64 × 64)` products (the value stream and the
//! two `∂/∂q` tangent streams, forward and backward). Each kernel exists for
//!
//! * x86-64 **AVX-512** (F/DQ/VL/BW) and **AVX2 + FMA**, selected at run time by CPUID (no `std`
//!   needed, so the selection works in every build of the core),
//! * wasm32 **SIMD128** when the crate is compiled with `target-feature=+simd128` (the repository's
//!   `.cargo/config.toml` does this),
//! * a portable **scalar** fallback,
//!
//! and every variant is checked against a naive reference in the tests. The matrix products are
//! register-blocked (`6 × 64` `f32` tiles on AVX-512) with `B` panels of `KC` rows (the private `lanes` module) kept in
//! L1. The activation passes: on x86 the `f32` softplus forward is written over the lanes with fused
//! multiply-adds (`lanes::softplus3`, four registers at a time; elsewhere, and for `tanh` and `f64`,
//! branch-free scalar code that the compiler vectorises inside the same `#[target_feature]` wrappers);
//! the backward pass is one explicit-lane pass on every SIMD instruction set (`lanes::act_backward`,
//! the portable formula's operations in their order).
//!
//! Results of different instruction sets differ in the last bits (fused vs separate multiply-add,
//! summation order); a given instruction set is deterministic.

pub(crate) mod act;
mod lanes;
#[cfg(target_arch = "wasm32")]
mod wasm;
#[cfg(target_arch = "x86_64")]
mod x86;

use super::config::Activation;
use super::Real;
use alloc::vec::Vec;
use core::sync::atomic::{AtomicU8, Ordering};

/// An instruction set the kernels can run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Isa {
    /// Portable scalar code (whatever the compiler makes of it for the baseline target).
    Scalar,
    /// wasm32 SIMD128.
    Simd128,
    /// x86-64 AVX2 with FMA.
    Avx2,
    /// x86-64 AVX-512 (F, DQ, VL, BW).
    Avx512,
}

impl Isa {
    /// Short lower-case name (`scalar`, `simd128`, `avx2`, `avx512`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Scalar => "scalar",
            Self::Simd128 => "simd128",
            Self::Avx2 => "avx2",
            Self::Avx512 => "avx512",
        }
    }

    /// Parse [`name`](Self::name).
    pub fn from_name(s: &str) -> Option<Self> {
        [Self::Scalar, Self::Simd128, Self::Avx2, Self::Avx512].into_iter().find(|i| i.name() == s)
    }

    /// Every instruction set this machine (or this build, for wasm) can run, scalar first.
    pub fn available() -> Vec<Isa> {
        // Only the targets with vector kernels push more (bare metal keeps the scalar one).
        #[cfg_attr(
            not(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128"))),
            allow(unused_mut)
        )]
        let mut v = alloc::vec![Isa::Scalar];
        #[cfg(target_arch = "x86_64")]
        {
            let d = detected();
            if d >= 1 {
                v.push(Isa::Avx2);
            }
            if d >= 2 {
                v.push(Isa::Avx512);
            }
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        v.push(Isa::Simd128);
        v
    }

    /// True if this machine can run the instruction set.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => detected() >= 1,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => detected() >= 2,
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 => true,
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }
}

#[cfg(target_arch = "x86_64")]
static DETECTED: AtomicU8 = AtomicU8::new(u8::MAX);

#[cfg(target_arch = "x86_64")]
fn detected() -> u8 {
    let d = DETECTED.load(Ordering::Relaxed);
    if d != u8::MAX {
        return d;
    }
    let d = x86::detect();
    DETECTED.store(d, Ordering::Relaxed);
    d
}

/// Upper limit on the instruction set [`best`] picks (`u8::MAX` = no limit).
static LIMIT: AtomicU8 = AtomicU8::new(u8::MAX);

/// Cap the instruction set the network uses (for benchmarks comparing them); `None` removes the cap.
/// Process-wide; results of the kernels never depend on it beyond the last bits.
pub fn set_isa_limit(limit: Option<Isa>) {
    LIMIT.store(limit.map_or(u8::MAX, |i| i as u8), Ordering::Relaxed);
}

/// The fastest available instruction set (under the limit of [`set_isa_limit`]).
pub fn best() -> Isa {
    let limit = LIMIT.load(Ordering::Relaxed);
    Isa::available().into_iter().filter(|i| (*i as u8) <= limit).max().unwrap_or(Isa::Scalar)
}

/// The cached choice of [`best`] (recomputed when the limit changes); used on hot paths.
#[inline]
pub(crate) fn current() -> Isa {
    static CACHE: AtomicU8 = AtomicU8::new(u8::MAX);
    static CACHE_LIMIT: AtomicU8 = AtomicU8::new(u8::MAX - 1);
    let limit = LIMIT.load(Ordering::Relaxed);
    if CACHE_LIMIT.load(Ordering::Relaxed) == limit {
        let c = CACHE.load(Ordering::Relaxed);
        if let Some(i) = [Isa::Scalar, Isa::Simd128, Isa::Avx2, Isa::Avx512].into_iter().find(|i| *i as u8 == c) {
            return i;
        }
    }
    let b = best();
    CACHE.store(b as u8, Ordering::Relaxed);
    CACHE_LIMIT.store(limit, Ordering::Relaxed);
    b
}

/// `s` as a slice of `T`: the same elements, for a caller that has matched `R` to `T` ([`is_f32`]).
///
/// # Safety
/// `R` and `T` must be the same type.
#[cfg_attr(not(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128"))), allow(dead_code))]
#[inline(always)]
pub(crate) unsafe fn same<R, T>(s: &[R]) -> &[T] {
    // SAFETY: the caller guarantees `R = T`.
    unsafe { core::slice::from_raw_parts(s.as_ptr().cast(), s.len()) }
}

/// [`same`] for a mutable slice.
///
/// # Safety
/// `R` and `T` must be the same type.
#[cfg_attr(not(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128"))), allow(dead_code))]
#[inline(always)]
pub(crate) unsafe fn same_mut<R, T>(s: &mut [R]) -> &mut [T] {
    // SAFETY: the caller guarantees `R = T`.
    unsafe { core::slice::from_raw_parts_mut(s.as_mut_ptr().cast(), s.len()) }
}

#[inline(always)]
pub(crate) fn is_f32<R: Real>() -> bool {
    core::any::TypeId::of::<R>() == core::any::TypeId::of::<f32>()
}

fn check_gemm(
    m: usize,
    n: usize,
    k: usize,
    la: usize,
    rsa: usize,
    csa: usize,
    lb: usize,
    rsb: usize,
    lc: usize,
    rsc: usize,
) {
    if m == 0 || n == 0 {
        return;
    }
    // Checked arithmetic: shapes whose extents overflow `usize` are refused, not wrapped.
    let extent =
        |rows: usize, stride: usize, cols: usize| (rows - 1).checked_mul(stride).and_then(|x| x.checked_add(cols));
    assert!(extent(m, rsc, n).is_some_and(|e| e <= lc), "gemm: C too short");
    if k > 0 {
        let a_end = (m - 1).checked_mul(rsa).and_then(|x| (k - 1).checked_mul(csa).and_then(|y| x.checked_add(y)));
        assert!(a_end.is_some_and(|e| e < la), "gemm: A too short");
        assert!(extent(k, rsb, n).is_some_and(|e| e <= lb), "gemm: B too short");
    }
}

/// `C (=|+=) A · B`, `C` `m × n`: `A(i, p) = a[i·rsa + p·csa]`, `B(p, j) = b[p·rsb + j]`,
/// `C(i, j) = c[i·rsc + j]`; `accumulate` adds to `C` instead of overwriting it.
///
/// # Panics
/// If a slice is too short for the shapes and strides (a programming error).
pub fn gemm<R: Real>(
    isa: Isa,
    m: usize,
    n: usize,
    k: usize,
    a: &[R],
    rsa: usize,
    csa: usize,
    b: &[R],
    rsb: usize,
    c: &mut [R],
    rsc: usize,
    accumulate: bool,
) {
    check_gemm(m, n, k, a.len(), rsa, csa, b.len(), rsb, c.len(), rsc);
    if m == 0 || n == 0 {
        return;
    }
    let (a, b, c) = (a.as_ptr(), b.as_ptr(), c.as_mut_ptr());
    // SAFETY: bounds checked above; each arm runs only where its instruction set is available.
    unsafe {
        match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if detected() >= 2 => x86::gemm_avx512(m, n, k, a, rsa, csa, b, rsb, c, rsc, accumulate),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if detected() >= 1 => x86::gemm_avx2(m, n, k, a, rsa, csa, b, rsb, c, rsc, accumulate),
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 => {
                if is_f32::<R>() {
                    lanes::gemm::<wasm::F32x4, 2, 4>(
                        m,
                        n,
                        k,
                        a.cast(),
                        rsa,
                        csa,
                        b.cast(),
                        rsb,
                        c.cast(),
                        rsc,
                        accumulate,
                    )
                } else {
                    lanes::gemm::<wasm::F64x2, 3, 4>(
                        m,
                        n,
                        k,
                        a.cast(),
                        rsa,
                        csa,
                        b.cast(),
                        rsb,
                        c.cast(),
                        rsc,
                        accumulate,
                    )
                }
            }
            _ => {
                if is_f32::<R>() {
                    lanes::gemm::<lanes::Scalar<f32>, 4, 4>(
                        m,
                        n,
                        k,
                        a.cast(),
                        rsa,
                        csa,
                        b.cast(),
                        rsb,
                        c.cast(),
                        rsc,
                        accumulate,
                    )
                } else {
                    lanes::gemm::<lanes::Scalar<f64>, 4, 4>(
                        m,
                        n,
                        k,
                        a.cast(),
                        rsa,
                        csa,
                        b.cast(),
                        rsb,
                        c.cast(),
                        rsc,
                        accumulate,
                    )
                }
            }
        }
    }
}

/// `C (=|+=) A · Bᵀ`, `C` `m × n`: `A(i, p) = a[i·lda + p]`, `B(j, p) = b[j·ldb + p]`,
/// `C(i, j) = c[i·rsc + j·csc]`.
///
/// # Panics
/// If a slice is too short for the shapes and strides (a programming error).
pub fn gemm_nt<R: Real>(
    isa: Isa,
    m: usize,
    n: usize,
    k: usize,
    a: &[R],
    lda: usize,
    b: &[R],
    ldb: usize,
    c: &mut [R],
    rsc: usize,
    csc: usize,
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    let extent =
        |rows: usize, stride: usize, cols: usize| (rows - 1).checked_mul(stride).and_then(|x| x.checked_add(cols));
    let c_end = (m - 1).checked_mul(rsc).and_then(|x| (n - 1).checked_mul(csc).and_then(|y| x.checked_add(y)));
    assert!(c_end.is_some_and(|e| e < c.len()), "gemm_nt: C too short");
    assert!(
        extent(m, lda, k).is_some_and(|e| e <= a.len()) && extent(n, ldb, k).is_some_and(|e| e <= b.len()),
        "gemm_nt: A or B too short"
    );
    let (a, b, c) = (a.as_ptr(), b.as_ptr(), c.as_mut_ptr());
    // SAFETY: bounds checked above; each arm runs only where its instruction set is available.
    unsafe {
        match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if detected() >= 2 => x86::gemm_nt_avx512(m, n, k, a, lda, b, ldb, c, rsc, csc, accumulate),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if detected() >= 1 => x86::gemm_nt_avx2(m, n, k, a, lda, b, ldb, c, rsc, csc, accumulate),
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 => {
                if is_f32::<R>() {
                    lanes::gemm_nt::<wasm::F32x4>(m, n, k, a.cast(), lda, b.cast(), ldb, c.cast(), rsc, csc, accumulate)
                } else {
                    lanes::gemm_nt::<wasm::F64x2>(m, n, k, a.cast(), lda, b.cast(), ldb, c.cast(), rsc, csc, accumulate)
                }
            }
            _ => {
                if is_f32::<R>() {
                    lanes::gemm_nt::<lanes::Scalar<f32>>(
                        m,
                        n,
                        k,
                        a.cast(),
                        lda,
                        b.cast(),
                        ldb,
                        c.cast(),
                        rsc,
                        csc,
                        accumulate,
                    )
                } else {
                    lanes::gemm_nt::<lanes::Scalar<f64>>(
                        m,
                        n,
                        k,
                        a.cast(),
                        lda,
                        b.cast(),
                        ldb,
                        c.cast(),
                        rsc,
                        csc,
                        accumulate,
                    )
                }
            }
        }
    }
}

/// Whether [`act_forward`] stores `σ''` for `act` (tanh, whose `σ'' = −2 t σ'` needs the sign of
/// `t`), rather than leaving it to [`act_backward`] to recompute from `σ'` (softplus: `σ'(1 − σ')`; one
/// stream fewer to write and read, a training step ≈ 2 % faster, BENCHMARKS.md, fifth stop).
pub fn stores_second(act: Activation) -> bool {
    act::stores_second(act)
}

/// Activation of one layer: the value stream's `h = σ(pre + bias)`, `d1 = σ'` and, for an activation
/// whose backward needs it stored ([`stores_second`]: tanh), `d2 = σ''` over `rows × w` (softplus
/// leaves `d2`, which may be empty, alone: [`act_backward`] recomputes its `σ''` from `σ'`), and the
/// tangent streams `t_k = d1 ⊙ u_k` (`u`, `t`: whole blocks of `rows · w` each, none for `u = t = []`)
/// in the same pass.
#[allow(unused_unsafe, clippy::too_many_arguments)] // no unsafe arm on targets without SIMD dispatch
pub fn act_forward<R: Real>(
    isa: Isa,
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
    assert_eq!(u.len(), t.len(), "act_forward: tangent inputs and outputs");
    // SAFETY: each arm runs only where its instruction set is available.
    unsafe {
        match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if detected() >= 2 => x86::act_forward_avx512(act, rows, w, pre, bias, h, d1, d2, u, t),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if detected() >= 1 => x86::act_forward_avx2(act, rows, w, pre, bias, h, d1, d2, u, t),
            _ => act::forward(act, rows, w, pre, bias, h, d1, d2, u, t),
        }
    }
}

/// Ask the cache hierarchy for the line that holds `x`, ahead of its use: x86-64's `prefetcht0`; in
/// wasm, which has no prefetch, a load whose value is dropped (volatile, so that it stays: the
/// processor still overlaps such independent misses); nothing elsewhere. No value, and so no bit,
/// changes.
#[inline(always)]
pub(crate) fn prefetch<T: Copy>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing into the program and never faults; `x` is a live reference.
    unsafe {
        core::arch::x86_64::_mm_prefetch::<{ core::arch::x86_64::_MM_HINT_T0 }>((x as *const T).cast());
    }
    #[cfg(target_arch = "wasm32")]
    // SAFETY: `x` is a live reference to an initialised `Copy` value.
    unsafe {
        let _ = core::ptr::read_volatile(x);
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "wasm32")))]
    let _ = x;
}

/// A computation whose `#[inline(always)]` [`run`](Kernel::run) the wrappers of [`run_kernel`]
/// compile for one instruction set (as the activation passes are): element-wise code over
/// [`Pack`](super::lanewise::Pack)s becomes that set's vector instructions.
pub(crate) trait Kernel {
    /// The computation (annotate the implementation `#[inline(always)]`).
    fn run(&mut self);
}

/// Run `k` compiled for `isa` (the portable build where `isa` is not available).
#[allow(unused_unsafe)] // no unsafe arm on targets without SIMD dispatch
pub(crate) fn run_kernel<K: Kernel>(isa: Isa, k: &mut K) {
    // SAFETY: each arm runs only where its instruction set is available.
    unsafe {
        match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if detected() >= 2 => x86::run_avx512(k),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if detected() >= 1 => x86::run_avx2(k),
            _ => k.run(),
        }
    }
}

/// Backward through one layer's activation, in place. On entry `g = [h̄ ; t̄_1 … t̄_n_tan]` (blocks of
/// `len(d1)`), `u = [· ; u_1 … u_n_tan]` (the tangent pre-activations, same layout); on exit
/// `g = [ā ; ū_1 …]` with `ā = σ' ⊙ h̄ + σ'' ⊙ Σ_k u_k ⊙ t̄_k` and `ū_k = σ' ⊙ t̄_k`; and the layer's
/// bias gradient `gbias[j] += Σ_r ā[r·w + j]` over the rows of width `w = len(gbias)`, in row order
/// (nothing for an empty `gbias`). `σ''` is `d2` where [`act_forward`] stored it for `act`
/// ([`stores_second`]), else (softplus, `d2` empty) `σ'(1 − σ')`.
#[allow(unused_unsafe, clippy::too_many_arguments)] // no unsafe arm on targets without SIMD dispatch
pub fn act_backward<R: Real>(
    isa: Isa,
    act: Activation,
    n_tan: usize,
    u: &[R],
    d1: &[R],
    d2: &[R],
    g: &mut [R],
    gbias: &mut [R],
) {
    assert!(gbias.is_empty() || d1.len() % gbias.len() == 0, "act_backward: rows of width len(gbias)");
    // An empty `d2` means "recompute softplus's `σ''`": a tanh caller that forgot its `σ''` must not get
    // softplus's silently.
    assert_eq!(stores_second(act), !d2.is_empty(), "act_backward: {act:?} with σ'' stored: {}", !d2.is_empty());
    // SAFETY: each arm runs only where its instruction set is available.
    unsafe {
        match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if detected() >= 2 => x86::act_backward_avx512(n_tan, u, d1, d2, g, gbias),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if detected() >= 1 => x86::act_backward_avx2(n_tan, u, d1, d2, g, gbias),
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 => {
                if is_f32::<R>() {
                    lanes::act_backward::<wasm::F32x4>(n_tan, same(u), same(d1), same(d2), same_mut(g), same_mut(gbias))
                } else {
                    lanes::act_backward::<wasm::F64x2>(n_tan, same(u), same(d1), same(d2), same_mut(g), same_mut(gbias))
                }
            }
            _ => act::backward(n_tan, u, d1, d2, g, gbias),
        }
    }
}

/// One Adam / AMSGrad update, element-wise and vectorised, with the scalar formula's operations in its
/// order, so that every instruction set gives the same bits: `m ← β₁m + (1−β₁)g`,
/// `v ← β₂v + ((1−β₂)g)g`, `v̂ ← max(v̂, v)` (AMSGrad, when `v_max` is not empty), and
/// `p ← p − (lr·(m·c₁)) / (√(v̂·c₂) + ε)` with the bias corrections `c₁ = 1/(1−β₁ᵗ)`, `c₂ = 1/(1−β₂ᵗ)`.
///
/// # Panics
/// If the slices' lengths differ (`v_max` may be empty).
#[allow(clippy::too_many_arguments, unused_unsafe)]
pub fn adam_step<R: Real>(
    isa: Isa,
    [beta1, beta2, c1, c2, lr, eps]: [f64; 6],
    grad: &[R],
    m: &mut [R],
    v: &mut [R],
    v_max: &mut [R],
    params: &mut [R],
) {
    let n = params.len();
    assert!(
        grad.len() == n && m.len() == n && v.len() == n && (v_max.is_empty() || v_max.len() == n),
        "adam_step: slices of different lengths"
    );
    let (b1, b2) = (R::from_f64(beta1), R::from_f64(beta2));
    let k = lanes::AdamStep {
        b1,
        one_minus_b1: R::ONE - b1,
        b2,
        one_minus_b2: R::ONE - b2,
        c1: R::from_f64(c1),
        c2: R::from_f64(c2),
        lr: R::from_f64(lr),
        eps: R::from_f64(eps),
    };
    let vmax = if v_max.is_empty() { core::ptr::null_mut() } else { v_max.as_mut_ptr() };
    let (g, mp, vp, pp) = (grad.as_ptr(), m.as_mut_ptr(), v.as_mut_ptr(), params.as_mut_ptr());
    // SAFETY: the lengths are checked above; each arm runs only where its instruction set is available.
    unsafe {
        let done = match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if detected() >= 2 => x86::adam_avx512(n, &k, g, mp, vp, vmax, pp),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if detected() >= 1 => x86::adam_avx2(n, &k, g, mp, vp, vmax, pp),
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 => {
                if is_f32::<R>() {
                    let k: &lanes::AdamStep<f32> = &*(&k as *const lanes::AdamStep<R>).cast();
                    lanes::adam::<wasm::F32x4>(n, k, g.cast(), mp.cast(), vp.cast(), vmax.cast(), pp.cast())
                } else {
                    let k: &lanes::AdamStep<f64> = &*(&k as *const lanes::AdamStep<R>).cast();
                    lanes::adam::<wasm::F64x2>(n, k, g.cast(), mp.cast(), vp.cast(), vmax.cast(), pp.cast())
                }
            }
            _ => 0,
        };
        // The rest (and everything on the scalar path), one element at a time: the same operations.
        let (g, mp, vp, pp) = (g.add(done), mp.add(done), vp.add(done), pp.add(done));
        let vmax = if vmax.is_null() { vmax } else { vmax.add(done) };
        if is_f32::<R>() {
            let k: &lanes::AdamStep<f32> = &*(&k as *const lanes::AdamStep<R>).cast();
            lanes::adam::<lanes::Scalar<f32>>(n - done, k, g.cast(), mp.cast(), vp.cast(), vmax.cast(), pp.cast());
        } else {
            let k: &lanes::AdamStep<f64> = &*(&k as *const lanes::AdamStep<R>).cast();
            lanes::adam::<lanes::Scalar<f64>>(n - done, k, g.cast(), mp.cast(), vp.cast(), vmax.cast(), pp.cast());
        }
    }
}

/// The `f32` multiply-add peak of one thread on instruction set `isa`: `iters` iterations of
/// independent register-only multiply-add chains (the roofline the products are measured against;
/// time it in the shell). Returns a checksum (keep it, or the work may be optimised away) and the
/// floating-point operations done (a multiply-add counts two; wasm's is a multiply and an add). For
/// [`Isa::Scalar`] it is the scalar loop's rate, no bound for the scalar kernels (the compiler
/// vectorises their products for the baseline target).
#[allow(unused_unsafe)] // no unsafe arm on targets without SIMD dispatch
pub fn multiply_add_peak(isa: Isa, iters: usize) -> (f32, u64) {
    // Inputs the compiler cannot see through: a contraction towards the fixed point `c / (1 − b)`.
    let x = core::hint::black_box([0.999_999_f32, 1.0e-7, 1.0]);
    // SAFETY: each arm runs only where its instruction set is available.
    unsafe {
        match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if detected() >= 2 => x86::peak_avx512(iters, &x),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if detected() >= 1 => x86::peak_avx2(iters, &x),
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 => {
                (lanes::peak::<wasm::F32x4>(iters, &x), iters as u64 * lanes::peak_flops_per_iter::<wasm::F32x4>())
            }
            _ => (
                lanes::peak::<lanes::Scalar<f32>>(iters, &x),
                iters as u64 * lanes::peak_flops_per_iter::<lanes::Scalar<f32>>(),
            ),
        }
    }
}

/// Naive triple-loop `C (=|+=) A · B` in `f64`, the reference the kernels are tested against.
pub fn gemm_reference<R: Real>(
    m: usize,
    n: usize,
    k: usize,
    a: &[R],
    rsa: usize,
    csa: usize,
    b: &[R],
    rsb: usize,
    c: &mut [R],
    rsc: usize,
    accumulate: bool,
) {
    for i in 0..m {
        for j in 0..n {
            let mut s = 0.0;
            for p in 0..k {
                s += a[i * rsa + p * csa].to_f64() * b[p * rsb + j].to_f64();
            }
            let cp = &mut c[i * rsc + j];
            *cp = if accumulate { R::from_f64(cp.to_f64() + s) } else { R::from_f64(s) };
        }
    }
}
