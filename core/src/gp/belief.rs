//! The sparse GP belief: information-form posterior over the inducing-feature weights.

use super::features::{AxisFactor, MAX_AXIS};
use super::{GpError, GpSettings, PackedCholesky};
use crate::capacity::{Capacity, Host, Storage, Zeroed};
use crate::real::Real;
use core::marker::PhantomData;

/// Axis features precomputed for a list of coordinates (a raster's columns or rows), so
/// that grid evaluations cost no exponentials. Stored feature-major (`MAX_AXIS` columns
/// of [`Self::CAPACITY`] coordinates each) in `T`, of scalars `R`, so grid evaluation
/// runs over contiguous coordinates and vectorises: `T::LEN * size_of::<R>()` bytes.
#[derive(Clone)]
pub struct AxisTable<T, R = f64> {
    n: usize,
    t: T,
    _r: PhantomData<R>,
}

impl<R: Real, T: Storage<R>> AxisTable<T, R> {
    /// Coordinates the table holds at most: `T::LEN / MAX_AXIS`.
    pub const CAPACITY: usize = T::LEN / MAX_AXIS;

    /// An empty table.
    pub const EMPTY: Self = Self {
        n: 0,
        t: T::ZERO,
        _r: PhantomData,
    };

    /// Fills the table with the axis features of `coords` (metres); extra coordinates
    /// beyond [`Self::CAPACITY`] are an error.
    pub fn fill(
        &mut self,
        axis: &AxisFactor,
        coords: impl Iterator<Item = f64>,
    ) -> Result<(), GpError> {
        self.n = 0;
        let mut row = [0.0; MAX_AXIS];
        for t in coords {
            axis.eval(t, &mut row);
            self.set_row(self.n, &row)?;
            self.n += 1;
        }
        Ok(())
    }

    /// Sets `n` rows directly, row `k` written by `row_of(k, row)` (e.g. averaged axis
    /// features); more than [`Self::CAPACITY`] is an error.
    pub fn fill_with(
        &mut self,
        n: usize,
        mut row_of: impl FnMut(usize, &mut [f64; MAX_AXIS]),
    ) -> Result<(), GpError> {
        if n > Self::CAPACITY {
            return Err(GpError::BufferTooSmall);
        }
        let mut row = [0.0; MAX_AXIS];
        for k in 0..n {
            row_of(k, &mut row);
            self.set_row(k, &row)?;
        }
        self.n = n;
        Ok(())
    }

    fn set_row(&mut self, k: usize, row: &[f64; MAX_AXIS]) -> Result<(), GpError> {
        if k >= Self::CAPACITY {
            return Err(GpError::BufferTooSmall);
        }
        let t = self.t.as_mut_slice();
        for (a, v) in row.iter().enumerate() {
            t[a * Self::CAPACITY + k] = R::from_f64(*v);
        }
        Ok(())
    }

    /// Coordinates held.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Axis feature row of coordinate `k` (all `MAX_AXIS` slots; only the axis's first
    /// `d` are meaningful), gathered from the columns.
    pub fn row(&self, k: usize) -> [R; MAX_AXIS] {
        let k = k.min(Self::CAPACITY.saturating_sub(1));
        let mut row = [R::ZERO; MAX_AXIS];
        for (a, r) in row.iter_mut().enumerate() {
            *r = self.t.as_slice()[a * Self::CAPACITY + k];
        }
        row
    }

    /// Feature `a` of every coordinate held (`len()` values).
    fn column(&self, a: usize) -> &[R] {
        let start = a * Self::CAPACITY;
        self.t.as_slice().get(start..start + self.n).unwrap_or(&[])
    }
}

/// Largest magnitude accepted for a coordinate (metres) or value (normalised units):
/// beyond it the information sums could overflow or swamp the prior. Values are
/// normalised to about [0, 1] and coordinates lie in the workspace, so this is a guard
/// against corrupt input, not a modelling limit.
pub const MAX_ABS_INPUT: f64 = 1e6;

