//! Informative path planning: the lake problem on the POMCPOW solver's interface.
//!
//! * State: the drone's cell, its remaining budget, and the imagined images along the
//!   simulated path (cell and a standard-normal draw each, at most the profile's
//!   [`Capacity::DEPTH`]), plus the
//!   standard errors of the imagined mean so far. The belief itself is never copied:
//!   every imagined quantity is a low-rank correction of the drone's real belief,
//!   recomputed from the path.
//! * Actions: the neighbouring cells the drone may enter (inside the grid and its
//!   allowed region).
//! * Observation: the imagined image, drawn from the GP's predictive distribution.
//! * Reward: the quantile standard-error objective ([`crate::objective`]).
//!
//! # Imagined images
//! An imagined image over cell `c` is absorbed as its *footprint mean*: one scalar
//! observation `y = a_c^T v + e` of the mean of the latent field over the image's data
//! pixels, with noise variance `sigma^2 / n_c`. At the paper's scales the 25 pixels of an
//! image span 3.2 m x 2.4 m, a quarter of the 12 m lengthscale (prior correlation above
//! 0.96 across the footprint), so almost all of an image's information is its mean; the
//! exact 25-pixel update is what real images get. This makes imagining rank one.
//!
//! # The cell cache and the path conditioning
//! Once per planning step, the first time the search reaches a cell `i`, it caches
//! `g_i = A^-1 a_i` (one pair of triangular solves) and the row `G_ij = a_i^T g_j` of the
//! cached cells' footprint-mean covariances (`i + 1` dot products). An imagined path of
//! `k` images then works in the `k`-dimensional span of its cells' `g`: a Gram-Schmidt
//! of the `k x k` block of `G` (`O(k^3)` scalars) gives each image's posterior variance
//! and the mean-weight change `sum_j beta_j g_j` (`k D` multiply-adds), and one grid
//! evaluation of that change feeds the objective. `a` itself is not kept (it was half
//! the cache: 41 x 1,232 B on the paper's settings), and `g` is stored as `f32` (its
//! rounding, 6e-8 relative, is far below anything the objective resolves; it changes a
//! planned path only rarely, 3 of the default study's 2,760 missions, see the README);
//! the products are taken in `f64`. The variance term is `n_c` times the posterior variance of the
//! footprint mean, a lower bound on the pixels' summed variance that is within a few
//! per cent of it at these scales.
//!
//! `Imagine::Mean` draws no noise (the imagined image equals the predicted mean); then
//! the GP mean does not move and only the variance term rewards a stop. The default,
//! `Imagine::Sample`, draws from the predictive distribution.

use crate::capacity::{Capacity, CapacityError, Host, Storage, Zeroed};
use crate::config::{MAX_DRONES, MAX_GRID_SIDE, MAX_QUANTILES};
use crate::geometry::{Cell, Mask, Move, Workspace};
use crate::gp::{AxisTable, SparseGp, MAX_AXIS};
use crate::objective::{
    objective_value_in, transpose_weights, Objective, ObjectiveError, ObjectiveForm,
};
use crate::pomcpow::Problem;
use crate::probe::{within, NoProbe, Phase, Probe};
use crate::real::Real;
use crate::rng::standard_normal_in;
use rand_xoshiro::Xoshiro256PlusPlus;

/// How imagined images are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Imagine {
    /// A draw from the GP's predictive distribution (mean plus predictive noise).
    Sample,
    /// The predicted mean (no draw).
    Mean,
}

/// A simulated state of the drone; `C` sets the path's and the quantiles' capacity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IppState<C: Capacity = Host> {
    /// Where the drone is.
    pub cell: Cell,
    /// Steps it may still take.
    pub budget: u16,
    /// Imagined images so far on this simulated path.
    pub depth: u8,
    /// The imagined images, `slots[..depth]` and `draws[..depth]` ([`Capacity::DEPTH`] at
    /// most): their cells' cache slots and their standard-normal draws, in two arrays so
    /// that a tree particle carries no padding (16 B less each).
    pub slots: C::PathSlots,
    /// See [`IppState::slots`].
    pub draws: C::PathDraws,
    /// Standard errors of the imagined mean after the path, one per quantile.
    pub se: C::QuantilesF32,
}

