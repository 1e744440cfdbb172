//! Small dense linear algebra over fixed-size arrays.
//!
//! The lab's mechanical systems have a handful of degrees of freedom, so vectors are `[f64; N]` and
//! matrices `[[f64; N]; N]` (row-major, `m[row][col]`) with `N` a const generic: no allocation, no
//! bounds checks in the hot loops, and any number of DoF with the same code.

/// A vector of `N` generalised coordinates, velocities or forces.
pub type Vector<const N: usize> = [f64; N];
/// An `N × N` matrix, row-major: `m[row][col]`.
pub type Matrix<const N: usize> = [[f64; N]; N];

/// The zero vector.
#[inline]
pub const fn zeros<const N: usize>() -> Vector<N> {
    [0.0; N]
}

/// The zero matrix.
#[inline]
pub const fn zero_matrix<const N: usize>() -> Matrix<N> {
    [[0.0; N]; N]
}

/// The identity matrix.
#[inline]
pub fn identity<const N: usize>() -> Matrix<N> {
    let mut m = zero_matrix();
    for i in 0..N {
        m[i][i] = 1.0;
    }
    m
}

/// `aᵀ b`.
#[inline]
pub fn dot<const N: usize>(a: &Vector<N>, b: &Vector<N>) -> f64 {
    let mut s = 0.0;
    for i in 0..N {
        s += a[i] * b[i];
    }
    s
}

/// `a + b`.
#[inline]
pub fn add<const N: usize>(a: &Vector<N>, b: &Vector<N>) -> Vector<N> {
    core::array::from_fn(|i| a[i] + b[i])
}

/// `a − b`.
#[inline]
pub fn sub<const N: usize>(a: &Vector<N>, b: &Vector<N>) -> Vector<N> {
    core::array::from_fn(|i| a[i] - b[i])
}

/// `s · a`.
#[inline]
pub fn scale<const N: usize>(s: f64, a: &Vector<N>) -> Vector<N> {
    core::array::from_fn(|i| s * a[i])
}

/// `a + s · b`.
#[inline]
pub fn axpy<const N: usize>(a: &Vector<N>, s: f64, b: &Vector<N>) -> Vector<N> {
    core::array::from_fn(|i| a[i] + s * b[i])
}

/// `M v`.
#[inline]
pub fn mat_vec<const N: usize>(m: &Matrix<N>, v: &Vector<N>) -> Vector<N> {
    core::array::from_fn(|i| dot(&m[i], v))
}

/// `vᵀ M w`.
#[inline]
pub fn bilinear<const N: usize>(v: &Vector<N>, m: &Matrix<N>, w: &Vector<N>) -> f64 {
    dot(v, &mat_vec(m, w))
}

/// `A + B`.
#[inline]
pub fn mat_add<const N: usize>(a: &Matrix<N>, b: &Matrix<N>) -> Matrix<N> {
    core::array::from_fn(|i| add(&a[i], &b[i]))
}

/// `s · A`.
#[inline]
pub fn mat_scale<const N: usize>(s: f64, a: &Matrix<N>) -> Matrix<N> {
    core::array::from_fn(|i| scale(s, &a[i]))
}

/// `A B`.
#[inline]
pub fn mat_mul<const N: usize>(a: &Matrix<N>, b: &Matrix<N>) -> Matrix<N> {
    core::array::from_fn(|i| core::array::from_fn(|j| (0..N).map(|k| a[i][k] * b[k][j]).sum()))
}

/// `Aᵀ`.
#[inline]
pub fn transpose<const N: usize>(a: &Matrix<N>) -> Matrix<N> {
    core::array::from_fn(|i| core::array::from_fn(|j| a[j][i]))
}

/// Largest absolute difference between `A` and `Aᵀ`.
pub fn asymmetry<const N: usize>(a: &Matrix<N>) -> f64 {
    let mut worst = 0.0_f64;
    for i in 0..N {
        for j in 0..N {
            worst = worst.max((a[i][j] - a[j][i]).abs());
        }
    }
    worst
}

