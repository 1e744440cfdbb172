//! The rig's sensor pipeline: quantised encoders, filtered-difference velocities, low-passed
//! finite-difference accelerations — causal online, and zero-phase offline for data sets.
//!
//! ## Encoders
//!
//! Both rigs measure positions with incremental optical encoders read in quadrature; the host sees an
//! integer count `n` and the position `n Δ`. The QUBE-Servo 2 has 2048 counts/rev on both joints
//! (`Δ = 2π/2048 ≈ 3.07 mrad`). The IP02 (Quanser's published values): the cart encoder turns with a
//! 56-tooth position pinion on the rack of pitch `0.01/6.01 m`, 4096 counts/rev, so
//! `Δ_x = 56 · (0.01/6.01) / 4096 ≈ 2.2749e-5 m` (Quanser's `K_EC`, "22.7485 µm/count"); the pendulum
//! encoder has 4096 counts/rev (`K_EP = 2π/4096 ≈ 1.53 mrad`). [`Encoder::quantise`] rounds to the
//! nearest count, so the reading error is uniform in `[−Δ/2, Δ/2]` with zero mean when the encoder was
//! zeroed on a count; the lab zeroes the pendulum encoder hanging, and since `π` is a whole number of
//! counts (1024 or 2048) the grid contains `0` and `±π`.
//!
//! ## Velocity: filtered difference
//!
//! Quanser differentiates encoder positions with the high-pass filter `ω_c s/(s + ω_c)`, `ω_c = 50 rad/s`
//! (a derivative seen through a first-order low-pass with a 20 ms time constant). Here it is the
//! backward difference followed by the exact discrete first-order low-pass:
//!
//! ```text
//! d_k = (x_k − x_{k−1}) / T,      v_k = v_{k−1} + β (d_k − v_{k−1}),      β = 1 − exp(−ω_c T).
//! ```
//!
//! The transfer function is `V(z)/X(z) = (β/T)(1 − z⁻¹)/(1 − (1−β) z⁻¹)`: its pole `exp(−ω_c T)` is the
//! continuous filter's pole mapped exactly, its gain on a ramp (the velocity's DC gain) is exactly 1,
//! and a step in velocity is followed as `1 − exp(−ω_c t)` at the sample times. The price of the filter
//! is a lag: a sinusoid of frequency `ω ≪ 1/T` falls behind by ≈ `atan(ω τ_d) + ωT/2`, where
//! `τ_d = T(1 − β)/β ≈ 19 ms` is the discrete low-pass's delay (the continuous filter's `1/ω_c = 20 ms`)
//! and `T/2` that of the backward difference; a ramp is followed with a delay of `τ_d + T/2`.
//!
//! ## Acceleration
//!
//! Online, the acceleration is the same filtered difference applied to the velocity estimate, with its
//! own cutoff ([`SensorConfig::acceleration_cutoff_rad_s`]). Offline, for data sets, positions are
//! differentiated by central differences and smoothed by a second-order Butterworth low-pass run
//! forward and then backward ([`zero_phase_lowpass`]): the phase cancels exactly, the magnitude is the
//! Butterworth's squared (`−6 dB` at the cutoff), and nothing lags.

use crate::linalg::Vector;
use crate::math;
use alloc::vec;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// Quanser's velocity filter cutoff (rad/s).
pub const QUANSER_VELOCITY_CUTOFF_RAD_S: f64 = 50.0;
/// QUBE-Servo 2 encoder resolution, both joints (counts per revolution).
pub const QUBE_COUNTS_PER_REV: u32 = 2048;
/// IP02 pendulum encoder resolution (counts per revolution).
pub const IP02_PENDULUM_COUNTS_PER_REV: u32 = 4096;
/// IP02 cart encoder resolution (m per count): a 56-tooth position pinion on a rack of pitch
/// `0.01/6.01 m` per tooth, 4096 counts per pinion revolution (Quanser's `K_EC`).
pub const IP02_CART_M_PER_COUNT: f64 = 56.0 * (0.01 / 6.01) / 4096.0;

/// An incremental encoder with resolution `Δ` (rad or m per count).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Encoder {
    /// Position per count `Δ` (rad or m); `0` means an ideal, unquantised sensor.
    pub resolution: f64,
}

