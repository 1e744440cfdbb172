//! From encoder counts to the state a controller acts on: positions from the unwrapped counts (with the
//! calibration's offsets), velocities and accelerations by the rig's filtered difference
//! ([`crate::sensor`], Quanser's 50 rad/s first-order filter) — the same pipeline the realistic
//! simulated plant feeds its controllers, so the gains tuned there carry over.

use crate::model::State;
use crate::protocol::frame::Info;
use crate::sensor::{Encoder, OnlinePipeline, SensorConfig};

/// What the estimator gives at one sample, in the device's raw frame (positions from the counters'
/// zero, i.e. not calibrated).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawEstimate {
    /// Unwrapped counts `[encoder 0, encoder 1]`.
    pub counts: [i64; 2],
    /// Positions `counts · Δ` (rad, or m for the cart).
    pub q: [f64; 2],
    /// Filtered-difference velocities.
    pub dq: [f64; 2],
    /// Filtered-difference accelerations.
    pub ddq: [f64; 2],
}

/// Offsets from calibration: the counts of the active joint's centre and of the pendulum hanging.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Offsets {
    /// Encoder-0 counts at the arm's / cart's centre (`q_a = 0`).
    pub active_zero_counts: i64,
    /// Encoder-1 counts with the pendulum hanging (`α = π`).
    pub pendulum_hanging_counts: i64,
}

/// Most lost periods [`Estimator::update`] fills in (10 s at 500 Hz).
pub const MAX_FILLED_PERIODS: u32 = 5000;

/// The estimator (module docs).
#[derive(Clone, Debug)]
pub struct Estimator {
    si_per_count: [f64; 2],
    velocity_cutoff_rad_s: f64,
    acceleration_cutoff_rad_s: f64,
    period_s: f64,
    pipeline: Option<OnlinePipeline<2>>,
    last_counts: [i64; 2],
}

impl Estimator {
    /// An estimator for the bridge described by `info`, with the filter cutoffs of `sensor`, at sample
    /// period `period_s`.
    pub fn new(info: &Info, sensor: &SensorConfig, period_s: f64) -> Self {
        Self {
            si_per_count: [info.si_per_count(0), info.si_per_count(1)],
            velocity_cutoff_rad_s: sensor.velocity_cutoff_rad_s,
            acceleration_cutoff_rad_s: sensor.acceleration_cutoff_rad_s,
            period_s,
            pipeline: None,
            last_counts: [0; 2],
        }
    }

    /// Position per count of each axis (rad or m).
    pub fn si_per_count(&self) -> [f64; 2] {
        self.si_per_count
    }

    fn positions(&self, counts: [i64; 2]) -> [f64; 2] {
        [counts[0] as f64 * self.si_per_count[0], counts[1] as f64 * self.si_per_count[1]]
    }

    /// Feed the counts of a sample that followed `missed_before` lost periods. Lost samples are filled
    /// with positions interpolated linearly, so the filters keep their uniform time base — every lost
    /// period up to [`MAX_FILLED_PERIODS`] (10 s; the link's state timeout ends a run long before); a
    /// longer gap restarts the filters at the new position instead of faking a shorter one.
    pub fn update(&mut self, counts: [i64; 2], missed_before: u32) -> RawEstimate {
        if missed_before > MAX_FILLED_PERIODS {
            self.pipeline = None;
        }
        let q = self.positions(counts);
        let reading = match &mut self.pipeline {
            None => {
                // Counts are already quantised: the pipeline's encoders pass positions through.
                let enc = [Encoder { resolution: 0.0 }; 2];
                let p = OnlinePipeline::new(
                    enc,
                    self.velocity_cutoff_rad_s,
                    self.acceleration_cutoff_rad_s,
                    self.period_s,
                    &q,
                );
                let r = *p.reading();
                self.pipeline = Some(p);
                r
            }
            Some(p) => {
                let gap = missed_before;
                if gap > 0 {
                    let prev = [
                        self.last_counts[0] as f64 * self.si_per_count[0],
                        self.last_counts[1] as f64 * self.si_per_count[1],
                    ];
                    for k in 1..=gap {
                        let w = f64::from(k) / f64::from(gap + 1);
                        p.update(&[prev[0] + w * (q[0] - prev[0]), prev[1] + w * (q[1] - prev[1])]);
                    }
                }
                p.update(&q)
            }
        };
        self.last_counts = counts;
        RawEstimate { counts, q, dq: reading.dq, ddq: reading.ddq }
    }

    /// The calibrated state of a raw estimate: `q_a = (c₀ − centre) Δ₀`, `α = π + (c₁ − hanging) Δ₁`.
    pub fn calibrated(&self, raw: &RawEstimate, offsets: &Offsets) -> State<2> {
        State::new(self.calibrated_q(raw, offsets), raw.dq)
    }

    /// The calibrated positions of a raw estimate.
    pub fn calibrated_q(&self, raw: &RawEstimate, offsets: &Offsets) -> [f64; 2] {
        [
            (raw.counts[0] - offsets.active_zero_counts) as f64 * self.si_per_count[0],
            core::f64::consts::PI + (raw.counts[1] - offsets.pendulum_hanging_counts) as f64 * self.si_per_count[1],
        ]
    }
}
