//! The networks' own exp and ln_1p polynomials (`lab_core::delan::real`) against libm, in f64 and f32.

use lab_core::delan::real::*;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn polynomial_exp_matches_libm_in_f64_and_f32() {
    let mut worst64 = 0.0_f64;
    let mut worst32 = 0.0_f64;
    let mut worst_m1 = 0.0_f64;
    for i in 0..20_000 {
        let y = -(i as f64) * 0.004_7;
        worst64 = worst64.max(rel(f64::exp_nonpos(y), lab_core::math::exp(y)));
        worst_m1 = worst_m1.max(rel(f64::expm1_nonpos(y), lab_core::math::exp_m1(y)));
        let yf = y as f32;
        if yf > -80.0 {
            worst32 = worst32.max(rel(f32::exp_nonpos(yf) as f64, lab_core::math::exp(yf as f64)));
        }
    }
    for y in [-1e-12, -1e-8, -1e-5, -3e-3] {
        worst_m1 = worst_m1.max(rel(f64::expm1_nonpos(y), lab_core::math::exp_m1(y)));
    }
    assert!(worst64 < 1e-15, "exp f64 {worst64:e}");
    assert!(worst_m1 < 1e-15, "expm1 f64 {worst_m1:e}");
    assert!(worst32 < 6e-7, "exp f32 {worst32:e}");
}

#[test]
fn polynomial_ln_1p_matches_libm_on_unit_interval() {
    let mut w64 = 0.0_f64;
    let mut w32 = 0.0_f64;
    for i in 0..=10_000 {
        let e = i as f64 / 10_000.0;
        let e = e * e * e; // dense near 0
        if e > 0.0 {
            w64 = w64.max(rel(f64::ln_1p_unit(e), lab_core::math::ln_1p(e)));
            w32 = w32.max(rel(f32::ln_1p_unit(e as f32) as f64, lab_core::math::ln_1p((e as f32) as f64)));
        }
    }
    assert!(w64 < 1e-15, "{w64:e}");
    assert!(w32 < 6e-7, "{w32:e}");
}

/// `exp_neg_reduce`/`exp_neg_finish` (the activation pass's `e^−|x|` without the negation) must give
/// the bits of `exp_nonpos(−a)` for every `a ≥ 0`, the clamp, zero and a NaN included, in both
/// precisions: the pass's results, and so training, did not change when it moved to them.
fn check_exp_neg_bits<R: Real>(clamp: f64) {
    let mut a: Vec<f64> = (0..60_000).map(|i| i as f64 * 0.0017).collect();
    a.extend((0..2_000).map(|i| clamp * (1.0 + 1e-3 * (i as f64 / 999.5 - 1.0))));
    a.extend([0.0, 1e-30, 1e-8, 0.5 * core::f64::consts::LN_2, clamp, 2.0 * clamp, 1e30, f64::INFINITY]);
    for &v in &a {
        let v = R::from_f64(v);
        let (g, k) = R::exp_neg_reduce(v);
        let got = R::exp_neg_finish(g, k).to_f64();
        let want = R::exp_nonpos(-v).to_f64();
        assert_eq!(got.to_bits(), want.to_bits(), "{} e^−a at a = {:e}: {got:e} against {want:e}", R::NAME, v.to_f64());
    }
    let nan = R::from_f64(f64::NAN);
    let (g, k) = R::exp_neg_reduce(nan);
    assert_eq!(
        R::exp_neg_finish(g, k).to_f64().to_bits(),
        R::exp_nonpos(-nan).to_f64().to_bits(),
        "{} at NaN",
        R::NAME
    );
}

lab_testkit::lab_test! {
    fn regression_exp_without_the_negation_gives_exp_nonpos_bits() {
        check_exp_neg_bits::<f64>(708.0);
        check_exp_neg_bits::<f32>(87.0);
    }
}
