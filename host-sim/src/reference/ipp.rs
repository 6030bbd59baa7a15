//! The exact lake problem: the reference for the core's [`qipp_core::ipp`], on the same
//! [`Problem`] trait.
//!
//! What differs from the bounded core, and only this:
//! * The belief is the exact dense GP conditioned on the real data (no inducing
//!   features).
//! * An imagined image is a *full joint draw* of its data pixels from the predictive
//!   distribution given the real data and the images imagined earlier on the simulated
//!   path (mean + latent covariance + measurement noise), not the footprint mean (rank
//!   one) the core absorbs.
//! * The mean after the image is conditioned exactly on the path's images, and the
//!   variance term is the exact sum of the image pixels' latent variances (the core uses
//!   `n` times the variance of the footprint mean, a lower bound).
//!
//! Shared with the core: the objective's definition
//! ([`qipp_core::objective::objective_value`] of the Maritz-Jarrett standard errors, via
//! [`MjWeights`], of the mean over the same objective raster: the stride-`s` data
//! pixels, 625 at the paper's stride 5), the actions
//! ([`qipp_core::ipp::allowed_moves`]), terminal states, the discount and the
//! random-rollout estimate.
//!
//! # Cost
//! [`RefIppProblem::prepare`] runs once per planning step: one Cholesky factor of the
//! real data's `K + s^2 I` and, with `V = L^-1 K(D, .)`, the posterior mean over the
//! objective points `O` and the posterior covariances `Sigma(O, C)` and `Sigma(C, C)`,
//! where `C` are the data pixels of the cells within Manhattan distance `depth` of the
//! drone (a diamond of at most 41 cells, 1,025 pixels): about `n^2 (|O| + |C|) +
//! n |C| (|O| + |C|)` flops for `n` data, about 1 Gflop at 400 (one drone, 15 steps).
//!
//! An imagined image then needs no more solves against the data. The path's images and
//! the new one (`m <= 25 depth` pixels) give `M = Sigma(P, P) + s^2 I = L_M L_M^T`. The
//! draws are kept *whitened*: image `i` is `z_i ~ N(0, I)` with
//! `y = mu + L_M z`, which is exactly the joint predictive draw, and makes the
//! conditioning on all of them `alpha = M^-1 (y - mu) = L_M^-T z`. The mean over `O`
//! after the images is `mu_O + Sigma(O, P) alpha`; the new pixels' latent variances
//! given the path are `Sigma_jj - |row_j of L_M over the path's columns|^2`. Per step:
//! one `m x m` Cholesky (`m^3 / 3`, 0.33 Mflop at 100), one `|O| x m` product, one sort.

use nalgebra::{Cholesky, DMatrix, DVector};
use qipp_core::config::MAX_QUANTILES;
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::ipp::{allowed_moves, CellSet, Imagine};
use qipp_core::objective::objective_value;
use qipp_core::pomcpow::{random_rollout, Problem};
use qipp_core::quantile::{quantile_sorted, MjWeights, QuantileError, QuantileSet};
use qipp_core::rng::standard_normal;
use rand_xoshiro::Xoshiro256PlusPlus;
use std::fmt;

use super::exact_gp::{se_kernel, ExactGpSettings};

/// Maritz-Jarrett weight window: wide enough for any objective raster the host builds
/// (the walk keeps the ranks whose weight matters, some hundreds).
const MJ_WINDOW: usize = 4096;

/// "No image yet" in [`RefState::image`].
pub const NO_IMAGE: u32 = u32::MAX;

/// Why the reference problem could not be set up or prepared.
#[derive(Debug, Clone, PartialEq)]
pub enum RefIppError {
    /// Stride 0 or no data pixel on the objective raster.
    NoObjectivePoints,
    /// From the Maritz-Jarrett weights or the quantiles.
    Quantile(QuantileError),
    /// The real data's covariance did not factorise.
    NotPositiveDefinite,
    /// Planning depth 0.
    BadDepth,
}

impl fmt::Display for RefIppError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoObjectivePoints => {
                f.write_str("no data pixel on the objective raster (or stride 0)")
            }
            Self::Quantile(e) => write!(f, "quantiles: {e:?}"),
            Self::NotPositiveDefinite => {
                f.write_str("the data covariance is not positive definite")
            }
            Self::BadDepth => f.write_str("planning depth must be at least 1"),
        }
    }
}

impl std::error::Error for RefIppError {}

impl From<QuantileError> for RefIppError {
    fn from(e: QuantileError) -> Self {
        Self::Quantile(e)
    }
}

