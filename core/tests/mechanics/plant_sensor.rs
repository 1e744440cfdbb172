//! The sensor pipeline against closed forms: encoder quantisation, the filtered-difference
//! velocity's DC gain and time constant, its phase lag, and the zero-phase offline filter.
use core::f64::consts::{PI, TAU};
use lab_core::sensor::{
    self, Butterworth2, Encoder, FilteredDifference, LowPass, OnlinePipeline, SensorConfig, IP02_CART_M_PER_COUNT,
};
use lab_core::systems::System;
use lab_testkit::assert_close;

const T: f64 = lab_core::sim::CONTROL_PERIOD_S;

/// Amplitude and phase of `x` against `sin(ω t)` over the index range, by projection (the range must
/// span whole periods).
fn amplitude_phase(x: &[f64], omega: f64, range: core::ops::Range<usize>) -> (f64, f64) {
    let (mut s, mut c) = (0.0, 0.0);
    let n = range.len() as f64;
    for k in range {
        let t = k as f64 * T;
        s += x[k] * (omega * t).sin();
        c += x[k] * (omega * t).cos();
    }
    let (s, c) = (2.0 * s / n, 2.0 * c / n);
    ((s * s + c * c).sqrt(), c.atan2(s))
}

lab_testkit::lab_test! {
    fn encoders_quantise_to_the_nearest_count_of_the_published_resolutions() {
        let qube = Encoder::from_counts_per_rev(2048);
        assert_eq!(qube.resolution, TAU / 2048.0);
        let cfg = SensorConfig::for_system(System::Furuta);
        assert_eq!(cfg.encoder_resolution, [TAU / 2048.0; 2]);
        // IP02: Quanser's K_EC = 22.7485 µm/count and K_EP = 2π/4096 rad/count.
        let cfg = SensorConfig::for_system(System::Cartpole);
        assert_close("K_EC", cfg.encoder_resolution[0], 22.7485e-6, 1e-10, 0.0);
        assert_eq!(cfg.encoder_resolution[0], IP02_CART_M_PER_COUNT);
        assert_eq!(cfg.encoder_resolution[1], TAU / 4096.0);
        for enc in [qube, Encoder { resolution: IP02_CART_M_PER_COUNT }] {
            let d = enc.resolution;
            // A slow ramp over 50 counts: the reading moves in steps of exactly one count and never
            // errs by more than half a count.
            let mut last = enc.quantise(-10.0 * d);
            let mut steps = 0;
            for i in 0..=100_000 {
                let x = -10.0 * d + i as f64 * (50.0 * d / 100_000.0);
                let r = enc.quantise(x);
                assert!((r - x).abs() <= 0.5 * d * (1.0 + 1e-12), "error {} at {x}", r - x);
                assert_close("on the grid", r / d, (r / d).round(), 1e-9, 0.0);
                if r != last {
                    assert_close("step", r - last, d, 1e-12 * d, 1e-9);
                    steps += 1;
                    last = r;
                }
            }
            assert!((49..=51).contains(&steps), "{steps} steps");
            assert_eq!(enc.counts(7.0 * d + 0.3 * d), 7);
            assert_eq!(enc.counts(-7.0 * d - 0.3 * d), -7);
        }
        // Hanging (±π) is on the angle grids.
        assert_eq!(qube.quantise(PI), PI);
        assert_eq!(Encoder::from_counts_per_rev(4096).quantise(-PI), -PI);
        assert_eq!(Encoder { resolution: 0.0 }.quantise(0.123), 0.123);
    }

    fn velocity_filter_has_unit_dc_gain_and_the_50_rad_s_time_constant() {
        let wc = 50.0;
        // Ramp x = v t: the estimate converges to v.
        let mut fd = FilteredDifference::new(wc, T, 0.0);
        let v = 1.7;
        let mut est = 0.0;
        for k in 1..=2000 {
            est = fd.update(v * k as f64 * T);
        }
        assert_close("DC gain", est, v, 1e-12, 0.0);
        // Step in velocity from rest: 1 − e^{−ω_c t} at the samples; one time constant (20 ms =
        // 10 samples) reaches 63.2 %.
        let mut fd = FilteredDifference::new(wc, T, 0.0);
        for k in 1..=40 {
            let e = fd.update(v * k as f64 * T);
            assert_close(&format!("step response at k = {k}"), e / v, 1.0 - (-wc * k as f64 * T).exp(), 1e-12, 0.0);
        }
        let lp = LowPass::new(wc, T);
        assert_close("β", lp.beta(), 1.0 - (-0.1_f64).exp(), 1e-15, 0.0);
    }

    fn online_acceleration_has_unit_dc_gain_on_a_parabola() {
        let a = -3.2;
        let mut p = OnlinePipeline::<1>::new([Encoder { resolution: 0.0 }], 50.0, 50.0, T, &[0.0]);
        let mut r = *p.reading();
        for k in 1..=3000 {
            let t = k as f64 * T;
            r = p.update(&[0.5 * a * t * t]);
        }
        assert_close("q̈ estimate", r.ddq[0], a, 1e-9, 0.0);
        // The velocity estimate of a parabola lags by the two delays: half a sample for the backward
        // difference and 1/ω_c' = T/β for the discrete filter (β = 1 − e^{−ω_c T}).
        let beta = 1.0 - (-50.0 * T).exp();
        let t_end = 3000.0 * T;
        let lag = 0.5 * T + T * (1.0 - beta) / beta;
        assert_close("q̇ lag", r.dq[0], a * (t_end - lag), 1e-9, 0.0);
    }

    fn causal_velocity_lags_a_sine_by_the_filter_phase() {
        let omega = 2.0 * PI * 2.0; // 2 Hz
        let n = 5000;
        let x: Vec<f64> = (0..n).map(|k| (omega * k as f64 * T).sin()).collect();
        let mut fd = FilteredDifference::new(50.0, T, x[0]);
        let v: Vec<f64> = x.iter().map(|&xi| fd.update(xi)).collect();
        // Exact discrete frequency response of (β/T)(1 − z⁻¹)/(1 − (1−β) z⁻¹) at z = e^{iωT}.
        let beta = 1.0 - (-50.0 * T).exp();
        let (c, s) = ((omega * T).cos(), (omega * T).sin());
        let num = (beta / T * (1.0 - c), beta / T * s);
        let den = (1.0 - (1.0 - beta) * c, (1.0 - beta) * s);
        let mag = ((num.0 * num.0 + num.1 * num.1) / (den.0 * den.0 + den.1 * den.1)).sqrt();
        let phase = num.1.atan2(num.0) - den.1.atan2(den.0);
        // The velocity of sin is ω cos = ω sin(· + π/2).
        let (amp, ph) = amplitude_phase(&v, omega, 1000..5000);
        assert_close("gain", amp, mag, 1e-6 * omega, 0.0);
        assert_close("phase", ph, phase, 1e-6, 0.0);
        let lag = PI / 2.0 - ph;
        assert!(lag > 0.2, "the causal filter lags: {lag} rad");
        // ≈ atan(ω τ_d) + ωT/2 for ωT ≪ 1: the discrete low-pass delays by τ_d = T(1 − β)/β ≈ 19 ms
        // (the continuous filter's 1/ω_c = 20 ms), the backward difference by half a sample.
        let tau_d = T * (1.0 - beta) / beta;
        assert_close("lag ≈ atan(ω τ_d) + ωT/2", lag, (omega * tau_d).atan() + 0.5 * omega * T, 0.0, 0.01);
    }

    fn zero_phase_filter_has_no_lag_on_a_sine() {
        let wc = 100.0;
        let omega = 2.0 * PI * 5.0;
        let n = 4000;
        let x: Vec<f64> = (0..n).map(|k| (omega * k as f64 * T).sin()).collect();
        let y = sensor::zero_phase_lowpass(&x, wc, T);
        let (amp, ph) = amplitude_phase(&y, omega, 500..3500);
        assert!(ph.abs() < 1e-6, "zero-phase filter shifted the sine by {ph} rad");
        // Magnitude: the Butterworth's squared, |H|² = 1/(1 + (Ω/Ω_c)⁴) with pre-warped frequencies.
        let (w, w_c) = ((0.5 * omega * T).tan(), (0.5 * wc * T).tan());
        let want = 1.0 / (1.0 + (w / w_c).powi(4));
        assert_close("zero-phase gain", amp, want, 1e-6, 0.0);
        // The causal Butterworth on its own lags.
        let mut z = x.clone();
        Butterworth2::new(wc, T).filter_in_place(&mut z);
        let (_, ph1) = amplitude_phase(&z, omega, 500..3500);
        assert!(ph1 < -0.3, "single pass phase {ph1}");
        // Constant and linear signals pass unchanged, ends included (odd-reflection padding).
        let ramp: Vec<f64> = (0..300).map(|k| 2.0 - 0.01 * k as f64).collect();
        for (a, b) in sensor::zero_phase_lowpass(&ramp, wc, T).iter().zip(&ramp) {
            assert_close("ramp", *a, *b, 1e-7, 0.0);
        }
    }

    fn zero_phase_derivatives_of_a_sine_match_the_closed_form() {
        let omega = 2.0 * PI * 1.5;
        let n = 3000;
        let q: Vec<f64> = (0..n).map(|k| 0.3 * (omega * k as f64 * T).sin()).collect();
        let (dq, ddq) = sensor::zero_phase_derivatives(&q, 100.0, T);
        for k in 200..n - 200 {
            let t = k as f64 * T;
            assert_close("q̇", dq[k], 0.3 * omega * (omega * t).cos(), 2e-3 * 0.3 * omega, 0.0);
            assert_close("q̈", ddq[k], -0.3 * omega * omega * (omega * t).sin(), 4e-3 * 0.3 * omega * omega, 0.0);
        }
    }
}
