//! Success rates with their uncertainty: the 95 % Wilson score interval of a binomial proportion.
//!
//! For `k` successes in `n` trials, `p̂ = k/n` and `z` the normal quantile (1.96 for 95 %), the Wilson
//! interval is `(p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n)`. Unlike the normal approximation it
//! stays inside `[0, 1]` and is not empty at `k = 0` or `k = n`, which is where Table I's cells sit.

use crate::math;
use serde::{Deserialize, Serialize};

/// The normal quantile of a two-sided 95 % interval.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// A success rate and its 95 % Wilson score interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    /// Successes.
    pub successes: u32,
    /// Trials.
    pub trials: u32,
    /// `successes / trials` (0 for no trials).
    pub rate: f64,
    /// Lower end of the 95 % Wilson interval.
    pub ci_low: f64,
    /// Upper end of the 95 % Wilson interval.
    pub ci_high: f64,
}

impl Rate {
    /// The rate of `successes` in `trials` with its 95 % interval (`[0, 1]` for no trials).
    pub fn new(successes: u32, trials: u32) -> Self {
        let (ci_low, ci_high) = wilson_interval(successes, trials, Z_95);
        let rate = if trials == 0 { 0.0 } else { f64::from(successes) / f64::from(trials) };
        Self { successes, trials, rate, ci_low, ci_high }
    }
}

/// The Wilson score interval of `successes` in `trials` at normal quantile `z` (module docs).
pub fn wilson_interval(successes: u32, trials: u32, z: f64) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let n = f64::from(trials);
    let p = f64::from(successes.min(trials)) / n;
    let z2 = z * z;
    let centre = p + z2 / (2.0 * n);
    let half = z * math::sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n));
    let d = 1.0 + z2 / n;
    // The interval contains p̂ (at k = 0 and k = n exactly, where rounding could put an end a few ulps past it).
    (((centre - half) / d).clamp(0.0, p), ((centre + half) / d).clamp(p, 1.0))
}
