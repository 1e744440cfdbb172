//! Every SIMD variant of the DeLaN kernels (AVX-512, AVX2+FMA, SIMD128, scalar) against naive
//! references: matrix products of awkward shapes and strides, and the activation passes against the
//! library (`libm`) activation functions.

use lab_core::delan::config::Activation;
use lab_core::delan::kernels::{self, Isa};
use lab_core::delan::Real;
use lab_core::rng::Rng;
use lab_testkit::assert_close;

fn random<R: Real>(n: usize, rng: &mut Rng) -> Vec<R> {
    (0..n).map(|_| R::from_f64(rng.uniform_range(-1.0, 1.0))).collect()
}

fn check_gemm<R: Real>(isa: Isa, tol: f64) {
    let mut rng = Rng::seed_from_u64(5);
    // Few rows (≤ 3: one configuration's streams at control time) take their own tiles: wide, narrow
    // and ragged `n`, and `k` beyond one panel.
    let shapes = [
        (1, 1, 1),
        (3, 64, 64),
        (1, 64, 64),
        (2, 80, 9),
        (3, 133, 200),
        (7, 17, 5),
        (13, 64, 4),
        (64, 64, 300),
        (4, 64, 1539),
        (25, 33, 70),
        (6, 3, 64),
        (195, 64, 4),
        (195, 64, 2),
        (4, 64, 195),
        (9, 40, 3),
        (8, 64, 70),
        (11, 48, 33),
        (10, 64, 130),
    ];
    for &(m, n, k) in &shapes {
        for transposed_a in [false, true] {
            for accumulate in [false, true] {
                let (rsa, csa) = if transposed_a { (1, m + 2) } else { (k + 1, 1) };
                let a = random::<R>((m - 1) * rsa + (k - 1) * csa + 1, &mut rng);
                let rsb = n + 3;
                let b = random::<R>((k - 1) * rsb + n, &mut rng);
                let rsc = n + 1;
                let c0 = random::<R>((m - 1) * rsc + n, &mut rng);
                let mut c = c0.clone();
                let mut want = c0.clone();
                kernels::gemm(isa, m, n, k, &a, rsa, csa, &b, rsb, &mut c, rsc, accumulate);
                kernels::gemm_reference(m, n, k, &a, rsa, csa, &b, rsb, &mut want, rsc, accumulate);
                for i in 0..m {
                    for j in 0..n {
                        let e = i * rsc + j;
                        let what = format!(
                            "{} {} gemm {m}×{n}×{k} t={transposed_a} acc={accumulate} [{i},{j}]",
                            isa.name(),
                            R::NAME
                        );
                        assert_close(&what, c[e].to_f64(), want[e].to_f64(), tol * (k as f64).sqrt(), 0.0);
                    }
                    // Padding between rows is untouched.
                    if i + 1 < m {
                        assert_eq!(c[i * rsc + n], c0[i * rsc + n], "padding overwritten");
                    }
                }
            }
        }
    }
}

/// Every tile — a block of many rows, the few-row tiles, the short-sum strips, the scalar edge —
/// sums each output's products in order, one multiply-add after another: a row of a product has the
/// bits of that row computed alone.
fn check_gemm_rows_alone<R: Real>(isa: Isa) {
    let mut rng = Rng::seed_from_u64(9);
    // Rows left over after the six-row blocks: 4 (64 = 10 · 6 + 4, one broadcasts-first block), 2
    // (8), 3 + 2 (11), 4 with sums beyond one panel (10).
    for &(m, n, k) in &[
        (195, 64, 4),
        (195, 64, 1),
        (13, 80, 3),
        (4, 64, 195),
        (4, 70, 300),
        (9, 64, 64),
        (7, 19, 2),
        (64, 64, 195),
        (8, 48, 33),
        (11, 40, 70),
        (10, 64, 300),
    ] {
        for transposed_a in [false, true] {
            let (rsa, csa) = if transposed_a { (1, m) } else { (k, 1) };
            let a = random::<R>((m - 1) * rsa + (k - 1) * csa + 1, &mut rng);
            let b = random::<R>(k * n, &mut rng);
            for accumulate in [false, true] {
                let c0 = random::<R>(m * n, &mut rng);
                let mut c = c0.clone();
                kernels::gemm(isa, m, n, k, &a, rsa, csa, &b, n, &mut c, n, accumulate);
                for i in 0..m {
                    let ai: Vec<R> = (0..k).map(|p| a[i * rsa + p * csa]).collect();
                    let mut row = c0[i * n..(i + 1) * n].to_vec();
                    kernels::gemm(isa, 1, n, k, &ai, k, 1, &b, n, &mut row, n, accumulate);
                    for j in 0..n {
                        assert_eq!(
                            c[i * n + j].to_f64().to_bits(),
                            row[j].to_f64().to_bits(),
                            "{} {} gemm {m}×{n}×{k} t={transposed_a} acc={accumulate} [{i},{j}]: row alone",
                            isa.name(),
                            R::NAME
                        );
                    }
                }
            }
        }
    }
}

