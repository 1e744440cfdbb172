//! Scalar math with a reproducibility guarantee.
//!
//! With the `libm` feature (the default) every transcendental function is the pure-Rust `libm`
//! implementation, so the same inputs give the same bits on x86-64, aarch64 and wasm32 (platform
//! `libm`s differ in the last ulp). Basic arithmetic is IEEE-754 everywhere; Rust never contracts
//! `a * b + c` into a fused multiply-add on its own, and the golden-covered paths call no `mul_add`.

macro_rules! unary {
    ($($(#[$doc:meta])* $name:ident => $libm:ident, $libmf:ident;)*) => {
        $(
            $(#[$doc])*
            #[inline]
            pub fn $name(x: f64) -> f64 {
                #[cfg(feature = "libm")]
                { libm::$libm(x) }
                #[cfg(not(feature = "libm"))]
                { x.$name() }
            }
        )*
        /// The same functions for `f32`.
        pub mod f32 {
            $(
                $(#[$doc])*
                #[inline]
                pub fn $name(x: f32) -> f32 {
                    #[cfg(feature = "libm")]
                    { libm::$libmf(x) }
                    #[cfg(not(feature = "libm"))]
                    { x.$name() }
                }
            )*
        }
    };
}

unary! {
    /// Sine.
    sin => sin, sinf;
    /// Cosine.
    cos => cos, cosf;
    /// Tangent.
    tan => tan, tanf;
    /// Exponential `e^x`.
    exp => exp, expf;
    /// `e^x − 1`, accurate near 0.
    exp_m1 => expm1, expm1f;
    /// Natural logarithm.
    ln => log, logf;
    /// `ln(1 + x)`, accurate near 0.
    ln_1p => log1p, log1pf;
    /// Hyperbolic tangent.
    tanh => tanh, tanhf;
    /// Arc tangent.
    atan => atan, atanf;
    /// Round half away from zero.
    round => round, roundf;
    /// Largest integer ≤ x.
    floor => floor, floorf;
}

/// Square root, correctly rounded on every target (so the same bits everywhere). On wasm32 with
/// SIMD128 it is lane 0 of `f64x2.sqrt` (also IEEE-exact; the scalar `f64.sqrt` intrinsic is unstable
/// in Rust): `libm` uses the instruction on x86-64 but on wasm32 only with unstable features, and its
/// bit-by-bit software square root was ≈ 2 % of a training step in the page.
#[inline]
pub fn sqrt(x: f64) -> f64 {
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    {
        use core::arch::wasm32::*;
        f64x2_extract_lane::<0>(f64x2_sqrt(f64x2_splat(x)))
    }
    #[cfg(all(not(all(target_arch = "wasm32", target_feature = "simd128")), feature = "libm"))]
    {
        libm::sqrt(x)
    }
    #[cfg(all(not(all(target_arch = "wasm32", target_feature = "simd128")), not(feature = "libm")))]
    {
        x.sqrt()
    }
}

/// [`sqrt`] for `f32` (on wasm32 with SIMD128, lane 0 of `f32x4.sqrt`).
#[inline]
pub fn sqrtf(x: f32) -> f32 {
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    {
        use core::arch::wasm32::*;
        f32x4_extract_lane::<0>(f32x4_sqrt(f32x4_splat(x)))
    }
    #[cfg(all(not(all(target_arch = "wasm32", target_feature = "simd128")), feature = "libm"))]
    {
        libm::sqrtf(x)
    }
    #[cfg(all(not(all(target_arch = "wasm32", target_feature = "simd128")), not(feature = "libm")))]
    {
        x.sqrt()
    }
}

/// Four-quadrant arc tangent of `y / x`.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    #[cfg(feature = "libm")]
    {
        libm::atan2(y, x)
    }
    #[cfg(not(feature = "libm"))]
    {
        y.atan2(x)
    }
}

/// `x` raised to a floating-point power.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    #[cfg(feature = "libm")]
    {
        libm::pow(x, y)
    }
    #[cfg(not(feature = "libm"))]
    {
        x.powf(y)
    }
}

/// Sine and cosine together: with `libm`, one argument reduction for both (the same bits as
/// [`sin`] and [`cos`] called apart).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    #[cfg(feature = "libm")]
    {
        libm::sincos(x)
    }
    #[cfg(not(feature = "libm"))]
    {
        (sin(x), cos(x))
    }
}

/// Wrap an angle to `(−π, π]`.
#[inline]
pub fn wrap_angle(x: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    let mut y = x - TAU * floor((x + PI) / TAU);
    if y <= -PI {
        y += TAU;
    }
    y
}

/// The sign of `x` as the paper uses it: `+1`, `−1`, or `0` at exactly zero (and for NaN).
#[inline]
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Softplus `ln(1 + e^x)`, computed without overflow.
#[inline]
pub fn softplus(x: f64) -> f64 {
    if x > 30.0 {
        x
    } else if x < -30.0 {
        exp(x)
    } else {
        ln_1p(exp(x))
    }
}
