//! One axis of the separable Nystrom features: inducing coordinates and the Cholesky
//! factor of their 1-D kernel matrix.

use super::GpError;
use nalgebra::{ArrayStorage, DVectorViewMut, SMatrix};

/// A `MAX_AXIS x MAX_AXIS` matrix (column-major, nalgebra's fixed-size storage).
type AxisMatrix = SMatrix<f64, MAX_AXIS, MAX_AXIS>;

/// Most inducing coordinates on either axis, in every profile: 14, the paper's x axis
/// (80 m at about l / 2). It sizes the axis factors and the rows of the axis tables.
pub const MAX_AXIS: usize = 14;

/// Inducing coordinates `u_0..u_{d-1}` evenly over `[origin, origin + extent]` and the lower Cholesky
/// factor `L` of `K_ab = exp(-(u_a - u_b)^2 / (2 l^2)) + jitter`. The axis feature of a
/// coordinate `t` is `L^-1 k(u, t)`; 2-D features are outer products of two axes.
///
/// `L` is the leading `d x d` block of a fixed `MAX_AXIS x MAX_AXIS` nalgebra matrix
/// (zero elsewhere).
#[derive(Debug, Clone, PartialEq)]
pub struct AxisFactor {
    d: usize,
    inv_two_l2: f64,
    spacing: f64,
    u: [f64; MAX_AXIS],
    l: AxisMatrix,
}

impl AxisFactor {
    /// An unset axis (d = 0).
    pub const EMPTY: Self = Self {
        d: 0,
        inv_two_l2: 0.0,
        spacing: 0.0,
        u: [0.0; MAX_AXIS],
        l: AxisMatrix::from_array_storage(ArrayStorage([[0.0; MAX_AXIS]; MAX_AXIS])),
    };

    /// Checks the arguments of [`AxisFactor::set`] without touching any factor.
    pub fn check(d: usize, extent_m: f64, l_m: f64) -> Result<(), GpError> {
        if !(2..=MAX_AXIS).contains(&d) {
            return Err(GpError::TooManyFeatures);
        }
        if !(extent_m.is_finite() && extent_m > 0.0 && l_m.is_finite() && l_m > 0.0) {
            return Err(GpError::BadSettings);
        }
        if extent_m / (d - 1) as f64 > l_m {
            return Err(GpError::SpacingTooCoarse);
        }
        Ok(())
    }

    /// Sets `d` inducing coordinates over `[origin_m, origin_m + extent_m]` for
    /// lengthscale `l_m`, in place (a drone has no stack to spare for a second factor).
    /// The kernel matrix depends only on the spacing, so a window at another origin has
    /// the same factor, bit for bit. The jitter starts at
    /// 1e-10 and grows tenfold up to 1e-4 until the factorisation succeeds. On an
    /// argument error ([`AxisFactor::check`]) `self` is unchanged; if even the largest
    /// jitter fails (an SE kernel matrix never does) it is left unset (`d = 0`).
    pub fn set(&mut self, d: usize, origin_m: f64, extent_m: f64, l_m: f64) -> Result<(), GpError> {
        Self::check(d, extent_m, l_m)?;
        if !origin_m.is_finite() {
            return Err(GpError::NotFinite);
        }
        let spacing = extent_m / (d - 1) as f64;
        self.d = d;
        self.inv_two_l2 = 1.0 / (2.0 * l_m * l_m);
        // Each coordinate's distance to the others is `(a - b) spacing` whatever the
        // origin (the factor below is built from `u_a - u_b` computed as that product).
        for (a, u) in self.u.iter_mut().enumerate() {
            *u = if a < d {
                origin_m + a as f64 * spacing
            } else {
                0.0
            };
        }
        self.spacing = spacing;
        let mut jitter = 1e-10;
        while jitter <= 1e-4 {
            if self.factor(jitter) {
                return Ok(());
            }
            jitter *= 10.0;
        }
        self.d = 0;
        Err(GpError::IllConditioned)
    }

    /// Unsets the axis (`d = 0`).
    pub fn unset(&mut self) {
        self.d = 0;
    }

    /// Factors `K + jitter I` into the leading `d x d` block of `self.l`, in place
    /// (nalgebra's left-looking column Cholesky on views of the fixed matrix: no copy of
    /// the 1.5 KiB matrix on a drone's stack); false if a pivot is not positive.
    fn factor(&mut self, jitter: f64) -> bool {
        let (d, spacing, inv) = (self.d, self.spacing, self.inv_two_l2);
        let l = &mut self.l;
        l.fill(0.0);
        for j in 0..d {
            for i in j..d {
                let du = i as f64 * spacing - j as f64 * spacing;
                l[(i, j)] = libm::exp(-du * du * inv) + if i == j { jitter } else { 0.0 };
            }
        }
        for j in 0..d {
            for k in 0..j {
                let f = -l[(j, k)];
                let (mut col_j, col_k) = l.columns_range_pair_mut(j, k);
                col_j
                    .rows_range_mut(j..d)
                    .axpy(f, &col_k.rows_range(j..d), 1.0);
            }
            let pivot = l[(j, j)];
            if pivot.is_nan() || pivot <= 0.0 {
                return false;
            }
            let denom = libm::sqrt(pivot);
            l[(j, j)] = denom;
            let mut below = l.view_range_mut(j + 1..d, j);
            below /= denom;
        }
        true
    }

    /// Number of inducing coordinates.
    pub fn len(&self) -> usize {
        self.d
    }

    /// True when unset.
    pub fn is_empty(&self) -> bool {
        self.d == 0
    }

    /// The inducing coordinates, metres.
    pub fn coords(&self) -> &[f64] {
        &self.u[..self.d]
    }

    /// Writes the axis feature `L^-1 k(u, t)` of coordinate `t` (metres) into `out[..d]`.
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let d = self.d;
        let Some(out) = out.get_mut(..d) else {
            return;
        };
        for (o, u) in out.iter_mut().zip(&self.u) {
            let du = t - u;
            *o = libm::exp(-du * du * self.inv_two_l2);
        }
        let mut v = DVectorViewMut::from_slice(out, d);
        // Every pivot is positive (checked when factored), so the solve succeeds.
        let _ = self
            .l
            .view((0, 0), (d, d))
            .solve_lower_triangular_mut(&mut v);
    }
}
