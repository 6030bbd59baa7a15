//! The paper's quantile standard-error objective,
//! `f(X_i) = d / |Q| + c * sum_{x_j in X_i} sigma^2(x_j)`, with
//! `d = || se(mu_before(X#), Q) - se(mu_after(X#), Q) ||_1`: how much one more image would
//! change the Maritz-Jarrett standard errors of the quantiles of the GP mean over the
//! lake, plus an exploration bonus on the image's latent variance.
//!
//! # The objective raster
//! The standard errors are taken over the GP mean on the *objective raster*: the data
//! pixels of X# on a stride (`stride` pixels apart in x and y, starting at `stride / 2`).
//! With the default stride 5 on the paper's raster that is the centre pixel of every
//! camera footprint, 625 points; stride 1 is the literal X# (15,625 points, a host-only
//! capacity). The mean is smooth at the 12 m lengthscale (pixels are 0.64 m), so the
//! strided quantiles differ from the full-raster ones by far less than the estimation
//! error; the cost is 25 times lower.
//!
//! # Hot path
//! [`Objective::set_base`] evaluates the current mean once per real step, sorts it
//! and computes `se_before`. Each imagined image then costs one grid evaluation of the
//! *change* of the mean (`ny Dx Dy + nx ny Dx` flops), a partial sort, and the
//! Maritz-Jarrett sums over each quantile's precomputed weight window.
//!
//! The imagined mean is sorted as order-preserving integer keys by a radix sort on the
//! top 16 (`f32`) or 24 (`f64`) bits of their span (key minus the smallest key) and an
//! insertion pass for the
//! few keys those leave tied: exactly a full sort's result, with no O(n log n) wide
//! compares. On the Cortex-M7 the first radix sort (top 24 bits of the raw key) took the
//! planning step from 66.3 M to 53.1 M instructions against selecting the ranks the
//! Maritz-Jarrett windows read (n = 625: about ranks 77..546 for the quartiles, 482..625
//! for the extrema) and sorting only those; digits taken over the span, and an insertion
//! pass that costs one compare per key in order, cut the sort from 34 K to 27 K
//! instructions per image. An imagined image moves the mean by up to
//! the prior standard deviation over a lengthscale, so it reorders much of the raster:
//! sorting from the base order (insertion sort) was tried and lost.

//!
//! # Measured values ([`ObjectiveForm::Measured`])
//! The standard errors are taken over the values the drone has measured or received
//! (its GP's data), kept sorted in the raster's buffers, so the form costs no RAM: at
//! most `OBJECTIVE_POINTS - MAX_IMAGE_PIXELS` values (561 on the paper profile, 960 on
//! the host's), room always left for one imagined image. At capacity the summary
//! halves: it keeps every other sorted value (alternating which half from one halving
//! to the next), and from then on keeps every `2^t`-th value of each new image in its
//! sorted order (a running phase carried from image to image), the imagined image's
//! too. Each kept value then stands for `2^t` measured ones: the summary's standard
//! errors are about `2^(t/2)` times the full set's, so both are scaled by `2^(-t/2)`
//! to keep the balance with the variance term. An imagined image's values are the
//! posterior means at its data pixels given the path (the mean after its imagined
//! footprint observation). Every image of a simulated path is scored against the values
//! really measured (the authors' code scores one image; a deeper one here sees the
//! path before it only through its means), and an imagined image never halves the
//! summary: near capacity it joins at the current thinning.

use crate::capacity::{Capacity, CapacityError, Host, Storage, Zeroed};
use crate::config::{MAX_CAMERA_SIDE, MAX_IMAGE_PIXELS, MAX_QUANTILES};
use crate::geometry::{Mask, PixelRect, Raster};
use crate::gp::{AxisTable, GpError, GridOrder, SparseGp, GRID_BLOCK, MAX_AXIS};
use crate::quantile::{mj_se_sorted_in, quantile_sorted, MjWindow, QuantileError, QuantileSet};
use crate::real::Real;

/// Why the objective could not be set up or evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ObjectiveError {
    /// Stride zero, or the strided raster has more than `u16::MAX` points.
    TooManyPoints,
    /// The strided raster, its side or the quantile set exceeds the profile's capacity
    /// (or the Maritz-Jarrett window it needs does).
    Capacity(CapacityError),
    /// No data pixel on the objective raster.
    NoData,
    /// An image footprint outside the raster, or wider than [`MAX_CAMERA_SIDE`].
    OutsideRaster,
    /// From the GP.
    Gp(GpError),
    /// From the quantiles.
    Quantile(QuantileError),
}

impl From<GpError> for ObjectiveError {
    fn from(e: GpError) -> Self {
        Self::Gp(e)
    }
}

impl From<QuantileError> for ObjectiveError {
    fn from(e: QuantileError) -> Self {
        Self::Quantile(e)
    }
}

/// The objective's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectiveSettings {
    /// `c`, the weight of the summed latent variance of the image's pixels. The paper
    /// does not state its value; see the README for how the default was chosen.
    pub variance_weight: f64,
    /// Objective-raster stride in pixels (1 = every pixel of X#).
    pub stride: usize,
    /// Which values the standard errors are taken over.
    pub form: ObjectiveForm,
}

impl Default for ObjectiveSettings {
    fn default() -> Self {
        Self {
            variance_weight: DEFAULT_VARIANCE_WEIGHT,
            stride: 5,
            form: ObjectiveForm::GpMean,
        }
    }
}