/// Lower-triangular Cholesky factor `L` with `A = L Lᵀ`, or `None` if `A` is not (numerically)
/// symmetric positive definite. Only the lower triangle of `A` is read.
pub fn cholesky<const N: usize>(a: &Matrix<N>) -> Option<Matrix<N>> {
    let mut l = zero_matrix::<N>();
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if !(d > 0.0) || !d.is_finite() {
            return None;
        }
        let djj = crate::math::sqrt(d);
        l[j][j] = djj;
        for i in (j + 1)..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / djj;
        }
    }
    Some(l)
}

/// Solve `L Lᵀ x = b` given the Cholesky factor `L`.
pub fn cholesky_solve<const N: usize>(l: &Matrix<N>, b: &Vector<N>) -> Vector<N> {
    let mut y = *b;
    for i in 0..N {
        for k in 0..i {
            y[i] -= l[i][k] * y[k];
        }
        y[i] /= l[i][i];
    }
    for i in (0..N).rev() {
        for k in (i + 1)..N {
            y[i] -= l[k][i] * y[k];
        }
        y[i] /= l[i][i];
    }
    y
}

/// Solve `A x = b` by Gaussian elimination with partial pivoting; `None` if `A` is singular
/// (a pivot below `1e-300` in magnitude) or the result is not finite.
pub fn solve<const N: usize>(a: &Matrix<N>, b: &Vector<N>) -> Option<Vector<N>> {
    let mut m = *a;
    let mut x = *b;
    for col in 0..N {
        let mut piv = col;
        for r in (col + 1)..N {
            if m[r][col].abs() > m[piv][col].abs() {
                piv = r;
            }
        }
        if !(m[piv][col].abs() > 1e-300) {
            return None;
        }
        m.swap(col, piv);
        x.swap(col, piv);
        for r in (col + 1)..N {
            let f = m[r][col] / m[col][col];
            for c in col..N {
                m[r][c] -= f * m[col][c];
            }
            x[r] -= f * x[col];
        }
    }
    for i in (0..N).rev() {
        for k in (i + 1)..N {
            x[i] -= m[i][k] * x[k];
        }
        x[i] /= m[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Solve `A x = b` for a mass matrix: Cholesky when `A` is positive definite, pivoted elimination
/// otherwise (an identified model need not be physical); `None` if `A` is singular.
pub fn solve_spd_or_general<const N: usize>(a: &Matrix<N>, b: &Vector<N>) -> Option<Vector<N>> {
    match cholesky(a) {
        Some(l) => Some(cholesky_solve(&l, b)),
        None => solve(a, b),
    }
}

/// Smallest eigenvalue of a symmetric matrix, by the Cholesky-shift bisection on `A − λI`.
///
/// Accurate to about `1e-12` relative to the matrix's scale; used to check positive definiteness.
pub fn min_eigenvalue_symmetric<const N: usize>(a: &Matrix<N>) -> f64 {
    // Gershgorin bounds bracket the spectrum.
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for i in 0..N {
        let r: f64 = (0..N).filter(|&j| j != i).map(|j| a[i][j].abs()).sum();
        lo = lo.min(a[i][i] - r);
        hi = hi.max(a[i][i] + r);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return f64::NAN;
    }
    // λ_min is the largest λ for which A − λI is positive definite.
    let shifted = |lam: f64| {
        let mut m = *a;
        for i in 0..N {
            m[i][i] -= lam;
        }
        cholesky(&m).is_some()
    };
    let (mut a_lo, mut a_hi) = (lo - 1e-300, hi);
    for _ in 0..200 {
        let mid = 0.5 * (a_lo + a_hi);
        if shifted(mid) {
            a_lo = mid;
        } else {
            a_hi = mid;
        }
        if (a_hi - a_lo) <= 1e-14 * (hi - lo).abs().max(1e-300) {
            break;
        }
    }
    0.5 * (a_lo + a_hi)
}
