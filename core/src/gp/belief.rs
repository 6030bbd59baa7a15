//! The sparse GP belief: information-form posterior over the inducing-feature weights.

use super::features::{AxisFactor, MAX_AXIS};
use super::{GpError, GpSettings, PackedCholesky, RANK_BLOCK};
use crate::capacity::{Capacity, Host, Storage};
use crate::real::Real;
use core::marker::PhantomData;

/// Coordinates an [`AxisMemo`] remembers: an image's pixels share their columns and
/// rows, 5 each for the paper's 5 x 5 camera. A wider image still gets its features
/// right, computing each one again (as without the memo).
const AXIS_MEMO: usize = 5;

/// The axis features of the last [`AXIS_MEMO`] coordinates seen (by their bits, replaced
/// oldest first), so that absorbing an image costs one axis evaluation (`d`
/// exponentials and a triangular solve in `f64`) per column and per row, not per
/// pixel: on a core without a double-precision FPU that is most of absorbing a frame.
/// `4 + AXIS_MEMO * (8 + MAX_AXIS * size_of::<R>())` bytes of stack, per axis.
struct AxisMemo<R> {
    len: usize,
    next: usize,
    keys: [u64; AXIS_MEMO],
    rows: [[R; MAX_AXIS]; AXIS_MEMO],
}

impl<R: Real> AxisMemo<R> {
    const EMPTY: Self = Self {
        len: 0,
        next: 0,
        keys: [0; AXIS_MEMO],
        rows: [[R::ZERO; MAX_AXIS]; AXIS_MEMO],
    };

    /// `axis`'s feature of `t` metres, rounded to `R`.
    fn get(&mut self, axis: &AxisFactor, t: f64) -> [R; MAX_AXIS] {
        let key = t.to_bits();
        if let Some(k) = self.keys[..self.len].iter().position(|&k| k == key) {
            return self.rows[k];
        }
        let mut f = [0.0; MAX_AXIS];
        axis.eval(t, &mut f);
        let row = f.map(R::from_f64);
        let slot = self.next;
        self.keys[slot] = key;
        self.rows[slot] = row;
        self.next = (slot + 1) % AXIS_MEMO;
        self.len = (self.len + 1).min(AXIS_MEMO);
        row
    }
}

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

/// Largest weight of a pseudo-observation ([`SparseGp::absorb_weighted_iter`]): 2^32, a
/// count of measurements. Beyond it an `f32` factor loses the prior (a weight of 1e20
/// moved a mean by 1e8, measured), so it is refused as out of range.
pub const MAX_WEIGHT: f64 = 4_294_967_296.0;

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
    /// `g = sigma^-2 Phi^T n` (each point's feature vector times its weight `n`): what
    /// `b` changes by per unit of prior mean, so that a caller can move the prior mean
    /// after the data ([`SparseGp::ones_vector`]). Kept beside `b`, read by nothing the
    /// planner runs: D multiply-adds a pixel (0.4 % of its rank-1 update).
    ones: C::Features,
    /// The values absorbed: weighted count, sum, squares, least and largest.
    moments: ValueMoments,
    absorbed: u64,
}

/// What a belief has absorbed, summed over its (pseudo-)observations with their
/// weights: enough for the values' mean and spread without keeping them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValueMoments {
    /// Sum of the weights (measurements).
    pub weight: f64,
    /// Weighted sum of the values.
    pub sum: f64,
    /// Weighted sum of the values squared.
    pub sum_sq: f64,
    /// Least value (0 before any).
    pub min: f64,
    /// Largest value (0 before any).
    pub max: f64,
}

impl ValueMoments {
    /// Nothing absorbed. All zero, so that a drone's `EMPTY` stays all zero bytes (a
    /// `static` of it in `.bss`, not in flash).
    pub const EMPTY: Self = Self {
        weight: 0.0,
        sum: 0.0,
        sum_sq: 0.0,
        min: 0.0,
        max: 0.0,
    };