/// A simulated state: the drone's cell and budget, the last imagined image on the path
/// (the path is the chain of parents in the problem's image arena) and the standard
/// errors of the mean after the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefState {
    /// Where the drone is.
    pub cell: Cell,
    /// Steps it may still take.
    pub budget: u16,
    /// Imagined images on the path.
    pub depth: u8,
    /// The last imagined image ([`NO_IMAGE`] at the root).
    pub image: u32,
    /// Standard errors after the path, one per quantile.
    pub se: [f64; MAX_QUANTILES],
}

/// One imagined image: its cell (slot in the step's cell list), its parent on the path
/// and its whitened draw `zs[z..z + n]`.
#[derive(Debug, Clone, Copy)]
struct ImageNode {
    parent: u32,
    slot: u32,
    z: usize,
}

/// A cell reachable this planning step: its data pixels are `px[start..start + len]`
/// of the step's pixel list.
#[derive(Debug, Clone, Copy)]
struct CellBlock {
    start: usize,
    len: usize,
}

/// The exact lake problem. Configure once per mission ([`RefIppProblem::new`]),
/// [`prepare`](RefIppProblem::prepare) once per planning step.
pub struct RefIppProblem {
    ws: Workspace,
    allowed: CellSet,
    gp: ExactGpSettings,
    imagine: Imagine,
    variance_weight: f64,
    discount: f64,
    quantiles: QuantileSet,
    weights: Vec<MjWeights<MJ_WINDOW>>,
    /// Objective points (metres).
    obj: Vec<(f64, f64)>,
    // ---- per planning step ----
    root: Cell,
    radius: usize,
    /// Slot of each cell (row-major cell index) in `blocks`, `u32::MAX` if unreachable.
    slot_of: Vec<u32>,
    blocks: Vec<CellBlock>,
    /// Data pixels of the reachable cells (metres).
    px: Vec<(f64, f64)>,
    /// Posterior mean at the objective points given the real data.
    mu_o: DVector<f64>,
    se_base: Vec<f64>,
    /// `Sigma(O, C)`, `|O| x |C|`.
    sigma_oc: DMatrix<f64>,
    /// `Sigma(C, C)`.
    sigma_cc: DMatrix<f64>,
    images: Vec<ImageNode>,
    zs: Vec<f64>,
    /// Scratch.
    sorted: Vec<f64>,
    /// Generative steps this planning step (for profiling).
    pub steps: u64,
}

