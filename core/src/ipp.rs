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
//! exact 25-pixel update is what real images get. This makes imagining rank one: with
//! `g_c = A^-1 a_c` cached per cell once per planning step (one pair of triangular
//! solves), an imagined image at depth `k` costs `O(k D)` for the path conditioning plus
//! one grid evaluation of the mean change. The variance term is `n_c` times the posterior
//! variance of the footprint mean, a lower bound on the pixels' summed variance that is
//! within a few per cent of it at these scales.
//!
//! `Imagine::Mean` draws no noise (the imagined image equals the predicted mean); then
//! the GP mean does not move and only the variance term rewards a stop. The default,
//! `Imagine::Sample`, draws from the predictive distribution.

use crate::capacity::{Capacity, CapacityError, Host, Storage, Zeroed};
use crate::config::{MAX_GRID_SIDE, MAX_QUANTILES};
use crate::geometry::{Cell, Mask, Move, Workspace};
use crate::gp::{AxisTable, SparseGp, MAX_AXIS};
use crate::objective::{objective_value, Objective, ObjectiveError};
use crate::pomcpow::Problem;
use rand_core::RngCore;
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

/// One imagined image on a simulated path.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Imagined {
    /// Index of the cell in the plan cache.
    pub slot: u8,
    /// The standard-normal draw that made the image (0 for `Imagine::Mean`).
    pub z: f32,
}

impl Zeroed for Imagined {
    const ZERO: Self = Self { slot: 0, z: 0.0 };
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
    /// The imagined images, `path[..depth]` ([`Capacity::DEPTH`] at most).
    pub path: C::Path,
    /// Standard errors of the imagined mean after `path`, one per quantile.
    pub se: C::QuantilesF32,
}