/// The values whose quantile standard errors the objective compares before and after
/// an imagined image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ObjectiveForm {
    /// The paper's: the GP mean over the objective raster, before and after the image
    /// conditions it. The default.
    #[default]
    GpMean,
    /// The form of the authors' later public code: the values measured so far (the
    /// drone's own and those received), without and with the imagined image's predicted
    /// pixel means appended. Kept in a fixed-capacity summary (see [`Objective`]'s
    /// "Measured values"); one image costs two 5 x 5 grid evaluations (the mean and its
    /// change) and a merge instead of a raster evaluation and sort.
    Measured,
}

/// Default `c`. The standard-error change `d / |Q|` of one image is of order 1e-3 to
/// 1e-1 and the variance sum of a fresh 25-pixel image is up to 25 s2, so `c` must be
/// small for the quantile term to matter. 1e-2 was chosen over 1e-3, 1e-1 and 1 on the
/// built-in fields (synthetic-B, st-clair, synthetic:5; 10 seeds, both quantile sets),
/// never on the Baltic test fields.
pub const DEFAULT_VARIANCE_WEIGHT: f64 = 1e-2;

/// `d / |Q| + c * var_sum`: the paper's objective from its two parts.
pub fn objective_value(se_before: &[f64], se_after: &[f64], variance_sum: f64, c: f64) -> f64 {
    objective_value_in::<f64>(se_before, se_after, variance_sum, c)
}

/// [`objective_value`] computed in `R` (the inputs rounded to it): a profile's
/// precision (`f64`: exactly `objective_value`).
pub fn objective_value_in<R: Real>(
    se_before: &[f64],
    se_after: &[f64],
    variance_sum: f64,
    c: f64,
) -> f64 {
    let q = R::from_f64(se_before.len().max(1) as f64);
    let d: R = se_before
        .iter()
        .zip(se_after)
        .map(|(&a, &b)| (R::from_f64(a) - R::from_f64(b)).abs())
        .sum();
    (d / q + R::from_f64(c) * R::from_f64(variance_sum)).to_f64()
}

/// The strided raster of GP means on which standard errors are taken, with its sorted
/// base order and Maritz-Jarrett weights, sized by the profile `C`
/// ([`Capacity::OBJECTIVE_POINTS`], [`Capacity::OBJECTIVE_SIDE`],
/// [`Capacity::MJ_WINDOW`], [`Capacity::QUANTILES`]; sizes in `core/README.md`).
#[derive(Clone)]
pub struct Objective<C: Capacity = Host> {
    tx: AxisTable<C::ObjectiveAxis, C::Real>,
    ty: AxisTable<C::ObjectiveAxis, C::Real>,
    /// Grid index of each data point: `j * nx + i` of the strided grid, or `i * ny + j`
    /// when evaluated by columns.
    data: C::PointsU16,
    /// Per strided-grid row (per column when evaluated by columns), the blocks of
    /// [`GRID_BLOCK`] outputs that hold a data point (bit `i / GRID_BLOCK`): grid
    /// evaluations skip the others (land).
    rows: C::ObjectiveRows,
    n_data: usize,
    /// Scratch: the whole strided grid; then the sorted mean (after an imagined image,
    /// valid in `ranks` only).
    grid: C::PointsReal,
    /// Base mean at the data points.
    base: C::PointsReal,
    /// Data points in ascending order of the base mean.
    order: C::PointsU16,
    /// Scratch: order keys of the imagined mean, and the radix sort's second buffer.
    keys: C::PointsKey,
    spare: C::PointsKey,
    /// The ranks (0-based, half-open) that the standard errors read: the union of the
    /// quantiles' weight windows.
    ranks: (usize, usize),
    /// The raster is evaluated and stored column by column ([`Capacity::OBJECTIVE_BY_COLUMNS`]).
    by_columns: bool,
    quantiles: QuantileSet,
    /// Maritz-Jarrett weights: for the raster's `n_data` points ([`ObjectiveForm::GpMean`]),
    /// or for `mj_n` values ([`ObjectiveForm::Measured`]: the summary with a whole image
    /// appended, the common case).
    weights: C::MjWindows,
    se_base: C::QuantilesF64,
    form: ObjectiveForm,
    /// The raster the objective was reset for (footprint coordinates).
    raster: Raster,
    /// [`ObjectiveForm::Measured`]: the summary's length (its values sorted in `base`),
    /// `log2` of the values each kept one stands for, the running phase (values seen
    /// since the last kept one, modulo `2^thin`), and the `n` the weights are for.
    measured: usize,
    thin: u32,
    phase: u32,
    mj_n: usize,
}

impl<C: Capacity> Objective<C> {
    /// An unset objective raster.
    pub const EMPTY: Self = Self {
        tx: AxisTable::EMPTY,
        ty: AxisTable::EMPTY,
        data: C::PointsU16::ZERO,
        rows: C::ObjectiveRows::ZERO,
        n_data: 0,
        grid: C::PointsReal::ZERO,
        base: C::PointsReal::ZERO,
        order: C::PointsU16::ZERO,
        keys: C::PointsKey::ZERO,
        spare: C::PointsKey::ZERO,
        ranks: (0, 0),
        by_columns: false,
        quantiles: QuantileSet::EMPTY,
        weights: C::MjWindows::ZERO,
        se_base: C::QuantilesF64::ZERO,
        form: ObjectiveForm::GpMean,
        raster: Raster::ZERO,
        measured: 0,
        thin: 0,
        phase: 0,
        mj_n: 0,
    };