const NO_SLOT: u8 = u8::MAX;

/// Images on one imagined path: the path's and the new one.
const MAX_PATH: usize = crate::config::MAX_DEPTH + 1;

/// Cells allowed to a drone (its partition; all cells by default). 512 bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct CellSet {
    words: [u64; MAX_GRID_SIDE * MAX_GRID_SIDE / 64],
}

impl CellSet {
    /// Every cell allowed.
    pub const ALL: Self = Self {
        words: [u64::MAX; MAX_GRID_SIDE * MAX_GRID_SIDE / 64],
    };
    /// No cell allowed.
    pub const NONE: Self = Self {
        words: [0; MAX_GRID_SIDE * MAX_GRID_SIDE / 64],
    };

    fn bit(cell: Cell) -> (usize, u64) {
        let k = cell.row as usize * MAX_GRID_SIDE + cell.col as usize;
        (k / 64, 1u64 << (k % 64))
    }

    /// Allows or forbids `cell` (cells beyond `MAX_GRID_SIDE` are ignored).
    pub fn set(&mut self, cell: Cell, allowed: bool) {
        let (w, b) = Self::bit(cell);
        if let Some(word) = self.words.get_mut(w) {
            if allowed {
                *word |= b;
            } else {
                *word &= !b;
            }
        }
    }

    /// True when `cell` is allowed.
    pub fn contains(&self, cell: Cell) -> bool {
        let (w, b) = Self::bit(cell);
        self.words.get(w).is_some_and(|word| word & b != 0)
    }
}

/// A drone's share of the lake in a team: the Voronoi region of its start among the
/// team's starts (cell centres, Euclidean metres; ties to the lower index, as the
/// partitioned communication mode's regions). Imagined images outside the share have
/// their reward scaled by `outside_weight`, so drones that rarely hear each other stop
/// imaging what a teammate will (every drone knows the team's starts: they are the
/// mission plan). `outside_weight = 1` ([`TeamShare::NONE`], the default) is the paper's
/// planner, bit for bit. Kept as the starts' lake cells, so it holds on a window that
/// moves: 40 bytes, whatever the lake, held once (in the drone's settings; the planner
/// borrows it). [`TeamShare::NONE`] is all zero bytes (the weight is kept as its
/// discount, `1 - outside_weight`), so a drone's empty state stays zero-initialised (in
/// `.bss` on a chip, not copied from flash).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TeamShare {
    starts: [Cell; MAX_DRONES],
    n: u8,
    own: u8,
    /// `1 - outside_weight`: 0 weighs every image the same.
    outside_discount: f32,
}

/// Why a team share was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ShareError {
    /// No starts, more than [`MAX_DRONES`], or `own` not one of them.
    BadTeam,
    /// The weight is not in [0, 1].
    BadWeight,
}

impl TeamShare {
    /// No share: every image weighs the same (the paper's planner).
    pub const NONE: Self = Self {
        starts: [Cell::new(0, 0); MAX_DRONES],
        n: 0,
        own: 0,
        outside_discount: 0.0,
    };

    /// The weight alone, before the team's starts are known (no effect until
    /// [`TeamShare::with_team`]).
    pub fn weight_only(outside_weight: f32) -> Result<Self, ShareError> {
        if !(0.0..=1.0).contains(&outside_weight) {
            return Err(ShareError::BadWeight);
        }
        Ok(Self {
            outside_discount: 1.0 - outside_weight,
            ..Self::NONE
        })
    }

    /// This weight for drone `own` of a team starting at `starts` (lake cells, by drone
    /// index).
    pub fn with_team(&self, starts: &[Cell], own: usize) -> Result<Self, ShareError> {
        if starts.is_empty() || starts.len() > MAX_DRONES || own >= starts.len() {
            return Err(ShareError::BadTeam);
        }
        let mut s = *self;
        s.starts[..starts.len()].copy_from_slice(starts);
        (s.n, s.own) = (starts.len() as u8, own as u8);
        Ok(s)
    }

    /// The weight of images outside the share.
    pub fn outside_weight(&self) -> f32 {
        1.0 - self.outside_discount
    }

