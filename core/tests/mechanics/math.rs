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

#[test]
fn sin_cos_gives_the_bits_of_sin_and_cos_apart() {
    // One argument reduction for both must not move a bit: the DeLaN features and every golden use it.
    let mut x = 0.5_f64;
    let specials = [0.0, -0.0, 1e-300, core::f64::consts::PI, -core::f64::consts::FRAC_PI_2, 1e6, -3.0e9, 1e300];
    let check = |x: f64| {
        let (s, c) = sin_cos(x);
        assert_eq!((s.to_bits(), c.to_bits()), (sin(x).to_bits(), cos(x).to_bits()), "x = {x:e}");
    };
    for v in specials {
        check(v);
    }
    for i in 0..20_000 {
        // A deterministic spread over ±100 rad and a few large arguments.
        x = (x * 3.987_654_321 + 0.123_456_789).fract();
        let scale = if i % 100 == 0 { 1e7 } else { 100.0 };
        check((2.0 * x - 1.0) * scale);
    }
    let (s, c) = sin_cos(f64::NAN);
    assert!(s.is_nan() && c.is_nan());
}
