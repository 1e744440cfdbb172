//! Table I's statistics (`lab_core::eval::stats`): the Wilson interval.

use lab_core::eval::stats::*;

#[test]
fn wilson_matches_its_closed_form_at_the_ends_and_a_textbook_value() {
    // k = n: the lower end is n / (n + z²), the upper 1.
    let (lo, hi) = wilson_interval(30, 30, Z_95);
    assert!((lo - 30.0 / (30.0 + Z_95 * Z_95)).abs() < 1e-12 && hi == 1.0, "{lo} {hi}");
    // k = 0 mirrors it.
    let (lo, hi) = wilson_interval(0, 30, Z_95);
    assert!(lo == 0.0 && (hi - Z_95 * Z_95 / (30.0 + Z_95 * Z_95)).abs() < 1e-12);
    // 81 of 263 (Wilson 1927 / Newcombe 1998 example 1): 0.2553 – 0.3662.
    let (lo, hi) = wilson_interval(81, 263, Z_95);
    assert!((lo - 0.2553).abs() < 5e-5 && (hi - 0.3662).abs() < 5e-5, "{lo} {hi}");
    let r = Rate::new(270, 300);
    assert!(r.ci_low < 0.9 && r.ci_high > 0.9 && r.rate == 0.9);
    assert_eq!(Rate::new(0, 0).ci_high, 1.0);
}