    /// The reward weight of an image at `cell` of the planning window `ws` (whose
    /// raster's origin is the window's corner in lake metres): 1 inside the share (or
    /// with no share, or a team of one), `outside_weight` outside.
    pub fn weight_at(&self, ws: &Workspace, cell: Cell) -> f64 {
        if self.n < 2 || self.outside_discount == 0.0 {
            return 1.0;
        }
        let (x, y) = ws.cell_centre_m(cell);
        let (cw, ch) = (
            ws.raster.width_m / ws.cols as f64,
            ws.raster.height_m / ws.rows as f64,
        );
        let mut best = (f64::INFINITY, 0u8);
        for (k, c) in self.starts[..self.n as usize].iter().enumerate() {
            let dx = (c.col as f64 + 0.5) * cw - x;
            let dy = (c.row as f64 + 0.5) * ch - y;
            let d = dx * dx + dy * dy;
            if d < best.0 {
                best = (d, k as u8);
            }
        }
        if best.1 == self.own {
            1.0
        } else {
            1.0 - self.outside_discount as f64
        }
    }
}

/// The IPP problem: the real belief (borrowed), the objective raster and the per-step
/// cell cache, sized by the profile `C` ([`Capacity::GRID_SIDE`],
/// [`Capacity::PLAN_CELLS`], [`Capacity::DEPTH`]). Built per planning step by
/// [`IppProblem::prepare`].
pub struct IppProblem<C: Capacity = Host> {
    ws: Workspace,
    allowed: CellSet,
    imagine: Imagine,
    variance_weight: f64,
    discount: f64,
    noise_var: f64,
    /// The GP's prior signal standard deviation (the imagined draws' scale).
    signal_sd: f64,
    /// Per-cell mean axis features over the footprint's columns / rows.
    cell_fx: AxisTable<C::GridAxis, C::Real>,
    cell_fy: AxisTable<C::GridAxis, C::Real>,
    root: Cell,
    /// Cache slot of each cell within `DEPTH` moves of the root (a `(2 DEPTH + 1)^2`
    /// square), `NO_SLOT` if not cached yet.
    slot_of: C::Slots,
    /// Per cached cell: the data pixels in its footprint, and `g = A^-1 a`
    /// (`a` its footprint-mean feature vector), `D` long, stored as `f32` (see the
    /// module docs).
    cache_n: C::CellCounts,
    cache_g: C::CellVectors,
    /// `G_ij = a_i^T A^-1 a_j` of the cached cells, packed lower-triangular: the prior
    /// covariances of their footprint means under the real belief (whitened units).
    /// Path conditioning needs nothing else of `a`.
    gram: C::CellGram,
    cached: usize,
    /// Cache misses this step (for profiling).
    pub misses: u32,
    /// Generative steps this step (for profiling).
    pub steps: u32,
}

/// Why a planning step could not be prepared.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum IppError {
    /// Depth zero or above the profile's [`Capacity::DEPTH`].
    TooDeep,
    /// The workspace does not fit the profile.
    Capacity(CapacityError),
    /// From the objective.
    Objective(ObjectiveError),
}

impl From<ObjectiveError> for IppError {
    fn from(e: ObjectiveError) -> Self {
        Self::Objective(e)
    }
}

impl<C: Capacity> IppProblem<C> {
    /// An unset problem, all zero bytes (see [`crate::drone::Drone::EMPTY`]);
    /// [`IppProblem::configure`] and [`IppProblem::prepare`] set every field before use.
    pub const EMPTY: Self = Self {
        ws: Workspace::ZERO,
        allowed: CellSet::NONE,
        imagine: Imagine::Sample,
        variance_weight: 0.0,
        discount: 0.0,
        noise_var: 0.0,
        signal_sd: 0.0,
        cell_fx: AxisTable::EMPTY,
        cell_fy: AxisTable::EMPTY,
        root: Cell::new(0, 0),
        slot_of: C::Slots::ZERO,
        cache_n: C::CellCounts::ZERO,
        cache_g: C::CellVectors::ZERO,
        gram: C::CellGram::ZERO,
        cached: 0,
        misses: 0,
        steps: 0,
    };

