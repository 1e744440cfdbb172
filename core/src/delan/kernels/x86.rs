//! x86-64 kernels: AVX2 + FMA (256-bit) and AVX-512 (512-bit), selected at run time.
//!
//! The AVX-512 intrinsics are stable since Rust 1.89; the workspace still declares 1.85 as its MSRV
//! (the pinned toolchain is 1.95), hence the `incompatible_msrv` allowance on this module.
#![allow(clippy::incompatible_msrv)]

use super::lanes::{self, Lanes};
use crate::delan::config::Activation;
use crate::delan::Real;
use core::arch::x86_64::*;

macro_rules! x86_lanes {
    ($name:ident, $reg:ty, $t:ty, $w:expr, regs = $regs:expr,
     zero = $zero:ident, splat = $splat:ident, load = $load:ident, store = $store:ident,
     fma = $fma:ident, add = $add:ident, mul = $mul:ident, sub = $sub:ident, div = $div:ident,
     sqrt = $sqrt:ident, max = $max:ident, hsum = |$v:ident| $hsum:expr
     $(, hsum_4x4 = |$acc:ident| $hsum16:expr)?
     $(, hsum_4 = |$acc4:ident| $hsum4:expr)?) => {
        #[derive(Clone, Copy)]
        pub(crate) struct $name($reg);
        impl Lanes for $name {
            type E = $t;
            const W: usize = $w;
            const REGS: usize = $regs;
            #[inline(always)]
            unsafe fn zero() -> Self {
                // SAFETY: only reached inside functions compiled with the feature.
                Self(unsafe { $zero() })
            }
            #[inline(always)]
            unsafe fn splat(p: *const $t) -> Self {
                // SAFETY: the caller guarantees `p` and the feature.
                Self(unsafe { $splat(*p) })
            }
            #[inline(always)]
            unsafe fn load(p: *const $t) -> Self {
                // SAFETY: the caller guarantees `W` valid elements at `p` and the feature.
                Self(unsafe { $load(p) })
            }
            #[inline(always)]
            unsafe fn store(p: *mut $t, v: Self) {
                // SAFETY: the caller guarantees `W` valid elements at `p` and the feature.
                unsafe { $store(p, v.0) }
            }
            #[inline(always)]
            unsafe fn mul_add(a: Self, b: Self, c: Self) -> Self {
                // SAFETY: the caller guarantees the feature.
                Self(unsafe { $fma(a.0, b.0, c.0) })
            }
            #[inline(always)]
            unsafe fn add(a: Self, b: Self) -> Self {
                // SAFETY: the caller guarantees the feature.
                Self(unsafe { $add(a.0, b.0) })
            }
            #[inline(always)]
            unsafe fn hsum(v: Self) -> $t {
                let $v = v.0;
                // SAFETY: the caller guarantees the feature.
                unsafe { $hsum }
            }
            $(
                const NT_4X4: bool = true;
                #[inline(always)]
                unsafe fn hsum_4x4(acc: &[Self; 16]) -> [$t; 16] {
                    let $acc: [$reg; 16] = core::array::from_fn(|r| acc[r].0);
                    // SAFETY: the caller guarantees the feature.
                    unsafe { $hsum16 }
                }
            )?
            $(
                const NT_2X4: bool = true;
                #[inline(always)]
                unsafe fn hsum_4(acc: &[Self; 4]) -> [$t; 4] {
                    let $acc4: [$reg; 4] = [acc[0].0, acc[1].0, acc[2].0, acc[3].0];
                    // SAFETY: the caller guarantees the feature.
                    unsafe { $hsum4 }
                }
            )?
            #[inline(always)]
            unsafe fn mul(a: Self, b: Self) -> Self {
                // SAFETY: the caller guarantees the feature.
                Self(unsafe { $mul(a.0, b.0) })
            }
            #[inline(always)]
            unsafe fn sub(a: Self, b: Self) -> Self {
                // SAFETY: the caller guarantees the feature.
                Self(unsafe { $sub(a.0, b.0) })
            }
            #[inline(always)]
            unsafe fn div(a: Self, b: Self) -> Self {
                // SAFETY: the caller guarantees the feature.
                Self(unsafe { $div(a.0, b.0) })
            }
            #[inline(always)]
            unsafe fn sqrt(a: Self) -> Self {
                // SAFETY: the caller guarantees the feature.
                Self(unsafe { $sqrt(a.0) })
            }
            #[inline(always)]
            unsafe fn max(a: Self, b: Self) -> Self {
                // SAFETY: the caller guarantees the feature (`max` returns `b` on NaN or equal zeros).
                Self(unsafe { $max(a.0, b.0) })
            }
        }
    };
}