fn check_gemm_nt<R: Real>(isa: Isa, tol: f64) {
    let mut rng = Rng::seed_from_u64(6);
    for &(m, n, k) in &[(1, 1, 1), (9, 4, 64), (5, 7, 19), (3, 4, 128), (2, 1, 33)] {
        let (lda, ldb, rsc) = (k + 2, k + 1, n + 2);
        let a = random::<R>((m - 1) * lda + k, &mut rng);
        let b = random::<R>((n - 1) * ldb + k, &mut rng);
        for accumulate in [false, true] {
            let c0 = random::<R>((m - 1) * rsc + n, &mut rng);
            let mut c = c0.clone();
            kernels::gemm_nt(isa, m, n, k, &a, lda, &b, ldb, &mut c, rsc, 1, accumulate);
            // Column by column (`C(i, j) = c[i + j·(m + 1)]`): the same bits.
            let ldt = m + 1;
            let mut ct = vec![R::ZERO; (n - 1) * ldt + m];
            for i in 0..m {
                for j in 0..n {
                    ct[i + j * ldt] = c0[i * rsc + j];
                }
            }
            kernels::gemm_nt(isa, m, n, k, &a, lda, &b, ldb, &mut ct, 1, ldt, accumulate);
            for i in 0..m {
                for j in 0..n {
                    let what = format!("{} {} gemm_nt {m}×{n}×{k} [{i},{j}] column by column", isa.name(), R::NAME);
                    assert_eq!(ct[i + j * ldt].to_f64().to_bits(), c[i * rsc + j].to_f64().to_bits(), "{what}");
                    let s: f64 = (0..k).map(|p| a[i * lda + p].to_f64() * b[j * ldb + p].to_f64()).sum();
                    let want = if accumulate { c0[i * rsc + j].to_f64() + s } else { s };
                    let what = format!("{} {} gemm_nt {m}×{n}×{k} [{i},{j}]", isa.name(), R::NAME);
                    assert_close(&what, c[i * rsc + j].to_f64(), want, tol * (k as f64).sqrt(), 0.0);
                }
            }
        }
    }
}

/// The heads' shape (`n = 4` outputs, rows of `C` contiguous, or head by head as the batched pass
/// stores them), which an instruction set may compute four rows at a time: every row the bits of that
/// row alone, and close to the exact sum.
fn check_gemm_nt_heads<R: Real>(isa: Isa, tol: f64) {
    let mut rng = Rng::seed_from_u64(8);
    for &(m, k) in &[(4, 64), (9, 64), (195, 64), (7, 32), (6, 20)] {
        let (n, lda, ldb, rsc) = (4, k, k + 3, 4);
        let a = random::<R>(m * lda, &mut rng);
        let b = random::<R>((n - 1) * ldb + k, &mut rng);
        for accumulate in [false, true] {
            let c0 = random::<R>(m * rsc, &mut rng);
            let mut c = c0.clone();
            kernels::gemm_nt(isa, m, n, k, &a, lda, &b, ldb, &mut c, rsc, 1, accumulate);
            let mut heads: Vec<R> = (0..n * m).map(|q| c0[(q % m) * rsc + q / m]).collect();
            kernels::gemm_nt(isa, m, n, k, &a, lda, &b, ldb, &mut heads, 1, m, accumulate);
            for i in 0..m {
                for j in 0..n {
                    let (x, y) = (heads[i + j * m].to_f64(), c[i * rsc + j].to_f64());
                    assert_eq!(
                        x.to_bits(),
                        y.to_bits(),
                        "{} {} gemm_nt {m}×4×{k} [{i},{j}] head by head",
                        isa.name(),
                        R::NAME
                    );
                }
                let mut row = c0[i * rsc..(i + 1) * rsc].to_vec();
                kernels::gemm_nt(isa, 1, n, k, &a[i * lda..(i + 1) * lda], lda, &b, ldb, &mut row, rsc, 1, accumulate);
                for j in 0..n {
                    let what =
                        format!("{} {} gemm_nt {m}×4×{k} [{i},{j}], accumulate {accumulate}", isa.name(), R::NAME);
                    assert_eq!(c[i * rsc + j].to_f64().to_bits(), row[j].to_f64().to_bits(), "{what}: row by row");
                    let s: f64 = (0..k).map(|p| a[i * lda + p].to_f64() * b[j * ldb + p].to_f64()).sum();
                    let want = if accumulate { c0[i * rsc + j].to_f64() + s } else { s };
                    assert_close(&what, c[i * rsc + j].to_f64(), want, tol * (k as f64).sqrt(), 0.0);
                }
            }
        }
    }
}

