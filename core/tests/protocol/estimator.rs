//! The rig's velocity estimator on encoder counts: slopes of ramps, and gaps in the frame stream.

use lab_core::protocol::frame::{features, Info};
use lab_core::rig::estimator::*;
use lab_core::sensor::SensorConfig;
use lab_core::systems::System;

/// The handshake of an emulated QUBE (the protocol tests' bridge, flagged as emulated).
fn qube_info() -> Info {
    Info { nonce: 1, features: features::EMULATED, ..crate::protocol::test_info() }
}

#[test]
fn regression_a_gap_longer_than_fifty_periods_does_not_spike_the_velocity() {
    let info = qube_info();
    let mut e = Estimator::new(&info, &SensorConfig::for_system(System::Furuta), 0.002);
    let slope = 3.0 * info.si_per_count(0) / 0.002;
    for k in 0..300i64 {
        e.update([3 * k, 0], 0);
    }
    // 120 periods lost (0.24 s, inside the link's state timeout), then the ramp goes on.
    let r = e.update([3 * 420, 0], 120);
    assert!((r.dq[0] - slope).abs() < 1e-6 * slope, "after the gap: {} vs {slope}", r.dq[0]);
}

#[test]
fn a_ramp_of_counts_gives_its_slope_and_gaps_do_not_disturb_it() {
    let info = qube_info();
    let mut e = Estimator::new(&info, &SensorConfig::for_system(System::Furuta), 0.002);
    // 3 counts per period = 3 · 2π/2048 / 2 ms ≈ 4.60 rad/s.
    let slope = 3.0 * info.si_per_count(0) / 0.002;
    let mut last = None;
    for k in 0..600i64 {
        if k % 97 == 50 {
            continue; // a lost frame
        }
        let missed = if k % 97 == 51 { 1 } else { 0 };
        last = Some(e.update([3 * k, -2 * k], missed));
    }
    let r = last.unwrap();
    assert!((r.dq[0] - slope).abs() < 1e-6 * slope, "{} vs {slope}", r.dq[0]);
    assert!((r.dq[1] + 2.0 / 3.0 * slope).abs() < 1e-6 * slope);
    assert!(r.ddq[0].abs() < 1e-3, "a ramp has no acceleration: {}", r.ddq[0]);
    let off = Offsets { active_zero_counts: 100, pendulum_hanging_counts: -24 };
    let s = e.calibrated(&r, &off);
    assert!((s.q[0] - (3.0 * 599.0 - 100.0) * info.si_per_count(0)).abs() < 1e-12);
    assert!((s.q[1] - (core::f64::consts::PI + (-2.0 * 599.0 + 24.0) * info.si_per_count(1))).abs() < 1e-12);
}