x86_lanes!(
    Avx2F32,
    __m256,
    f32,
    8,
    regs = 16,
    zero = _mm256_setzero_ps,
    splat = _mm256_set1_ps,
    load = _mm256_loadu_ps,
    store = _mm256_storeu_ps,
    fma = _mm256_fmadd_ps,
    add = _mm256_add_ps,
    mul = _mm256_mul_ps,
    sub = _mm256_sub_ps,
    div = _mm256_div_ps,
    sqrt = _mm256_sqrt_ps,
    max = _mm256_max_ps,
    // Lanes `l` and `l + 4`, then `+ 2`, `+ 1` (the order `hsum_4` reproduces).
    hsum = |v| {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_add_ss(s, _mm_shuffle_ps::<1>(s, s));
        _mm_cvtss_f32(s)
    },
    // The same three steps on four at once: the 128-bit halves of pairs (distance 4), then lanes
    // `0, 1` with `2, 3` of each half (distance 2), then lane pairs (1); lanes 0, 4, 1, 5 of the last
    // hold the sums of `a[0]`, `a[1]`, `a[2]`, `a[3]`.
    hsum_4 = |a| {
        let ab = _mm256_add_ps(_mm256_permute2f128_ps::<0x20>(a[0], a[1]), _mm256_permute2f128_ps::<0x31>(a[0], a[1]));
        let cd = _mm256_add_ps(_mm256_permute2f128_ps::<0x20>(a[2], a[3]), _mm256_permute2f128_ps::<0x31>(a[2], a[3]));
        let t = _mm256_add_ps(_mm256_shuffle_ps::<0x44>(ab, cd), _mm256_shuffle_ps::<0xEE>(ab, cd));
        let u = _mm256_add_ps(_mm256_shuffle_ps::<0x88>(t, t), _mm256_shuffle_ps::<0xDD>(t, t));
        let mut out = [0.0_f32; 8];
        _mm256_storeu_ps(out.as_mut_ptr(), u);
        [out[0], out[4], out[1], out[5]]
    }
);
x86_lanes!(
    Avx2F64,
    __m256d,
    f64,
    4,
    regs = 16,
    zero = _mm256_setzero_pd,
    splat = _mm256_set1_pd,
    load = _mm256_loadu_pd,
    store = _mm256_storeu_pd,
    fma = _mm256_fmadd_pd,
    add = _mm256_add_pd,
    mul = _mm256_mul_pd,
    sub = _mm256_sub_pd,
    div = _mm256_div_pd,
    sqrt = _mm256_sqrt_pd,
    max = _mm256_max_pd,
    hsum = |v| {
        let s = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
        let s = _mm_add_sd(s, _mm_unpackhi_pd(s, s));
        _mm_cvtsd_f64(s)
    }
);
x86_lanes!(
    Avx512F32,
    __m512,
    f32,
    16,
    regs = 32,
    zero = _mm512_setzero_ps,
    splat = _mm512_set1_ps,
    load = _mm512_loadu_ps,
    store = _mm512_storeu_ps,
    fma = _mm512_fmadd_ps,
    add = _mm512_add_ps,
    mul = _mm512_mul_ps,
    sub = _mm512_sub_ps,
    div = _mm512_div_ps,
    sqrt = _mm512_sqrt_ps,
    max = _mm512_max_ps,
    // Lanes `l` and `l + 8`, then `+ 4`, `+ 2`, `+ 1` (the order `hsum_4x4` reproduces).
    hsum = |v| {
        let s = _mm512_add_ps(v, _mm512_shuffle_f32x4::<0x4E>(v, v));
        let s = _mm512_add_ps(s, _mm512_shuffle_f32x4::<0xB1>(s, s));
        let s = _mm512_add_ps(s, _mm512_permute_ps::<0x4E>(s));
        let s = _mm512_add_ps(s, _mm512_permute_ps::<0xB1>(s));
        _mm512_cvtss_f32(s)
    },
    // The same four steps on all sixteen at once, each step halving the vectors: pairs of
    // 256-bit halves (distance 8), of 128-bit quarters (4), of lane pairs (2), of lanes (1); lane
    // `4c + k` of the last holds the sum of `acc[4k + c]`, put in order by one permutation.
    hsum_4x4 = |a| {
        let b: [__m512; 8] = core::array::from_fn(|t| {
            let (x, y) = (a[2 * t], a[2 * t + 1]);
            _mm512_add_ps(_mm512_shuffle_f32x4::<0x44>(x, y), _mm512_shuffle_f32x4::<0xEE>(x, y))
        });
        let c: [__m512; 4] = core::array::from_fn(|u| {
            let (x, y) = (b[2 * u], b[2 * u + 1]);
            _mm512_add_ps(_mm512_shuffle_f32x4::<0x88>(x, y), _mm512_shuffle_f32x4::<0xDD>(x, y))
        });
        let d: [__m512; 2] = core::array::from_fn(|v| {
            let (x, y) = (c[2 * v], c[2 * v + 1]);
            _mm512_add_ps(_mm512_shuffle_ps::<0x44>(x, y), _mm512_shuffle_ps::<0xEE>(x, y))
        });
        let e = _mm512_add_ps(_mm512_shuffle_ps::<0x88>(d[0], d[1]), _mm512_shuffle_ps::<0xDD>(d[0], d[1]));
        let idx = _mm512_setr_epi32(0, 4, 8, 12, 1, 5, 9, 13, 2, 6, 10, 14, 3, 7, 11, 15);
        let mut out = [0.0_f32; 16];
        _mm512_storeu_ps(out.as_mut_ptr(), _mm512_permutexvar_ps(idx, e));
        out
    }
);
x86_lanes!(
    Avx512F64,
    __m512d,
    f64,
    8,
    regs = 32,
    zero = _mm512_setzero_pd,
    splat = _mm512_set1_pd,
    load = _mm512_loadu_pd,
    store = _mm512_storeu_pd,
    fma = _mm512_fmadd_pd,
    add = _mm512_add_pd,
    mul = _mm512_mul_pd,
    sub = _mm512_sub_pd,
    div = _mm512_div_pd,
    sqrt = _mm512_sqrt_pd,
    max = _mm512_max_pd,
    hsum = |v| _mm512_reduce_add_pd(v)
);