fn reference_act(act: Activation, x: f64) -> (f64, f64, f64) {
    match act {
        Activation::Softplus => {
            let s = lab_core::math::softplus(x);
            let sig = 1.0 / (1.0 + lab_core::math::exp(-x));
            (s, sig, sig * (1.0 - sig))
        }
        Activation::Tanh => {
            let t = lab_core::math::tanh(x);
            (t, 1.0 - t * t, -2.0 * t * (1.0 - t * t))
        }
    }
}

fn check_activation<R: Real>(isa: Isa, tol: f64) {
    let mut rng = Rng::seed_from_u64(7);
    // Widths with a remainder after whole registers (37) and after whole groups of registers (70:
    // the AVX-512 softplus takes four registers, 64 elements, at a time).
    for ((rows, w), act) in
        [(5, 37), (3, 70)].into_iter().flat_map(|s| [(s, Activation::Softplus), (s, Activation::Tanh)])
    {
        let n = rows * w;
        let mut pre: Vec<R> = (0..n).map(|_| R::from_f64(rng.uniform_range(-12.0, 12.0))).collect();
        pre[0] = R::from_f64(0.0);
        pre[1] = R::from_f64(-1e-6);
        pre[2] = R::from_f64(100.0);
        pre[3] = R::from_f64(-100.0);
        let bias = random::<R>(w, &mut rng);
        // `σ''` is stored for tanh only; softplus's backward recomputes it as `σ'(1 − σ')`.
        let stored = kernels::stores_second(act);
        let n2 = if stored { n } else { 0 };
        let (mut h, mut d1, mut d2) = (vec![R::ZERO; n], vec![R::ZERO; n], vec![R::ZERO; n2]);
        // The tangents of the same pass (two streams), checked below.
        let n_tan = 2;
        let u = random::<R>((n_tan + 1) * n, &mut rng);
        let mut t = vec![R::ZERO; n_tan * n];
        kernels::act_forward(isa, act, rows, w, &pre, &bias, &mut h, &mut d1, &mut d2, &u[n..], &mut t);
        // Without tangent streams: the same value stream.
        let (mut h0, mut d10, mut d20) = (vec![R::ZERO; n], vec![R::ZERO; n], vec![R::ZERO; n2]);
        kernels::act_forward(isa, act, rows, w, &pre, &bias, &mut h0, &mut d10, &mut d20, &[], &mut []);
        assert!(h == h0 && d1 == d10 && d2 == d20, "{} {act:?}: the tangents change the value stream", isa.name());
        // The `σ''` the backward uses, in R.
        let second = |e: usize| if stored { d2[e] } else { d1[e] * (R::ONE - d1[e]) };
        for r in 0..rows {
            for j in 0..w {
                let e = r * w + j;
                let x = pre[e].to_f64() + bias[j].to_f64();
                let x = R::from_f64(x).to_f64(); // the kernel adds in R
                let (s0, s1, s2) = reference_act(act, x);
                let what = format!("{} {} {act:?}({x})", isa.name(), R::NAME);
                assert_close(&format!("{what} σ"), h[e].to_f64(), s0, tol, tol);
                assert_close(&format!("{what} σ'"), d1[e].to_f64(), s1, tol, tol);
                assert_close(&format!("{what} σ''"), second(e).to_f64(), s2, tol, tol);
            }
        }
        // Tangents and the backward combination against their definitions.
        let g0 = random::<R>((n_tan + 1) * n, &mut rng);
        let mut g = g0.clone();
        let gbias0 = random::<R>(w, &mut rng);
        let mut gbias = gbias0.clone();
        kernels::act_backward(isa, act, n_tan, &u, &d1, &d2, &mut g, &mut gbias);
        let mut g_alone = g0.clone();
        kernels::act_backward(isa, act, n_tan, &u, &d1, &d2, &mut g_alone, &mut []);
        assert!(g == g_alone, "{}: the bias gradient changes the adjoints", isa.name());
        for j in 0..w {
            let mut want = gbias0[j];
            for r in 0..rows {
                want += g[r * w + j]; // in row order, in R: the same bits
            }
            assert_eq!(gbias[j].to_f64().to_bits(), want.to_f64().to_bits(), "{} bias gradient [{j}]", isa.name());
        }
        // Bit for bit, the element's operations in their order (in R): ā = ((h̄ σ') + σ''(u₁ t̄₁)) + σ''(u₂ t̄₂).
        for e in 0..n {
            let mut a = g0[e] * d1[e];
            for k in 0..n_tan {
                let o = (k + 1) * n + e;
                a += second(e) * (u[o] * g0[o]);
                assert_eq!(g[o].to_f64().to_bits(), (g0[o] * d1[e]).to_f64().to_bits(), "{} ū [{o}]", isa.name());
            }
            assert_eq!(g[e].to_f64().to_bits(), a.to_f64().to_bits(), "{} ā [{e}]", isa.name());
        }
        for e in 0..n {
            let mut want = d1[e].to_f64() * g0[e].to_f64();
            for k in 0..n_tan {
                let o = (k + 1) * n + e;
                // One multiply in R on every path (the fused and the separate tangent passes alike).
                assert_eq!(
                    t[k * n + e].to_f64().to_bits(),
                    (d1[e] * u[o]).to_f64().to_bits(),
                    "{} tangent [{o}]",
                    isa.name()
                );
                want += second(e).to_f64() * u[o].to_f64() * g0[o].to_f64();
                assert_close("ū", g[o].to_f64(), d1[e].to_f64() * g0[o].to_f64(), tol, tol);
            }
            assert_close("ā", g[e].to_f64(), want, 4.0 * tol, 4.0 * tol);
        }
    }
}

