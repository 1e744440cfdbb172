//! Small dense linear algebra (`lab_core::linalg`): Cholesky, general solve, singular matrices,
//! eigenvalues.

use lab_core::linalg::*;

#[test]
fn cholesky_solves_spd_system() {
    let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
    let b = [1.0, -2.0, 0.5];
    let x = solve_spd_or_general(&a, &b).unwrap();
    let r = sub(&mat_vec(&a, &x), &b);
    assert!(lab_core::math::sqrt(dot(&r, &r)) < 1e-14);
}

#[test]
fn general_solve_handles_indefinite_matrix() {
    let a = [[0.0, 1.0], [1.0, 0.0]];
    assert!(cholesky(&a).is_none());
    let x = solve_spd_or_general(&a, &[2.0, 3.0]).unwrap();
    assert_eq!(x, [3.0, 2.0]);
}

#[test]
fn singular_matrix_is_reported() {
    assert!(solve(&[[1.0, 2.0], [2.0, 4.0]], &[1.0, 1.0]).is_none());
}

#[test]
fn min_eigenvalue_matches_closed_form_2x2() {
    let a = [[2.0, 1.0], [1.0, 3.0]];
    let expect = 2.5 - lab_core::math::sqrt(1.25);
    assert!((min_eigenvalue_symmetric(&a) - expect).abs() < 1e-10);
    let b = [[1.0, 2.0], [2.0, 1.0]];
    assert!((min_eigenvalue_symmetric(&b) + 1.0).abs() < 1e-10);
}