impl lanes::Lanes32 for Avx2F32 {
    #[inline(always)]
    unsafe fn abs(a: Self) -> Self {
        // SAFETY: the caller guarantees the feature.
        Self(unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), a.0) })
    }
    #[inline(always)]
    unsafe fn select_nonneg(x: Self, a: Self, b: Self) -> Self {
        // SAFETY: the caller guarantees the feature.
        unsafe { Self(_mm256_blendv_ps(b.0, a.0, _mm256_cmp_ps::<_CMP_GE_OQ>(x.0, _mm256_setzero_ps()))) }
    }
    #[inline(always)]
    unsafe fn mul_pow2(p: Self, n: Self) -> Self {
        // SAFETY: the caller guarantees the feature; `n` is integral, so the conversion is exact.
        unsafe {
            let e = _mm256_slli_epi32::<23>(_mm256_add_epi32(_mm256_cvtps_epi32(n.0), _mm256_set1_epi32(127)));
            Self(_mm256_mul_ps(p.0, _mm256_castsi256_ps(e)))
        }
    }
}

impl lanes::Lanes32 for Avx512F32 {
    #[inline(always)]
    unsafe fn abs(a: Self) -> Self {
        // SAFETY: the caller guarantees the feature.
        Self(unsafe { _mm512_abs_ps(a.0) })
    }
    #[inline(always)]
    unsafe fn select_nonneg(x: Self, a: Self, b: Self) -> Self {
        // SAFETY: the caller guarantees the feature.
        unsafe { Self(_mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_GE_OQ>(x.0, _mm512_setzero_ps()), b.0, a.0)) }
    }
    #[inline(always)]
    unsafe fn mul_pow2(p: Self, n: Self) -> Self {
        // SAFETY: the caller guarantees the feature (`vscalefps`: `p · 2^⌊n⌋`, rounded once).
        Self(unsafe { _mm512_scalef_ps(p.0, n.0) })
    }
}

