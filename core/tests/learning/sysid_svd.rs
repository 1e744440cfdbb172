//! The SysID linear algebra: the one-sided Jacobi SVD against decompositions known in closed form or
//! by construction, and the streaming Givens QR against the SVD of the stacked matrix.
use lab_core::rng::Rng;
use lab_core::sysid::svd::{svd, DMatrix, GivensQr};
use lab_testkit::assert_close;

/// A random orthogonal `n × n` matrix: a product of `n` Householder reflections.
fn random_orthogonal(rng: &mut Rng, n: usize) -> DMatrix {
    let mut q = DMatrix::identity(n);
    for _ in 0..n {
        let v: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let vv: f64 = v.iter().map(|x| x * x).sum();
        let mut h = DMatrix::identity(n);
        for i in 0..n {
            for j in 0..n {
                *h.at(i, j) -= 2.0 * v[i] * v[j] / vv;
            }
        }
        q = q.mul(&h);
    }
    q
}

/// `U diag(σ) Vᵀ` for `m × n` with `U` the first `n` columns of an orthogonal `m × m` (m ≥ n).
fn compose(u: &DMatrix, sigma: &[f64], v: &DMatrix) -> DMatrix {
    let (m, n) = (u.rows, v.rows);
    let mut us = DMatrix::zeros(m, n);
    for i in 0..m {
        for j in 0..n {
            *us.at(i, j) = u.get(i, j) * sigma[j];
        }
    }
    us.mul(&v.transpose())
}

fn orthonormality_error(m: &DMatrix, cols: usize) -> f64 {
    let mut worst = 0.0_f64;
    for a in 0..cols {
        for b in 0..cols {
            let d: f64 = (0..m.rows).map(|i| m.get(i, a) * m.get(i, b)).sum();
            worst = worst.max((d - if a == b { 1.0 } else { 0.0 }).abs());
        }
    }
    worst
}

