//! A packed lower-triangular Cholesky factor with rank-1 updates and triangular solves.
//!
//! Storage is column-major packed: column `k` holds rows `k..n` contiguously, starting at
//! `k n - k (k - 1) / 2`, so the rank-1 update and both solves run over contiguous memory.

use crate::capacity::Storage;
use crate::real::Real;
use core::marker::PhantomData;

/// Cholesky factor `L` (lower) of an `n x n` SPD matrix in the packed storage `P` of
/// scalars `R` (`n (n + 1) / 2 <= P::LEN`). Packed, not a square nalgebra matrix: half
/// the memory, and the drone's largest part.
#[derive(Clone)]
pub struct PackedCholesky<P, R = f64> {
    n: usize,
    l: P,
    _r: PhantomData<R>,
}

impl<R: Real, P: Storage<R>> PackedCholesky<P, R> {
    /// An empty factor (n = 0). `const` so it can sit in a `static`.
    pub const EMPTY: Self = Self {
        n: 0,
        l: P::ZERO,
        _r: PhantomData,
    };

    /// Largest dimension the storage holds.
    pub const MAX_DIM: usize = max_dim(P::LEN);

    /// Start of column `k` in the packed array.
    #[inline]
    fn col(&self, k: usize) -> usize {
        k * self.n - k * k.saturating_sub(1) / 2
    }

    /// Reset to the identity of dimension `n` (capped at [`Self::MAX_DIM`]).
    pub fn set_identity(&mut self, n: usize) {
        self.n = n.min(Self::MAX_DIM);
        let l = self.l.as_mut_slice();
        l.iter_mut().for_each(|v| *v = R::ZERO);
        for k in 0..self.n {
            let c = k * self.n - k * k.saturating_sub(1) / 2;
            l[c] = R::ONE;
        }
    }

    /// `L L^T <- L L^T + x x^T`; `x` (length >= n) is used as scratch and destroyed.
    /// Numerically stable (an update, never a downdate): the diagonal only grows.
    pub fn rank1_update(&mut self, x: &mut [R]) {
        let n = self.n;
        let x = match x.get_mut(..n) {
            Some(x) => x,
            None => return,
        };
        for k in 0..n {
            let xk = x[k];
            if xk == R::ZERO {
                continue;
            }
            let c = self.col(k);
            let l = self.l.as_mut_slice();
            let lkk = l[c];
            let r = (lkk * lkk + xk * xk).sqrt();
            let (cs, sn) = (r / lkk, xk / lkk);
            l[c] = r;
            let column = &mut l[c + 1..c + n - k];
            for (lik, xi) in column.iter_mut().zip(x[k + 1..].iter_mut()) {
                *lik = (*lik + sn * *xi) / cs;
                *xi = cs * *xi - sn * *lik;
            }
        }
    }

    /// Solve `L z = v` in place (`v` length >= n).
    pub fn solve_lower(&self, v: &mut [R]) {
        let n = self.n;
        let v = match v.get_mut(..n) {
            Some(v) => v,
            None => return,
        };
        let l = self.l.as_slice();
        for k in 0..n {
            let c = self.col(k);
            let zk = v[k] / l[c];
            v[k] = zk;
            if zk != R::ZERO {
                for (vi, lik) in v[k + 1..].iter_mut().zip(&l[c + 1..c + n - k]) {
                    *vi -= *lik * zk;
                }
            }
        }
    }

    /// Solve `L^T w = z` in place.
    pub fn solve_upper(&self, v: &mut [R]) {
        let n = self.n;
        let v = match v.get_mut(..n) {
            Some(v) => v,
            None => return,
        };
        let l = self.l.as_slice();
        for k in (0..n).rev() {
            let c = self.col(k);
            let dot: R = v[k + 1..]
                .iter()
                .zip(&l[c + 1..c + n - k])
                .map(|(a, b)| *a * *b)
                .sum();
            v[k] = (v[k] - dot) / l[c];
        }
    }

    /// Solve `L L^T w = v` in place.
    pub fn solve(&self, v: &mut [R]) {
        self.solve_lower(v);
        self.solve_upper(v);
    }
}

/// The largest `n` with `n (n + 1) / 2 <= len`.
const fn max_dim(len: usize) -> usize {
    let mut n = 0;
    while (n + 1) * (n + 2) / 2 <= len {
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_then_solve_matches_dense() {
        // A = I + x x^T + y y^T for small n; check A w = v.
        let n = 5;
        let mut ch = PackedCholesky::<[f64; 15], f64>::EMPTY;
        assert_eq!(PackedCholesky::<[f64; 15], f64>::MAX_DIM, 5);
        ch.set_identity(n);
        let xs = [[1.0, 0.5, -0.2, 0.0, 0.3], [0.0, 2.0, 1.0, -1.0, 0.5]];
        let mut a = [[0.0f64; 5]; 5];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        for x in &xs {
            for i in 0..n {
                for j in 0..n {
                    a[i][j] += x[i] * x[j];
                }
            }
            let mut s = *x;
            ch.rank1_update(&mut s);
        }
        let v = [1.0, -2.0, 0.5, 3.0, 0.0];
        let mut w = v;
        ch.solve(&mut w);
        for i in 0..n {
            let r: f64 = (0..n).map(|j| a[i][j] * w[j]).sum();
            assert!((r - v[i]).abs() < 1e-12, "row {i}: {r} vs {}", v[i]);
        }
    }
}