macro_rules! wrappers {
    ($feat:literal, $gemm:ident, $gemm_nt:ident, $act_f:ident, $act_b:ident, $run:ident,
     $l32:ty, $mr32:expr, $nr32:expr, $l64:ty, $mr64:expr, $nr64:expr) => {
        /// [`lanes::gemm`] for this instruction set.
        ///
        /// # Safety
        /// The CPU must support the feature; the pointers must satisfy [`lanes::gemm`].
        #[target_feature(enable = $feat)]
        pub(crate) unsafe fn $gemm<R: Real>(
            m: usize,
            n: usize,
            k: usize,
            a: *const R,
            rsa: usize,
            csa: usize,
            b: *const R,
            rsb: usize,
            c: *mut R,
            rsc: usize,
            acc: bool,
        ) {
            // SAFETY: forwarded; the element type is matched by name before the casts.
            unsafe {
                if super::is_f32::<R>() {
                    lanes::gemm::<$l32, $mr32, $nr32>(m, n, k, a.cast(), rsa, csa, b.cast(), rsb, c.cast(), rsc, acc)
                } else {
                    lanes::gemm::<$l64, $mr64, $nr64>(m, n, k, a.cast(), rsa, csa, b.cast(), rsb, c.cast(), rsc, acc)
                }
            }
        }

        /// [`lanes::gemm_nt`] for this instruction set.
        ///
        /// # Safety
        /// The CPU must support the feature; the pointers must satisfy [`lanes::gemm_nt`].
        #[target_feature(enable = $feat)]
        pub(crate) unsafe fn $gemm_nt<R: Real>(
            m: usize,
            n: usize,
            k: usize,
            a: *const R,
            lda: usize,
            b: *const R,
            ldb: usize,
            c: *mut R,
            rsc: usize,
            csc: usize,
            acc: bool,
        ) {
            // SAFETY: forwarded; the element type is matched by name before the casts.
            unsafe {
                if super::is_f32::<R>() {
                    lanes::gemm_nt::<$l32>(m, n, k, a.cast(), lda, b.cast(), ldb, c.cast(), rsc, csc, acc)
                } else {
                    lanes::gemm_nt::<$l64>(m, n, k, a.cast(), lda, b.cast(), ldb, c.cast(), rsc, csc, acc)
                }
            }
        }

        /// [`super::act::forward`] compiled for this instruction set (auto-vectorised); the `f32`
        /// softplus pass with explicit lanes ([`lanes::softplus_forward`]).
        ///
        /// # Safety
        /// The CPU must support the feature.
        #[target_feature(enable = $feat)]
        #[allow(clippy::too_many_arguments)]
        pub(crate) unsafe fn $act_f<R: Real>(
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
            if super::is_f32::<R>() && act == Activation::Softplus {
                // SAFETY: the element type is matched before the casts; the feature is the caller's.
                unsafe {
                    use super::{same as c, same_mut as m};
                    lanes::softplus_forward::<$l32, 4>(rows, w, c(pre), c(bias), m(h), m(d1), c(u), m(t))
                }
            } else {
                super::act::forward(act, rows, w, pre, bias, h, d1, d2, u, t)
            }
        }

        /// [`super::Kernel::run`] compiled for this instruction set (auto-vectorised).
        ///
        /// # Safety
        /// The CPU must support the feature.
        #[target_feature(enable = $feat)]
        pub(crate) unsafe fn $run<K: super::Kernel>(k: &mut K) {
            k.run()
        }

        /// [`super::act::backward`] in one pass a register at a time ([`lanes::act_backward`]).
        ///
        /// # Safety
        /// The CPU must support the feature.
        #[target_feature(enable = $feat)]
        pub(crate) unsafe fn $act_b<R: Real>(n_tan: usize, u: &[R], d1: &[R], d2: &[R], g: &mut [R], gbias: &mut [R]) {
            // SAFETY: the element type is matched before the casts; the feature is the caller's;
            // the shapes are those `act::backward` takes (checked by the callee).
            unsafe {
                use super::{same as c, same_mut as m};
                if super::is_f32::<R>() {
                    lanes::act_backward::<$l32>(n_tan, c(u), c(d1), c(d2), m(g), m(gbias))
                } else {
                    lanes::act_backward::<$l64>(n_tan, c(u), c(d1), c(d2), m(g), m(gbias))
                }
            }
        }
    };
}

