//! Linear-quadratic regulator design for single-input systems, in `no_std`.
//!
//! * [`discretise_zoh`]: the exact zero-order-hold discretisation `x_{k+1} = A_d x_k + B_d u_k` of
//!   `ẋ = A x + B u` over one period (`A_d = e^{A T}`, `B_d = ∫₀ᵀ e^{A s} ds B`), by a Taylor series with
//!   scaling and squaring.
//! * [`dlqr`]: the discrete algebraic Riccati equation
//!   `P = Q + Aᵀ P A − Aᵀ P B (r + Bᵀ P B)⁻¹ Bᵀ P A` solved by the structure-preserving doubling
//!   algorithm (Chu, Fan & Lin 2005; quadratic convergence), its residual checked, and the gain
//!   `K = (r + Bᵀ P B)⁻¹ Bᵀ P A` of the optimal feedback `u = −K x`.
//! * [`spectral_radius`]: the largest eigenvalue magnitude, to check closed-loop stability.
//!
//! `N` is the state dimension; matrices are [`Matrix<N>`] (row-major).

use crate::linalg::{self, Matrix, Vector};
use crate::math;
use core::fmt;

/// Why an LQR design failed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LqrError {
    /// An input is not finite, `Q` is not symmetric positive semi-definite on its diagonal, or `r ≤ 0`.
    BadInput,
    /// A matrix to invert was singular.
    Singular,
    /// The doubling iteration did not converge (the pair is not stabilisable / detectable).
    NoConvergence,
    /// The solution does not satisfy the Riccati equation to the required accuracy (relative residual).
    Residual(f64),
    /// The closed loop `A − B K` is not stable (its spectral radius).
    Unstable(f64),
}

impl fmt::Display for LqrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadInput => f.write_str("LQR: non-finite input, negative state weight or non-positive input weight"),
            Self::Singular => f.write_str("LQR: singular matrix in the Riccati iteration"),
            Self::NoConvergence => f.write_str("LQR: the Riccati iteration did not converge (not stabilisable?)"),
            Self::Residual(r) => write!(f, "LQR: Riccati residual {r:e} too large"),
            Self::Unstable(rho) => write!(f, "LQR: closed loop not stable (spectral radius {rho})"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for LqrError {}

/// The solution of a discrete LQR problem.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LqrSolution<const N: usize> {
    /// The stabilising solution `P` of the discrete algebraic Riccati equation.
    pub p: Matrix<N>,
    /// The optimal gain: `u = −K x`.
    pub k: Vector<N>,
    /// Spectral radius of the closed loop `A − B K` (< 1).
    pub closed_loop_radius: f64,
}

fn norm1<const N: usize>(m: &Matrix<N>) -> f64 {
    (0..N).map(|j| (0..N).map(|i| m[i][j].abs()).sum::<f64>()).fold(0.0, f64::max)
}

fn outer<const N: usize>(a: &Vector<N>, b: &Vector<N>) -> Matrix<N> {
    core::array::from_fn(|i| core::array::from_fn(|j| a[i] * b[j]))
}

/// `M⁻¹`, or `None` if `M` is singular.
pub fn inverse<const N: usize>(m: &Matrix<N>) -> Option<Matrix<N>> {
    let mut cols = [[0.0; N]; N];
    for (j, col) in cols.iter_mut().enumerate() {
        let mut e = [0.0; N];
        e[j] = 1.0;
        *col = linalg::solve(m, &e)?;
    }
    Some(linalg::transpose(&cols))
}

/// Zero-order-hold discretisation of `ẋ = A x + B u` over `dt_s`: `(A_d, B_d)`.
pub fn discretise_zoh<const N: usize>(a: &Matrix<N>, b: &Vector<N>, dt_s: f64) -> (Matrix<N>, Vector<N>) {
    // Scale so that ‖A h‖₁ ≤ 1/2, sum the series, then square back up:
    // Φ(2h) = Φ(h)², Γ(2h) = (I + Φ(h)) Γ(h), with Γ(h) = ∫₀ʰ e^{As} ds.
    let norm = norm1(a) * dt_s.abs();
    let mut squarings = 0u32;
    while norm / f64::from(1u32 << squarings.min(30)) > 0.5 && squarings < 30 {
        squarings += 1;
    }
    let h = dt_s / f64::from(1u32 << squarings);
    let ah = linalg::mat_scale(h, a);
    let mut phi = linalg::identity::<N>();
    let mut gamma_over_h = linalg::identity::<N>(); // Σ (Ah)^k / (k+1)!
    let mut term = linalg::identity::<N>(); // (Ah)^k / k!
    for k in 1..=24 {
        term = linalg::mat_scale(1.0 / k as f64, &linalg::mat_mul(&term, &ah));
        phi = linalg::mat_add(&phi, &term);
        gamma_over_h = linalg::mat_add(&gamma_over_h, &linalg::mat_scale(1.0 / (k + 1) as f64, &term));
    }
    let mut gamma = linalg::mat_scale(h, &gamma_over_h);
    for _ in 0..squarings {
        gamma = linalg::mat_mul(&linalg::mat_add(&linalg::identity::<N>(), &phi), &gamma);
        phi = linalg::mat_mul(&phi, &phi);
    }
    (phi, linalg::mat_vec(&gamma, b))
}