    /// Chooses the strided points of `raster` that `mask` says have data, precomputes
    /// their axis features for `gp` and the Maritz-Jarrett weights of `quantiles`; in
    /// `form` (the measured values start empty).
    pub fn reset(
        &mut self,
        raster: &Raster,
        mask: &Mask,
        stride: usize,
        form: ObjectiveForm,
        gp: &SparseGp<C>,
        quantiles: &QuantileSet,
    ) -> Result<(), ObjectiveError> {
        if stride == 0 {
            return Err(ObjectiveError::TooManyPoints);
        }
        let off = stride / 2;
        let nx = raster.nx.saturating_sub(off).div_ceil(stride);
        let ny = raster.ny.saturating_sub(off).div_ceil(stride);
        if nx == 0 || ny == 0 || nx * ny > u16::MAX as usize {
            return Err(ObjectiveError::TooManyPoints);
        }
        if nx > C::OBJECTIVE_SIDE || ny > C::OBJECTIVE_SIDE {
            return Err(ObjectiveError::Capacity(CapacityError::ObjectiveSide));
        }
        if nx * ny > C::OBJECTIVE_POINTS {
            return Err(ObjectiveError::Capacity(CapacityError::ObjectivePoints));
        }
        if quantiles.len() > C::QUANTILES {
            return Err(ObjectiveError::Capacity(CapacityError::Quantiles));
        }
        self.tx
            .fill(gp.axis_x(), (0..nx).map(|a| raster.x_m(off + a * stride)))?;
        self.ty
            .fill(gp.axis_y(), (0..ny).map(|b| raster.y_m(off + b * stride)))?;
        self.n_data = 0;
        self.ranks = (0, 0);
        self.form = form;
        self.raster = *raster;
        (self.measured, self.thin, self.phase, self.mj_n) = (0, 0, 0, 0);
        // The grid is stored row by row (`j * nx + i`), or column by column (`i * ny +
        // j`) when evaluated so; `rows` holds the blocks of each row (or column).
        // Columns when the profile allows it and it costs fewer multiply-adds:
        // nx Dx Dy + nx ny Dy against ny Dx Dy + nx ny Dx (GridOrder).
        let (dx, dy) = (gp.axis_x().len(), gp.axis_y().len());
        // The measured form evaluates 5 x 5 footprints by rows: the cell cache's
        // weight vectors (which follow `by_columns`) must be in row order for it.
        self.by_columns = C::OBJECTIVE_BY_COLUMNS
            && form == ObjectiveForm::GpMean
            && nx * dx * dy + nx * ny * dy < ny * dx * dy + nx * ny * dx;
        let (outer, inner) = if self.by_columns { (nx, ny) } else { (ny, nx) };
        let data = self.data.as_mut_slice();
        for (o, row) in self.rows.as_mut_slice().iter_mut().enumerate().take(outer) {
            *row = 0;
            for i in 0..inner {
                let (a, b) = if self.by_columns { (o, i) } else { (i, o) };
                if !mask.is_no_data(raster.index(off + a * stride, off + b * stride)) {
                    data[self.n_data] = (o * inner + i) as u16;
                    self.n_data += 1;
                    *row |= 1 << (i / GRID_BLOCK).min(31);
                }
            }
        }
        if self.n_data == 0 {
            return Err(ObjectiveError::NoData);
        }
        self.quantiles = quantiles.clone();
        if form == ObjectiveForm::Measured {
            // The longest set the standard errors are taken over: a full summary and
            // an image. Its window must fit, or every reward would fail in flight.
            let longest = Self::MEASURED_CAPACITY + MAX_IMAGE_PIXELS;
            for &p in quantiles.as_slice() {
                match C::Mj::new(longest, p) {
                    Err(QuantileError::WindowTooSmall { .. }) => {
                        return Err(ObjectiveError::Capacity(CapacityError::MjWindow))
                    }
                    other => {
                        other?;
                    }
                }
            }
            return self.set_base(gp);
        }
        let mut ranks = (self.n_data, 0);
        for (w, &p) in self
            .weights
            .as_mut_slice()
            .iter_mut()
            .zip(quantiles.as_slice())
        {
            *w = match C::Mj::new(self.n_data, p) {
                Err(QuantileError::WindowTooSmall { .. }) => {
                    return Err(ObjectiveError::Capacity(CapacityError::MjWindow))
                }
                other => other?,
            };
            ranks = (ranks.0.min(w.start()), ranks.1.max(w.start() + w.len()));
        }
        self.ranks = (ranks.0.min(ranks.1), ranks.1);
        self.set_base(gp)
    }

    /// Number of data points on the objective raster.
    pub fn len(&self) -> usize {
        self.n_data
    }

    /// True when no point has data (never after a successful reset).
    pub fn is_empty(&self) -> bool {
        self.n_data == 0
    }

    /// The quantile set.
    pub fn quantiles(&self) -> &QuantileSet {
        &self.quantiles
    }

    /// Standard errors of the base mean, one per quantile.
    pub fn se_base(&self) -> &[f64] {
        &self.se_base.as_slice()[..self.quantiles.len()]
    }

    /// Evaluates the GP mean at the data points, sorts it and computes `se_before`.
    /// Call after every real change of the belief.
    pub fn set_base(&mut self, gp: &SparseGp<C>) -> Result<(), ObjectiveError> {
        if self.form == ObjectiveForm::Measured {
            return self.set_base_measured();
        }
        let n = self.n_data;
        let mut wt = C::Features::ZERO;
        let w = if self.by_columns {
            let wt = wt.as_mut_slice();
            transpose_weights(gp.mean_weights(), gp.axis_x().len(), gp.axis_y().len(), wt);
            &wt[..]
        } else {
            gp.mean_weights()
        };
        self.eval_grid(gp, w, C::Real::from_f64(gp.settings().prior_mean))?;
        let grid = self.grid.as_mut_slice();
        let base = self.base.as_mut_slice();
        for (b, &g) in base[..n].iter_mut().zip(&self.data.as_slice()[..n]) {
            *b = grid[g as usize];
        }
        let order = self.order.as_mut_slice();
        for (k, o) in order[..n].iter_mut().enumerate() {
            *o = k as u16;
        }
        order[..n].sort_unstable_by_key(|&a| base[a as usize].order_key());
        for (s, &o) in grid[..n].iter_mut().zip(&order[..n]) {
            *s = base[o as usize];
        }
        let mut se = [0.0; MAX_QUANTILES];
        self.se_of_sorted(&mut se)?;
        let q = self.quantiles.len();
        self.se_base.as_mut_slice()[..q].copy_from_slice(&se[..q]);
        Ok(())
    }