wrappers!(
    "avx2,fma",
    gemm_avx2,
    gemm_nt_avx2,
    act_forward_avx2,
    act_backward_avx2,
    run_avx2,
    Avx2F32,
    6,
    2,
    Avx2F64,
    6,
    2
);
wrappers!(
    "avx512f,avx512dq,avx512vl,avx512bw,avx2,fma",
    gemm_avx512,
    gemm_nt_avx512,
    act_forward_avx512,
    act_backward_avx512,
    run_avx512,
    Avx512F32,
    6,
    4,
    Avx512F64,
    6,
    4
);

/// What the CPU supports, by CPUID (no `std` needed): `2` = AVX-512 (F, DQ, VL, BW) with OS support,
/// `1` = AVX2 + FMA, `0` = neither.
pub(crate) fn detect() -> u8 {
    #[target_feature(enable = "xsave")]
    unsafe fn xcr0() -> u64 {
        // SAFETY: only called after CPUID reported OSXSAVE.
        unsafe { _xgetbv(0) }
    }
    #[allow(unused_unsafe)]
    // SAFETY: CPUID exists on every x86-64 CPU; XGETBV only after CPUID reports OSXSAVE.
    unsafe {
        let max_leaf = __cpuid(0).eax;
        let l1 = __cpuid(1);
        let fma = l1.ecx & (1 << 12) != 0;
        let osxsave = l1.ecx & (1 << 27) != 0;
        let avx = l1.ecx & (1 << 28) != 0;
        if max_leaf < 7 || !(fma && osxsave && avx) {
            return 0;
        }
        let xcr0 = xcr0();
        if xcr0 & 0x6 != 0x6 {
            return 0;
        }
        let l7 = __cpuid_count(7, 0);
        let avx2 = l7.ebx & (1 << 5) != 0;
        let f = l7.ebx & (1 << 16) != 0;
        let dq = l7.ebx & (1 << 17) != 0;
        let bw = l7.ebx & (1 << 30) != 0;
        let vl = l7.ebx & (1 << 31) != 0;
        if avx2 && f && dq && bw && vl && xcr0 & 0xe6 == 0xe6 {
            2
        } else if avx2 {
            1
        } else {
            0
        }
    }
}

macro_rules! step_wrappers {
    ($feat:literal, $peak:ident, $adam:ident, $l32:ty, $l64:ty) => {
        /// [`lanes::peak`] on this instruction set (`f32`); returns the checksum and the operations done.
        ///
        /// # Safety
        /// The CPU must support the feature.
        #[target_feature(enable = $feat)]
        pub(crate) unsafe fn $peak(iters: usize, x: &[f32; 3]) -> (f32, u64) {
            // SAFETY: the feature is enabled on this function.
            (unsafe { lanes::peak::<$l32>(iters, x) }, iters as u64 * lanes::peak_flops_per_iter::<$l32>())
        }

        /// [`lanes::adam`] on this instruction set (`f32` or `f64` by `R`); returns how many elements
        /// it did.
        ///
        /// # Safety
        /// The CPU must support the feature; the pointers must satisfy [`lanes::adam`].
        #[target_feature(enable = $feat)]
        pub(crate) unsafe fn $adam<R: Real>(
            n: usize,
            k: &lanes::AdamStep<R>,
            g: *const R,
            m: *mut R,
            v: *mut R,
            vmax: *mut R,
            p: *mut R,
        ) -> usize {
            // SAFETY: forwarded; the element type is matched by name before the casts.
            unsafe {
                if super::is_f32::<R>() {
                    let k: &lanes::AdamStep<f32> = &*(k as *const lanes::AdamStep<R>).cast();
                    lanes::adam::<$l32>(n, k, g.cast(), m.cast(), v.cast(), vmax.cast(), p.cast())
                } else {
                    let k: &lanes::AdamStep<f64> = &*(k as *const lanes::AdamStep<R>).cast();
                    lanes::adam::<$l64>(n, k, g.cast(), m.cast(), v.cast(), vmax.cast(), p.cast())
                }
            }
        }
    };
}

step_wrappers!("avx2,fma", peak_avx2, adam_avx2, Avx2F32, Avx2F64);
step_wrappers!("avx512f,avx512dq,avx512vl,avx512bw,avx2,fma", peak_avx512, adam_avx512, Avx512F32, Avx512F64);
