//! Scalar helpers (`lab_core::math`): angle wrapping, a stable softplus.

use lab_core::math::*;

#[test]
fn wrap_angle_maps_into_half_open_interval() {
    use core::f64::consts::PI;
    assert_eq!(wrap_angle(0.0), 0.0);
    assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
    assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
    assert!((wrap_angle(2.0 * PI + 0.5) - 0.5).abs() < 1e-12);
    assert!((wrap_angle(-2.0 * PI - 0.5) + 0.5).abs() < 1e-12);
}

#[test]
fn softplus_is_stable_at_extremes() {
    assert_eq!(softplus(100.0), 100.0);
    assert!(softplus(-100.0) > 0.0);
    assert!((softplus(0.0) - core::f64::consts::LN_2).abs() < 1e-15);
}