const NO_SLOT: u8 = u8::MAX;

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
    /// Per-cell mean axis features over the footprint's columns / rows.
    cell_fx: AxisTable<C::GridAxis>,
    cell_fy: AxisTable<C::GridAxis>,
    root: Cell,
    /// Cache slot of each cell within `DEPTH` moves of the root (a `(2 DEPTH + 1)^2`
    /// square), `NO_SLOT` if not cached yet.
    slot_of: C::Slots,
    /// Per cached cell: the cell, the data pixels in its footprint, the footprint-mean
    /// feature vector `a` (kept: shoreline footprints cost 25 feature evaluations to
    /// rebuild) and `g = A^-1 a`, each `D` long.
    cache_cell: C::CellKeys,
    cache_n: C::CellCounts,
    cache_a: C::CellVectors,
    cache_g: C::CellVectors,
    cached: usize,
    /// Path-conditioning scratch (`u_i` rows, `D` long each), kept here so a step does
    /// not zero 6 KB of stack each time; rows are written before they are read.
    scratch_u: C::PathVectors,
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
        cell_fx: AxisTable::EMPTY,
        cell_fy: AxisTable::EMPTY,
        root: Cell::new(0, 0),
        slot_of: C::Slots::ZERO,
        cache_cell: C::CellKeys::ZERO,
        cache_n: C::CellCounts::ZERO,
        cache_a: C::CellVectors::ZERO,
        cache_g: C::CellVectors::ZERO,
        cached: 0,
        scratch_u: C::PathVectors::ZERO,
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
            path: C::Path::ZERO,
            se,
        }
    }

    /// The footprint-mean feature vector `a_c` of `cell` into `out`, and the number of
    /// data pixels in its footprint.
    /// The cache slot of `cell`, filling it on first use.
    fn slot(&mut self, cell: Cell, gp: &SparseGp<C>, mask: &Mask) -> Option<u8> {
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
        let d = C::FEATURES;
        let range = self.cached * d..(self.cached + 1) * d;
        let a = self.cache_a.as_mut_slice().get_mut(range.clone())?;
        let n = footprint_features(&self.ws, &self.cell_fx, &self.cell_fy, cell, gp, mask, a);
        let g = self.cache_g.as_mut_slice().get_mut(range)?;
        g.copy_from_slice(a);
        gp.solve(g);
        self.cache_cell.as_mut_slice()[self.cached] = cell;
        self.cache_n.as_mut_slice()[self.cached] = n;
        let slot = self.cached as u8;
        self.slot_of.as_mut_slice()[k] = slot;
        self.cached += 1;
        self.misses += 1;
        Some(slot)
    }

    /// Imagines an image at `cell` after the images `path` and returns
    /// `(reward, z, se_after)`. `z` is drawn from `rng` unless `Imagine::Mean`.
    #[allow(clippy::too_many_arguments)]
    fn imagine_at(
        &mut self,
        s: &IppState<C>,
        cell: Cell,
        gp: &SparseGp<C>,
        mask: &Mask,
        objective: &mut Objective<C>,
        rng: &mut Xoshiro256PlusPlus,
        se_after: &mut [f64; MAX_QUANTILES],
    ) -> Option<(f64, Imagined)> {
        self.steps += 1;
        let d = gp.features();
        // Cache and path rows are `C::FEATURES` apart; the belief uses the first `d`.
        let stride = C::FEATURES;
        let depth = (s.depth as usize).min(C::DEPTH);
        let new_slot = self.slot(cell, gp, mask)?;
        // Path conditioning: u_i = g'_i / sqrt(S'_i), g'_i = g_i - sum_{l<i} u_l (u_l^T a_i).
        let (noise_var, imagine, variance_weight) =
            (self.noise_var, self.imagine, self.variance_weight);
        let (cache_a, cache_g, cache_n) = (
            self.cache_a.as_slice(),
            self.cache_g.as_slice(),
            self.cache_n.as_slice(),
        );
        let u = self.scratch_u.as_mut_slice();
        let mut delta = C::Features::ZERO;
        let delta = delta.as_mut_slice();
        let mut last = (0.0, 0u16);
        let path = s.path.as_slice();
        for step in 0..=depth {
            let (slot, z) = if step < depth {
                let im = path.get(step)?;
                (im.slot, im.z as f64)
            } else {
                (new_slot, 0.0)
            };
            let slot = slot as usize;
            let n = *cache_n.get(slot)?;
            let (head, tail) = u.split_at_mut(step * stride);
            let ui = tail.get_mut(..d)?;
            if n == 0 {
                // An all-land footprint carries no information: its row is zero.
                ui.iter_mut().for_each(|x| *x = 0.0);
                if step == depth {
                    last = (0.0, 0);
                }
                continue;
            }
            let a = cache_a.get(slot * stride..slot * stride + d)?;
            ui.copy_from_slice(cache_g.get(slot * stride..slot * stride + d)?);
            for ul in head.chunks_exact(stride) {
                let ul = &ul[..d];
                let proj: f64 = ul.iter().zip(a).map(|(x, y)| x * y).sum();
                for (x, y) in ui.iter_mut().zip(ul) {
                    *x -= proj * y;
                }
            }
            let var_mean: f64 = ui.iter().zip(a).map(|(x, y)| x * y).sum::<f64>().max(0.0);
            let s_pred = var_mean + noise_var / n as f64;
            let inv = 1.0 / libm::sqrt(s_pred);
            ui.iter_mut().for_each(|x| *x *= inv);
            if step < depth {
                for (dl, x) in delta[..d].iter_mut().zip(ui.iter()) {
                    *dl += x * z;
                }
            } else {
                last = (var_mean, n);
            }
        }
        let z = match imagine {
            Imagine::Mean => 0.0,
            Imagine::Sample => standard_normal(rng),
        };
        let sig = libm::sqrt(gp.settings().signal_var);
        let un = u.get(depth * stride..depth * stride + d)?;
        for (dl, x) in delta[..d].iter_mut().zip(un) {
            *dl = sig * (*dl + x * z);
        }
        let q = objective.quantiles().len();
        objective
            .se_with_delta(gp, &delta[..d], &mut se_after[..q])
            .ok()?;
        let mut before = [0.0; MAX_QUANTILES];
        for (b, s) in before.iter_mut().zip(s.se.as_slice()) {
            *b = *s as f64;
        }
        let (var_mean, n) = last;
        let reward = objective_value(
            &before[..q],
            &se_after[..q],
            n as f64 * var_mean,
            variance_weight,
        );
        Some((
            reward,
            Imagined {
                slot: new_slot,
                z: z as f32,
            },
        ))
    }
}