/// The sparse GP belief (see the [module docs](super) for the model, costs and memory).
///
/// About 100 KB in `f64`, 52 KB in `f32` ([`Capacity::Real`]), fixed; build it in place with [`SparseGp::reset`] (in a `static` on the
/// firmware, a `Box` on the host).
///
/// ```
/// use qipp_core::gp::{GpSettings, SparseGp};
/// let mut gp = Box::new(<SparseGp>::EMPTY);
/// gp.reset(GpSettings::default(), 80.0, 60.0).unwrap();
/// gp.absorb_points(&[(40.0, 30.0, 0.8), (41.0, 30.0, 0.7)]).unwrap();
/// assert!((gp.mean_at(40.5, 30.0) - 0.75).abs() < 0.05);
/// assert!(gp.variance_at(40.5, 30.0) < 0.01);
/// assert!(gp.variance_at(0.0, 0.0) > 0.9); // far from the data: about the prior
/// ```
///
/// `C` sets the most features it holds ([`Capacity::FEATURES_X`] x
/// [`Capacity::FEATURES_Y`]) and so its size.
#[derive(Clone)]
pub struct SparseGp<C: Capacity = Host> {
    settings: GpSettings,
    ax: AxisFactor,
    ay: AxisFactor,
    chol: PackedCholesky<C::Packed, C::Real>,
    /// `b = sigma^-2 Phi^T (y - m0)`.
    b: C::Features,
    /// Mean weights `sqrt(s2) A^-1 b`: the mean is `m0 + (fx (x) fy)^T w`.
    w: C::Features,
    absorbed: u64,
}

impl<C: Capacity> SparseGp<C> {
    /// An unset belief (no features); call [`SparseGp::reset`] before use.
    pub const EMPTY: Self = Self {
        settings: GpSettings {
            lengthscale_m: 0.0,
            signal_var: 0.0,
            noise_sd: 0.0,
            prior_mean: 0.0,
            features_x: 0,
            features_y: 0,
        },
        ax: AxisFactor::EMPTY,
        ay: AxisFactor::EMPTY,
        chol: PackedCholesky::EMPTY,
        b: C::Features::ZERO,
        w: C::Features::ZERO,
        absorbed: 0,
    };

    /// Sets the hyper-parameters and the `width x height` metre workspace, and forgets
    /// all data (the prior). On a settings error the belief is left unchanged; if a kernel
    /// matrix cannot be factorised (never seen for the SE kernel) it is left unset.
    pub fn reset(
        &mut self,
        settings: GpSettings,
        width_m: f64,
        height_m: f64,
    ) -> Result<(), GpError> {
        settings.validate()?;
        if settings.features_x > C::FEATURES_X || settings.features_y > C::FEATURES_Y {
            return Err(GpError::TooManyFeatures);
        }
        let l = settings.lengthscale_m;
        AxisFactor::check(settings.features_x, width_m, l)?;
        AxisFactor::check(settings.features_y, height_m, l)?;
        // In place: the factors are set only after every argument is checked, and a
        // factorisation that fails (never for an SE kernel) leaves the belief unset.
        let factored = self
            .ax
            .set(settings.features_x, width_m, l)
            .and_then(|()| self.ay.set(settings.features_y, height_m, l));
        if let Err(e) = factored {
            self.ax.unset();
            self.ay.unset();
            self.chol.set_identity(0);
            return Err(e);
        }
        self.settings = settings;
        self.chol
            .set_identity(settings.features_x * settings.features_y);
        self.b = C::Features::ZERO;
        self.w = C::Features::ZERO;
        self.absorbed = 0;
        Ok(())
    }

    /// Forgets all data, keeping the settings.
    pub fn clear(&mut self) {
        self.chol.set_identity(self.features());
        self.b = C::Features::ZERO;
        self.w = C::Features::ZERO;
        self.absorbed = 0;
    }

    /// The hyper-parameters.
    pub fn settings(&self) -> &GpSettings {
        &self.settings
    }

    /// The x axis factor.
    pub fn axis_x(&self) -> &AxisFactor {
        &self.ax
    }

    /// The y axis factor.
    pub fn axis_y(&self) -> &AxisFactor {
        &self.ay
    }

    /// Number of features D = Dx Dy. Feature `a Dy + b` pairs x coordinate `a`, y `b`.
    pub fn features(&self) -> usize {
        self.ax.len() * self.ay.len()
    }

    /// Pixels absorbed so far (no-data pixels are not counted).
    pub fn absorbed(&self) -> u64 {
        self.absorbed
    }

    /// The mean weights `w`: `mu(x) = m0 + (fx(x) (x) fy(y))^T w`.
    pub fn mean_weights(&self) -> &[C::Real] {
        &self.w.as_slice()[..self.features()]
    }

    /// The feature vector `phi(x, y) = sqrt(s2) fx (x) fy` into `out[..D]`.
    pub fn feature_vector(&self, x_m: f64, y_m: f64, out: &mut [C::Real]) -> Result<(), GpError> {
        let (dx, dy) = (self.ax.len(), self.ay.len());
        let out = out.get_mut(..dx * dy).ok_or(GpError::BufferTooSmall)?;
        let (fx, fy) = self.axis_features(x_m, y_m);
        let s = C::Real::from_f64(libm::sqrt(self.settings.signal_var));
        outer(&fx[..dx], &fy[..dy], s, out);
        Ok(())
    }