impl RefIppProblem {
    /// The problem for a drone confined to `allowed`, with the exact GP's `gp` settings,
    /// the objective's variance weight and stride, and the quantiles.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ws: &Workspace,
        mask: &Mask,
        allowed: &CellSet,
        gp: ExactGpSettings,
        imagine: Imagine,
        variance_weight: f64,
        stride: usize,
        discount: f64,
        quantiles: &QuantileSet,
    ) -> Result<Self, RefIppError> {
        let obj = objective_points(ws, mask, stride);
        if obj.is_empty() {
            return Err(RefIppError::NoObjectivePoints);
        }
        let weights = quantiles
            .as_slice()
            .iter()
            .map(|&p| MjWeights::new(obj.len(), p))
            .collect::<Result<Vec<_>, _>>()?;
        let slot_of = vec![u32::MAX; ws.cells()];
        Ok(Self {
            ws: *ws,
            allowed: allowed.clone(),
            gp,
            imagine,
            variance_weight,
            discount,
            quantiles: quantiles.clone(),
            weights,
            mu_o: DVector::zeros(obj.len()),
            obj,
            root: Cell::new(0, 0),
            radius: 0,
            slot_of,
            blocks: Vec::new(),
            px: Vec::new(),
            se_base: Vec::new(),
            sigma_oc: DMatrix::zeros(0, 0),
            sigma_cc: DMatrix::zeros(0, 0),
            images: Vec::new(),
            zs: Vec::new(),
            sorted: Vec::new(),
            steps: 0,
        })
    }

    /// The cells the drone may enter.
    pub fn allowed(&self) -> &CellSet {
        &self.allowed
    }

    /// The objective points (metres).
    pub fn objective_points(&self) -> &[(f64, f64)] {
        &self.obj
    }

    /// The posterior mean at the objective points after the last `prepare`.
    pub fn base_mean(&self) -> &[f64] {
        self.mu_o.as_slice()
    }

    /// Standard errors of the base mean after the last `prepare`.
    pub fn se_base(&self) -> &[f64] {
        &self.se_base
    }

    /// Quantiles of the base mean (the drone's own estimate) after the last `prepare`.
    pub fn base_quantiles(&self) -> Vec<f64> {
        let mut v = self.mu_o.as_slice().to_vec();
        v.sort_by(f64::total_cmp);
        self.quantiles
            .as_slice()
            .iter()
            .map(|&p| quantile_sorted(&v, p).unwrap_or(f64::NAN))
            .collect()
    }

    /// Starts a planning step from `root` given the real `data` (`(x, y, value)`, metres,
    /// no NaN): posterior mean over the objective points and covariances over the cells
    /// within `depth` moves (see the module docs). Forgets the previous step's images.
    pub fn prepare(
        &mut self,
        data: &[(f64, f64, f64)],
        root: Cell,
        depth: usize,
        mask: &Mask,
    ) -> Result<(), RefIppError> {
        if depth == 0 {
            return Err(RefIppError::BadDepth);
        }
        self.root = root;
        self.radius = depth;
        self.images.clear();
        self.zs.clear();
        self.steps = 0;
        // The reachable diamond.
        self.slot_of.iter_mut().for_each(|s| *s = u32::MAX);
        self.blocks.clear();
        self.px.clear();
        let r = self.ws.raster;
        for row in 0..self.ws.rows {
            for col in 0..self.ws.cols {
                let cell = Cell::new(col as u8, row as u8);
                if cell.manhattan(root) as usize > depth || !self.allowed.contains(cell) {
                    continue;
                }
                let start = self.px.len();
                for (i, j) in self.ws.footprint(cell) {
                    if !mask.is_no_data(r.index(i, j)) {
                        self.px.push((r.x_m(i), r.y_m(j)));
                    }
                }
                self.slot_of[self.ws.cell_index(cell)] = self.blocks.len() as u32;
                self.blocks.push(CellBlock {
                    start,
                    len: self.px.len() - start,
                });
            }
        }
        let (no, nc, n) = (self.obj.len(), self.px.len(), data.len());
        let k = |p: (f64, f64), q: (f64, f64)| se_kernel(&self.gp, p, q);
        let mut sigma_oc = DMatrix::from_fn(no, nc, |i, j| k(self.obj[i], self.px[j]));
        let mut sigma_cc = DMatrix::from_fn(nc, nc, |i, j| k(self.px[i], self.px[j]));
        let mut mu_o = DVector::from_element(no, self.gp.prior_mean);
        if n > 0 {
            let s2 = self.gp.noise_sd * self.gp.noise_sd;
            let kdd = DMatrix::from_fn(n, n, |i, j| {
                let v = k((data[i].0, data[i].1), (data[j].0, data[j].1));
                if i == j {
                    v + s2
                } else {
                    v
                }
            });
            let l = Cholesky::new(kdd)
                .ok_or(RefIppError::NotPositiveDefinite)?
                .unpack();
            // V = L^-1 [K(D, O) K(D, C)], beta = L^-1 (y - m0).
            let mut v = DMatrix::from_fn(n, no + nc, |i, j| {
                let p = (data[i].0, data[i].1);
                if j < no {
                    k(p, self.obj[j])
                } else {
                    k(p, self.px[j - no])
                }
            });
            let mut beta = DVector::from_iterator(n, data.iter().map(|d| d.2 - self.gp.prior_mean));
            forward_substitute(&l, &mut v);
            if !l.solve_lower_triangular_mut(&mut beta) {
                return Err(RefIppError::NotPositiveDefinite);
            }
            // Explicit transposes: `gemm` runs on matrixmultiply's kernels, `gemm_tr`
            // on dot products (ten times slower here).
            let vot = v.columns(0, no).transpose();
            let vct = v.columns(no, nc).transpose();
            let vc = v.columns(no, nc);
            mu_o.gemv(1.0, &vot, &beta, 1.0);
            sigma_oc.gemm(-1.0, &vot, &vc, 1.0);
            sigma_cc.gemm(-1.0, &vct, &vc, 1.0);
        }
        self.mu_o = mu_o;
        self.sigma_oc = sigma_oc;
        self.sigma_cc = sigma_cc;
        let mut sorted = self.mu_o.as_slice().to_vec();
        sorted.sort_by(f64::total_cmp);
        self.se_base = self
            .weights
            .iter()
            .map(|w| w.se(&sorted))
            .collect::<Result<Vec<_>, _>>()?;
        self.sorted = sorted;
        Ok(())
    }

    /// The root state for a drone at `cell` with `budget` steps left.
    pub fn root_state(&self, cell: Cell, budget: u16) -> RefState {
        let mut se = [0.0; MAX_QUANTILES];
        se[..self.se_base.len()].copy_from_slice(&self.se_base);
        RefState {
            cell,
            budget,
            depth: 0,
            image: NO_IMAGE,
            se,
        }
    }

    /// Draws an image at `cell` after the path ending in `s.image`: its whitened pixel
    /// draws go into the arena with a new image node, whose id is returned. `None` when
    /// `cell` is outside the step's diamond.
    fn draw_image(
        &mut self,
        s: &RefState,
        cell: Cell,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Option<u32> {
        let slot = *self.slot_of.get(self.ws.cell_index(cell))?;
        let new = *self.blocks.get(slot as usize)?;
        self.images.push(ImageNode {
            parent: s.image,
            slot,
            z: self.zs.len(),
        });
        for _ in 0..new.len {
            let z = match self.imagine {
                Imagine::Sample => standard_normal(rng),
                Imagine::Mean => 0.0,
            };
            self.zs.push(z);
        }
        Some(self.images.len() as u32 - 1)
    }

    /// The reward of image `id` (from [`RefIppProblem::draw_image`]) after its path,
    /// whose standard errors were `se_before`, and the standard errors after it.
    fn score_image(
        &mut self,
        id: u32,
        se_before: &[f64; MAX_QUANTILES],
    ) -> Option<(f64, [f64; MAX_QUANTILES])> {
        self.steps += 1;
        let node = *self.images.get(id as usize)?;
        let new = *self.blocks.get(node.slot as usize)?;
        // The path before the image, oldest first.
        let mut path = Vec::new();
        let mut up = node.parent;
        while let Some(im) = self.images.get(up as usize) {
            path.push(*im);
            up = im.parent;
        }
        path.reverse();
        let q = self.quantiles.len();
        let mut se_after = *se_before;
        if new.len == 0 {
            // No data pixel in view: the image tells nothing.
            let reward =
                objective_value(&se_before[..q], &se_before[..q], 0.0, self.variance_weight);
            return Some((reward, se_after));
        }
        // Pixel indices (into `px`) and whitened draws of the path, then the new image.
        let mut idx: Vec<usize> = Vec::with_capacity(25 * (path.len() + 1));
        let mut w: Vec<f64> = Vec::with_capacity(idx.capacity());
        for im in path.iter().chain([&node]) {
            let b = self.blocks[im.slot as usize];
            idx.extend(b.start..b.start + b.len);
            w.extend_from_slice(&self.zs[im.z..im.z + b.len]);
        }
        let p = idx.len() - new.len;
        let m = idx.len();
        let s2 = self.gp.noise_sd * self.gp.noise_sd;
        let mm = DMatrix::from_fn(m, m, |i, j| {
            self.sigma_cc[(idx[i], idx[j])] + if i == j { s2 } else { 0.0 }
        });
        let l = Cholesky::new(mm)?.unpack();
        // Latent variances of the new pixels given the real data and the path.
        let var_sum: f64 = (p..m)
            .map(|r| {
                let c: f64 = (0..p).map(|c| l[(r, c)] * l[(r, c)]).sum();
                (self.sigma_cc[(idx[r], idx[r])] - c).max(0.0)
            })
            .sum();
        let mut alpha = DVector::from_vec(w);
        if !l.tr_solve_lower_triangular_mut(&mut alpha) {
            return None;
        }
        let sorted = &mut self.sorted;
        sorted.clear();
        sorted.extend_from_slice(self.mu_o.as_slice());
        for (&j, &a) in idx.iter().zip(alpha.iter()) {
            for (v, c) in sorted.iter_mut().zip(self.sigma_oc.column(j).iter()) {
                *v += a * c;
            }
        }
        sorted.sort_by(f64::total_cmp);
        for (out, wt) in se_after.iter_mut().zip(&self.weights) {
            *out = wt.se(sorted).ok()?;
        }
        let reward = objective_value(
            &se_before[..q],
            &se_after[..q],
            var_sum,
            self.variance_weight,
        );
        Some((reward, se_after))
    }

    /// `s --a-->` before its image is scored: the new cell, one step less budget, one
    /// image more, with the image drawn (`NO_IMAGE` outside the diamond, which cannot
    /// happen within the planning depth) and the standard errors still those before it.
    fn next_state(&mut self, s: &RefState, a: Cell, rng: &mut Xoshiro256PlusPlus) -> RefState {
        let mut next = *s;
        next.cell = a;
        next.budget = s.budget.saturating_sub(1);
        next.depth = s.depth.saturating_add(1);
        next.image = self.draw_image(s, a, rng).unwrap_or(NO_IMAGE);
        next
    }
}

