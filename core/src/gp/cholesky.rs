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

    /// `L L^T <- L L^T + sum_j x_j x_j^T` for the [`RANK_BLOCK`] vectors `xs` (each of
    /// length >= n; destroyed): exactly [`PackedCholesky::rank1_update`] of `xs[0]`,
    /// then `xs[1]`, ... (every entry of `L` and of the vectors sees the same operations
    /// in the same order: column `k`'s rotations depend only on columns before it), but
    /// each entry of `L` is loaded and stored once per block instead of once per vector.
    pub fn rank_block_update(&mut self, xs: [&mut [R]; RANK_BLOCK]) {
        let n = self.n;
        let [Some(x0), Some(x1), Some(x2), Some(x3), Some(x4)] = xs.map(|x| x.get_mut(..n)) else {
            return;
        };
        let mut xs = [x0, x1, x2, x3, x4];
        for k in 0..n {
            let c = self.col(k);
            let l = self.l.as_mut_slice();
            // Column k's rotations, one per vector in turn (none where its entry is 0).
            let mut lkk = l[c];
            let mut rot = [(R::ONE, R::ZERO); RANK_BLOCK];
            let mut on = [false; RANK_BLOCK];
            for ((x, rot), on) in xs.iter().zip(&mut rot).zip(&mut on) {
                let xk = x[k];
                if xk != R::ZERO {
                    let r = (lkk * lkk + xk * xk).sqrt();
                    *rot = (r / lkk, xk / lkk);
                    *on = true;
                    lkk = r;
                }
            }
            l[c] = lkk;
            let column = &mut l[c + 1..c + n - k];
            let [x0, x1, x2, x3, x4] = &mut xs;
            if on == [true; RANK_BLOCK] {
                // The common case, unrolled: the rotations stay in registers.
                let rows = column
                    .iter_mut()
                    .zip(x0[k + 1..].iter_mut())
                    .zip(x1[k + 1..].iter_mut())
                    .zip(x2[k + 1..].iter_mut())
                    .zip(x3[k + 1..].iter_mut())
                    .zip(x4[k + 1..].iter_mut());
                for (((((lik, a), b), cc), d), e) in rows {
                    let mut v = *lik;
                    for ((cs, sn), xi) in rot.iter().zip([a, b, cc, d, e]) {
                        v = (v + *sn * *xi) / *cs;
                        *xi = *cs * *xi - *sn * v;
                    }
                    *lik = v;
                }
            } else {
                for (idx, lik) in column.iter_mut().enumerate() {
                    let i = k + 1 + idx;
                    let mut v = *lik;
                    for (((cs, sn), on), x) in rot.iter().zip(&on).zip([&mut *x0, x1, x2, x3, x4]) {
                        if let (true, Some(xi)) = (*on, x.get_mut(i)) {
                            v = (v + *sn * *xi) / *cs;
                            *xi = *cs * *xi - *sn * v;
                        }
                    }
                    *lik = v;
                }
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
        // Two columns at a time: each v_i below them is loaded and stored once for both
        // (v_i - l_ik z_k - l_ik+1 z_k+1, in that order: the column-by-column result).
        let mut k = 0;
        while k < n {
            let c = self.col(k);
            let zk = v[k] / l[c];
            v[k] = zk;
            if k + 1 == n {
                break;
            }
            let c1 = self.col(k + 1);
            if zk != R::ZERO {
                v[k + 1] -= l[c + 1] * zk;
            }
            let zk1 = v[k + 1] / l[c1];
            v[k + 1] = zk1;
            let below = &mut v[k + 2..];
            let (col0, col1) = (&l[c + 2..c + n - k], &l[c1 + 1..c1 + n - k - 1]);
            match (zk != R::ZERO, zk1 != R::ZERO) {
                (true, true) => {
                    for ((vi, a), b) in below.iter_mut().zip(col0).zip(col1) {
                        *vi = *vi - *a * zk - *b * zk1;
                    }
                }
                (true, false) => {
                    for (vi, a) in below.iter_mut().zip(col0) {
                        *vi -= *a * zk;
                    }
                }
                (false, true) => {
                    for (vi, b) in below.iter_mut().zip(col1) {
                        *vi -= *b * zk1;
                    }
                }
                (false, false) => {}
            }
            k += 2;
        }
    }

    /// [`PackedCholesky::solve_lower`] in `f64`, the factor's entries widened (column by
    /// column, plainly: for the few solves whose sums cancel).
    pub fn solve_lower_f64(&self, v: &mut [f64]) {
        let n = self.n;
        let Some(v) = v.get_mut(..n) else {
            return;
        };
        let l = self.l.as_slice();
        for k in 0..n {
            let c = self.col(k);
            let zk = v[k] / l[c].to_f64();
            v[k] = zk;
            for (vi, a) in v[k + 1..].iter_mut().zip(&l[c + 1..c + n - k]) {
                *vi -= a.to_f64() * zk;
            }
        }
    }

    /// [`PackedCholesky::solve_upper`] in `f64`, the factor's entries widened.
    pub fn solve_upper_f64(&self, v: &mut [f64]) {
        let n = self.n;
        let Some(v) = v.get_mut(..n) else {
            return;
        };
        let l = self.l.as_slice();
        for k in (0..n).rev() {
            let c = self.col(k);
            let dot: f64 = v[k + 1..]
                .iter()
                .zip(&l[c + 1..c + n - k])
                .map(|(a, b)| *a * b.to_f64())
                .sum();
            v[k] = (v[k] - dot) / l[c].to_f64();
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

/// Vectors [`PackedCholesky::rank_block_update`] takes at once: a row of the paper's
/// 5 x 5 image.
pub const RANK_BLOCK: usize = 5;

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
    extern crate std;
    use super::*;

    /// A block update is, bit for bit, the rank-1 updates of its vectors in turn, in
    /// `f64` and `f32`, with exact zeros among the entries (rotations skipped) and
    /// without; and the two-column forward solve is the column-by-column one.
    #[test]
    fn block_update_and_solve_are_the_sequential_ones_bit_for_bit() {
        fn check<R: Real>() {
            const N: usize = 9;
            let mut seq = PackedCholesky::<[R; N * (N + 1) / 2], R>::EMPTY;
            seq.set_identity(N);
            let mut blk = seq.clone();
            let mut state = 0x2545_f491_4f6c_dd1du64;
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                R::from_f64((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
            };
            for round in 0..6 {
                let mut xs: [[R; N]; RANK_BLOCK] = core::array::from_fn(|_| [R::ZERO; N]);
                // Zeros scattered (odd rounds), one vector all zero (round 2), runs of
                // leading zeros of different lengths (round 4: rotations off in the
                // first columns, on later), and none.
                for (j, x) in xs.iter_mut().enumerate() {
                    for (i, v) in x.iter_mut().enumerate() {
                        let zero = (round % 2 == 1 && (i + j) % 3 == 0)
                            || (round == 2 && j == 1)
                            || (round == 4 && i < 2 * j);
                        *v = if zero { R::ZERO } else { next() };
                    }
                }
                let mut copies = xs;
                for x in copies.iter_mut() {
                    seq.rank1_update(x);
                }
                blk.rank_block_update(xs.each_mut().map(|x| &mut x[..]));
                let bits = |c: &PackedCholesky<[R; N * (N + 1) / 2], R>| {
                    c.l.as_slice()
                        .iter()
                        .map(|v| v.to_f64().to_bits())
                        .collect::<std::vec::Vec<_>>()
                };
                assert_eq!(bits(&seq), bits(&blk), "round {round}");
                let v: [R; N] = core::array::from_fn(|_| next());
                let mut a = v;
                seq.solve_lower(&mut a);
                let mut b = v;
                for k in 0..N {
                    let c = seq.col(k);
                    let zk = b[k] / seq.l.as_slice()[c];
                    b[k] = zk;
                    if zk != R::ZERO {
                        for (bi, l) in b[k + 1..].iter_mut().zip(&seq.l.as_slice()[c + 1..]) {
                            *bi -= *l * zk;
                        }
                    }
                }
                assert_eq!(
                    a.map(|x| x.to_f64().to_bits()),
                    b.map(|x| x.to_f64().to_bits())
                );
            }
        }
        check::<f64>();
        check::<f32>();
    }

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