    /// Sets the workspace, the allowed cells and the planner's constants for a belief
    /// with `gp`'s settings. Call once per mission (and when the GP settings change).
    pub fn configure(
        &mut self,
        ws: &Workspace,
        allowed: &CellSet,
        imagine: Imagine,
        variance_weight: f64,
        discount: f64,
        gp: &SparseGp<C>,
    ) -> Result<(), IppError> {
        let gp_err = |e| IppError::Objective(ObjectiveError::Gp(e));
        if ws.cols > C::GRID_SIDE || ws.rows > C::GRID_SIDE {
            return Err(IppError::Capacity(CapacityError::GridSide));
        }
        self.ws = *ws;
        self.allowed = allowed.clone();
        self.imagine = imagine;
        self.variance_weight = variance_weight;
        self.discount = discount;
        let sd = gp.settings().noise_sd;
        self.noise_var = sd * sd;
        self.signal_sd = libm::sqrt(gp.settings().signal_var);
        // Footprint-mean axis features: average the pixel features over a cell's columns.
        let r = ws.raster;
        let mean_axis = |axis: &crate::gp::AxisFactor,
                         first: usize,
                         count: usize,
                         coord: &dyn Fn(usize) -> f64,
                         out: &mut [f64]| {
            let mut tmp = [0.0; MAX_AXIS];
            out.iter_mut().for_each(|o| *o = 0.0);
            for p in first..first + count {
                axis.eval(coord(p), &mut tmp);
                for (o, t) in out.iter_mut().zip(&tmp) {
                    *o += t / count as f64;
                }
            }
        };
        self.cell_fx
            .fill_with(ws.cols, |c, row| {
                mean_axis(gp.axis_x(), c * ws.cam_x, ws.cam_x, &|i| r.x_m(i), row)
            })
            .map_err(gp_err)?;
        self.cell_fy
            .fill_with(ws.rows, |c, row| {
                mean_axis(gp.axis_y(), c * ws.cam_y, ws.cam_y, &|j| r.y_m(j), row)
            })
            .map_err(gp_err)?;
        Ok(())
    }

    /// The cells the drone may enter.
    pub fn allowed(&self) -> &CellSet {
        &self.allowed
    }

    /// Starts a planning step from `root`: forgets the cell cache. The objective raster
    /// must already hold the real belief's base (see [`Objective::set_base`]).
    pub fn prepare(&mut self, root: Cell, depth: usize) -> Result<(), IppError> {
        if depth == 0 || depth > C::DEPTH {
            return Err(IppError::TooDeep);
        }
        self.root = root;
        self.slot_of
            .as_mut_slice()
            .iter_mut()
            .for_each(|s| *s = NO_SLOT);
        self.cached = 0;
        self.misses = 0;
        self.steps = 0;
        Ok(())
    }

    /// The root state for a drone at `cell` with `budget` steps left and the objective's
    /// base standard errors.
    pub fn root_state(&self, cell: Cell, budget: u16, objective: &Objective<C>) -> IppState<C> {
        let mut se = C::QuantilesF32::ZERO;
        for (s, b) in se.as_mut_slice().iter_mut().zip(objective.se_base()) {
            *s = *b as f32;
        }
        IppState {
            cell,
            budget,
            depth: 0,
            slots: C::PathSlots::ZERO,
            draws: C::PathDraws::ZERO,
            se,
        }
    }

    /// The footprint-mean feature vector `a_c` of `cell` into `out`, and the number of
    /// data pixels in its footprint.
    /// The cache slot of `cell`, filling it on first use (as `probe`'s
    /// [`Phase::CellSolve`]).
    fn slot(
        &mut self,
        cell: Cell,
        gp: &SparseGp<C>,
        mask: &Mask,
        transposed: bool,
        probe: &mut impl Probe,
    ) -> Option<u8> {
        let side = 2 * C::DEPTH + 1;
        let dc = cell.col as isize - self.root.col as isize + C::DEPTH as isize;
        let dr = cell.row as isize - self.root.row as isize + C::DEPTH as isize;
        if dc < 0 || dr < 0 || dc as usize >= side || dr as usize >= side {
            return None;
        }
        let k = dr as usize * side + dc as usize;
        let existing = *self.slot_of.as_slice().get(k)?;
        if existing != NO_SLOT {
            return Some(existing);
        }
        if self.cached >= C::PLAN_CELLS {
            return None;
        }
        within(probe, Phase::CellSolve, || {
            self.fill_slot(k, cell, gp, mask, transposed)
        })
    }

