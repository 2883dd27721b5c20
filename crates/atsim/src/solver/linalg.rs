//! The Rosenbrock method's dense linear algebra on the leading `m x m` block of an `N x N`
//! array: LU factorisation with partial pivoting (`P A = L U`, the diagonal holding `U`'s
//! reciprocals) and the solve `L U x = P b` by forward and back substitution.

/// LU factorisation with partial pivoting of the leading `m` x `m` block of `a` (row-major),
/// in place (the diagonal holds the reciprocals of `U`'s); false when it is singular. Only the
/// block's entries are touched: a row swap exchanges the first `m` entries.
#[inline(always)]
pub(super) fn lu_factor<const N: usize>(
    a: &mut [[f64; N]; N],
    piv: &mut [usize; N],
    m: usize,
) -> bool {
    for k in 0..m {
        let mut p = k;
        for r in k + 1..m {
            if a[r][k].abs() > a[p][k].abs() {
                p = r;
            }
        }
        piv[k] = p;
        if a[p][k] == 0.0 || !a[p][k].is_finite() {
            return false;
        }
        if p != k {
            for c in 0..m {
                let v = a[p][c];
                a[p][c] = a[k][c];
                a[k][c] = v;
            }
        }
        let inv = 1.0 / a[k][k];
        // The diagonal keeps the pivot's reciprocal: the solves multiply.
        a[k][k] = inv;
        // The pivot row apart from the rows it updates (no aliasing, no copy).
        let (upper, lower) = a.split_at_mut(k + 1);
        let pivot = &upper[k];
        for row in lower.iter_mut().take(m - k - 1) {
            let l = row[k] * inv;
            row[k] = l;
            if l != 0.0 {
                for c in k + 1..m {
                    row[c] -= l * pivot[c];
                }
            }
        }
    }
    true
}

/// Solves with the factors of [`lu_factor`]: `x` holds the right-hand side in its first `m`
/// entries and receives the solution there.
#[inline(always)]
pub(super) fn lu_solve<const N: usize>(
    a: &[[f64; N]; N],
    piv: &[usize; N],
    m: usize,
    x: &mut [f64; N],
) {
    // The factorisation swapped whole rows (multipliers included): permute first.
    for k in 0..m {
        x.swap(k, piv[k]);
    }
    for k in 0..m {
        for r in k + 1..m {
            x[r] -= a[r][k] * x[k];
        }
    }
    for k in (0..m).rev() {
        let mut acc = x[k];
        for c in k + 1..m {
            acc -= a[k][c] * x[c];
        }
        x[k] = acc * a[k][k];
    }
}