/// Spectral radius `max |λ_i(M)|` by Gelfand's formula `lim ‖M^(2^k)‖^(1/2^k)` with renormalised
/// repeated squaring (exact for any diagonalisable or defective `M` in the limit; accurate to a few
/// parts in 10⁹ after the 48 squarings used here).
pub fn spectral_radius<const N: usize>(m: &Matrix<N>) -> f64 {
    let mut x = *m;
    let mut log_scale = 0.0;
    let mut power = 1.0;
    for _ in 0..48 {
        let n = norm1(&x);
        if n == 0.0 {
            return 0.0;
        }
        if !n.is_finite() {
            return f64::INFINITY;
        }
        x = linalg::mat_scale(1.0 / n, &x);
        log_scale += math::ln(n) / power;
        x = linalg::mat_mul(&x, &x);
        power *= 2.0;
    }
    let n = norm1(&x);
    if n == 0.0 {
        return 0.0;
    }
    math::exp(log_scale + math::ln(n) / power)
}

/// Discrete LQR for `x_{k+1} = A x_k + B u_k` minimising `Σ xᵀ Q x + r u²` (see the module docs).
pub fn dlqr<const N: usize>(a: &Matrix<N>, b: &Vector<N>, q: &Matrix<N>, r: f64) -> Result<LqrSolution<N>, LqrError> {
    let finite = a.iter().chain(q.iter()).all(|row| row.iter().all(|v| v.is_finite()))
        && b.iter().all(|v| v.is_finite())
        && r.is_finite();
    if !finite || !(r > 0.0) || (0..N).any(|i| q[i][i] < 0.0) {
        return Err(LqrError::BadInput);
    }
    let id = linalg::identity::<N>();
    let mut ak = *a;
    let mut gk = linalg::mat_scale(1.0 / r, &outer(b, b));
    let mut hk = *q;
    let mut converged = false;
    for _ in 0..100 {
        let w = linalg::mat_add(&id, &linalg::mat_mul(&gk, &hk));
        let w_inv = inverse(&w).ok_or(LqrError::Singular)?;
        let w_inv_a = linalg::mat_mul(&w_inv, &ak);
        let a_next = linalg::mat_mul(&ak, &w_inv_a);
        let g_next = linalg::mat_add(
            &gk,
            &linalg::mat_mul(&linalg::mat_mul(&ak, &linalg::mat_mul(&w_inv, &gk)), &linalg::transpose(&ak)),
        );
        let h_next = linalg::mat_add(&hk, &linalg::mat_mul(&linalg::mat_mul(&linalg::transpose(&ak), &hk), &w_inv_a));
        let change = norm1(&linalg::mat_add(&h_next, &linalg::mat_scale(-1.0, &hk)));
        let scale = norm1(&h_next).max(1e-300);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if !change.is_finite() || !scale.is_finite() {
            return Err(LqrError::NoConvergence);
        }
        if change <= 1e-14 * scale {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(LqrError::NoConvergence);
    }
    // Symmetrise against rounding, then the gain and the checks.
    let p: Matrix<N> = core::array::from_fn(|i| core::array::from_fn(|j| 0.5 * (hk[i][j] + hk[j][i])));
    let pb = linalg::mat_vec(&p, b);
    let denom = r + linalg::dot(b, &pb);
    let pa = linalg::mat_mul(&p, a);
    // K = (r + Bᵀ P B)⁻¹ Bᵀ P A, i.e. K_j = Σ_i b_i (PA)_ij / denom.
    let k: Vector<N> = core::array::from_fn(|j| (0..N).map(|i| b[i] * pa[i][j]).sum::<f64>() / denom);
    let at = linalg::transpose(a);
    let atpa = linalg::mat_mul(&at, &pa);
    let atpb = linalg::mat_vec(&at, &pb);
    let rhs: Matrix<N> = core::array::from_fn(|i| core::array::from_fn(|j| q[i][j] + atpa[i][j] - atpb[i] * k[j]));
    let residual = norm1(&linalg::mat_add(&p, &linalg::mat_scale(-1.0, &rhs))) / norm1(&p).max(1e-300);
    if !(residual < 1e-9) {
        return Err(LqrError::Residual(residual));
    }
    let a_cl: Matrix<N> = core::array::from_fn(|i| core::array::from_fn(|j| a[i][j] - b[i] * k[j]));
    let rho = spectral_radius(&a_cl);
    if !(rho < 1.0) {
        return Err(LqrError::Unstable(rho));
    }
    Ok(LqrSolution { p, k, closed_loop_radius: rho })
}