    /// Caches `cell` in the next free slot (`k` its place in `slot_of`), its weight
    /// vector in the objective's order (`transposed`: [`Objective::by_columns`]; one
    /// objective plans a whole step, so every slot of a step has its order).
    fn fill_slot(
        &mut self,
        k: usize,
        cell: Cell,
        gp: &SparseGp<C>,
        mask: &Mask,
        transposed: bool,
    ) -> Option<u8> {
        let (i, stride, d) = (self.cached, C::FEATURES, gp.features());
        let mut a = C::Features::ZERO;
        let a = a.as_mut_slice();
        let n = footprint_features(&self.ws, &self.cell_fx, &self.cell_fy, cell, gp, mask, a);
        let mut g = C::Features::ZERO;
        let g = g.as_mut_slice();
        g.copy_from_slice(a);
        gp.solve(g);
        let stored = self
            .cache_g
            .as_mut_slice()
            .get_mut(i * stride..i * stride + d)?;
        if transposed {
            // In the objective's transposed order (`transpose_weights`), so that an
            // imagined weight change is summed straight into it; `a` too (into `g`'s
            // place), for the Gram row below.
            let (dx, dy) = (gp.axis_x().len(), gp.axis_y().len());
            for (ix, row) in g.chunks_exact(dy.max(1)).take(dx).enumerate() {
                for (iy, v) in row.iter().enumerate() {
                    if let Some(s) = stored.get_mut(iy * dx + ix) {
                        *s = v.to_f32();
                    }
                }
            }
            transpose_weights(a, dx, dy, g);
            a[..d].copy_from_slice(&g[..d]);
        } else {
            for (s, v) in stored.iter_mut().zip(g.iter()) {
                *s = v.to_f32();
            }
        }
        // Row i of G against every cached cell, itself included: a_i^T g_j, with the
        // stored (rounded) g_j, so G is the covariance the conditioning works with.
        let cache_g = self.cache_g.as_slice();
        let row = self
            .gram
            .as_mut_slice()
            .get_mut(i * (i + 1) / 2..=i * (i + 1) / 2 + i)?;
        for (j, gij) in row.iter_mut().enumerate() {
            let gj = cache_g.get(j * stride..j * stride + d)?;
            *gij = a[..d]
                .iter()
                .zip(gj)
                .map(|(x, y)| *x * C::Real::from_f32(*y))
                .sum();
        }
        self.cache_n.as_mut_slice()[i] = n;
        let slot = i as u8;
        self.slot_of.as_mut_slice()[k] = slot;
        self.cached += 1;
        self.misses += 1;
        Some(slot)
    }

    /// `G_ij` of cache slots `i` and `j`.
    fn gram_at(&self, i: u8, j: u8) -> Option<C::Real> {
        let (i, j) = (i.max(j) as usize, i.min(j) as usize);
        self.gram.as_slice().get(i * (i + 1) / 2 + j).copied()
    }

    /// The standard-normal draw of one imagined image (0 for `Imagine::Mean`), rounded
    /// to the `f32` a state keeps of it: the image's own reward and every later image on
    /// its path see the same value.
    fn draw(&self, rng: &mut Xoshiro256PlusPlus) -> f32 {
        match self.imagine {
            Imagine::Mean => 0.0,
            Imagine::Sample => standard_normal_in::<C::Real>(rng).to_f32(),
        }
    }

