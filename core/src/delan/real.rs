//! The floating-point types the network runs in.
//!
//! [`Real`] is implemented for `f32` (training speed: twice the SIMD lanes) and `f64` (gradient checks
//! against finite differences, and the [`LagrangianModel`](crate::model::LagrangianModel) evaluation
//! the controllers use). Library transcendental functions go through [`crate::math`]; the activation
//! kernels use the vectorisable polynomial approximations [`Real::exp_nonpos`], [`Real::expm1_nonpos`]
//! and [`Real::ln_1p_unit`] (pure IEEE arithmetic, so they too give the same bits on every target for
//! the same instruction sequence), which are checked against [`crate::math`] in the tests.

use core::fmt::{Debug, Display};
use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};
use serde::de::DeserializeOwned;
use serde::Serialize;

mod sealed {
    /// Only `f32` and `f64` are [`Real`](super::Real): the kernels reinterpret slices of `R` as one
    /// of the two, which would be unsound for any other type.
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// The arithmetic operators, by value and in place: what a [`Real`] and a pack of them
/// (`lanewise::Pack`) share.
pub trait Arithmetic:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
}

impl<T> Arithmetic for T where
    T: Copy
        + Add<Output = T>
        + Sub<Output = T>
        + Mul<Output = T>
        + Div<Output = T>
        + Neg<Output = T>
        + AddAssign
        + SubAssign
        + MulAssign
        + DivAssign
{
}

/// A floating-point scalar the DeLaN network can run in (`f32` or `f64`; sealed: no other type can
/// implement it).
pub trait Real:
    sealed::Sealed
    + Arithmetic
    + Default
    + Debug
    + Display
    + PartialEq
    + PartialOrd
    + Send
    + Sync
    + 'static
    + Serialize
    + DeserializeOwned
{
    /// `0`.
    const ZERO: Self;
    /// `1`.
    const ONE: Self;
    /// `"f32"` or `"f64"`.
    const NAME: &'static str;

    /// Conversion from `f64` (rounding for `f32`).
    fn from_f64(x: f64) -> Self;
    /// Exact conversion to `f64`.
    fn to_f64(self) -> f64;
    /// Absolute value.
    fn abs(self) -> Self;
    /// The larger of two values.
    fn max(self, other: Self) -> Self;
    /// The smaller of two values.
    fn min(self, other: Self) -> Self;
    /// True unless NaN or infinite.
    fn is_finite(self) -> bool;
    /// Square root (through [`crate::math`]).
    fn sqrt(self) -> Self;
    /// `e^x` (through [`crate::math`]).
    fn exp(self) -> Self;
    /// `ln(1 + x)` (through [`crate::math`]).
    fn ln_1p(self) -> Self;
    /// Softplus `ln(1 + e^x)` (through [`crate::math`]).
    fn softplus(self) -> Self {
        let ax = self.abs();
        self.max(Self::ZERO) + (-ax).exp().ln_1p()
    }
    /// Logistic sigmoid `1 / (1 + e^−x)`, the derivative of softplus.
    fn sigmoid(self) -> Self {
        let e = (-self.abs()).exp();
        let r = Self::ONE / (Self::ONE + e);
        if self >= Self::ZERO {
            r
        } else {
            e * r
        }
    }

    /// `e^y` for `y ≤ 0` by range reduction and a polynomial (vectorisable; relative error of a few
    /// ulp; results below the smallest normal number are flushed to `e^(−87)` / `e^(−708)` territory,
    /// i.e. `y` is clamped there).
    fn exp_nonpos(y: Self) -> Self;
    /// The range reduction of [`exp_nonpos`](Self::exp_nonpos) of `−a` for `a ≥ 0` (or NaN), without
    /// the negation: `(g, k)` with `−a = n ln 2 − g` (`g` the negated reduced argument) and `k` the
    /// float whose low mantissa bits hold the integer `n` — so that a pass can store the pair and
    /// finish later with [`exp_neg_finish`](Self::exp_neg_finish).
    fn exp_neg_reduce(a: Self) -> (Self, Self);
    /// `e^−a` from [`exp_neg_reduce`](Self::exp_neg_reduce)'s pair, with the bits of
    /// `exp_nonpos(−a)`: IEEE rounding is symmetric in sign, so each step is the negation of
    /// `exp_nonpos`'s (`z·even − g·odd` is its `f·odd + z·even` for `g = −f`).
    fn exp_neg_finish(g: Self, k: Self) -> Self;
    /// `e^y − 1` for `y ≤ 0`, accurate near 0 (vectorisable).
    fn expm1_nonpos(y: Self) -> Self;
    /// `2 atanh(s) = ln((1 + s) / (1 − s))` for `|s| ≤ 0.1716` (`3 − 2√2`), by its odd series
    /// (vectorisable).
    fn atanh2_small(s: Self) -> Self;
    /// `ln(1 + e)` for `e ∈ [0, 1]`, accurate for small `e` (vectorisable): `2 atanh(e / (2 + e))`, or
    /// for `e > √2 − 1`, `ln 2 + 2 atanh((e − 1) / (e + 3))`.
    #[inline(always)]
    fn ln_1p_unit(e: Self) -> Self {
        let big = e > Self::from_f64(core::f64::consts::SQRT_2 - 1.0);
        let one = Self::ONE;
        let (num, den) = if big { (e - one, e + Self::from_f64(3.0)) } else { (e, e + Self::from_f64(2.0)) };
        let l = Self::atanh2_small(num / den);
        if big {
            l + Self::from_f64(core::f64::consts::LN_2)
        } else {
            l
        }
    }
}