impl Encoder {
    /// An angle encoder with `counts` counts per revolution.
    pub fn from_counts_per_rev(counts: u32) -> Self {
        Self { resolution: core::f64::consts::TAU / f64::from(counts) }
    }
    /// The count nearest to position `x` (saturating for absurd positions).
    pub fn counts(&self, x: f64) -> i64 {
        if self.resolution > 0.0 {
            math::round(x / self.resolution) as i64
        } else {
            0
        }
    }
    /// The position the encoder reports for true position `x`: `Δ · round(x/Δ)`; `x` itself when
    /// `Δ = 0`.
    #[inline]
    pub fn quantise(&self, x: f64) -> f64 {
        if self.resolution > 0.0 {
            math::round(x / self.resolution) * self.resolution
        } else {
            x
        }
    }
}

/// The exact discrete first-order low-pass `y_k = y_{k−1} + β (u_k − y_{k−1})`,
/// `β = 1 − exp(−ω_c T)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LowPass {
    beta: f64,
    y: f64,
}

impl LowPass {
    /// A filter with cutoff `cutoff_rad_s` at sample period `dt_s`, starting at output 0. A cutoff of
    /// `+∞` (or any `ω_c T` large enough that `β` rounds to 1) passes the input through.
    pub fn new(cutoff_rad_s: f64, dt_s: f64) -> Self {
        Self { beta: -math::exp_m1(-cutoff_rad_s * dt_s), y: 0.0 }
    }
    /// The smoothing factor `β`.
    pub fn beta(&self) -> f64 {
        self.beta
    }
    /// Set the output (and state) to `y`.
    pub fn reset(&mut self, y: f64) {
        self.y = y;
    }
    /// Feed one input sample; returns the new output.
    #[inline]
    pub fn update(&mut self, u: f64) -> f64 {
        self.y += self.beta * (u - self.y);
        self.y
    }
    /// The current output.
    pub fn output(&self) -> f64 {
        self.y
    }
}

/// Differentiator as on the rig: backward difference through a first-order low-pass.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilteredDifference {
    dt_s: f64,
    prev: f64,
    filter: LowPass,
}

impl FilteredDifference {
    /// A differentiator at sample period `dt_s` with cutoff `cutoff_rad_s`, primed at input `x0` with
    /// derivative estimate 0.
    pub fn new(cutoff_rad_s: f64, dt_s: f64, x0: f64) -> Self {
        Self { dt_s, prev: x0, filter: LowPass::new(cutoff_rad_s, dt_s) }
    }
    /// Restart at input `x0` with derivative estimate `d0`.
    pub fn reset(&mut self, x0: f64, d0: f64) {
        self.prev = x0;
        self.filter.reset(d0);
    }
    /// Feed the next input sample; returns the derivative estimate.
    #[inline]
    pub fn update(&mut self, x: f64) -> f64 {
        let d = (x - self.prev) / self.dt_s;
        self.prev = x;
        self.filter.update(d)
    }
    /// The current derivative estimate.
    pub fn output(&self) -> f64 {
        self.filter.output()
    }
}

/// Sensor settings of a rig (2 DoF: `[active, passive]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Encoder resolution per joint (rad or m per count); quantisation applies on the realistic plant.
    pub encoder_resolution: [f64; 2],
    /// Velocity filter cutoff `ω_c` (rad/s).
    pub velocity_cutoff_rad_s: f64,
    /// Acceleration filter cutoff (rad/s) of the online pipeline.
    pub acceleration_cutoff_rad_s: f64,
    /// Cutoff (rad/s) of the offline zero-phase filter (−6 dB point of the forward-backward pass).
    pub offline_cutoff_rad_s: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self::for_system(crate::systems::System::Furuta)
    }
}