    /// Standard errors of the mean changed by the weight change `delta_w`
    /// (`mu + (fx (x) fy)^T delta_w`), into `se_out[..|Q|]`. `delta_w` is transposed
    /// (`[b * Dx + a]`, see [`transpose_weights`]) when [`Objective::by_columns`]: the
    /// caller builds it so, and no copy is made on the step's hottest path.
    pub fn se_with_delta(
        &mut self,
        gp: &SparseGp<C>,
        delta_w: &[C::Real],
        se_out: &mut [f64],
    ) -> Result<(), ObjectiveError> {
        let n = self.n_data;
        self.eval_grid(gp, delta_w, C::Real::ZERO)?;
        let grid = self.grid.as_mut_slice();
        let keys = &mut self.keys.as_mut_slice()[..n];
        for ((k, &b), &g) in keys
            .iter_mut()
            .zip(self.base.as_slice())
            .zip(self.data.as_slice())
        {
            *k = (b + grid.get(g as usize).copied().unwrap_or(C::Real::NAN)).order_key();
        }
        let (lo, hi) = self.ranks;
        radix_sort::<C::Real>(keys, &mut self.spare.as_mut_slice()[..n]);
        for (s, &k) in grid[lo..hi].iter_mut().zip(&keys[lo..hi]) {
            *s = C::Real::from_order_key(k);
        }
        self.se_of_sorted(se_out)
    }

    /// True when the objective takes weight changes transposed
    /// ([`Objective::se_with_delta`]): it evaluates and stores its raster column by
    /// column ([`Capacity::OBJECTIVE_BY_COLUMNS`], decided in [`Objective::reset`]).
    pub fn by_columns(&self) -> bool {
        self.by_columns
    }

    /// The mean of weights `w` (offset `base`; transposed, `w[b * Dx + a]`, when
    /// evaluated by columns) over the blocks of the raster that hold data, into `grid`
    /// (row by row, or column by column: see [`Objective::reset`]).
    fn eval_grid(
        &mut self,
        gp: &SparseGp<C>,
        w: &[C::Real],
        base: C::Real,
    ) -> Result<(), ObjectiveError> {
        let grid = self.grid.as_mut_slice();
        let rows = self.rows.as_slice();
        let blocks = |j: usize| rows.get(j).copied().unwrap_or(0);
        let order = if self.by_columns {
            GridOrder::Columns
        } else {
            GridOrder::Rows
        };
        gp.eval_grid_blocks(order, w, base, &self.tx, &self.ty, blocks, grid)?;
        Ok(())
    }

    fn se_of_sorted(&self, se_out: &mut [f64]) -> Result<(), ObjectiveError> {
        let sorted = &self.grid.as_slice()[..self.n_data];
        let weights = &self.weights.as_slice()[..self.quantiles.len()];
        for (out, w) in se_out.iter_mut().zip(weights) {
            *out = w.se(sorted)?;
        }
        Ok(())
    }

    /// The quantiles of the base mean (the drone's own estimate, the paper's
    /// `quantiles(mu(X#), Q)`), into `out[..|Q|]`.
    pub fn base_quantiles(&self, out: &mut [f64]) -> Result<(), ObjectiveError> {
        let mut sorted_base = C::PointsReal::ZERO;
        let sorted_base = sorted_base.as_mut_slice();
        let n = self.n_data;
        let base = self.base.as_slice();
        for (s, &o) in sorted_base[..n].iter_mut().zip(&self.order.as_slice()[..n]) {
            *s = base[o as usize];
        }
        for (o, &p) in out.iter_mut().zip(self.quantiles.as_slice()) {
            *o = quantile_sorted(&sorted_base[..n], p)?;
        }
        Ok(())
    }
}

/// Most halvings of the measured summary ([`ObjectiveForm::Measured`]): past them (more
/// than `2^24` values per kept one, never in a mission) new values are dropped.
const MAX_THIN: u32 = 24;

/// Footprint axis features: one image's columns or rows.
type FootprintAxis<R> = AxisTable<[R; MAX_CAMERA_SIDE * MAX_AXIS], R>;

impl<C: Capacity> Objective<C> {
    /// Most values the measured summary keeps ([`ObjectiveForm::Measured`]): the raster's
    /// buffers less room for one imagined image.
    pub const MEASURED_CAPACITY: usize = C::OBJECTIVE_POINTS.saturating_sub(MAX_IMAGE_PIXELS);

    /// The form set at the last [`Objective::reset`].
    pub fn form(&self) -> ObjectiveForm {
        self.form
    }

    /// Values in the measured summary, and how many measured values each stands for
    /// (`2^t`, 1 until the summary first fills).
    pub fn measured(&self) -> (usize, u64) {
        (self.measured, 1u64 << self.thin)
    }