macro_rules! common {
    () => {
        #[inline(always)]
        fn abs(self) -> Self {
            self.abs()
        }
        #[inline(always)]
        fn max(self, other: Self) -> Self {
            if self > other {
                self
            } else {
                other
            }
        }
        #[inline(always)]
        fn min(self, other: Self) -> Self {
            if self < other {
                self
            } else {
                other
            }
        }
        #[inline(always)]
        fn is_finite(self) -> bool {
            self.is_finite()
        }
    };
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const NAME: &'static str = "f64";
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    common!();
    #[inline]
    fn sqrt(self) -> Self {
        crate::math::sqrt(self)
    }
    #[inline]
    fn exp(self) -> Self {
        crate::math::exp(self)
    }
    #[inline]
    fn ln_1p(self) -> Self {
        crate::math::ln_1p(self)
    }

    #[inline(always)]
    fn exp_nonpos(y: Self) -> Self {
        const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52: adding it rounds to an integer
        let y = if y > -708.0 { y } else { -708.0 };
        let t = y * core::f64::consts::LOG2_E;
        let k = t + MAGIC;
        let n = k - MAGIC;
        let f = (y - n * LN2_HI_64) - n * LN2_LO_64;
        let p = exp_poly_64(f);
        let bits = k.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(1023) << 52;
        (p + 1.0) * f64::from_bits(bits)
    }

    #[inline(always)]
    fn exp_neg_reduce(a: Self) -> (Self, Self) {
        // `exp_nonpos(−a)`'s steps negated: `min(a, 708.0)` is `−max(−a, −708.0)` (a NaN clamps
        // too), `M − a log₂e` is its `M + y log₂e`, `(a + n ln2_hi) + n ln2_lo` its
        // `−((y − n ln2_hi) − n ln2_lo)`.
        const MAGIC: f64 = 6_755_399_441_055_744.0;
        let a = if a < 708.0 { a } else { 708.0 };
        let k = MAGIC - a * core::f64::consts::LOG2_E;
        let n = k - MAGIC;
        ((a + n * LN2_HI_64) + n * LN2_LO_64, k)
    }

    #[inline(always)]
    fn exp_neg_finish(g: Self, k: Self) -> Self {
        const MAGIC: f64 = 6_755_399_441_055_744.0;
        let z = g * g;
        let (odd, even) = exp_poly_parts_64(z);
        let p = z * even - g * odd;
        let bits = k.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(1023) << 52;
        (p + 1.0) * f64::from_bits(bits)
    }

    #[inline(always)]
    fn expm1_nonpos(y: Self) -> Self {
        const MAGIC: f64 = 6_755_399_441_055_744.0;
        let y = if y > -708.0 { y } else { -708.0 };
        let t = y * core::f64::consts::LOG2_E;
        let k = t + MAGIC;
        let n = k - MAGIC;
        let f = (y - n * LN2_HI_64) - n * LN2_LO_64;
        let q = exp_poly_64(f); // e^f − 1
        let bits = k.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(1023) << 52;
        let s = f64::from_bits(bits);
        // e^y − 1 = 2^n (q + 1) − 1 = 2^n q + (2^n − 1), exact for n = 0.
        s * q + (s - 1.0)
    }

    #[inline(always)]
    fn atanh2_small(s: Self) -> Self {
        // 2s (1 + z/3 + z²/5 + … + z⁹/19), z = s² ≤ 0.0295: truncation below 3e-17 (relative).
        // Even and odd powers of z in two independent chains (half the latency of one Horner chain).
        let z = s * s;
        let w = z * z;
        let even = 1.0 + w * (1.0 / 5.0 + w * (1.0 / 9.0 + w * (1.0 / 13.0 + w * (1.0 / 17.0))));
        let odd = 1.0 / 3.0 + w * (1.0 / 7.0 + w * (1.0 / 11.0 + w * (1.0 / 15.0 + w * (1.0 / 19.0))));
        let s2 = s + s;
        s2 + s2 * (z * odd + (even - 1.0))
    }
}

const LN2_HI_64: f64 = 6.931_471_803_691_238e-1;
const LN2_LO_64: f64 = 1.908_214_929_270_587_7e-10;
const LN2_HI_32: f32 = 0.693_145_75;
const LN2_LO_32: f32 = 1.428_606_8e-6;