impl SensorConfig {
    /// The rig's encoders with Quanser's 50 rad/s velocity filter.
    pub fn for_system(system: crate::systems::System) -> Self {
        let encoder_resolution = match system {
            crate::systems::System::Furuta => {
                let e = Encoder::from_counts_per_rev(QUBE_COUNTS_PER_REV).resolution;
                [e, e]
            }
            crate::systems::System::Cartpole => {
                [IP02_CART_M_PER_COUNT, Encoder::from_counts_per_rev(IP02_PENDULUM_COUNTS_PER_REV).resolution]
            }
        };
        Self {
            encoder_resolution,
            velocity_cutoff_rad_s: QUANSER_VELOCITY_CUTOFF_RAD_S,
            acceleration_cutoff_rad_s: QUANSER_VELOCITY_CUTOFF_RAD_S,
            offline_cutoff_rad_s: 2.0 * QUANSER_VELOCITY_CUTOFF_RAD_S,
        }
    }
    /// Range check; the error names the field.
    pub fn validate(&self) -> Result<(), crate::systems::ParamError> {
        for (i, r) in self.encoder_resolution.iter().enumerate() {
            let field = alloc::format!("encoder_resolution[{i}]");
            crate::systems::check_positive(&field, *r, true)?;
            // 0 is "no quantisation"; a step below a nano-unit is none in practice and overflows
            // `x / step` for the smallest ones.
            if *r != 0.0 && *r < 1e-9 {
                return Err(crate::systems::ParamError {
                    field,
                    message: alloc::format!("must be 0 (no quantisation) or ≥ 1e-9, found {r}"),
                });
            }
        }
        crate::systems::check_positive("velocity_cutoff_rad_s", self.velocity_cutoff_rad_s, false)?;
        crate::systems::check_positive("acceleration_cutoff_rad_s", self.acceleration_cutoff_rad_s, false)?;
        crate::systems::check_positive("offline_cutoff_rad_s", self.offline_cutoff_rad_s, false)?;
        Ok(())
    }
}

/// What the online pipeline reports at one sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorReading<const N: usize> {
    /// Encoder positions (rad or m).
    #[serde(with = "crate::model::serde_arrays")]
    pub q: Vector<N>,
    /// Filtered-difference velocities.
    #[serde(with = "crate::model::serde_arrays")]
    pub dq: Vector<N>,
    /// Filtered-difference accelerations.
    #[serde(with = "crate::model::serde_arrays")]
    pub ddq: Vector<N>,
}

/// The causal online pipeline for `N` joints: encoders → velocity → acceleration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlinePipeline<const N: usize> {
    #[serde(with = "crate::model::serde_arrays")]
    encoders: [Encoder; N],
    #[serde(with = "crate::model::serde_arrays")]
    velocity: [FilteredDifference; N],
    #[serde(with = "crate::model::serde_arrays")]
    acceleration: [FilteredDifference; N],
    last: SensorReading<N>,
}

impl<const N: usize> OnlinePipeline<N> {
    /// A pipeline at sample period `dt_s`, primed at the (true) positions `q0` as a rig that starts at
    /// rest: velocity and acceleration estimates 0.
    pub fn new(
        encoders: [Encoder; N],
        velocity_cutoff_rad_s: f64,
        acceleration_cutoff_rad_s: f64,
        dt_s: f64,
        q0: &Vector<N>,
    ) -> Self {
        let qm: Vector<N> = core::array::from_fn(|i| encoders[i].quantise(q0[i]));
        Self {
            encoders,
            velocity: core::array::from_fn(|i| FilteredDifference::new(velocity_cutoff_rad_s, dt_s, qm[i])),
            acceleration: core::array::from_fn(|_| FilteredDifference::new(acceleration_cutoff_rad_s, dt_s, 0.0)),
            last: SensorReading { q: qm, dq: [0.0; N], ddq: [0.0; N] },
        }
    }
    /// Restart at true positions `q0`, estimates 0.
    pub fn reset(&mut self, q0: &Vector<N>) {
        for i in 0..N {
            let qm = self.encoders[i].quantise(q0[i]);
            self.velocity[i].reset(qm, 0.0);
            self.acceleration[i].reset(0.0, 0.0);
            self.last.q[i] = qm;
        }
        self.last.dq = [0.0; N];
        self.last.ddq = [0.0; N];
    }
    /// Feed the true positions of the next sample; returns what the rig reads.
    pub fn update(&mut self, q_true: &Vector<N>) -> SensorReading<N> {
        for i in 0..N {
            let qm = self.encoders[i].quantise(q_true[i]);
            let v = self.velocity[i].update(qm);
            let a = self.acceleration[i].update(v);
            self.last.q[i] = qm;
            self.last.dq[i] = v;
            self.last.ddq[i] = a;
        }
        self.last
    }
    /// The last reading.
    pub fn reading(&self) -> &SensorReading<N> {
        &self.last
    }
}