    /// Adds one image's measured values (non-finite ones skipped; at most
    /// [`MAX_IMAGE_PIXELS`] a call, any beyond taken as the next image's) to the measured
    /// summary, halving it when full. Nothing in [`ObjectiveForm::GpMean`]. Call
    /// [`Objective::set_base`] after.
    pub fn add_measured(&mut self, values: impl IntoIterator<Item = f64>) {
        if self.form != ObjectiveForm::Measured {
            return;
        }
        let mut batch = [C::Real::ZERO; MAX_IMAGE_PIXELS];
        let mut k = 0;
        // Finite in the profile's scalar too (an f64 beyond f32's range would poison
        // the summary).
        let finite = values
            .into_iter()
            .map(C::Real::from_f64)
            .filter(|v| v.is_finite());
        for v in finite {
            if k == MAX_IMAGE_PIXELS {
                self.add_sorted(&mut batch[..k]);
                k = 0;
            }
            batch[k] = v;
            k += 1;
        }
        self.add_sorted(&mut batch[..k]);
    }

    fn add_sorted(&mut self, batch: &mut [C::Real]) {
        sort_small(batch);
        let cap = Self::MEASURED_CAPACITY;
        while self.measured + kept_count(batch.len(), self.phase, self.thin) > cap {
            if self.thin >= MAX_THIN {
                return;
            }
            self.halve();
        }
        let mut kept = [C::Real::ZERO; MAX_IMAGE_PIXELS];
        let (kk, phase) = thin_values(batch, self.phase, self.thin, &mut kept);
        self.phase = phase;
        // Merge from the back, in place: base[..n] and kept[..kk] into base[..n + kk].
        let base = self.base.as_mut_slice();
        let (mut i, mut j, n) = (self.measured, kk, self.measured);
        while j > 0 {
            let w = i + j - 1;
            let v = if i > 0 && base[i - 1] > kept[j - 1] {
                i -= 1;
                base[i]
            } else {
                j -= 1;
                kept[j]
            };
            base[w] = v;
        }
        self.measured = n + kk;
    }

    /// Keeps every other sorted value of the summary (the even ranks after an even
    /// number of halvings, the odd ones after an odd number): each kept value then
    /// stands for twice as many.
    fn halve(&mut self) {
        let parity = (self.thin % 2) as usize;
        let base = self.base.as_mut_slice();
        let mut w = 0;
        let mut r = parity;
        while r < self.measured {
            base[w] = base[r];
            w += 1;
            r += 2;
        }
        self.measured = w;
        self.thin += 1;
    }

    /// `2^(-t/2)`: the summary's standard errors scaled to the full set's.
    fn se_scale(&self) -> f64 {
        libm::exp2(-0.5 * self.thin as f64)
    }

    /// The measured form's [`Objective::set_base`]: the standard errors of the summary.
    fn set_base_measured(&mut self) -> Result<(), ObjectiveError> {
        let n = self.measured;
        let (base, grid) = (self.base.as_slice(), self.grid.as_mut_slice());
        grid[..n].copy_from_slice(&base[..n]);
        let mut se = [0.0; MAX_QUANTILES];
        self.se_measured(n, false, &mut se)?;
        let q = self.quantiles.len();
        self.se_base.as_mut_slice()[..q].copy_from_slice(&se[..q]);
        Ok(())
    }

    /// The scaled standard errors of the sorted `grid[..len]`, into `se_out[..|Q|]`
    /// (0 for no values). `keep`: from weights kept for `len` (recomputed when they are
    /// for another), the case of an image whose pixels all have data, so that the
    /// weights stay those of the summary with a whole image; otherwise walked once
    /// (the same incomplete-beta cost as computing weights, which stay as they are: an
    /// image on the shore does not evict them).
    fn se_measured(
        &mut self,
        len: usize,
        keep: bool,
        se_out: &mut [f64],
    ) -> Result<(), ObjectiveError> {
        let q = self.quantiles.len();
        let scale = self.se_scale();
        if len == 0 {
            se_out.iter_mut().take(q).for_each(|s| *s = 0.0);
            return Ok(());
        }
        if !keep {
            let sorted = &self.grid.as_slice()[..len];
            for (out, &p) in se_out.iter_mut().zip(self.quantiles.as_slice()) {
                *out = mj_se_sorted_in(sorted, p)? * scale;
            }
            return Ok(());
        }
        if len != self.mj_n {
            // Unset while the weights are rewritten: a failure part way leaves none
            // named valid.
            self.mj_n = 0;
            for (w, &p) in self
                .weights
                .as_mut_slice()
                .iter_mut()
                .zip(self.quantiles.as_slice())
            {
                *w = match C::Mj::new(len, p) {
                    Err(QuantileError::WindowTooSmall { .. }) => {
                        return Err(ObjectiveError::Capacity(CapacityError::MjWindow))
                    }
                    other => other?,
                };
            }
            self.mj_n = len;
        }
        let sorted = &self.grid.as_slice()[..len];
        for (out, w) in se_out.iter_mut().zip(&self.weights.as_slice()[..q]) {
            *out = w.se(sorted)? * scale;
        }
        Ok(())
    }