    /// Adds `weight` measurements averaging `value` (`weight` positive).
    pub fn add(&mut self, value: f64, weight: f64) {
        if self.weight == 0.0 {
            (self.min, self.max) = (value, value);
        }
        self.weight += weight;
        self.sum += weight * value;
        self.sum_sq += weight * value * value;
        self.min = self.min.min(value);
        self.max = self.max.max(value);
    }

    /// The weighted mean (`None` before any value).
    pub fn mean(&self) -> Option<f64> {
        (self.weight > 0.0).then(|| self.sum / self.weight)
    }

    /// The weighted variance about the mean, at least 0 (`None` before any value).
    pub fn variance(&self) -> Option<f64> {
        let m = self.mean()?;
        Some((self.sum_sq / self.weight - m * m).max(0.0))
    }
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
        ones: C::Features::ZERO,
        moments: ValueMoments::EMPTY,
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
        self.reset_window(settings, (0.0, 0.0), (width_m, height_m))
    }

    /// [`SparseGp::reset`] with the inducing grid over the window `[x0, x0 + width] x
    /// [y0, y0 + height]` metres (`origin_m = (x0, y0)`, `extent_m = (width, height)`)
    /// instead of `[0, width] x [0, height]`: the belief of a window that moves over a
    /// larger lake ([`super::WindowedGp`]). At the origin `(0, 0)` it is `reset`, bit for
    /// bit.
    pub fn reset_window(
        &mut self,
        settings: GpSettings,
        origin_m: (f64, f64),
        extent_m: (f64, f64),
    ) -> Result<(), GpError> {
        settings.validate()?;
        if settings.features_x > C::FEATURES_X || settings.features_y > C::FEATURES_Y {
            return Err(GpError::TooManyFeatures);
        }
        if !(origin_m.0.is_finite() && origin_m.1.is_finite()) {
            return Err(GpError::NotFinite);
        }
        if origin_m.0.abs() > MAX_ABS_INPUT || origin_m.1.abs() > MAX_ABS_INPUT {
            return Err(GpError::OutOfRange);
        }
        let l = settings.lengthscale_m;
        AxisFactor::check(settings.features_x, extent_m.0, l)?;
        AxisFactor::check(settings.features_y, extent_m.1, l)?;
        // In place: the factors are set only after every argument is checked, and a
        // factorisation that fails (never for an SE kernel) leaves the belief unset.
        let factored = self
            .ax
            .set(settings.features_x, origin_m.0, extent_m.0, l)
            .and_then(|()| self.ay.set(settings.features_y, origin_m.1, extent_m.1, l));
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
        self.ones = C::Features::ZERO;
        self.moments = ValueMoments::EMPTY;
        self.absorbed = 0;
        Ok(())
    }

    /// The rectangle the inducing grid spans, metres: `(x0, y0, x1, y1)` (all zero when
    /// unset).
    pub fn window_m(&self) -> (f64, f64, f64, f64) {
        let (cx, cy) = (self.ax.coords(), self.ay.coords());
        let first = |c: &[f64]| c.first().copied().unwrap_or(0.0);
        let last = |c: &[f64]| c.last().copied().unwrap_or(0.0);
        (first(cx), first(cy), last(cx), last(cy))
    }

    /// Forgets all data, keeping the settings.
    pub fn clear(&mut self) {
        self.chol.set_identity(self.features());
        self.b = C::Features::ZERO;
        self.w = C::Features::ZERO;
        self.ones = C::Features::ZERO;
        self.moments = ValueMoments::EMPTY;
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

    /// The axis features of `(x, y)` metres, from `memo` when these coordinates were
    /// seen in this call before: the same values as [`axis_features`](Self::axis_features).
    fn axis_features_memo(
        &self,
        memo: &mut (AxisMemo<C::Real>, AxisMemo<C::Real>),
        x_m: f64,
        y_m: f64,
    ) -> ([C::Real; MAX_AXIS], [C::Real; MAX_AXIS]) {
        (memo.0.get(&self.ax, x_m), memo.1.get(&self.ay, y_m))
    }

    /// Calls `f` with the feature vector ([`feature_vector`](Self::feature_vector)) of
    /// each of `points` (metres) in turn, each distinct x and y axis feature computed
    /// once: the same vectors, for an image's pixels at a fifth of the cost.
    pub fn for_each_feature_vector<I, F>(&self, points: I, mut f: F) -> Result<(), GpError>
    where
        I: IntoIterator<Item = (f64, f64)>,
        F: FnMut(&[C::Real]),
    {
        let mut phi = C::Features::ZERO;
        let phi = phi
            .as_mut_slice()
            .get_mut(..self.features())
            .ok_or(GpError::BufferTooSmall)?;
        let s = C::Real::from_f64(libm::sqrt(self.settings.signal_var));
        let (dx, dy) = (self.ax.len(), self.ay.len());
        let mut memo = (AxisMemo::EMPTY, AxisMemo::EMPTY);
        for (x, y) in points {
            let (fx, fy) = self.axis_features_memo(&mut memo, x, y);
            outer(&fx[..dx], &fy[..dy], s, phi);
            f(phi);
        }
        Ok(())
    }

    /// Absorbs measured points `(x m, y m, value)`; a NaN value is no-data and skipped.
    /// Returns how many were absorbed. A non-finite coordinate or infinite value is an
    /// error, and then nothing of this call is absorbed.
    pub fn absorb_points(&mut self, points: &[(f64, f64, f64)]) -> Result<usize, GpError> {
        self.absorb_iter(points.iter().copied())
    }

    /// [`SparseGp::absorb_points`] of the points an iterator yields, so that a caller
    /// builds no array of them. It is cloned and walked three times (two checks of every
    /// point, then the absorption), so it must yield the same points each time: a pure
    /// map over a range or a slice, as an image's footprint and a frame's values are.
    pub fn absorb_iter<I>(&mut self, points: I) -> Result<usize, GpError>
    where
        I: Iterator<Item = (f64, f64, f64)> + Clone,
    {
        self.absorb_weighted_iter(points.map(|(x, y, v)| (x, y, v, 1.0)))
    }

    /// Absorbs pseudo-observations `(x m, y m, mean, weight)`: each is `weight`
    /// measurements at one point whose values average `mean` (noise variance
    /// `sigma^2 / weight`), which gives the posterior of absorbing that many values one
    /// by one. A weight that is not positive and finite, or a NaN mean, is skipped; a
    /// weight above [`MAX_WEIGHT`] is [`GpError::OutOfRange`] (and nothing is absorbed).
    /// Returns the pseudo-observations absorbed. Errors as [`SparseGp::absorb_iter`],
    /// which is this with every weight 1 (bit for bit: that path multiplies by nothing).
    pub fn absorb_weighted_iter<I>(&mut self, points: I) -> Result<usize, GpError>
    where
        I: Iterator<Item = (f64, f64, f64, f64)> + Clone,
    {
        if points
            .clone()
            .any(|(x, y, v, _)| !x.is_finite() || !y.is_finite() || v.is_infinite())
        {
            return Err(GpError::NotFinite);
        }
        if points.clone().any(|(x, y, v, w)| {
            x.abs() > MAX_ABS_INPUT
                || y.abs() > MAX_ABS_INPUT
                || v.abs() > MAX_ABS_INPUT
                || w > MAX_WEIGHT
        }) {
            return Err(GpError::OutOfRange);
        }
        let d = self.features();
        let (m0, var_n) = (
            self.settings.prior_mean,
            self.settings.noise_sd * self.settings.noise_sd,
        );
        let inv_sd = C::Real::from_f64(1.0 / self.settings.noise_sd);
        let inv_var = C::Real::from_f64(1.0 / var_n);
        // The points' feature vectors, RANK_BLOCK at a time into one block update of
        // the factor (the same result as one rank-1 update each, in order).
        let mut phis: [C::Features; RANK_BLOCK] = core::array::from_fn(|_| C::Features::ZERO);
        if d > C::Features::LEN {
            return Err(GpError::BufferTooSmall);
        }
        let s = C::Real::from_f64(libm::sqrt(self.settings.signal_var));
        let (dx, dy) = (self.ax.len(), self.ay.len());
        let mut memo = (AxisMemo::EMPTY, AxisMemo::EMPTY);
        let mut n = 0;
        let mut filled = 0;
        for (x, y, v, weight) in points {
            if v.is_nan() || !(weight.is_finite() && weight > 0.0) {
                continue;
            }
            let (fx, fy) = self.axis_features_memo(&mut memo, x, y);
            // `filled < RANK_BLOCK` and `d <= C::Features::LEN` (checked above): no error
            // can come after the first point changed the belief.
            let phi = &mut phis[filled % RANK_BLOCK].as_mut_slice()[..d];
            outer(&fx[..dx], &fy[..dy], s, phi);
            let (r, scale, unit) = if weight == 1.0 {
                (C::Real::from_f64((v - m0) / var_n), inv_sd, inv_var)
            } else {
                let n = weight;
                (
                    C::Real::from_f64(n * (v - m0) / var_n),
                    C::Real::from_f64(libm::sqrt(n) / self.settings.noise_sd),
                    C::Real::from_f64(n / var_n),
                )
            };
            let b = self.b.as_mut_slice()[..d].iter_mut();
            for ((bj, gj), pj) in b.zip(self.ones.as_mut_slice()).zip(phi.iter()) {
                *bj += *pj * r;
                *gj += *pj * unit;
            }
            self.moments.add(v, weight);
            phi.iter_mut().for_each(|p| *p *= scale);
            filled += 1;
            if filled == RANK_BLOCK {
                self.chol
                    .rank_block_update(phis.each_mut().map(|p| p.as_mut_slice()));
                filled = 0;
            }
            n += 1;
        }
        for phi in &mut phis[..filled] {
            self.chol.rank1_update(phi.as_mut_slice());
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

    /// `v <- L^-T v`: with `z ~ N(0, I)`, `L^-T z ~ N(0, A^-1)`, a draw of the
    /// whitened weights' posterior deviation.
    pub fn solve_upper(&self, v: &mut [C::Real]) {
        self.chol.solve_upper(v);
    }

    /// [`SparseGp::solve_lower`] in `f64` against the factor's entries (for sums that
    /// cancel, e.g. `n / sigma^2 - |L^-1 g|^2`; software `f64` on a single-precision FPU).
    pub fn solve_lower_f64(&self, v: &mut [f64]) {
        self.chol.solve_lower_f64(v);
    }

    /// [`SparseGp::solve_upper`] in `f64` against the factor's entries.
    pub fn solve_upper_f64(&self, v: &mut [f64]) {
        self.chol.solve_upper_f64(v);
    }

    /// `b = sigma^-2 Phi^T (y - m0)`, the information vector (`D` values).
    pub fn information_vector(&self) -> &[C::Real] {
        &self.b.as_slice()[..self.features()]
    }

    /// `g = sigma^-2 Phi^T n`, each absorbed point's feature vector times its weight:
    /// the information vector of data all equal to 1 at prior mean 0. A prior mean `m`
    /// instead of `m0` makes the information vector `b - (m - m0) g`.
    pub fn ones_vector(&self) -> &[C::Real] {
        &self.ones.as_slice()[..self.features()]
    }

    /// The values absorbed (weighted count, sum, squares, range).
    pub fn moments(&self) -> &ValueMoments {
        &self.moments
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
        self.eval_grid_blocks(GridOrder::Rows, weights, base, tx, ty, |_| u32::MAX, out)
    }

    /// [`SparseGp::eval_grid`] on part of the grid, in either [`GridOrder`]. By rows: in
    /// row `j`, only the blocks of [`GRID_BLOCK`] outputs whose bit is set in
    /// `blocks(j)` (bit `b` for outputs `b GRID_BLOCK ..`; the partial last block is bit
    /// `nx / GRID_BLOCK`); the other outputs are left as they were, and each output
    /// computed is exactly `eval_grid`'s. By columns: the same, transposed (`out[i * ny
    /// + j]`, the weights transposed, `blocks(i)` the blocks of outputs `j` of column
    /// `i`).
    #[allow(clippy::too_many_arguments)]
    pub fn eval_grid_blocks<TX: Storage<C::Real>, TY: Storage<C::Real>>(
        &self,
        order: GridOrder,
        weights: &[C::Real],
        base: C::Real,
        tx: &AxisTable<TX, C::Real>,
        ty: &AxisTable<TY, C::Real>,
        blocks: impl Fn(usize) -> u32,
        out: &mut [C::Real],
    ) -> Result<(), GpError> {
        let d = (self.ax.len(), self.ay.len());
        match order {
            GridOrder::Rows => eval_blocks(d, weights, base, tx, ty, blocks, out),
            GridOrder::Columns => eval_blocks((d.1, d.0), weights, base, ty, tx, blocks, out),
        }
    }
}

/// The order in which a grid of means is evaluated and stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridOrder {
    /// Row by row (`out[j * nx + i]`): the y features contracted first, the x features
    /// summed last; cost `ny Dx Dy + nx ny Dx`.
    Rows,
    /// Column by column (`out[i * ny + j]`), from transposed weights (`w[b * Dx + a]`
    /// the weight of x-feature `a` and y-feature `b`): the x features contracted first,
    /// the y features summed last; cost `nx Dx Dy + nx ny Dy` (fewer multiply-adds than
    /// by rows when `Dx > Dy` on a square grid: the paper's 25 x 25 points and 14 x 11
    /// features, 15 % fewer). The same sums in another order, so an output can differ
    /// from the row order's in the last bits.
    Columns,
}

/// [`SparseGp::eval_grid_blocks`] for `d = (Dx, Dy)` features along the axes of `tx`
/// (the outputs of a row) and `ty` (the rows).
fn eval_blocks<R: Real, TX: Storage<R>, TY: Storage<R>>(
    (dx, dy): (usize, usize),
    weights: &[R],
    base: R,
    tx: &AxisTable<TX, R>,
    ty: &AxisTable<TY, R>,
    blocks: impl Fn(usize) -> u32,
    out: &mut [R],
) -> Result<(), GpError> {
    let (nx, ny) = (tx.len(), ty.len());
    let weights = weights.get(..dx * dy).ok_or(GpError::BufferTooSmall)?;
    let out = out.get_mut(..nx * ny).ok_or(GpError::BufferTooSmall)?;
    let cols: [&[R]; MAX_AXIS] = core::array::from_fn(|a| tx.column(a));
    let cols = &cols[..dx];
    let ycols: [&[R]; MAX_AXIS] = core::array::from_fn(|b| ty.column(b));
    let ycols = &ycols[..dy];
    const BLOCK: usize = GRID_BLOCK;
    // Rows in blocks of BLOCK: first the block's contractions with the weights,
    // t_a(j) = sum_b W_ab fy_b(j) (`contract_rows`), then its rows two at a time
    // where both have outputs to compute: each feature column value read once
    // serves both rows (16 accumulators), the step's hottest loop.
    let mut j0 = 0;
    while j0 < ny {
        let nb = (ny - j0).min(BLOCK);
        if (j0..j0 + nb).all(|j| blocks(j) == 0) {
            j0 += nb;
            continue;
        }
        let mut t = [[R::ZERO; BLOCK]; MAX_AXIS];
        contract_rows(weights, dy, ycols, j0, nb, &mut t[..dx]);
        let t_of = |k: usize| -> [R; MAX_AXIS] {
            core::array::from_fn(|a| t.get(a).map_or(R::ZERO, |r| r[k % BLOCK]))
        };
        let mut k = 0;
        while k < nb {
            let j = j0 + k;
            let m0 = blocks(j);
            let m1 = if k + 1 < nb { blocks(j + 1) } else { 0 };
            if m0 == 0 {
                k += 1;
                continue;
            }
            let t0 = t_of(k);
            let rows = out.get_mut(j * nx..).unwrap_or(&mut []);
            if m1 == 0 {
                let row0 = rows.get_mut(..nx).unwrap_or(&mut []);
                grid_row_pair(&t0[..dx], None, cols, base, (m0, 0), row0, &mut []);
                k += 1;
                continue;
            }
            let t1 = t_of(k + 1);
            let (row0, row1) = rows.split_at_mut(nx.min(rows.len()));
            let row1 = row1.get_mut(..nx).unwrap_or(&mut []);
            grid_row_pair(&t0[..dx], Some(&t1[..dx]), cols, base, (m0, m1), row0, row1);
            k += 2;
        }
        j0 += nb;
    }
    Ok(())
}

/// The contractions of rows `j0 .. j0 + nb` (`nb <= GRID_BLOCK`) with the weights `w`
/// (row-major `Dx x Dy`): `t[a][k] = sum_b w[a Dy + b] fy_b(j0 + k)`, from the y axis
/// table's columns `ycols`, summed in the order of `b` from the float sum's neutral
/// element (exactly `Iterator::sum` over `b`). Two features at a time in a full block:
/// each column value read once serves both.
fn contract_rows<R: Real>(
    w: &[R],
    dy: usize,
    ycols: &[&[R]],
    j0: usize,
    nb: usize,
    t: &mut [[R; GRID_BLOCK]],
) {
    const BLOCK: usize = GRID_BLOCK;
    let zero: R = core::iter::empty::<R>().sum();
    let wrows = w.chunks_exact(dy.max(1));
    if nb < BLOCK {
        for (ta, wrow) in t.iter_mut().zip(wrows) {
            for (k, tk) in ta.iter_mut().enumerate().take(nb) {
                *tk = wrow
                    .iter()
                    .zip(ycols)
                    .map(|(w, col)| *w * col.get(j0 + k).copied().unwrap_or(R::ZERO))
                    .sum();
            }
        }
        return;
    }
    let mut pairs = t.chunks_exact_mut(2);
    let mut wpairs = w.chunks_exact(2 * dy.max(1));
    for (tp, wp) in (&mut pairs).zip(&mut wpairs) {
        let (w0, w1) = wp.split_at(dy);
        let (mut a0, mut a1) = ([zero; BLOCK], [zero; BLOCK]);
        for ((x0, x1), col) in w0.iter().zip(w1).zip(ycols) {
            if let Some(f) = col.get(j0..j0 + BLOCK) {
                for ((a0, a1), f) in a0.iter_mut().zip(a1.iter_mut()).zip(f) {
                    *a0 += *x0 * *f;
                    *a1 += *x1 * *f;
                }
            }
        }
        tp[0] = a0;
        tp[1] = a1;
    }
    for (ta, wrow) in pairs
        .into_remainder()
        .iter_mut()
        .zip(wpairs.remainder().chunks_exact(dy.max(1)))
    {
        let mut a0 = [zero; BLOCK];
        for (x0, col) in wrow.iter().zip(ycols) {
            if let Some(f) = col.get(j0..j0 + BLOCK) {
                for (a0, f) in a0.iter_mut().zip(f) {
                    *a0 += *x0 * *f;
                }
            }
        }
        *ta = a0;
    }
}

/// One or two grid rows from their contractions `t0` (and `t1`) and the feature columns
/// `cols`: `row[i] = base + t_0 cols_0[i] + t_1 cols_1[i] + ...`, summed in that order,
/// for the blocks of [`GRID_BLOCK`] outputs set in the row's mask (bit `b` for outputs
/// `b GRID_BLOCK ..`, the partial last block bit `nx / GRID_BLOCK`); the other outputs
/// are left as they were. A block set in either row is computed for both (the column
/// values read once), and stored only where set.
fn grid_row_pair<R: Real>(
    t0: &[R],
    t1: Option<&[R]>,
    cols: &[&[R]],
    base: R,
    (m0, m1): (u32, u32),
    row0: &mut [R],
    row1: &mut [R],
) {
    const BLOCK: usize = GRID_BLOCK;
    let nx = row0.len();
    let bit = |m: u32, b: usize| m & (1 << b.min(31)) != 0;
    let mut i0 = 0;
    for b in 0..nx / BLOCK {
        let (s0, s1) = (bit(m0, b), bit(m1, b));
        if s0 || s1 {
            let (mut a0, mut a1) = ([base; BLOCK], [base; BLOCK]);
            match t1 {
                Some(t1) if s1 => {
                    for ((x0, x1), col) in t0.iter().zip(t1).zip(cols) {
                        if let Some(f) = col.get(i0..i0 + BLOCK) {
                            for ((a0, a1), f) in a0.iter_mut().zip(a1.iter_mut()).zip(f) {
                                *a0 += *x0 * *f;
                                *a1 += *x1 * *f;
                            }
                        }
                    }
                }
                _ => {
                    for (x0, col) in t0.iter().zip(cols) {
                        if let Some(f) = col.get(i0..i0 + BLOCK) {
                            for (a0, f) in a0.iter_mut().zip(f) {
                                *a0 += *x0 * *f;
                            }
                        }
                    }
                }
            }
            if let (true, Some(o)) = (s0, row0.get_mut(i0..i0 + BLOCK)) {
                o.copy_from_slice(&a0);
            }
            if let (true, Some(o)) = (s1, row1.get_mut(i0..i0 + BLOCK)) {
                o.copy_from_slice(&a1);
            }
        }
        i0 += BLOCK;
    }
    if i0 == nx {
        return;
    }
    let last = nx / BLOCK;
    for (t, m, row) in [(Some(t0), m0, row0), (t1, m1, row1)] {
        let (Some(t), true) = (t, bit(m, last)) else {
            continue;
        };
        let rest = row.get_mut(i0..).unwrap_or(&mut []);
        rest.iter_mut().for_each(|o| *o = base);
        for (ta, col) in t.iter().zip(cols) {
            for (o, f) in rest.iter_mut().zip(col.get(i0..).unwrap_or(&[])) {
                *o += *ta * *f;
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capacity::{Host, Paper, Zeroed};
    extern crate std;
    use std::boxed::Box;
    use std::vec::Vec;

    /// The axis memo changes no feature: [`SparseGp::for_each_feature_vector`] gives
    /// each point's [`SparseGp::feature_vector`] bit for bit, for a 5 x 5 image (every
    /// coordinate remembered), a 7 x 7 one (more columns than the memo holds, so they
    /// are evicted and computed again) and points with nothing shared; and absorbing
    /// the points gives the weights of absorbing them one at a time.
    fn memo_matches_direct<C: Capacity>() {
        let mut gp: Box<SparseGp<C>> = Box::new(SparseGp::EMPTY);
        gp.reset(GpSettings::default(), 80.0, 60.0).unwrap();
        let d = gp.features();
        let grid = |side: usize| -> Vec<(f64, f64)> {
            (0..side * side)
                .map(|k| {
                    (
                        10.0 + 1.6 * (k % side) as f64,
                        20.0 + 1.6 * (k / side) as f64,
                    )
                })
                .collect()
        };
        let scattered: Vec<(f64, f64)> = (0..30)
            .map(|k| {
                (
                    libm::fmod(k as f64 * 7.3, 80.0),
                    libm::fmod(k as f64 * 3.1, 60.0),
                )
            })
            .collect();
        for points in [grid(5), grid(7), scattered] {
            let mut got = Vec::new();
            gp.for_each_feature_vector(points.iter().copied(), |phi| got.push(phi.to_vec()))
                .unwrap();
            assert_eq!(got.len(), points.len());
            for (&(x, y), g) in points.iter().zip(&got) {
                let mut want = std::vec![C::Real::ZERO; d];
                gp.feature_vector(x, y, &mut want).unwrap();
                assert_eq!(g, &want, "({x}, {y})");
            }
            let values: Vec<(f64, f64, f64)> = points
                .iter()
                .enumerate()
                .map(|(k, &(x, y))| (x, y, 0.3 + 0.01 * k as f64))
                .collect();
            let mut all: Box<SparseGp<C>> = Box::new(SparseGp::EMPTY);
            let mut one: Box<SparseGp<C>> = Box::new(SparseGp::EMPTY);
            all.reset(GpSettings::default(), 80.0, 60.0).unwrap();
            one.reset(GpSettings::default(), 80.0, 60.0).unwrap();
            all.absorb_points(&values).unwrap();
            for p in &values {
                one.absorb_points(core::slice::from_ref(p)).unwrap();
            }
            assert_eq!(all.mean_weights(), one.mean_weights());
        }
    }

    #[test]
    fn axis_memo_changes_no_feature() {
        memo_matches_direct::<Host>();
        memo_matches_direct::<Paper>();
    }

    /// `eval_grid_blocks` equals the grid written out plainly, bit for bit: each
    /// output `base + t_0 fx_0(i) + t_1 fx_1(i) + ...` with `t_a = sum_b W_ab fy_b(j)`
    /// (an iterator sum), only in the blocks a row's mask sets; the rest untouched.
    fn eval_matches_plain<C: Capacity>() {
        let mut gp: Box<SparseGp<C>> = Box::new(SparseGp::EMPTY);
        gp.reset(GpSettings::default(), 80.0, 60.0).unwrap();
        let (dx, dy) = (gp.axis_x().len(), gp.axis_y().len());
        let (nx, ny) = (25, 23);
        let mut tx: Box<AxisTable<C::ObjectiveAxis, C::Real>> = Box::new(AxisTable::EMPTY);
        let mut ty: Box<AxisTable<C::ObjectiveAxis, C::Real>> = Box::new(AxisTable::EMPTY);
        tx.fill(gp.axis_x(), (0..nx).map(|i| 1.6 + 3.2 * i as f64))
            .unwrap();
        ty.fill(gp.axis_y(), (0..ny).map(|j| 1.3 + 2.6 * j as f64))
            .unwrap();
        let w: Vec<C::Real> = (0..dx * dy)
            .map(|k| C::Real::from_f64(libm::sin(k as f64 * 0.7) * 0.3))
            .collect();
        let base = C::Real::from_f64(0.4);
        // Rows all off, all on, and mixed blocks (the last bit is the partial block).
        let mask = |j: usize| match j % 5 {
            0 => 0,
            1 => u32::MAX,
            2 => 0b1010,
            3 => 0b0101,
            _ => 0b0011,
        };
        let sentinel = C::Real::from_f64(-7.0);
        let mut out = std::vec![sentinel; nx * ny];
        gp.eval_grid_blocks(GridOrder::Rows, &w, base, &tx, &ty, mask, &mut out)
            .unwrap();
        for j in 0..ny {
            let fy = ty.row(j);
            let t: Vec<C::Real> = w
                .chunks_exact(dy)
                .map(|row| row.iter().zip(&fy[..dy]).map(|(a, b)| *a * *b).sum())
                .collect();
            for i in 0..nx {
                let fx = tx.row(i);
                let set = mask(j) & (1 << (i / GRID_BLOCK)) != 0;
                let want = if set {
                    t.iter()
                        .zip(&fx[..dx])
                        .fold(base, |acc, (ta, f)| acc + *ta * *f)
                } else {
                    sentinel
                };
                let got = out[j * nx + i];
                assert!(got == want, "({i}, {j}): {got:?} != {want:?}");
            }
        }
        // By columns, from the transposed weights: the same grid, transposed, to the
        // rounding of the other summation order (with every block on).
        let mut wt = std::vec![C::Real::ZERO; dx * dy];
        crate::objective::transpose_weights(&w, dx, dy, &mut wt);
        let (mut rows, mut cols) = (std::vec![sentinel; nx * ny], std::vec![sentinel; nx * ny]);
        gp.eval_grid(&w, base, &tx, &ty, &mut rows).unwrap();
        gp.eval_grid_blocks(
            GridOrder::Columns,
            &wt,
            base,
            &tx,
            &ty,
            |_| u32::MAX,
            &mut cols,
        )
        .unwrap();
        let eps = if C::Real::BITS == 32 { 1e-5 } else { 1e-13 };
        for j in 0..ny {
            for i in 0..nx {
                let (r, c) = (rows[j * nx + i].to_f64(), cols[i * ny + j].to_f64());
                assert!((r - c).abs() <= eps, "({i}, {j}): rows {r} columns {c}");
            }
        }
    }

    #[test]
    fn grid_evaluation_is_the_plain_sum() {
        eval_matches_plain::<Paper>();
        eval_matches_plain::<Host>();
    }
}
