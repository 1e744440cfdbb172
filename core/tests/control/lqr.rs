//! The LQR design's linear algebra (`lab_core::control::lqr`).

use lab_core::control::lqr::*;

#[test]
fn inverse_of_a_known_matrix() {
    let m = [[4.0, 7.0], [2.0, 6.0]];
    let inv = inverse(&m).unwrap();
    let want = [[0.6, -0.7], [-0.2, 0.4]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((inv[i][j] - want[i][j]).abs() < 1e-15);
        }
    }
    assert!(inverse(&[[1.0, 2.0], [2.0, 4.0]]).is_none());
}
