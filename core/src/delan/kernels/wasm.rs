//! wasm32 SIMD128 kernels (128-bit lanes; wasm has no fused multiply-add without relaxed SIMD, so
//! `mul_add` is a multiply and an add).

use super::lanes::Lanes;
use core::arch::wasm32::*;

/// Four `f32` lanes.
#[derive(Clone, Copy)]
pub(crate) struct F32x4(v128);
/// Two `f64` lanes.
#[derive(Clone, Copy)]
pub(crate) struct F64x2(v128);

impl Lanes for F32x4 {
    type E = f32;
    const W: usize = 4;
    #[inline(always)]
    unsafe fn zero() -> Self {
        Self(f32x4_splat(0.0))
    }
    #[inline(always)]
    unsafe fn splat(p: *const f32) -> Self {
        // SAFETY: the caller guarantees `p` is valid.
        Self(unsafe { v128_load32_splat(p.cast()) })
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        // SAFETY: the caller guarantees four valid elements at `p`.
        Self(unsafe { v128_load(p.cast()) })
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: Self) {
        // SAFETY: the caller guarantees four valid elements at `p`.
        unsafe { v128_store(p.cast(), v.0) }
    }
    #[inline(always)]
    unsafe fn mul_add(a: Self, b: Self, c: Self) -> Self {
        Self(f32x4_add(f32x4_mul(a.0, b.0), c.0))
    }
    #[inline(always)]
    unsafe fn add(a: Self, b: Self) -> Self {
        Self(f32x4_add(a.0, b.0))
    }
    #[inline(always)]
    unsafe fn mul(a: Self, b: Self) -> Self {
        Self(f32x4_mul(a.0, b.0))
    }
    #[inline(always)]
    unsafe fn sub(a: Self, b: Self) -> Self {
        Self(f32x4_sub(a.0, b.0))
    }
    #[inline(always)]
    unsafe fn div(a: Self, b: Self) -> Self {
        Self(f32x4_div(a.0, b.0))
    }
    #[inline(always)]
    unsafe fn sqrt(a: Self) -> Self {
        Self(f32x4_sqrt(a.0))
    }
    #[inline(always)]
    unsafe fn max(a: Self, b: Self) -> Self {
        // `pmax(b, a)` = `if b < a { a } else { b }`: `b` on NaN or equal zeros, as the trait asks.
        Self(f32x4_pmax(b.0, a.0))
    }
    #[inline(always)]
    unsafe fn hsum(v: Self) -> f32 {
        let v = v.0;
        (f32x4_extract_lane::<0>(v) + f32x4_extract_lane::<1>(v))
            + (f32x4_extract_lane::<2>(v) + f32x4_extract_lane::<3>(v))
    }
    const NT_2X4: bool = true;
    #[inline(always)]
    unsafe fn hsum_4(acc: &[Self; 4]) -> [f32; 4] {
        // [`hsum`]'s order on four at once: lanes `0 + 1` and `2 + 3` of each, then those two sums.
        let pair = |x: v128, y: v128| f32x4_add(u32x4_shuffle::<0, 2, 4, 6>(x, y), u32x4_shuffle::<1, 3, 5, 7>(x, y));
        let (ab, cd) = (pair(acc[0].0, acc[1].0), pair(acc[2].0, acc[3].0));
        let s = pair(ab, cd);
        [f32x4_extract_lane::<0>(s), f32x4_extract_lane::<1>(s), f32x4_extract_lane::<2>(s), f32x4_extract_lane::<3>(s)]
    }
}

impl Lanes for F64x2 {
    type E = f64;
    const W: usize = 2;
    #[inline(always)]
    unsafe fn zero() -> Self {
        Self(f64x2_splat(0.0))
    }
    #[inline(always)]
    unsafe fn splat(p: *const f64) -> Self {
        // SAFETY: the caller guarantees `p` is valid.
        Self(unsafe { v128_load64_splat(p.cast()) })
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        // SAFETY: the caller guarantees two valid elements at `p`.
        Self(unsafe { v128_load(p.cast()) })
    }
    #[inline(always)]
    unsafe fn store(p: *mut f64, v: Self) {
        // SAFETY: the caller guarantees two valid elements at `p`.
        unsafe { v128_store(p.cast(), v.0) }
    }
    #[inline(always)]
    unsafe fn mul_add(a: Self, b: Self, c: Self) -> Self {
        Self(f64x2_add(f64x2_mul(a.0, b.0), c.0))
    }
    #[inline(always)]
    unsafe fn add(a: Self, b: Self) -> Self {
        Self(f64x2_add(a.0, b.0))
    }
    #[inline(always)]
    unsafe fn mul(a: Self, b: Self) -> Self {
        Self(f64x2_mul(a.0, b.0))
    }
    #[inline(always)]
    unsafe fn sub(a: Self, b: Self) -> Self {
        Self(f64x2_sub(a.0, b.0))
    }
    #[inline(always)]
    unsafe fn div(a: Self, b: Self) -> Self {
        Self(f64x2_div(a.0, b.0))
    }
    #[inline(always)]
    unsafe fn sqrt(a: Self) -> Self {
        Self(f64x2_sqrt(a.0))
    }
    #[inline(always)]
    unsafe fn max(a: Self, b: Self) -> Self {
        // `pmax(b, a)` = `if b < a { a } else { b }`: `b` on NaN or equal zeros, as the trait asks.
        Self(f64x2_pmax(b.0, a.0))
    }
    #[inline(always)]
    unsafe fn hsum(v: Self) -> f64 {
        f64x2_extract_lane::<0>(v.0) + f64x2_extract_lane::<1>(v.0)
    }
    const NT_2X4: bool = true;
    #[inline(always)]
    unsafe fn hsum_4(acc: &[Self; 4]) -> [f64; 4] {
        // [`hsum`] on two at once: lane 0 of each plus lane 1 of each.
        let pair = |x: v128, y: v128| f64x2_add(u64x2_shuffle::<0, 2>(x, y), u64x2_shuffle::<1, 3>(x, y));
        let (ab, cd) = (pair(acc[0].0, acc[1].0), pair(acc[2].0, acc[3].0));
        [
            f64x2_extract_lane::<0>(ab),
            f64x2_extract_lane::<1>(ab),
            f64x2_extract_lane::<0>(cd),
            f64x2_extract_lane::<1>(cd),
        ]
    }
}