/// `e^f − 1` on `|f| ≤ ln2 / 2` (Taylor to degree 13; truncation below 2e-17), even and odd powers
/// in two independent chains.
#[inline(always)]
fn exp_poly_64(f: f64) -> f64 {
    let z = f * f;
    let (odd, even) = exp_poly_parts_64(z);
    f * odd + z * even
}

/// The two chains of [`exp_poly_64`] from `z = f²`: `(odd, even)` with `e^f − 1 = f·odd + z·even`.
#[inline(always)]
fn exp_poly_parts_64(z: f64) -> (f64, f64) {
    // odd: f (1 + z/3! + z²/5! + … + z⁶/13!), even: z (1/2! + z/4! + … + z⁵/12!)
    let odd = 1.0
        + z * (1.0 / 6.0
            + z * (1.0 / 120.0
                + z * (1.0 / 5_040.0
                    + z * (1.0 / 362_880.0 + z * (1.0 / 39_916_800.0 + z * (1.0 / 6_227_020_800.0))))));
    let even = 0.5
        + z * (1.0 / 24.0
            + z * (1.0 / 720.0 + z * (1.0 / 40_320.0 + z * (1.0 / 3_628_800.0 + z * (1.0 / 479_001_600.0)))));
    (odd, even)
}

/// `e^f − 1` on `|f| ≤ ln2 / 2` (Taylor to degree 7; truncation below 1e-8).
#[inline(always)]
fn exp_poly_32(f: f32) -> f32 {
    let z = f * f;
    let (odd, even) = exp_poly_parts_32(z);
    f * odd + z * even
}

/// The two chains of [`exp_poly_32`] from `z = f²`: `(odd, even)` with `e^f − 1 = f·odd + z·even`.
#[inline(always)]
fn exp_poly_parts_32(z: f32) -> (f32, f32) {
    let odd = 1.0 + z * (1.0 / 6.0 + z * (1.0 / 120.0 + z * (1.0 / 5_040.0)));
    let even = 0.5 + z * (1.0 / 24.0 + z * (1.0 / 720.0));
    (odd, even)
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const NAME: &'static str = "f32";
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    common!();
    #[inline]
    fn sqrt(self) -> Self {
        crate::math::sqrtf(self)
    }
    #[inline]
    fn exp(self) -> Self {
        crate::math::f32::exp(self)
    }
    #[inline]
    fn ln_1p(self) -> Self {
        crate::math::f32::ln_1p(self)
    }

    #[inline(always)]
    fn exp_nonpos(y: Self) -> Self {
        const MAGIC: f32 = 12_582_912.0; // 1.5 · 2^23
        let y = if y > -87.0 { y } else { -87.0 };
        let t = y * core::f32::consts::LOG2_E;
        let k = t + MAGIC;
        let n = k - MAGIC;
        let f = (y - n * LN2_HI_32) - n * LN2_LO_32;
        let p = exp_poly_32(f);
        let bits = k.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(127) << 23;
        (p + 1.0) * f32::from_bits(bits)
    }

    #[inline(always)]
    fn exp_neg_reduce(a: Self) -> (Self, Self) {
        // `exp_nonpos(−a)`'s steps negated: `min(a, 87.0)` is `−max(−a, −87.0)` (a NaN clamps
        // too), `M − a log₂e` is its `M + y log₂e`, `(a + n ln2_hi) + n ln2_lo` its
        // `−((y − n ln2_hi) − n ln2_lo)`.
        const MAGIC: f32 = 12_582_912.0;
        let a = if a < 87.0 { a } else { 87.0 };
        let k = MAGIC - a * core::f32::consts::LOG2_E;
        let n = k - MAGIC;
        ((a + n * LN2_HI_32) + n * LN2_LO_32, k)
    }

    #[inline(always)]
    fn exp_neg_finish(g: Self, k: Self) -> Self {
        const MAGIC: f32 = 12_582_912.0;
        let z = g * g;
        let (odd, even) = exp_poly_parts_32(z);
        let p = z * even - g * odd;
        let bits = k.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(127) << 23;
        (p + 1.0) * f32::from_bits(bits)
    }

    #[inline(always)]
    fn expm1_nonpos(y: Self) -> Self {
        const MAGIC: f32 = 12_582_912.0;
        let y = if y > -87.0 { y } else { -87.0 };
        let t = y * core::f32::consts::LOG2_E;
        let k = t + MAGIC;
        let n = k - MAGIC;
        let f = (y - n * LN2_HI_32) - n * LN2_LO_32;
        let q = exp_poly_32(f);
        let bits = k.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(127) << 23;
        let s = f32::from_bits(bits);
        s * q + (s - 1.0)
    }

    #[inline(always)]
    fn atanh2_small(s: Self) -> Self {
        // 2s (1 + z/3 + z²/5 + z³/7 + z⁴/9), z ≤ 0.0295: truncation below 3e-9 (relative).
        let z = s * s;
        let w = z * z;
        let even = w * (1.0 / 5.0 + w * (1.0 / 9.0));
        let odd = 1.0 / 3.0 + w * (1.0 / 7.0);
        let s2 = s + s;
        s2 + s2 * (z * odd + even)
    }
}