    /// The measured form's standard errors after the imagined image over `fp`, the mean
    /// changed by `delta_w` (rows order): the summary with the posterior means at the
    /// image's data pixels appended (thinned as a real image would be). Never inlined:
    /// its footprint tables (about 1.7 KB in `f32`) would otherwise join the paper
    /// form's planning stack frame.
    #[inline(never)]
    fn se_after_measured(
        &mut self,
        gp: &SparseGp<C>,
        delta_w: &[C::Real],
        fp: PixelRect,
        mask: &Mask,
        se_out: &mut [f64],
    ) -> Result<(), ObjectiveError> {
        let r = self.raster;
        let inside = |start: usize, len: usize, side: usize| {
            len <= MAX_CAMERA_SIDE && start.checked_add(len).is_some_and(|end| end <= side)
        };
        if !inside(fp.i0, fp.nx, r.nx) || !inside(fp.j0, fp.ny, r.ny) {
            return Err(ObjectiveError::OutsideRaster);
        }
        let (mut tx, mut ty) = (FootprintAxis::EMPTY, FootprintAxis::EMPTY);
        tx.fill(gp.axis_x(), (0..fp.nx).map(|a| r.x_m(fp.i0 + a)))?;
        ty.fill(gp.axis_y(), (0..fp.ny).map(|b| r.y_m(fp.j0 + b)))?;
        let mut mean = [C::Real::ZERO; MAX_IMAGE_PIXELS];
        let mut change = [C::Real::ZERO; MAX_IMAGE_PIXELS];
        let prior = C::Real::from_f64(gp.settings().prior_mean);
        let all = |_| u32::MAX;
        gp.eval_grid_blocks(
            GridOrder::Rows,
            gp.mean_weights(),
            prior,
            &tx,
            &ty,
            all,
            &mut mean,
        )?;
        gp.eval_grid_blocks(
            GridOrder::Rows,
            delta_w,
            C::Real::ZERO,
            &tx,
            &ty,
            all,
            &mut change,
        )?;
        let mut values = [C::Real::ZERO; MAX_IMAGE_PIXELS];
        let mut k = 0;
        for b in 0..fp.ny {
            for a in 0..fp.nx {
                let (o, v) = (b * fp.nx + a, &mut values[k.min(MAX_IMAGE_PIXELS - 1)]);
                if k < MAX_IMAGE_PIXELS && !mask.is_no_data(r.index(fp.i0 + a, fp.j0 + b)) {
                    *v = mean[o] + change[o];
                    k += 1;
                }
            }
        }
        sort_small(&mut values[..k]);
        let mut kept = [C::Real::ZERO; MAX_IMAGE_PIXELS];
        let (kk, _) = thin_values(&values[..k], self.phase, self.thin, &mut kept);
        let n = self.measured;
        let len = n + kk;
        let (base, grid) = (self.base.as_slice(), self.grid.as_mut_slice());
        let out = grid
            .get_mut(..len)
            .ok_or(ObjectiveError::Capacity(CapacityError::ObjectivePoints))?;
        merge_sorted(&base[..n], &kept[..kk], out);
        self.se_measured(len, k == fp.nx * fp.ny, se_out)
    }

    /// The standard errors after the imagined image over `fp` that changes the mean's
    /// weights by `delta_w` (transposed when [`Objective::by_columns`]), into
    /// `se_out[..|Q|]`: [`Objective::se_with_delta`] in the paper's form, the measured
    /// values with the image's predicted means appended in the measured one.
    pub fn se_after(
        &mut self,
        gp: &SparseGp<C>,
        delta_w: &[C::Real],
        fp: PixelRect,
        mask: &Mask,
        se_out: &mut [f64],
    ) -> Result<(), ObjectiveError> {
        match self.form {
            ObjectiveForm::GpMean => self.se_with_delta(gp, delta_w, se_out),
            ObjectiveForm::Measured => self.se_after_measured(gp, delta_w, fp, mask, se_out),
        }
    }

    /// The quantiles of the GP mean over the objective raster (the drone's own
    /// estimate), into `out[..|Q|]`: [`Objective::base_quantiles`] in the paper's form;
    /// in the measured one (which keeps no base mean) the mean evaluated afresh.
    pub fn mean_quantiles(
        &mut self,
        gp: &SparseGp<C>,
        out: &mut [f64],
    ) -> Result<(), ObjectiveError> {
        if self.form == ObjectiveForm::GpMean {
            return self.base_quantiles(out);
        }
        // The measured form evaluates by rows: the weights need no transposing.
        let base = C::Real::from_f64(gp.settings().prior_mean);
        self.quantiles_of_weights(gp, gp.mean_weights(), base, &mut [], out)
    }

    /// The quantiles over the objective raster's data points of the field
    /// `base + (fx (x) fy)^T w` (`w` in [`SparseGp::mean_weights`]' order: a posterior
    /// draw's weights, say), into `out[..|Q|]`. When the raster is evaluated by columns
    /// the weights are transposed into `scratch` (D long; else unused). Uses the
    /// raster's scratch grid and sort keys only: the planner's state is unchanged.
    pub fn quantiles_of_weights(
        &mut self,
        gp: &SparseGp<C>,
        w: &[C::Real],
        base: C::Real,
        scratch: &mut [C::Real],
        out: &mut [f64],
    ) -> Result<(), ObjectiveError> {
        let n = self.n_data;
        if self.by_columns {
            let (dx, dy) = (gp.axis_x().len(), gp.axis_y().len());
            let wt = scratch
                .get_mut(..dx * dy)
                .ok_or(ObjectiveError::Gp(GpError::BufferTooSmall))?;
            transpose_weights(w, dx, dy, wt);
            self.eval_grid(gp, wt, base)?;
        } else {
            self.eval_grid(gp, w, base)?;
        }
        let grid = self.grid.as_mut_slice();
        let keys = &mut self.keys.as_mut_slice()[..n];
        for (k, &g) in keys.iter_mut().zip(self.data.as_slice()) {
            *k = grid
                .get(g as usize)
                .copied()
                .unwrap_or(C::Real::NAN)
                .order_key();
        }
        radix_sort::<C::Real>(keys, &mut self.spare.as_mut_slice()[..n]);
        for (s, &k) in grid[..n].iter_mut().zip(keys.iter()) {
            *s = C::Real::from_order_key(k);
        }
        for (o, &p) in out.iter_mut().zip(self.quantiles.as_slice()) {
            *o = quantile_sorted(&grid[..n], p)?;
        }
        Ok(())
    }
}