/// Adam / AMSGrad on every instruction set against the scalar formula written out here, bit for bit
/// (lengths with and without a vector remainder; NaN gradients and equal zeros for `max`).
fn check_adam<R: Real>(isa: Isa) {
    let mut rng = Rng::seed_from_u64(9);
    for (n, ams) in [(1, false), (37, true), (4768, false), (4768, true), (64, true)] {
        let mut grad = random::<R>(n, &mut rng);
        let m0 = random::<R>(n, &mut rng);
        let v0: Vec<R> = random::<R>(n, &mut rng).into_iter().map(|x| x * x).collect();
        let mut vmax0: Vec<R> =
            if ams { random::<R>(n, &mut rng).into_iter().map(|x| x * x).collect() } else { vec![] };
        let p0 = random::<R>(n, &mut rng);
        if n > 40 {
            grad[5] = R::from_f64(f64::NAN);
            if ams {
                vmax0[7] = R::ZERO;
                grad[7] = R::ZERO;
            }
        }
        let k = [0.9, 0.999, 1.0 / (1.0 - 0.9f64.powi(3)), 1.0 / (1.0 - 0.999f64.powi(3)), 1e-3, 1e-8];
        let (mut m, mut v, mut vmax, mut p) = (m0.clone(), v0.clone(), vmax0.clone(), p0.clone());
        kernels::adam_step(isa, k, &grad, &mut m, &mut v, &mut vmax, &mut p);
        let r = |x: f64| R::from_f64(x);
        let (b1, b2, c1, c2, lr, eps) = (r(k[0]), r(k[1]), r(k[2]), r(k[3]), r(k[4]), r(k[5]));
        for i in 0..n {
            let g = grad[i];
            let mi = b1 * m0[i] + (R::ONE - b1) * g;
            let vi = b2 * v0[i] + (R::ONE - b2) * g * g;
            let vv = if ams { vmax0[i].max(vi) } else { vi };
            let pi = p0[i] - lr * (mi * c1) / ((vv * c2).sqrt() + eps);
            let what = format!("{} {} adam n={n} ams={ams} [{i}]", isa.name(), R::NAME);
            // NaNs compare as NaNs (wasm leaves their payload to the engine), everything else by its bits.
            let bits = |x: R| if x.to_f64().is_nan() { u64::MAX } else { x.to_f64().to_bits() };
            assert_eq!(bits(m[i]), bits(mi), "{what}: m");
            assert_eq!(bits(v[i]), bits(vi), "{what}: v");
            assert_eq!(bits(p[i]), bits(pi), "{what}: p");
            if ams {
                assert_eq!(bits(vmax[i]), bits(vv), "{what}: v_max");
            }
        }
    }
}