/// The objective raster's points: the data pixels at `stride / 2 + k stride` in x and y,
/// as the core's [`qipp_core::objective::Objective::reset`] chooses them.
pub fn objective_points(ws: &Workspace, mask: &Mask, stride: usize) -> Vec<(f64, f64)> {
    if stride == 0 {
        return Vec::new();
    }
    let r = ws.raster;
    let off = stride / 2;
    let mut out = Vec::new();
    for j in (off..r.ny).step_by(stride) {
        for i in (off..r.nx).step_by(stride) {
            if !mask.is_no_data(r.index(i, j)) {
                out.push((r.x_m(i), r.y_m(j)));
            }
        }
    }
    out
}

/// `m <- L^-1 m` for lower-triangular `L` with a positive diagonal, a block of rows
/// at a time (one matrix product for the rows solved, one small solve per block):
/// column-at-a-time substitution is several times slower at these sizes.
fn forward_substitute(l: &DMatrix<f64>, m: &mut DMatrix<f64>) {
    const BLOCK: usize = 64;
    let n = l.nrows();
    for r0 in (0..n).step_by(BLOCK) {
        let rb = BLOCK.min(n - r0);
        let (solved, mut rows) = m.rows_range_pair_mut(0..r0, r0..r0 + rb);
        if r0 > 0 {
            rows.gemm(-1.0, &l.view((r0, 0), (rb, r0)), &solved, 1.0);
        }
        // A Cholesky factor's diagonal is positive: this solve cannot fail.
        let _ = l
            .view((r0, r0), (rb, rb))
            .solve_lower_triangular_mut(&mut rows);
    }
}