/// How many of `k` sorted values a summary at `2^thin` with running `phase` keeps.
fn kept_count(k: usize, phase: u32, thin: u32) -> usize {
    let m = 1usize << thin;
    let first = (m - phase as usize % m) % m;
    if first >= k {
        0
    } else {
        (k - 1 - first) / m + 1
    }
}

/// Every `2^thin`-th of the sorted `values` from `phase` (values since the last kept
/// one) into `out`: how many, and the phase after.
fn thin_values<R: Copy>(values: &[R], phase: u32, thin: u32, out: &mut [R]) -> (usize, u32) {
    let mask = (1u32 << thin) - 1;
    let (mut kk, mut phase) = (0, phase & mask);
    for &v in values {
        if phase == 0 {
            if let Some(o) = out.get_mut(kk) {
                *o = v;
                kk += 1;
            }
        }
        phase = (phase + 1) & mask;
    }
    (kk, phase)
}

/// Sorts a few values (an image's) ascending by insertion.
fn sort_small<R: Real>(v: &mut [R]) {
    for i in 1..v.len() {
        let x = v[i];
        let mut j = i;
        while j > 0 && v[j - 1] > x {
            v[j] = v[j - 1];
            j -= 1;
        }
        v[j] = x;
    }
}

/// Merges the ascending `a` and `b` into `out` (`a.len() + b.len()` long).
fn merge_sorted<R: Real>(a: &[R], b: &[R], out: &mut [R]) {
    let (mut i, mut j) = (0, 0);
    for o in out.iter_mut() {
        let take_a = match (a.get(i), b.get(j)) {
            (Some(x), Some(y)) => x <= y,
            (Some(_), None) => true,
            _ => false,
        };
        if take_a {
            *o = a[i];
            i += 1;
        } else if let Some(&y) = b.get(j) {
            *o = y;
            j += 1;
        }
    }
}

/// `wt[b dx + a] = w[a dy + b]`: weights of `dx x dy` features (x-major) made y-major.
pub fn transpose_weights<R: Real>(w: &[R], dx: usize, dy: usize, wt: &mut [R]) {
    for (a, row) in w.chunks_exact(dy.max(1)).take(dx).enumerate() {
        for (b, &v) in row.iter().enumerate() {
            if let Some(t) = wt.get_mut(b * dx + a) {
                *t = v;
            }
        }
    }
}

/// Sorts `keys` ascending, exactly as a comparison sort would: a least-significant-digit
/// radix sort on the top 16 (32-bit keys) or 24 (64-bit) bits of `key - min`, in passes
/// of 8 bits through `spare` (the same length; a pass skipped when every key shares its
/// digit), which leaves only keys alike in those bits out of order, then an insertion
/// pass that orders those (they are adjacent and few). Taking the digits relative to the
/// smallest key, below the highest bit the keys differ in, spends the passes on the bits
/// that tell the imagined means apart (a lake's means share their sign, exponent and
/// leading mantissa bits). No comparison sort's O(n log n) wide compares: on a 32-bit
/// core the step's largest cost.
fn radix_sort<R: Real>(keys: &mut [R::Key], spare: &mut [R::Key]) {
    /// Most digits of 8 bits the radix sort orders by (from the highest bit keys differ
    /// in): 2 for 32-bit keys, 3 for 64-bit ones. A mean that dips below zero puts its
    /// keys far below the positive ones (the sign flips the key's top bit), so the span
    /// then runs over 2^63 for `f64`: its top 16 bits would leave 32 buckets per
    /// octave of the positive values and a long insertion pass; 24 bits leave 8 K.
    /// For `f32` 16 bits of a 2^31 span still give 256 per octave.
    const RADIX_PASSES: usize = 3;
    let passes = if R::BITS > 32 { 3 } else { 2 };
    let n = keys.len().min(spare.len());
    let keys = &mut keys[..n];
    let (Some(&first), true) = (keys.first(), n <= u16::MAX as usize) else {
        // Counts are u16: more keys than that (never on an objective raster) take the
        // comparison sort.
        keys.sort_unstable();
        return;
    };
    let (lo, hi) = keys
        .iter()
        .fold((first, first), |(lo, hi), &k| (lo.min(k), hi.max(k)));
    let bits = R::key_span_bits(lo, hi);
    if bits == 0 {
        return;
    }
    let low = bits.saturating_sub(8 * passes as u32);
    let shifts: [u32; RADIX_PASSES] = [low, low + 8, low + 16];
    // One pass counts every digit; then one scatter per digit that is not the same for
    // all keys.
    let mut count = [[0u16; 257]; RADIX_PASSES];
    let (count, shifts) = (&mut count[..passes], &shifts[..passes]);
    for &k in keys.iter() {
        for (c, &shift) in count.iter_mut().zip(shifts) {
            c[R::digit(k, lo, shift) + 1] += 1;
        }
    }
    let (mut src, mut dst) = (&mut keys[..], &mut spare[..n]);
    let mut in_spare = false;
    for (count, &shift) in count.iter_mut().zip(shifts) {
        if count.iter().any(|&c| c as usize == n) {
            continue;
        }
        for d in 1..257 {
            count[d] += count[d - 1];
        }
        for &k in src.iter() {
            let d = R::digit(k, lo, shift);
            if let Some(slot) = dst.get_mut(count[d] as usize) {
                *slot = k;
            }
            count[d] += 1;
        }
        core::mem::swap(&mut src, &mut dst);
        in_spare = !in_spare;
    }
    if in_spare {
        dst.copy_from_slice(src);
    }
    insertion_pass(keys);
}