lab_testkit::lab_test! {
    fn svd_of_a_diagonal_matrix_is_its_sorted_absolute_diagonal() {
        let d = [3.0, -7.0, 0.0, 1e-9, 2.5];
        let mut a = DMatrix::zeros(5, 5);
        for (i, x) in d.iter().enumerate() {
            *a.at(i, i) = *x;
        }
        let s = svd(&a);
        assert_eq!(s.sigma, vec![7.0, 3.0, 2.5, 1e-9, 0.0]);
        assert!(s.reconstruct().max_abs_diff(&a) < 1e-15);
        assert_eq!(s.rank(1e-8), 3);
        assert_eq!(s.rank(1e-12), 4);
    }

    fn svd_of_a_rank_one_matrix_has_one_singular_value_norm_u_times_norm_v() {
        let u = [1.0, -2.0, 0.5, 3.0];
        let v = [0.3, 0.4, -1.2];
        let a = DMatrix::from_rows(&u.iter().map(|ui| v.iter().map(|vj| ui * vj).collect()).collect::<Vec<_>>());
        let s = svd(&a);
        let nu = u.iter().map(|x| x * x).sum::<f64>().sqrt();
        let nv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert_close("σ₁", s.sigma[0], nu * nv, 0.0, 1e-14);
        assert!(s.sigma[1] < 1e-15 && s.sigma[2] < 1e-15, "{:?}", s.sigma);
        assert_eq!(s.rank(1e-12), 1);
        assert!(s.reconstruct().max_abs_diff(&a) < 1e-14);
    }

    fn svd_of_a_2x2_matches_the_closed_form() {
        // σ² are the eigenvalues of AᵀA: ½(tr ± √(tr² − 4 det²)) with tr = ‖A‖_F².
        let mut rng = Rng::seed_from_u64(11);
        for _ in 0..200 {
            let (a, b, c, d) = (rng.normal(), rng.normal(), rng.normal(), rng.normal());
            let m = DMatrix::from_rows(&[vec![a, b], vec![c, d]]);
            let s = svd(&m);
            let fro = a * a + b * b + c * c + d * d;
            let det = a * d - b * c;
            let disc = (fro * fro - 4.0 * det * det).max(0.0).sqrt();
            let s1 = (0.5 * (fro + disc)).sqrt();
            assert_close("σ₁", s.sigma[0], s1, 1e-15, 1e-13);
            // σ₂ from |det| = σ₁σ₂ (accurate even when σ₂ ≪ σ₁).
            assert_close("σ₂", s.sigma[1], det.abs() / s1, 1e-15, 1e-12);
        }
    }

    fn svd_recovers_constructed_singular_values_including_tiny_and_zero_ones() {
        let mut rng = Rng::seed_from_u64(5);
        let (m, n) = (9, 6);
        let sigma = [40.0, 3.0, 1.0, 1e-3, 1e-11, 0.0];
        let u = random_orthogonal(&mut rng, m);
        let v = random_orthogonal(&mut rng, n);
        let a = compose(&u, &sigma, &v);
        let s = svd(&a);
        for (got, want) in s.sigma.iter().zip(sigma) {
            // Absolute accuracy ε·σ_max, as any backward-stable SVD.
            assert_close("σ", *got, want, 40.0 * 1e-14, 1e-12);
        }
        assert!(s.reconstruct().max_abs_diff(&a) < 1e-13);
        assert!(orthonormality_error(&s.v, n) < 1e-13, "V not orthogonal");
        assert!(orthonormality_error(&s.u, 4) < 1e-12, "U's leading columns not orthonormal");
        assert_eq!(s.rank(1e-8), 4);
        assert_eq!(s.rank(1e-14), 5);
        assert!(s.sweeps < 15, "{} sweeps", s.sweeps);
    }

    fn svd_of_a_wide_matrix_is_the_transposes() {
        let mut rng = Rng::seed_from_u64(9);
        let a = DMatrix::from_rows(&(0..3).map(|_| (0..7).map(|_| rng.normal()).collect()).collect::<Vec<_>>());
        let s = svd(&a);
        let t = svd(&a.transpose());
        for k in 0..3 {
            assert_close("σ", s.sigma[k], t.sigma[k], 0.0, 1e-13);
        }
        assert!(s.sigma[3..].iter().all(|x| *x < 1e-14));
        assert!(s.reconstruct().max_abs_diff(&a) < 1e-13);
    }

    fn minimum_norm_solution_of_a_rank_deficient_system_is_orthogonal_to_the_null_space() {
        // A = [1 1; 1 1; 0 0]: x₁ + x₂ = 2 → minimum-norm x = (1, 1).
        let a = DMatrix::from_rows(&[vec![1.0, 1.0], vec![1.0, 1.0], vec![0.0, 0.0]]);
        let x = svd(&a).solve_min_norm(&[2.0, 2.0, 5.0], 1e-10);
        assert_close("x0", x[0], 1.0, 1e-15, 0.0);
        assert_close("x1", x[1], 1.0, 1e-15, 0.0);
    }

    fn givens_qr_keeps_the_singular_values_and_least_squares_solution_of_the_stacked_rows() {
        let mut rng = Rng::seed_from_u64(21);
        let (m, n) = (400, 7);
        let rows: Vec<Vec<f64>> = (0..m)
            .map(|i| (0..n).map(|j| rng.normal() * (1.0 + j as f64) + if j == 3 { 0.01 * i as f64 } else { 0.0 }).collect())
            .collect();
        let b: Vec<f64> = (0..m).map(|_| rng.normal()).collect();
        let a = DMatrix::from_rows(&rows);
        let mut qr = GivensQr::new(n);
        for (row, bi) in rows.iter().zip(&b) {
            qr.push(row, *bi);
        }
        assert_eq!(qr.rows(), m);
        let r = qr.r();
        for i in 0..n {
            for j in 0..i {
                assert_eq!(r.get(i, j), 0.0, "R is upper triangular");
            }
        }
        let sa = svd(&a);
        let sr = svd(&r);
        for k in 0..n {
            assert_close("σ(A) = σ(R)", sr.sigma[k], sa.sigma[k], 0.0, 1e-12);
        }
        let xa = sa.solve_min_norm(&b, 1e-12);
        let xr = sr.solve_min_norm(qr.qtb(), 1e-12);
        for k in 0..n {
            assert_close("x", xr[k], xa[k], 1e-13, 1e-10);
        }
        let norms = qr.column_norms();
        for (c, nc) in norms.iter().enumerate() {
            let direct = a.column(c).iter().map(|x| x * x).sum::<f64>().sqrt();
            assert_close("column norm", *nc, direct, 0.0, 1e-13);
        }
        let resid: f64 = a.mul_vec(&xa).iter().zip(&b).map(|(p, bi)| (p - bi) * (p - bi)).sum();
        let z2: f64 = qr.qtb().iter().map(|z| z * z).sum();
        assert_close("residual", qr.rhs_norm_sq() - z2, resid, 1e-12, 1e-10);
    }
}