    /// Imagines an image at `cell`, of standard-normal draw `z`, after the images of
    /// `s`'s path: its reward and its cell's cache slot, the standard errors after it in
    /// `se_after`.
    // Index loops over the small path matrices read as the formulas do.
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
    fn imagine_at(
        &mut self,
        s: &IppState<C>,
        cell: Cell,
        z: f32,
        gp: &SparseGp<C>,
        mask: &Mask,
        objective: &mut Objective<C>,
        share: &TeamShare,
        se_after: &mut [f64; MAX_QUANTILES],
        probe: &mut impl Probe,
    ) -> Option<(f64, u8)> {
        self.steps += 1;
        let d = gp.features();
        let stride = C::FEATURES;
        let depth = (s.depth as usize).min(C::DEPTH);
        let new_slot = self.slot(cell, gp, mask, objective.by_columns(), probe)?;
        // The images of the path, then the new one: cache slots and draws. The path's
        // algebra is in the profile's `Real` (`f32` on a chip: it is a few hundred
        // operations per image, software calls where `f64` is not in the FPU).
        let zero = C::Real::ZERO;
        let mut slots = [0u8; MAX_PATH];
        let mut zs = [zero; MAX_PATH];
        for ((slot, z), (&s_in, &z_in)) in slots
            .iter_mut()
            .zip(zs.iter_mut())
            .zip(s.slots.as_slice().iter().zip(s.draws.as_slice()))
        {
            (*slot, *z) = (s_in, C::Real::from_f32(z_in));
        }
        *slots.get_mut(depth)? = new_slot;
        let k = depth + 1;
        // G between the path's cells.
        let mut g_path = [[zero; MAX_PATH]; MAX_PATH];
        for i in 0..k {
            for j in 0..=i {
                let v = self.gram_at(slots[i], slots[j])?;
                g_path[i][j] = v;
                g_path[j][i] = v;
            }
        }
        // Path conditioning (sequential Gram-Schmidt of the imagined observations): the
        // whitened posterior weight direction of image i given images 0..i is
        // u_i = sum_j r[i][j] g_j, with
        //   c_i = e_i - sum_{l<i} r_l (r_l^T G e_i),   var_i = c_i^T G e_i  (>= 0),
        //   r_i = c_i / sqrt(var_i + sigma^2 / n_i);
        // `var_i` is the posterior variance of image i's footprint mean. The mean weight
        // change is sig * sum_i z_i u_i. All-land footprints carry no information.
        let mut r = [[zero; MAX_PATH]; MAX_PATH];
        let mut beta = [zero; MAX_PATH];
        let cache_n = self.cache_n.as_slice();
        let mut last = (zero, 0u16);
        for i in 0..k {
            let n = *cache_n.get(slots[i] as usize)?;
            if n == 0 {
                continue;
            }
            let mut c = [zero; MAX_PATH];
            c[i] = C::Real::ONE;
            for l in 0..i {
                let proj: C::Real = (0..=l).map(|j| r[l][j] * g_path[j][i]).sum();
                for j in 0..=l {
                    c[j] -= proj * r[l][j];
                }
            }
            let var_i = (0..=i)
                .map(|j| c[j] * g_path[j][i])
                .sum::<C::Real>()
                .max(zero);
            let noise = C::Real::from_f64(self.noise_var) / C::Real::from_f64(n as f64);
            let inv = C::Real::ONE / (var_i + noise).sqrt();
            for j in 0..=i {
                r[i][j] = c[j] * inv;
            }
            if i < depth {
                for j in 0..=i {
                    beta[j] += zs[i] * r[i][j];
                }
            } else {
                last = (var_i, n);
            }
        }
        let z = C::Real::from_f32(z);
        for j in 0..k {
            beta[j] += z * r[depth][j];
        }
        let sig = C::Real::from_f64(self.signal_sd);
        let mut delta = C::Features::ZERO;
        let delta = &mut delta.as_mut_slice()[..d];
        // delta = sig sum_j beta_j g_j, in the objective's order (the cache's).
        let cache_g = self.cache_g.as_slice();
        for j in 0..k {
            let b = sig * beta[j];
            let start = slots[j] as usize * stride;
            let gj = cache_g.get(start..start + d)?;
            for (dl, x) in delta.iter_mut().zip(gj) {
                *dl += b * C::Real::from_f32(*x);
            }
        }
        let variance_weight = self.variance_weight;
        let q = objective.quantiles().len();
        let fp = self.ws.footprint_rect(cell);
        within(probe, Phase::Objective, || {
            objective.se_after(gp, delta, fp, mask, &mut se_after[..q])
        })
        .ok()?;
        // Before: the paper's form, the mean after the path so far (the state's); the
        // measured form, the values really measured (each image of a simulated path is
        // scored against them, its means conditioned on the path before it), rounded as
        // the root state rounds them.
        let mut before = [0.0; MAX_QUANTILES];
        if objective.form() == ObjectiveForm::Measured {
            for (b, s) in before.iter_mut().zip(objective.se_base()) {
                *b = *s as f32 as f64;
            }
        } else {
            for (b, s) in before.iter_mut().zip(s.se.as_slice()) {
                *b = *s as f64;
            }
        }
        let (var_mean, n) = last;
        let reward = objective_value_in::<C::Real>(
            &before[..q],
            &se_after[..q],
            n as f64 * var_mean.to_f64(),
            variance_weight,
        );
        Some((reward * share.weight_at(&self.ws, cell), new_slot))
    }
}