/// Derivative of uniformly sampled data: central differences inside, one-sided at the two ends.
pub fn central_difference(x: &[f64], dt_s: f64) -> Vec<f64> {
    let n = x.len();
    let mut d = vec![0.0; n];
    if n < 2 {
        return d;
    }
    d[0] = (x[1] - x[0]) / dt_s;
    d[n - 1] = (x[n - 1] - x[n - 2]) / dt_s;
    for i in 1..n - 1 {
        d[i] = (x[i + 1] - x[i - 1]) / (2.0 * dt_s);
    }
    d
}

/// Second-order Butterworth low-pass by the bilinear transform with pre-warping (direct form II
/// transposed), unit DC gain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Butterworth2 {
    b: [f64; 3],
    a: [f64; 2],
}

impl Butterworth2 {
    /// Cutoff `cutoff_rad_s` (−3 dB) at sample period `dt_s`; the cutoff must lie below Nyquist
    /// (`ω_c T < π`), larger values are clamped just below it.
    pub fn new(cutoff_rad_s: f64, dt_s: f64) -> Self {
        let w = (cutoff_rad_s * dt_s).clamp(1e-9, core::f64::consts::PI * 0.999);
        let k = math::tan(0.5 * w);
        let r2 = core::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + r2 * k + k * k);
        let b0 = k * k * norm;
        Self { b: [b0, 2.0 * b0, b0], a: [2.0 * (k * k - 1.0) * norm, (1.0 - r2 * k + k * k) * norm] }
    }

    /// Filter `x` in place, starting from the steady state for the input `x[0]` (no start-up
    /// transient for data that begins at rest).
    pub fn filter_in_place(&self, x: &mut [f64]) {
        let Some(&u0) = x.first() else { return };
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        let mut z2 = (b2 - a2) * u0;
        let mut z1 = (1.0 - b0) * u0;
        for v in x.iter_mut() {
            let u = *v;
            let y = b0 * u + z1;
            z1 = b1 * u - a1 * y + z2;
            z2 = b2 * u - a2 * y;
            *v = y;
        }
    }
}

/// Zero-phase low-pass: a second-order Butterworth at `cutoff_rad_s` run forward, then backward, over
/// `x` extended at both ends by odd reflection (`25/(ω_c T)` samples, as far as `x` allows; the
/// filter's transient decays as `exp(−ω_c t/√2)`, so it is ≈ 2·10⁻⁸ of its start where the data
/// begin). The result has the Butterworth's squared magnitude and no phase shift at all; constant and
/// linear signals pass unchanged.
pub fn zero_phase_lowpass(x: &[f64], cutoff_rad_s: f64, dt_s: f64) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return x.to_vec();
    }
    let pad_want = math::round(25.0 / (cutoff_rad_s * dt_s).max(1e-9)).clamp(3.0, 1e6) as usize;
    let pad = pad_want.min(n - 1);
    let mut ext = Vec::with_capacity(n + 2 * pad);
    for i in (1..=pad).rev() {
        ext.push(2.0 * x[0] - x[i]);
    }
    ext.extend_from_slice(x);
    for i in 1..=pad {
        ext.push(2.0 * x[n - 1] - x[n - 1 - i]);
    }
    let f = Butterworth2::new(cutoff_rad_s, dt_s);
    f.filter_in_place(&mut ext);
    ext.reverse();
    f.filter_in_place(&mut ext);
    ext.reverse();
    ext[pad..pad + n].to_vec()
}

/// Offline derivatives of sampled positions: `q̇` = zero-phase low-pass of the central difference of
/// `q`, `q̈` = zero-phase low-pass of the central difference of that `q̇`.
pub fn zero_phase_derivatives(q: &[f64], cutoff_rad_s: f64, dt_s: f64) -> (Vec<f64>, Vec<f64>) {
    let dq = zero_phase_lowpass(&central_difference(q, dt_s), cutoff_rad_s, dt_s);
    let ddq = zero_phase_lowpass(&central_difference(&dq, dt_s), cutoff_rad_s, dt_s);
    (dq, ddq)
}