impl Problem for RefIppProblem {
    type State = RefState;
    type Action = Cell;
    /// The imagined image's id in the step's arena (the image is deterministic given the
    /// next state, so observation weights are 1).
    type Obs = u32;

    fn discount(&self) -> f64 {
        self.discount
    }

    fn is_terminal(&self, s: &RefState) -> bool {
        s.budget == 0 || s.depth as usize >= qipp_core::config::MAX_DEPTH
    }

    fn actions(&self, s: &RefState, out: &mut [Cell]) -> usize {
        allowed_moves(&self.ws, &self.allowed, s.cell, out)
    }

    fn step(
        &mut self,
        s: &RefState,
        a: Cell,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (RefState, u32, f64) {
        let mut next = self.next_state(s, a, rng);
        let r = self.complete(&mut next);
        (next, next.image, r)
    }

    fn step_deferred(
        &mut self,
        s: &RefState,
        a: Cell,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Option<(RefState, u32)> {
        let next = self.next_state(s, a, rng);
        Some((next, next.image))
    }

    /// Scores the image `next_state` drew (no reward, and the standard errors kept,
    /// for none).
    fn complete(&mut self, sp: &mut RefState) -> f64 {
        match self.score_image(sp.image, &sp.se) {
            Some((reward, se)) => {
                sp.se = se;
                reward
            }
            None => 0.0,
        }
    }

    fn obs_weight(&self, _s: &RefState, _a: Cell, _sp: &RefState, _o: &u32) -> f64 {
        1.0
    }

    fn estimate_value(&mut self, s: &RefState, depth: usize, rng: &mut Xoshiro256PlusPlus) -> f64 {
        random_rollout(self, s, depth, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::exact_gp::ExactGp;
    use rand_core::SeedableRng;

    fn gp() -> ExactGpSettings {
        ExactGpSettings {
            lengthscale_m: 12.0,
            signal_var: 1.0,
            noise_sd: 0.05,
            prior_mean: 0.0,
        }
    }

    fn data() -> Vec<(f64, f64, f64)> {
        (0..60)
            .map(|i| {
                (
                    (i % 10) as f64 * 3.0 + 20.0,
                    (i / 10) as f64 * 2.0 + 20.0,
                    0.3 + 0.01 * (i % 7) as f64,
                )
            })
            .collect()
    }

    fn problem() -> RefIppProblem {
        let ws = Workspace::paper();
        let mask = Mask::all_data(ws.raster.len());
        RefIppProblem::new(
            &ws,
            &mask,
            &CellSet::ALL,
            gp(),
            Imagine::Sample,
            1e-4,
            5,
            0.8,
            &QuantileSet::quartiles(),
        )
        .unwrap()
    }

    #[test]
    fn base_mean_is_the_exact_gp_mean() {
        let mut p = problem();
        let mask = Mask::all_data(125 * 125);
        p.prepare(&data(), Cell::new(12, 12), 4, &mask).unwrap();
        assert_eq!(p.objective_points().len(), 625);
        assert_eq!(p.blocks.len(), 41);
        let mut exact = ExactGp::new(gp()).unwrap();
        exact.add_many(data());
        let want = exact.predict_many(p.objective_points()).unwrap();
        for (m, w) in p.base_mean().iter().zip(&want) {
            assert!((m - w.0).abs() < 1e-9);
        }
        // The prior covariance minus the explained part: the diagonal is the exact
        // latent variance.
        let want = exact.predict_many(&p.px).unwrap();
        for (j, w) in want.iter().enumerate().step_by(37) {
            assert!((p.sigma_cc[(j, j)] - w.1).abs() < 1e-9);
        }
    }

    /// An imagined image conditions the mean exactly: after a path of two images, the
    /// mean equals the exact GP given the real data plus the two images, re-created
    /// from their whitened draws.
    #[test]
    fn path_conditioning_is_exact() {
        let mut p = problem();
        let mask = Mask::all_data(125 * 125);
        let d = data();
        p.prepare(&d, Cell::new(12, 12), 4, &mask).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let s0 = p.root_state(Cell::new(12, 12), 10);
        let (s1, _, r1) = p.step(&s0, Cell::new(13, 12), &mut rng);
        let (s2, _, r2) = p.step(&s1, Cell::new(13, 13), &mut rng);
        assert!(r1 > 0.0 && r2 > 0.0);
        // Re-create the images: y = mu + L z over the two images' pixels.
        let idx: Vec<usize> = [s1.image, s2.image]
            .iter()
            .flat_map(|&id| {
                let b = p.blocks[p.images[id as usize].slot as usize];
                b.start..b.start + b.len
            })
            .collect();
        let z: Vec<f64> = p.zs.clone();
        let m = idx.len();
        let mm = DMatrix::from_fn(m, m, |i, j| {
            p.sigma_cc[(idx[i], idx[j])] + if i == j { 0.0025 } else { 0.0 }
        });
        let l = Cholesky::new(mm).unwrap().unpack();
        let pts: Vec<(f64, f64)> = idx.iter().map(|&j| p.px[j]).collect();
        let mut exact = ExactGp::new(gp()).unwrap();
        exact.add_many(d.iter().copied());
        let mu: Vec<f64> = exact
            .predict_many(&pts)
            .unwrap()
            .iter()
            .map(|v| v.0)
            .collect();
        let y = DVector::from_vec(mu) + &l * DVector::from_vec(z);
        exact.add_many(pts.iter().zip(y.iter()).map(|(&(x, yy), &v)| (x, yy, v)));
        let after = exact.predict_many(p.objective_points()).unwrap();
        let mut sorted: Vec<f64> = after.iter().map(|v| v.0).collect();
        sorted.sort_by(f64::total_cmp);
        for (k, w) in p.weights.iter().enumerate() {
            assert!((w.se(&sorted).unwrap() - s2.se[k]).abs() < 1e-9);
        }
    }

    #[test]
    fn mean_imagining_only_rewards_variance() {
        let ws = Workspace::paper();
        let mask = Mask::all_data(ws.raster.len());
        let mut p = RefIppProblem::new(
            &ws,
            &mask,
            &CellSet::ALL,
            gp(),
            Imagine::Mean,
            1.0,
            5,
            0.8,
            &QuantileSet::quartiles(),
        )
        .unwrap();
        p.prepare(&data(), Cell::new(0, 0), 2, &mask).unwrap();
        let s0 = p.root_state(Cell::new(0, 0), 10);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let (s1, _, r) = p.step(&s0, Cell::new(1, 0), &mut rng);
        assert_eq!(s1.se, s0.se);
        // Far from the data the 25 pixels are nearly at the prior variance.
        assert!(r > 20.0 && r < 25.0, "{r}");
        // Revisiting the cell is worth far less.
        let (_, _, r2) = p.step(&s1, Cell::new(1, 0), &mut rng);
        assert!(r2 < 0.1 * r, "{r2}");
    }
}