impl<C: Capacity, P: Probe> IppView<'_, C, P> {
    /// `s --a-->` before its image is imagined: the new cell, one step less budget, and
    /// the image's draw appended to the path (its slot unset, the standard errors still
    /// those before it), with the draw, the observation.
    fn next_state(
        &mut self,
        s: &IppState<C>,
        a: Cell,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (IppState<C>, f32) {
        let z = self.problem.draw(rng);
        let mut next = *s;
        next.cell = a;
        next.budget = s.budget.saturating_sub(1);
        let k = s.depth as usize;
        if let (Some(slot), Some(draw)) = (
            next.slots.as_mut_slice().get_mut(k),
            next.draws.as_mut_slice().get_mut(k),
        ) {
            (*slot, *draw) = (NO_SLOT, z);
        }
        next.depth = s.depth.saturating_add(1).min(C::DEPTH as u8);
        (next, z)
    }

    /// The imagined image of `s --a-->` with draw `z`, as `probe`'s [`Phase::Imagine`]:
    /// its reward and the standard errors after it.
    fn imagine(
        &mut self,
        s: &IppState<C>,
        a: Cell,
        z: f32,
        se: &mut [f64; MAX_QUANTILES],
    ) -> Option<(f64, u8)> {
        self.probe.enter(Phase::Imagine);
        let imagined = self.problem.imagine_at(
            s,
            a,
            z,
            self.gp,
            self.mask,
            self.objective,
            self.share,
            se,
            &mut self.probe,
        );
        self.probe.exit(Phase::Imagine);
        imagined
    }
}

/// The footprint-mean feature vector `a_c` of `cell` into `out` (from the per-cell mean
/// axis tables when the footprint is all data), and the number of data pixels in it.
fn footprint_features<C: Capacity>(
    ws: &Workspace,
    cell_fx: &AxisTable<C::GridAxis, C::Real>,
    cell_fy: &AxisTable<C::GridAxis, C::Real>,
    cell: Cell,
    gp: &SparseGp<C>,
    mask: &Mask,
    out: &mut [C::Real],
) -> u16 {
    let (dx, dy) = (gp.axis_x().len(), gp.axis_y().len());
    let s = C::Real::from_f64(libm::sqrt(gp.settings().signal_var));
    let raster = ws.raster;
    let mut n = 0u16;
    let mut all = true;
    for (i, j) in ws.footprint(cell) {
        if mask.is_no_data(raster.index(i, j)) {
            all = false;
        } else {
            n += 1;
        }
    }
    if all {
        let (fx, fy) = (
            cell_fx.row(cell.col as usize),
            cell_fy.row(cell.row as usize),
        );
        crate::gp::outer(&fx[..dx], &fy[..dy], s, &mut out[..dx * dy]);
        return n;
    }
    out.iter_mut().for_each(|o| *o = C::Real::ZERO);
    if n == 0 {
        return 0;
    }
    let n_real = C::Real::from_f64(n as f64);
    let data = ws
        .footprint(cell)
        .filter(|&(i, j)| !mask.is_no_data(raster.index(i, j)))
        .map(|(i, j)| (raster.x_m(i), raster.y_m(j)));
    let summed = gp.for_each_feature_vector(data, |phi| {
        for (o, p) in out.iter_mut().zip(&phi[..dx * dy]) {
            *o += *p / n_real;
        }
    });
    if summed.is_err() {
        out.iter_mut().for_each(|o| *o = C::Real::ZERO);
    }
    n
}