    /// The two axis features of `(x, y)` metres, rounded to `C::Real`.
    fn axis_features(&self, x_m: f64, y_m: f64) -> ([C::Real; MAX_AXIS], [C::Real; MAX_AXIS]) {
        let mut fx = [0.0; MAX_AXIS];
        let mut fy = [0.0; MAX_AXIS];
        self.ax.eval(x_m, &mut fx);
        self.ay.eval(y_m, &mut fy);
        (fx.map(C::Real::from_f64), fy.map(C::Real::from_f64))
    }

    /// Absorbs measured points `(x m, y m, value)`; a NaN value is no-data and skipped.
    /// Returns how many were absorbed. A non-finite coordinate or infinite value is an
    /// error, and then nothing of this call is absorbed.
    pub fn absorb_points(&mut self, points: &[(f64, f64, f64)]) -> Result<usize, GpError> {
        if points
            .iter()
            .any(|&(x, y, v)| !x.is_finite() || !y.is_finite() || v.is_infinite())
        {
            return Err(GpError::NotFinite);
        }
        if points.iter().any(|&(x, y, v)| {
            x.abs() > MAX_ABS_INPUT || y.abs() > MAX_ABS_INPUT || v.abs() > MAX_ABS_INPUT
        }) {
            return Err(GpError::OutOfRange);
        }
        let d = self.features();
        let (m0, var_n) = (
            self.settings.prior_mean,
            self.settings.noise_sd * self.settings.noise_sd,
        );
        let inv_sd = C::Real::from_f64(1.0 / self.settings.noise_sd);
        let mut phi = C::Features::ZERO;
        let phi = phi.as_mut_slice();
        let mut n = 0;
        for &(x, y, v) in points {
            if v.is_nan() {
                continue;
            }
            self.feature_vector(x, y, phi)?;
            let r = C::Real::from_f64((v - m0) / var_n);
            for (bj, pj) in self.b.as_mut_slice()[..d].iter_mut().zip(&phi[..d]) {
                *bj += *pj * r;
            }
            phi[..d].iter_mut().for_each(|p| *p *= inv_sd);
            self.chol.rank1_update(phi);
            n += 1;
        }
        if n > 0 {
            self.absorbed += n as u64;
            self.refresh_weights();
        }
        Ok(n)
    }

    fn refresh_weights(&mut self) {
        let d = self.features();
        let w = self.w.as_mut_slice();
        w[..d].copy_from_slice(&self.b.as_slice()[..d]);
        self.chol.solve(w);
        let s = C::Real::from_f64(libm::sqrt(self.settings.signal_var));
        w[..d].iter_mut().for_each(|w| *w *= s);
    }

    /// `v <- A^-1 v` (posterior covariance of the whitened weights times `v`).
    pub fn solve(&self, v: &mut [C::Real]) {
        self.chol.solve(v);
    }

    /// `v <- L^-1 v`, so that `|L^-1 phi|^2 = phi^T A^-1 phi`.
    pub fn solve_lower(&self, v: &mut [C::Real]) {
        self.chol.solve_lower(v);
    }

    /// Posterior mean at `(x, y)` metres.
    pub fn mean_at(&self, x_m: f64, y_m: f64) -> f64 {
        let (dx, dy) = (self.ax.len(), self.ay.len());
        let (fx, fy) = self.axis_features(x_m, y_m);
        self.settings.prior_mean
            + bilinear(&self.w.as_slice()[..dx * dy], &fx[..dx], &fy[..dy]).to_f64()
    }

    /// Posterior latent variance (without measurement noise) at `(x, y)` metres.
    pub fn variance_at(&self, x_m: f64, y_m: f64) -> f64 {
        let mut phi = C::Features::ZERO;
        if self.feature_vector(x_m, y_m, phi.as_mut_slice()).is_err() {
            return self.settings.signal_var;
        }
        self.variance_of_features(phi.as_mut_slice())
    }

    /// Latent variance for a feature vector `phi` (from [`SparseGp::feature_vector`]);
    /// `phi` is used as scratch.
    pub fn variance_of_features(&self, phi: &mut [C::Real]) -> f64 {
        let d = self.features();
        let Some(phi) = phi.get_mut(..d) else {
            return self.settings.signal_var;
        };
        let prior_kept: C::Real = phi.iter().map(|p| *p * *p).sum();
        self.chol.solve_lower(phi);
        let post: C::Real = phi.iter().map(|p| *p * *p).sum();
        ((self.settings.signal_var - prior_kept.to_f64()).max(0.0) + post.to_f64()).max(0.0)
    }