/// The portable softplus forward (the scalar kernels, wasm's SIMD128 ones, which the compiler
/// vectorises from it, and every instruction set's `f64` pass) runs in stages, computes `e^−|x|`
/// without the negation (`Real::exp_neg_reduce`) and takes its range split `e = e^−|x| > √2 − 1` by
/// adding a selected constant or zero; it must give the bits of the formula below, written in one
/// piece with selects, as before, for every `x`: the grid spans both signs, the split's boundary and
/// `e` near 1.
fn check_softplus_split_bits<R: Real>(isa: Isa) {
    let mut xs: Vec<f64> = (0..40_000).map(|i| -30.0 + 60.0 * i as f64 / 39_999.0).collect();
    let edge = -(core::f64::consts::SQRT_2 - 1.0).ln();
    xs.extend((0..4_000).map(|i| edge + 1e-4 * (i as f64 / 1_999.5 - 1.0)));
    xs.extend((0..4_000).map(|i| -edge + 1e-4 * (i as f64 / 1_999.5 - 1.0)));
    xs.extend((0..4_000).map(|i| 1e-6 * (i as f64 / 1_999.5 - 1.0)));
    xs.extend([0.0, -0.0, 1e-30, -1e-30, 90.0, -90.0, 200.0, -200.0]);
    let w = 64;
    let rows = xs.len().div_ceil(w);
    let mut pre: Vec<R> = xs.iter().map(|&x| R::from_f64(x)).collect();
    pre.resize(rows * w, R::ZERO);
    let bias = vec![R::ZERO; w];
    let (mut h, mut d1) = (vec![R::ZERO; rows * w], vec![R::ZERO; rows * w]);
    kernels::act_forward(isa, Activation::Softplus, rows, w, &pre, &bias, &mut h, &mut d1, &mut [], &[], &mut []);
    let c = |v: f64| R::from_f64(v);
    for (i, &x) in pre.iter().enumerate() {
        let x = x + R::ZERO;
        let e = R::exp_nonpos(-x.abs());
        let big = e > c(core::f64::consts::SQRT_2 - 1.0);
        let num = if big { e - R::ONE } else { e };
        let den = if big { e + c(3.0) } else { e + c(2.0) };
        let a = R::ONE + e;
        let inv = R::ONE / (a * den);
        let r = den * inv;
        let l = R::atanh2_small(num * a * inv);
        let l = if big { l + c(core::f64::consts::LN_2) } else { l };
        let s0 = x.max(R::ZERO) + l;
        let s1 = if x >= R::ZERO { r } else { e * r };
        let what = format!("{} {} softplus at x = {:e}", isa.name(), R::NAME, x.to_f64());
        assert_eq!(h[i].to_f64().to_bits(), s0.to_f64().to_bits(), "{what}: σ");
        assert_eq!(d1[i].to_f64().to_bits(), s1.to_f64().to_bits(), "{what}: σ'");
    }
}

lab_testkit::lab_test! {
    fn delan_kernels_adam_gives_the_scalar_formulas_bits_on_every_isa() {
        for isa in Isa::available() {
            check_adam::<f32>(isa);
            check_adam::<f64>(isa);
        }
    }

    fn delan_kernels_every_isa_matches_the_reference_products() {
        let isas = Isa::available();
        assert!(isas.contains(&Isa::Scalar));
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        assert!(isas.contains(&Isa::Simd128), "the wasm build runs SIMD128");
        for isa in isas {
            check_gemm::<f32>(isa, 2e-6);
            check_gemm::<f64>(isa, 1e-14);
            check_gemm_nt::<f32>(isa, 2e-6);
            check_gemm_nt::<f64>(isa, 1e-14);
            check_gemm_rows_alone::<f32>(isa);
            check_gemm_rows_alone::<f64>(isa);
            check_gemm_nt_heads::<f32>(isa, 2e-6);
            check_gemm_nt_heads::<f64>(isa, 1e-14);
        }
    }

    fn regression_softplus_range_split_by_added_constants_gives_the_selects_bits() {
        // Every instruction set runs the portable forward in `f64`; in `f32` the ones without
        // x86's own formula.
        for isa in Isa::available() {
            if matches!(isa, Isa::Scalar | Isa::Simd128) {
                check_softplus_split_bits::<f32>(isa);
            }
            check_softplus_split_bits::<f64>(isa);
        }
    }

    fn delan_kernels_every_isa_matches_the_library_activations() {
        for isa in Isa::available() {
            check_activation::<f32>(isa, 2e-6);
            check_activation::<f64>(isa, 2e-14);
        }
    }

    fn delan_kernels_best_isa_is_the_widest_available() {
        let best = kernels::best();
        assert!(Isa::available().iter().all(|i| *i <= best));
        kernels::set_isa_limit(Some(Isa::Scalar));
        assert_eq!(kernels::best(), Isa::Scalar);
        kernels::set_isa_limit(None);
        assert_eq!(kernels::best(), best);
    }
}