/// The cells one move from `cell` that are in the workspace and in `allowed`, in
/// [`Move::ALL`] order, into `out`; returns how many (at most 4, and `out.len()`): a
/// drone's actions, for the core's planning problem and any other (the exact reference).
pub fn allowed_moves(ws: &Workspace, allowed: &CellSet, cell: Cell, out: &mut [Cell]) -> usize {
    let mut n = 0;
    for mv in Move::ALL {
        if let Some(c) = ws.step(cell, mv) {
            if allowed.contains(c) {
                if let Some(o) = out.get_mut(n) {
                    *o = c;
                    n += 1;
                }
            }
        }
    }
    n
}

/// The problem as the solver sees it: the IPP problem with the borrowed real belief, and
/// the probe told of each generative step ([`NoProbe`] unless profiling).
pub struct IppView<'a, C: Capacity = Host, P: Probe = NoProbe> {
    /// The per-step problem state.
    pub problem: &'a mut IppProblem<C>,
    /// The real belief (read only).
    pub gp: &'a SparseGp<C>,
    /// The no-data mask.
    pub mask: &'a Mask,
    /// The objective raster holding the real belief's base.
    pub objective: &'a mut Objective<C>,
    /// The drone's share of the lake in its team ([`TeamShare::NONE`]: none).
    pub share: &'a TeamShare,
    /// Told of [`Phase::Imagine`], [`Phase::CellSolve`] and [`Phase::Objective`].
    pub probe: P,
}

impl<C: Capacity, P: Probe> Problem for IppView<'_, C, P> {
    type State = IppState<C>;
    type Action = Cell;
    type Obs = f32;

    fn discount(&self) -> f64 {
        self.problem.discount
    }

    fn is_terminal(&self, s: &IppState<C>) -> bool {
        s.budget == 0 || s.depth as usize >= C::DEPTH
    }

    fn actions(&self, s: &IppState<C>, out: &mut [Cell]) -> usize {
        allowed_moves(&self.problem.ws, &self.problem.allowed, s.cell, out)
    }

    fn step(
        &mut self,
        s: &IppState<C>,
        a: Cell,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (IppState<C>, f32, f64) {
        let (mut next, z) = self.next_state(s, a, rng);
        let r = self.complete(&mut next);
        (next, z, r)
    }

    fn step_deferred(
        &mut self,
        s: &IppState<C>,
        a: Cell,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Option<(IppState<C>, f32)> {
        Some(self.next_state(s, a, rng))
    }

    /// Imagines the image `next_state` drew: its cell's slot and the standard errors
    /// after it go into `sp`, and its reward is returned. An image outside the cache
    /// (cannot happen within the planning depth) or an objective error gives no reward,
    /// and the image's slot stays unset (the path's later images get none either).
    fn complete(&mut self, sp: &mut IppState<C>) -> f64 {
        let Some(k) = (sp.depth as usize).checked_sub(1) else {
            return 0.0;
        };
        let Some(&z) = sp.draws.as_slice().get(k) else {
            return 0.0;
        };
        // The state before the image: the same path arrays, one image shorter, with the
        // standard errors before it (`next_state` kept them).
        let before = IppState {
            depth: k as u8,
            ..*sp
        };
        let mut se = [0.0; MAX_QUANTILES];
        let Some((reward, new_slot)) = self.imagine(&before, sp.cell, z, &mut se) else {
            return 0.0;
        };
        if let Some(slot) = sp.slots.as_mut_slice().get_mut(k) {
            *slot = new_slot;
        }
        for (n, v) in sp.se.as_mut_slice().iter_mut().zip(&se) {
            *n = *v as f32;
        }
        reward
    }

    fn obs_weight(&self, _s: &IppState<C>, _a: Cell, _sp: &IppState<C>, _o: &f32) -> f64 {
        1.0
    }

    fn estimate_value(
        &mut self,
        s: &IppState<C>,
        depth: usize,
        rng: &mut Xoshiro256PlusPlus,
    ) -> f64 {
        crate::pomcpow::random_rollout(self, s, depth, rng)
    }
}