/// Sorts keys that are in order but for runs of a few (what the radix passes leave:
/// keys alike in the bits they sorted by; none when those were all the bits the keys
/// differ in, and the pass then only checks). O(n) then; many keys out of order would
/// make it quadratic, so past `4 n` moves it finishes with a comparison sort (the same
/// result).
fn insertion_pass<K: Copy + Ord>(keys: &mut [K]) {
    let n = keys.len();
    let mut moves = 0;
    let mut i = 1;
    while i < n {
        // Skip the keys in order (nearly all) in a tight scan: one load and one compare
        // each. `keys[..i]` is sorted, so its largest key is `keys[i - 1]`.
        let Some(run) = keys
            .get(i - 1..)
            .and_then(|rest| rest.windows(2).position(|w| w[1] < w[0]))
        else {
            return;
        };
        i += run;
        let Some(&k) = keys.get(i) else {
            return;
        };
        let mut j = i;
        while let Some(&prev) = keys.get(j.wrapping_sub(1)) {
            if prev <= k {
                break;
            }
            keys[j] = prev;
            j -= 1;
        }
        keys[j] = k;
        moves += i - j;
        if moves > 4 * n {
            keys.sort_unstable();
            return;
        }
        i += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec::Vec;

    /// `radix_sort` orders the keys of `v` exactly as a full sort of the values does,
    /// in `f64` and (the values rounded) in `f32`.
    fn check_sorted(v: &[f64]) {
        check_sorted_in::<f64>(v);
        check_sorted_in::<f32>(v);
    }

    fn check_sorted_in<R: Real>(v: &[f64]) {
        let v: Vec<R> = v.iter().map(|&x| R::from_f64(x)).collect();
        let mut want = v.clone();
        want.sort_by_key(|x| x.order_key());
        let mut keys: Vec<R::Key> = v.iter().map(|&x| x.order_key()).collect();
        let mut spare = std::vec![R::Key::ZERO; keys.len()];
        radix_sort::<R>(&mut keys, &mut spare);
        let want: Vec<R::Key> = want.iter().map(|x| x.order_key()).collect();
        assert_eq!(keys, want, "{v:?}");
    }

    #[test]
    fn order_keys_sort_as_total_cmp() {
        let xs = [
            -3.5,
            -0.0,
            0.0,
            1e-300,
            2.0,
            f64::MAX,
            -f64::MAX,
            f64::INFINITY,
            f64::NAN,
        ];
        for a in xs {
            for b in xs {
                let want = a.total_cmp(&b);
                assert_eq!(want, a.order_key().cmp(&b.order_key()), "{a} {b}");
            }
        }
    }

    #[test]
    fn radix_sort_matches_a_full_sort() {
        // A scrambled 0..97 (40 is a unit mod the prime 97), then clustered and tied
        // values, signed zeros, a wide range and non-finite values; values that share
        // their keys' top bits (a few pairs, and 300 of them: the fallback), and a
        // lake-like field of 625 means.
        let spread: Vec<f64> = (0..97).map(|k| ((k * 40) % 97) as f64).collect();
        let clustered: Vec<f64> = (0..300)
            .map(|k| {
                if k % 7 == 0 {
                    0.5 + k as f64
                } else {
                    1e-9 * ((k * 13) % 29) as f64
                }
            })
            .collect();
        let zeros = [0.0, -0.0, 1.0, -0.0, 0.0, -1.0, 0.0, 0.0, -0.0];
        let wide = [f64::MAX, -f64::MAX, 0.0, 1.0, -1.0, f64::MIN_POSITIVE, 3.0];
        let odd = [1.0, f64::NAN, f64::INFINITY, -2.0, f64::NEG_INFINITY, 0.5];
        let pairs: Vec<f64> = (0..60)
            .map(|k| 0.25 + (k / 2) as f64 * 1e-3 + ((k * 7) % 2) as f64 * 1e-13)
            .rev()
            .collect();
        let alike: Vec<f64> = (0..300)
            .map(|k| 1.0 + ((k * 41) % 300) as f64 * 1e-14)
            .collect();
        let lake: Vec<f64> = (0..625)
            .map(|k| {
                let (i, j) = ((k % 25) as f64, (k / 25) as f64);
                0.4 + 0.3 * libm::sin(i / 4.0) * libm::cos(j / 5.0) - 1e-3 * ((k * 37) % 11) as f64
            })
            .collect();
        let cases: [&[f64]; 8] = [
            &spread, &clustered, &zeros, &wide, &odd, &pairs, &alike, &lake,
        ];
        for v in cases {
            check_sorted(v);
        }
        check_sorted(&[]);
        check_sorted(&[2.0]);
        check_sorted(&[0.375; 40]);
        // Keys that differ only below the top 16 bits of their span, and more keys than
        // the u16 counts hold (the comparison sort).
        let close: Vec<f64> = (0..500)
            .map(|k| 0.5 + ((k * 37) % 500) as f64 * 1e-9)
            .chain([0.25, 0.75])
            .collect();
        check_sorted(&close);
        let many: Vec<f64> = (0..70_000).map(|k| ((k * 7919) % 70_001) as f64).collect();
        check_sorted(&many);
    }

    #[test]
    fn objective_value_is_l1_over_q_plus_variance() {
        let f = objective_value(&[0.1, 0.2, 0.3], &[0.12, 0.1, 0.3], 2.0, 0.5);
        assert!((f - ((0.02 + 0.1) / 3.0 + 1.0)).abs() < 1e-15);
    }
}
