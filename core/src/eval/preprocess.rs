//! Offline preprocessing of a recorded data set: velocities and accelerations recomputed from the
//! positions by the zero-phase filter, and the motor force from the applied voltage with those
//! velocities — what exploration data ([`crate::collect`]), DeLaN's training data
//! ([`crate::eval::learning::training_data`]) and `lab-native simulate --sensor --filter zero-phase` pass through.

use crate::dataset::{columns, Dataset, DatasetError};
use crate::sensor;
use crate::systems::MotorModel;
use alloc::format;
use alloc::vec::Vec;

/// The mean time step of `samples` (s): what the zero-phase filters take as the sampling period of a
/// uniformly sampled recording (0 for fewer than two samples).
pub fn uniform_step_s(samples: &[crate::dataset::Sample<2>]) -> f64 {
    let n = samples.len();
    if n < 2 {
        return 0.0;
    }
    (samples[n - 1].t - samples[0].t) / (n - 1) as f64
}

/// Recompute a recorded data set's velocities and accelerations offline with the zero-phase filter
/// ([`sensor::zero_phase_derivatives`] at `cutoff_rad_s`) from its positions, and its motor forces from
/// the `voltage_applied` column with those velocities, `τ = [a V − b q̇_a, 0]`.
pub fn apply_zero_phase(dataset: &mut Dataset<2>, motor: &MotorModel, cutoff_rad_s: f64) -> Result<(), DatasetError> {
    let n = dataset.samples.len();
    if n < 2 {
        return Ok(());
    }
    let dt = uniform_step_s(&dataset.samples);
    for (i, w) in dataset.samples.windows(2).enumerate() {
        let step = w[1].t - w[0].t;
        if !(dt > 0.0) || (step - dt).abs() > 1e-6 * dt.max(1e-9) + 1e-9 {
            return Err(DatasetError {
                line: 0,
                column: Some("t".into()),
                message: format!("the zero-phase filter needs uniform sampling; sample {} is {step} s after the previous, not {dt} s", i + 1),
            });
        }
    }
    let volts: Vec<f64> = dataset
        .extra(columns::VOLTAGE_APPLIED)
        .ok_or_else(|| DatasetError {
            line: 0,
            column: Some(columns::VOLTAGE_APPLIED.into()),
            message: "column needed to recompute the motor force".into(),
        })?
        .to_vec();
    // A cell that was not a number (read as NaN, the data set's rule for extra columns) would become
    // a NaN force, and the force filter downstream would spread it over every sample.
    if let Some(k) = volts.iter().position(|v| !v.is_finite()) {
        return Err(DatasetError {
            line: 0,
            column: Some(columns::VOLTAGE_APPLIED.into()),
            message: format!(
                "sample {} has no usable voltage (`{}`): the motor force cannot be recomputed",
                k + 1,
                volts[k]
            ),
        });
    }
    for j in 0..2 {
        let q: Vec<f64> = dataset.samples.iter().map(|s| s.q[j]).collect();
        let (dq, ddq) = sensor::zero_phase_derivatives(&q, cutoff_rad_s, dt);
        for (k, s) in dataset.samples.iter_mut().enumerate() {
            s.dq[j] = dq[k];
            s.ddq[j] = ddq[k];
        }
    }
    for (s, v) in dataset.samples.iter_mut().zip(volts) {
        s.tau = [motor.force(v, s.dq[0]), 0.0];
    }
    Ok(())
}