    /// Mean over a grid: `out[j * nx + i] = mu(x_i, y_j)` for the coordinates of `tx`
    /// (nx) and `ty` (ny), with the weights `weights` (the belief's own
    /// [`SparseGp::mean_weights`] or a change of them) and offset `base` (the prior mean,
    /// or 0 for a change). Cost `ny Dx Dy + nx ny Dx`.
    pub fn eval_grid<TX: Storage<C::Real>, TY: Storage<C::Real>>(
        &self,
        weights: &[C::Real],
        base: C::Real,
        tx: &AxisTable<TX, C::Real>,
        ty: &AxisTable<TY, C::Real>,
        out: &mut [C::Real],
    ) -> Result<(), GpError> {
        self.eval_grid_blocks(weights, base, tx, ty, |_| u32::MAX, out)
    }

    /// [`SparseGp::eval_grid`] on part of the grid: in row `j`, only the blocks of
    /// [`GRID_BLOCK`] outputs whose bit is set in `blocks(j)` (bit `b` for outputs
    /// `b GRID_BLOCK ..`; the partial last block is bit `nx / GRID_BLOCK`); the other
    /// outputs are left as they were. Each output computed is exactly `eval_grid`'s.
    pub fn eval_grid_blocks<TX: Storage<C::Real>, TY: Storage<C::Real>>(
        &self,
        weights: &[C::Real],
        base: C::Real,
        tx: &AxisTable<TX, C::Real>,
        ty: &AxisTable<TY, C::Real>,
        blocks: impl Fn(usize) -> u32,
        out: &mut [C::Real],
    ) -> Result<(), GpError> {
        let (dx, dy) = (self.ax.len(), self.ay.len());
        let (nx, ny) = (tx.len(), ty.len());
        let weights = weights.get(..dx * dy).ok_or(GpError::BufferTooSmall)?;
        let out = out.get_mut(..nx * ny).ok_or(GpError::BufferTooSmall)?;
        let mut t = [C::Real::ZERO; MAX_AXIS];
        let cols: [&[C::Real]; MAX_AXIS] = core::array::from_fn(|a| tx.column(a));
        let cols = &cols[..dx];
        const BLOCK: usize = GRID_BLOCK;
        for (j, out_row) in out.chunks_exact_mut(nx).enumerate() {
            let mask = blocks(j);
            if mask == 0 {
                continue;
            }
            let fy_row = ty.row(j);
            let fy = &fy_row[..dy];
            for (ta, wrow) in t.iter_mut().zip(weights.chunks_exact(dy)) {
                *ta = wrow.iter().zip(fy).map(|(w, f)| *w * *f).sum();
            }
            // Blocks of BLOCK outputs held in registers across the feature loop; each
            // output still sums base + t_0 f_0 + t_1 f_1 + ... in that order.
            let mut row_blocks = out_row.chunks_exact_mut(BLOCK);
            let mut i0 = 0;
            for (b, block) in (&mut row_blocks).enumerate() {
                if mask & (1 << b.min(31)) == 0 {
                    i0 += BLOCK;
                    continue;
                }
                let mut acc = [base; BLOCK];
                for (ta, col) in t[..dx].iter().zip(cols) {
                    if let Some(f) = col.get(i0..i0 + BLOCK) {
                        for (a, f) in acc.iter_mut().zip(f) {
                            *a += *ta * *f;
                        }
                    }
                }
                block.copy_from_slice(&acc);
                i0 += BLOCK;
            }
            let rest = row_blocks.into_remainder();
            if rest.is_empty() || mask & (1 << (nx / BLOCK).min(31)) == 0 {
                continue;
            }
            rest.iter_mut().for_each(|o| *o = base);
            for (ta, col) in t[..dx].iter().zip(cols) {
                for (o, f) in rest.iter_mut().zip(col.get(i0..).unwrap_or(&[])) {
                    *o += *ta * *f;
                }
            }
        }
        Ok(())
    }
}

/// Outputs per block of [`SparseGp::eval_grid_blocks`] (held in registers together).
pub const GRID_BLOCK: usize = 8;

/// The outer product `out[a dy + b] = s fx[a] fy[b]` (a 2-D feature vector from two axes).
pub fn outer<R: Real>(fx: &[R], fy: &[R], s: R, out: &mut [R]) {
    for (row, &xa) in out.chunks_exact_mut(fy.len().max(1)).zip(fx) {
        for (o, &yb) in row.iter_mut().zip(fy) {
            *o = s * xa * yb;
        }
    }
}

/// `fx^T W fy` for `W` stored row-major `Dx x Dy`.
pub(crate) fn bilinear<R: Real>(w: &[R], fx: &[R], fy: &[R]) -> R {
    w.chunks_exact(fy.len().max(1))
        .zip(fx)
        .map(|(row, &xa)| xa * row.iter().zip(fy).map(|(a, b)| *a * *b).sum::<R>())
        .sum()
}