/// The footprint-mean feature vector `a_c` of `cell` into `out` (from the per-cell mean
/// axis tables when the footprint is all data), and the number of data pixels in it.
fn footprint_features<C: Capacity>(
    ws: &Workspace,
    cell_fx: &AxisTable<C::GridAxis>,
    cell_fy: &AxisTable<C::GridAxis>,
    cell: Cell,
    gp: &SparseGp<C>,
    mask: &Mask,
    out: &mut [f64],
) -> u16 {
    let (dx, dy) = (gp.axis_x().len(), gp.axis_y().len());
    let s = libm::sqrt(gp.settings().signal_var);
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
    out.iter_mut().for_each(|o| *o = 0.0);
    if n == 0 {
        return 0;
    }
    let mut phi = C::Features::ZERO;
    let phi = phi.as_mut_slice();
    for (i, j) in ws.footprint(cell) {
        if mask.is_no_data(raster.index(i, j)) {
            continue;
        }
        if gp.feature_vector(raster.x_m(i), raster.y_m(j), phi).is_ok() {
            for (o, p) in out.iter_mut().zip(&phi[..dx * dy]) {
                *o += p / n as f64;
            }
        }
    }
    n
}

/// A standard normal draw (Box-Muller on two 53-bit uniforms).
pub fn standard_normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    let u1 = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * core::f64::consts::PI * u2)
}

/// The problem as the solver sees it: the IPP problem with the borrowed real belief.
pub struct IppView<'a, C: Capacity = Host> {
    /// The per-step problem state.
    pub problem: &'a mut IppProblem<C>,
    /// The real belief (read only).
    pub gp: &'a SparseGp<C>,
    /// The no-data mask.
    pub mask: &'a Mask,
    /// The objective raster holding the real belief's base.
    pub objective: &'a mut Objective<C>,
}

impl<C: Capacity> Problem for IppView<'_, C> {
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
        let mut n = 0;
        for mv in Move::ALL {
            if let Some(c) = self.problem.ws.step(s.cell, mv) {
                if self.problem.allowed.contains(c) {
                    if let Some(o) = out.get_mut(n) {
                        *o = c;
                        n += 1;
                    }
                }
            }
        }
        n
    }

    fn step(
        &mut self,
        s: &IppState<C>,
        a: Cell,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (IppState<C>, f32, f64) {
        let mut se = [0.0; MAX_QUANTILES];
        let mut next = *s;
        next.cell = a;
        next.budget = s.budget.saturating_sub(1);
        match self
            .problem
            .imagine_at(s, a, self.gp, self.mask, self.objective, rng, &mut se)
        {
            Some((reward, im)) => {
                if let Some(p) = next.path.as_mut_slice().get_mut(s.depth as usize) {
                    *p = im;
                }
                next.depth = s.depth.saturating_add(1);
                for (n, v) in next.se.as_mut_slice().iter_mut().zip(&se) {
                    *n = *v as f32;
                }
                (next, im.z, reward)
            }
            // Outside the cache (cannot happen within the planning depth) or an objective
            // error: no reward, and the path does not grow.
            None => {
                next.depth = s.depth.saturating_add(1).min(C::DEPTH as u8);
                (next, 0.0, 0.0)
            }
        }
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
