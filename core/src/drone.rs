//! The onboard agent: one drone's belief, budget and position; it plans its next cell,
//! ingests its own images and the frames its teammates send, and reports its quantile
//! estimate.
//!
//! A mission, as the firmware and the host simulator run it:
//! 1. [`Drone::reset`] at the start cell; [`Drone::observe`] the first image (an image
//!    is taken at the start and after every move, so a budget of `B` steps gives
//!    `B + 1` images); broadcast the returned frame.
//! 2. While [`Drone::budget_left`] > 0: [`Drone::plan`], [`Drone::move_to`] the planned
//!    cell, [`Drone::observe`], broadcast; [`Drone::receive`] whatever frames arrive.
//! 3. [`Drone::estimate`] gives the quantiles of its GP mean over the lake.
//!
//! The drone ingests its own image through the same quantised codes its frame carries,
//! so every drone that holds the same frames holds the same data.
//!
//! # Receiving
//! [`Drone::receive_bytes`] is the radio path: the frame is decoded, its MAC checked
//! against the mission key, its sender checked against the team and its sequence number
//! against a replay window ([`crate::wire::Receiver`]); every drop is counted and none
//! touches the belief. Accepted frames wait in a small queue and are absorbed, in the
//! canonical order (step, sender, boot, seq) and without duplicates, before the next plan or
//! estimate. So frames that arrive twice or out of order between two plans change the
//! belief exactly as one in-order delivery does, bit for bit. A full queue
//! ([`Capacity::PENDING`] frames) is absorbed at once before the next frame joins it.
//!
//! # Lakes larger than the window
//! [`Drone::reset_lake`] flies a [`Lake`] of up to [`Capacity::LAKE_SIDE`] cells a
//! side in a planning window that follows the drone (its belief a [`WindowedGp`]; see
//! `core/README.md`). Cells, frames and moves are the lake's; the planner and the
//! objective see the window's workspace. [`Drone::reset`] is the window that is the
//! whole workspace: today's mission, bit for bit.
//!
//! # Capacity
//! Everything the drone stores is sized by its profile `C` ([`crate::capacity`]):
//! `Drone<Paper>` for the paper's settings on a small chip, `Drone<Host>` (the default)
//! for the simulator. [`Drone::reset`] refuses settings the profile cannot hold with
//! [`DroneError::Capacity`].

use crate::capacity::{Capacity, CapacityError, Host, Storage};
use crate::estimate::posterior::{
    posterior_estimate, DrawBuffer, PosteriorError, PosteriorSettings, PriorFit,
};
use crate::estimate::Estimate;
use crate::geometry::{Cell, Lake, Mask, Workspace};
use crate::gp::{GpError, GpSettings, SparseGp, WindowSettings, WindowedGp};
use crate::ipp::{CellSet, Imagine, IppError, IppProblem, IppView, TeamShare};
use crate::objective::{Objective, ObjectiveError, ObjectiveForm, ObjectiveSettings};
use crate::pomcpow::{PomcpowSettings, SearchError, SearchTree};
use crate::probe::{within, NoProbe, Phase, Probe};
use crate::quantile::QuantileSet;
use crate::wire::{
    MissionKey, ObservationFrame, Policy, Receiver, RxCounters, WireError, ALL_DRONES,
};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The search tree of a drone of profile `C`: scratch for one [`Drone::plan`], owned by
/// the caller (it may live in another memory region than the drone, be shared by drones
/// that plan in turn, or be read after the plan to see the search).
pub type PlanTree<C = Host> = <C as Capacity>::Tree;

/// What a drone is told before a mission.
#[derive(Debug, Clone)]
pub struct DroneSettings {
    /// This drone's id in the team, `< MAX_DRONES`.
    pub id: u8,
    /// The GP's hyper-parameters.
    pub gp: GpSettings,
    /// The objective's settings.
    pub objective: ObjectiveSettings,
    /// Which solver plans each step. [`Solver::Pomcpow`] (the paper's) unless set.
    pub solver: Solver,
    /// The planner's settings (POMCPOW's; the greedy solver uses `tree_queries`).
    pub planner: PomcpowSettings,
    /// Discount of the planning problem. Paper: 0.8.
    pub discount: f64,
    /// How imagined images are drawn.
    pub imagine: Imagine,
    /// Steps this drone may take.
    pub budget: u16,
    /// The quantiles to estimate.
    pub quantiles: QuantileSet,
    /// The team's mission key: frames are signed with it and received frames must carry
    /// its MAC. `None` sends unsigned frames.
    pub key: Option<MissionKey>,
    /// What the receive path accepts. [`Policy::RequireSigned`] unless explicitly set.
    pub policy: Policy,
    /// The team's drone ids, one bit each; frames from others are dropped.
    pub team: u32,
    /// The planning window on a lake larger than it ([`Drone::reset_lake`]): its size
    /// (the GP's features span it; whole cells of it, at most
    /// [`Capacity::GRID_SIDE`], are planned over), when it moves and which images it
    /// absorbs. Unused by [`Drone::reset`], whose window is the workspace. Default:
    /// 80 m x 60 m (the paper's lake), margin 20 m, halo 6 m.
    pub window: WindowSettings,
    /// Its share of the lake in its team: imagined images outside the Voronoi region
    /// of its start weigh less in the planner's reward ([`TeamShare`]). Default
    /// [`TeamShare::NONE`], the paper's planner.
    pub share: TeamShare,
}

impl Default for DroneSettings {
    fn default() -> Self {
        Self {
            id: 0,
            gp: GpSettings::default(),
            objective: ObjectiveSettings::default(),
            solver: Solver::Pomcpow,
            planner: PomcpowSettings::DEFAULT,
            discount: 0.8,
            imagine: Imagine::Sample,
            budget: 15,
            quantiles: QuantileSet::quartiles(),
            key: None,
            policy: Policy::RequireSigned,
            team: ALL_DRONES,
            window: WindowSettings::DEFAULT,
            share: TeamShare::NONE,
        }
    }
}

/// Which solver plans a drone's steps, on the same planning problem (the same imagined
/// images and reward).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Solver {
    /// POMCPOW ([`crate::pomcpow`]) with [`DroneSettings::planner`]: the paper's.
    #[default]
    Pomcpow,
    /// One-step lookahead ([`crate::greedy`]): the move whose next image scores best,
    /// each move's score the mean reward of `planner.tree_queries / moves` imagined
    /// images (at least one). Needs no tree.
    Greedy,
}

/// Why a drone call failed. Nothing the drone holds is changed by a failed call.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum DroneError {
    /// From the GP.
    Gp(GpError),
    /// From the objective.
    Objective(ObjectiveError),
    /// From the planning problem.
    Ipp(IppError),
    /// From the search.
    Search(SearchError),
    /// From a frame.
    Wire(WireError),
    /// The settings or the workspace do not fit the drone's capacity profile: this
    /// capacity is too small (see [`crate::capacity::Capacity`]).
    Capacity(CapacityError),
    /// [`Drone::reset`] has not succeeded yet.
    NotReset,
    /// The start cell is outside the grid or not allowed.
    BadStart,
    /// The move is not to an allowed neighbour.
    BadMove,
    /// The budget is spent: the drone stays and stops measuring.
    BudgetSpent,
    /// An image of the wrong size, or a frame whose camera or cell does not fit this
    /// workspace.
    BadImage,
    /// [`Drone::reset_lake`] on a lake larger than the window with the measured form of
    /// the objective, whose values a window move would lose: use
    /// [`ObjectiveForm::GpMean`] (over the window's raster) there.
    MeasuredOnWindow,
    /// [`Drone::reset_lake`]: a window of fewer cells than twice its margin plus one
    /// along an axis where the lake is larger (it could not keep the drone inside).
    WindowTooSmall,
    /// [`Drone::reset_lake`]: the window's raster (its cells times the camera's pixels)
    /// is past [`crate::config::MAX_RASTER_SIDE`] a side: a smaller window or camera.
    WindowTooLarge,
    /// From the posterior estimate ([`Drone::posterior_estimate`]).
    Posterior(PosteriorError),
}

impl From<PosteriorError> for DroneError {
    fn from(e: PosteriorError) -> Self {
        Self::Posterior(e)
    }
}

impl From<GpError> for DroneError {
    fn from(e: GpError) -> Self {
        Self::Gp(e)
    }
}
impl From<ObjectiveError> for DroneError {
    fn from(e: ObjectiveError) -> Self {
        match e {
            ObjectiveError::Capacity(c) => Self::Capacity(c),
            e => Self::Objective(e),
        }
    }
}
impl From<IppError> for DroneError {
    fn from(e: IppError) -> Self {
        match e {
            IppError::Capacity(c) => Self::Capacity(c),
            e => Self::Ipp(e),
        }
    }
}
impl From<SearchError> for DroneError {
    fn from(e: SearchError) -> Self {
        Self::Search(e)
    }
}
impl From<WireError> for DroneError {
    fn from(e: WireError) -> Self {
        Self::Wire(e)
    }
}

/// What one planning step decided.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PlanOutcome {
    /// The cell to move to next.
    pub next: Cell,
    /// Its Q value.
    pub q: f64,
    /// The tree filled up during the search.
    pub tree_full: bool,
    /// Simulations run.
    pub queries: u32,
    /// Generative steps (imagined images) evaluated.
    pub steps: u32,
    /// Cells whose per-step cache entry was built.
    pub cells: u32,
    /// Observation nodes used.
    pub obs_nodes: usize,
    /// Action nodes used.
    pub action_nodes: usize,
    /// Particles used.
    pub particles: usize,
}

/// One drone, its storage sized by the profile `C` (per-part sizes of each profile in
/// `core/README.md`); build it in place ([`Drone::EMPTY`] then [`Drone::reset`]).
pub struct Drone<C: Capacity = Host> {
    settings: DroneSettings,
    /// The lake: frames and the drone's cell are in its cells.
    lake: Lake,
    /// The planning window's lower-left cell in the lake (`(0, 0)` when the window is
    /// the lake): the planner's cells are numbered from it.
    window: (u8, u8),
    /// The window's planning workspace (the lake's own when the window covers it).
    ws: Workspace,
    /// The window's no-data mask.
    mask: Mask,
    /// [`Drone::reset_lake`]'s cell mask, one bit a lake cell (row-major): the cells the
    /// drone may enter, from which each window's mask and allowed cells are rebuilt.
    cells: C::LakeCells,
    belief: WindowedGp<C, C::Summary>,
    objective: Objective<C>,
    problem: IppProblem<C>,
    cell: Cell,
    budget_left: u16,
    /// Boot epoch its frames carry (0 until a journal says otherwise).
    boot: u16,
    seq: u32,
    step: u16,
    base_stale: bool,
    /// `None` until [`Drone::reset`] (an RNG cannot be built in a `const`).
    rng: Option<Xoshiro256PlusPlus>,
    images: u32,
    rx: Receiver,
    /// Frames queued for absorption, `pending[..n_pending]`.
    pending: C::Pending,
    n_pending: usize,
}

impl<C: Capacity> Drone<C> {
    /// The profile's storage types have the lengths its constants say (a compile-time
    /// check on a hand-written profile, made where [`Drone::EMPTY`] is used).
    const CONSISTENT: () = assert!(C::CONSISTENT, "capacity profile inconsistent");

    /// An unset drone. Every byte of it is zero (placeholders are zeros, never defaults),
    /// so a `static` initialised with it goes to `.bss`: no flash image of it. Keep it
    /// so; the firmware's memory test checks the flash size.
    pub const EMPTY: Self = {
        #[allow(clippy::let_unit_value)]
        let () = Self::CONSISTENT;
        Self::UNSET
    };

    const UNSET: Self = Self {
        settings: DroneSettings {
            id: 0,
            gp: GpSettings {
                lengthscale_m: 0.0,
                signal_var: 0.0,
                noise_sd: 0.0,
                prior_mean: 0.0,
                features_x: 0,
                features_y: 0,
            },
            objective: ObjectiveSettings {
                variance_weight: 0.0,
                stride: 0,
                form: ObjectiveForm::GpMean,
            },
            solver: Solver::Pomcpow,
            planner: PomcpowSettings::ZERO,
            discount: 0.0,
            imagine: Imagine::Sample,
            budget: 0,
            quantiles: QuantileSet::EMPTY,
            key: None,
            policy: Policy::RequireSigned,
            team: 0,
            window: WindowSettings::ZERO,
            share: TeamShare::NONE,
        },
        lake: Lake::ZERO,
        window: (0, 0),
        ws: Workspace::ZERO,
        mask: Mask::EMPTY,
        cells: C::LakeCells::ZERO,
        belief: WindowedGp::EMPTY,
        objective: Objective::EMPTY,
        problem: IppProblem::EMPTY,
        cell: Cell::new(0, 0),
        budget_left: 0,
        boot: 0,
        seq: 0,
        step: 0,
        base_stale: false,
        rng: None,
        images: 0,
        rx: Receiver::new(None, Policy::RequireSigned, 0),
        pending: C::Pending::ZERO,
        n_pending: 0,
    };

    /// Sets up a mission: settings, workspace, no-data mask, the cells this drone may
    /// enter, its start cell and the seed of its planner's RNG. The belief starts at
    /// the prior. Settings that do not fit the profile are refused with
    /// [`DroneError::Capacity`] before anything changes; on any other error the drone
    /// must be reset again before use. The window is the workspace: it never moves.
    pub fn reset(
        &mut self,
        settings: &DroneSettings,
        ws: &Workspace,
        mask: &Mask,
        allowed: &CellSet,
        start: Cell,
        seed: u64,
    ) -> Result<(), DroneError> {
        if !ws.contains(start) || !allowed.contains(start) {
            return Err(DroneError::BadStart);
        }
        Self::check(settings, ws)?;
        let (w, h) = (ws.raster.width_m, ws.raster.height_m);
        // A window that is the workspace: the belief is the sparse GP over it.
        let whole = WindowSettings {
            width_m: w,
            height_m: h,
            margin_m: 0.0,
            halo_m: 0.0,
            ..WindowSettings::DEFAULT
        };
        self.belief.reset(settings.gp, whole, (w, h))?;
        self.lake = Lake::of_workspace(ws);
        self.window = (0, 0);
        self.mask = mask.clone();
        self.configure_window(settings, ws, allowed)?;
        self.start(settings, start, seed);
        Ok(())
    }

    /// Sets up a mission on a lake of any size up to [`Capacity::LAKE_SIDE`] cells a
    /// side: `enter` says which lake cells the drone may enter (its data cells: the
    /// no-data mask is kept at cell resolution, one bit a cell). The drone plans in a
    /// window of `settings.window` (whole cells, at most [`Capacity::GRID_SIDE`] a side)
    /// that follows it, its belief a [`WindowedGp`] (see [`crate::gp::window`]); each
    /// window's no-data pixels are those of the cells it may not enter, and the
    /// objective is taken over the window's raster. On a lake the window covers this is
    /// [`Drone::reset`] with that mask.
    pub fn reset_lake(
        &mut self,
        settings: &DroneSettings,
        lake: &Lake,
        enter: impl Fn(Cell) -> bool,
        start: Cell,
        seed: u64,
    ) -> Result<(), DroneError> {
        if lake.cols > C::LAKE_SIDE || lake.rows > C::LAKE_SIDE {
            return Err(DroneError::Capacity(CapacityError::LakeSide));
        }
        if !lake.contains(start) || !enter(start) {
            return Err(DroneError::BadStart);
        }
        settings.window.validate()?;
        let (cell_w, cell_h) = lake.cell_m();
        // Whole cells of the window (rounded to the nearest), at most the grid's.
        let cells_of = |m: f64, cell: f64, all: usize| {
            (libm::round(m / cell) as usize)
                .min(all)
                .min(C::GRID_SIDE)
                .max(1)
        };
        let wc = cells_of(settings.window.width_m, cell_w, lake.cols);
        let wr = cells_of(settings.window.height_m, cell_h, lake.rows);
        let (mx, my) = Self::margin_cells(&settings.window, cell_w, cell_h);
        if (wc < lake.cols && wc <= 2 * mx) || (wr < lake.rows && wr <= 2 * my) {
            return Err(DroneError::WindowTooSmall);
        }
        if settings.objective.form == ObjectiveForm::Measured && (wc, wr) != (lake.cols, lake.rows)
        {
            return Err(DroneError::MeasuredOnWindow);
        }
        let probe = lake
            .window(0, 0, wc, wr)
            .map_err(|_| DroneError::WindowTooLarge)?;
        Self::check(settings, &probe)?;
        let bits = self.cells.as_mut_slice();
        bits.fill(0);
        for k in 0..lake.cells() {
            if lake.cell_of_index(k).is_some_and(&enter) {
                if let Some(w) = bits.get_mut(k / 32) {
                    *w |= 1 << (k % 32);
                }
            }
        }
        // The drone moves the window itself, by whole cells (`follow`): the belief's own
        // margin is unused, and 0 lets a window as thin as a narrow lake be valid.
        let window = WindowSettings {
            width_m: probe.raster.width_m,
            height_m: probe.raster.height_m,
            margin_m: 0.0,
            ..settings.window
        };
        self.belief
            .reset(settings.gp, window, (lake.width_m, lake.height_m))?;
        self.lake = *lake;
        let origin = Self::centred(start, (wc, wr), lake);
        self.place_window(settings, origin, (wc, wr))?;
        self.start(settings, start, seed);
        Ok(())
    }

    /// The planner's settings are valid and `settings` fit the profile on `ws`.
    fn check(settings: &DroneSettings, ws: &Workspace) -> Result<(), DroneError> {
        settings
            .planner
            .validate()
            .map_err(|b| DroneError::Search(SearchError::BadSettings(b)))?;
        Self::fits(settings, ws)
    }

    /// The window's margin in whole cells (rounded up): the window moves when the
    /// drone comes closer than this to one of its inner edges.
    fn margin_cells(w: &WindowSettings, cell_w: f64, cell_h: f64) -> (usize, usize) {
        (
            libm::ceil(w.margin_m / cell_w) as usize,
            libm::ceil(w.margin_m / cell_h) as usize,
        )
    }

    /// The lower-left cell of a `size` window centred on `cell`, clamped to the lake.
    fn centred(cell: Cell, size: (usize, usize), lake: &Lake) -> (u8, u8) {
        let axis = |c: u8, n: usize, all: usize| {
            (c as usize)
                .saturating_sub(n / 2)
                .min(all.saturating_sub(n)) as u8
        };
        (
            axis(cell.col, size.0, lake.cols),
            axis(cell.row, size.1, lake.rows),
        )
    }

    /// True when lake cell `cell` is set in the cell mask.
    fn may_enter(&self, cell: Cell) -> bool {
        if !self.lake.contains(cell) {
            return false;
        }
        let k = self.lake.cell_index(cell);
        self.cells
            .as_slice()
            .get(k / 32)
            .is_some_and(|w| w & (1 << (k % 32)) != 0)
    }

    // Kept out of line: its locals (the window's allowed cells) stay off the planning
    // path's stack on a small chip.
    #[inline(never)]
    /// Puts the window of `size` cells at lake cell `origin`: the belief rebuilt there,
    /// the window's workspace, no-data mask and allowed cells from the cell mask.
    fn place_window(
        &mut self,
        settings: &DroneSettings,
        origin: (u8, u8),
        size: (usize, usize),
    ) -> Result<(), DroneError> {
        let lake = self.lake;
        let ws = lake
            .window(origin.0 as usize, origin.1 as usize, size.0, size.1)
            .map_err(|_| DroneError::WindowTooLarge)?;
        self.window = origin;
        let mut allowed = CellSet::NONE;
        // Built in place: a mask is 2 KiB, too much for a small chip's stack.
        self.mask.set_all_data(ws.raster.len());
        for row in 0..ws.rows {
            for col in 0..ws.cols {
                let local = Cell::new(col as u8, row as u8);
                if self.may_enter(self.to_lake(local)) {
                    allowed.set(local, true);
                } else {
                    for (i, j) in ws.footprint(local) {
                        self.mask.set_no_data(ws.raster.index(i, j), true);
                    }
                }
            }
        }
        if !self.belief.covers_lake() {
            self.belief.place((ws.raster.x0_m, ws.raster.y0_m))?;
        }
        self.configure_window(settings, &ws, &allowed)
    }

    /// Sets the objective and the planning problem up on the window `ws`, whose mask
    /// is already in place.
    fn configure_window(
        &mut self,
        settings: &DroneSettings,
        ws: &Workspace,
        allowed: &CellSet,
    ) -> Result<(), DroneError> {
        let gp = self.belief.gp();
        self.objective.reset(
            &ws.raster,
            &self.mask,
            settings.objective.stride,
            settings.objective.form,
            gp,
            &settings.quantiles,
        )?;
        self.problem.configure(
            ws,
            allowed,
            settings.imagine,
            settings.objective.variance_weight,
            settings.discount,
            gp,
        )?;
        self.ws = *ws;
        Ok(())
    }

    /// The mission's start: position, budget, counters, RNG and receiver.
    fn start(&mut self, settings: &DroneSettings, start: Cell, seed: u64) {
        self.settings = settings.clone();
        self.cell = start;
        self.budget_left = settings.budget;
        self.boot = 0;
        self.seq = 0;
        self.step = 0;
        self.base_stale = false;
        self.rng = Some(Xoshiro256PlusPlus::seed_from_u64(seed));
        self.images = 0;
        self.rx = Receiver::new(
            settings.key.clone(),
            settings.policy,
            settings.team & !(1 << settings.id),
        )
        .expect_camera(self.lake.cam_x as u8, self.lake.cam_y as u8);
        self.n_pending = 0;
    }

    /// The lake cell of window cell `local`.
    fn to_lake(&self, local: Cell) -> Cell {
        Cell::new(
            local.col.saturating_add(self.window.0),
            local.row.saturating_add(self.window.1),
        )
    }

    /// The window cell of lake cell `cell`, if the window holds it.
    fn to_window(&self, cell: Cell) -> Option<Cell> {
        let local = Cell::new(
            cell.col.checked_sub(self.window.0)?,
            cell.row.checked_sub(self.window.1)?,
        );
        self.ws.contains(local).then_some(local)
    }

    #[inline(never)]
    /// After a move: re-centres the window on the drone along each axis where it came
    /// within the margin of an inner edge. Returns whether the window moved.
    fn follow(&mut self) -> Result<bool, DroneError> {
        if self.belief.covers_lake() {
            return Ok(false);
        }
        let Some(local) = self.to_window(self.cell) else {
            return Err(DroneError::BadMove);
        };
        let lake = self.lake;
        let (cell_w, cell_h) = lake.cell_m();
        let (mx, my) = Self::margin_cells(&self.settings.window, cell_w, cell_h);
        let size = (self.ws.cols, self.ws.rows);
        let near = |c: u8, o: u8, n: usize, all: usize, m: usize| {
            let (c, o) = (c as usize, o as usize);
            (c < m && o > 0) || (n - 1 - c < m && o + n < all)
        };
        let moved_x = near(local.col, self.window.0, size.0, lake.cols, mx);
        let moved_y = near(local.row, self.window.1, size.1, lake.rows, my);
        if !(moved_x || moved_y) {
            return Ok(false);
        }
        let centred = Self::centred(self.cell, size, &lake);
        let origin = (
            if moved_x { centred.0 } else { self.window.0 },
            if moved_y { centred.1 } else { self.window.1 },
        );
        let settings = self.settings.clone();
        self.place_window(&settings, origin, size)?;
        self.base_stale = true;
        Ok(true)
    }

    /// Checks `settings` and `ws` against every capacity of the profile that a setting
    /// alone decides (the objective raster's size, which also depends on the mask, is
    /// checked by [`Objective::reset`]).
    pub fn fits(settings: &DroneSettings, ws: &Workspace) -> Result<(), DroneError> {
        let fail = |c| Err(DroneError::Capacity(c));
        let (gp, planner) = (&settings.gp, &settings.planner);
        if gp.features_x > C::FEATURES_X || gp.features_y > C::FEATURES_Y {
            return fail(CapacityError::Features);
        }
        if settings.quantiles.len() > C::QUANTILES {
            return fail(CapacityError::Quantiles);
        }
        if ws.cols > C::GRID_SIDE || ws.rows > C::GRID_SIDE {
            return fail(CapacityError::GridSide);
        }
        let depth = planner.max_depth;
        if depth > C::DEPTH {
            return fail(CapacityError::Depth);
        }
        // A search of depth d reaches the cells within d moves: a diamond of
        // 2 d^2 + 2 d + 1.
        if 2 * depth * depth + 2 * depth + 1 > C::PLAN_CELLS {
            return fail(CapacityError::PlanCells);
        }
        // Each query adds at most one action node and one particle per level and one
        // observation node in all (then it rolls out): the tree never fills.
        let queries = planner.tree_queries as usize;
        if queries.saturating_mul(depth) > C::ACTION_NODES {
            return fail(CapacityError::ActionNodes);
        }
        if queries.saturating_add(1) > C::OBS_NODES {
            return fail(CapacityError::ObsNodes);
        }
        if queries.saturating_mul(depth) > C::PARTICLES {
            return fail(CapacityError::Particles);
        }
        Ok(())
    }

    /// This drone's id.
    pub fn id(&self) -> u8 {
        self.settings.id
    }

    /// Where it is.
    pub fn cell(&self) -> Cell {
        self.cell
    }

    /// Steps it may still take.
    pub fn budget_left(&self) -> u16 {
        self.budget_left
    }

    /// Mission step (moves made so far).
    pub fn step(&self) -> u16 {
        self.step
    }

    /// Images absorbed into its belief (its own and received).
    pub fn images(&self) -> u32 {
        self.images
    }

    /// The boot epoch its frames carry: how often it has booted in this mission, as
    /// its persistent storage counts (see `journal`). 0 after [`Drone::reset`].
    pub fn boot(&self) -> u16 {
        self.boot
    }

    /// Sets the boot epoch its next frames carry. Only a journal, which keeps the count
    /// on persistent storage, should call it: an epoch that goes back or repeats makes
    /// teammates drop this drone's frames as [`WireError::OldBoot`] or replays.
    ///
    /// [`WireError::OldBoot`]: crate::wire::WireError::OldBoot
    pub fn set_boot(&mut self, boot: u16) {
        self.boot = boot;
    }

    /// Its own images taken so far (the frames it has sent).
    pub fn images_own(&self) -> u32 {
        self.seq
    }

    /// Its belief over the planning window (read only): the sparse GP the planner and
    /// the objective read.
    pub fn belief(&self) -> &SparseGp<C> {
        self.belief.gp()
    }

    /// Its whole belief: the window's GP and the summary of every image.
    pub fn windowed(&self) -> &WindowedGp<C, C::Summary> {
        &self.belief
    }

    /// The lake its cells are numbered in.
    pub fn lake(&self) -> &Lake {
        &self.lake
    }

    /// The planning window: its lower-left lake cell and its workspace (cells numbered
    /// from that corner, raster at the window's origin).
    pub fn window(&self) -> (Cell, &Workspace) {
        (Cell::new(self.window.0, self.window.1), &self.ws)
    }

    /// Its settings.
    pub fn settings(&self) -> &DroneSettings {
        &self.settings
    }

    /// Takes in its own image at its current cell: `pixels` are the footprint's values
    /// in [`Workspace::footprint`] order, NaN for no-data. Returns the frame to send.
    pub fn observe(&mut self, pixels: &[f64]) -> Result<ObservationFrame, DroneError> {
        if pixels.len() != self.lake.image_pixels() {
            return Err(DroneError::BadImage);
        }
        let frame = ObservationFrame::from_values(
            self.settings.id,
            self.seq,
            self.step,
            self.cell,
            self.lake.cam_x as u8,
            self.lake.cam_y as u8,
            pixels,
        )?
        .with_boot(self.boot);
        self.absorb_frame(&frame)?;
        self.seq = self.seq.wrapping_add(1);
        Ok(frame)
    }

    /// Encodes `frame` (from [`Drone::observe`]) for the radio into `buf`, signed with
    /// the mission key when there is one; returns its length.
    pub fn encode(&self, frame: &ObservationFrame, buf: &mut [u8]) -> Result<usize, DroneError> {
        Ok(match &self.settings.key {
            Some(key) => frame.encode_signed(key, buf)?,
            None => frame.encode(buf)?,
        })
    }

    /// The radio receive path: authenticates and admits `bytes` (see the module docs)
    /// and queues the frame. A rejected frame is counted in [`Drone::rx_counters`] and
    /// changes nothing else.
    pub fn receive_bytes(&mut self, bytes: &[u8]) -> Result<(), DroneError> {
        let frame = self.rx.receive(bytes)?;
        self.receive(&frame)
    }

    /// Queues a teammate's already-authenticated frame for absorption before the next
    /// plan or estimate. A frame whose camera or cell does not fit the workspace is
    /// refused; one already queued (same sender, boot and seq) is ignored.
    pub fn receive(&mut self, frame: &ObservationFrame) -> Result<(), DroneError> {
        if !self.fits_lake(frame) {
            return Err(DroneError::BadImage);
        }
        if self
            .pending_frames()
            .iter()
            .any(|p| p.sender == frame.sender && p.boot == frame.boot && p.seq == frame.seq)
        {
            return Ok(());
        }
        if self.n_pending >= C::PENDING {
            self.flush_pending()?;
        }
        let slot = self
            .pending
            .as_mut_slice()
            .get_mut(self.n_pending)
            .ok_or(DroneError::BadImage)?;
        *slot = frame.clone();
        self.n_pending += 1;
        Ok(())
    }

    fn pending_frames(&self) -> &[ObservationFrame] {
        self.pending.as_slice().get(..self.n_pending).unwrap_or(&[])
    }

    /// What the receive path has accepted and dropped, by cause.
    pub fn rx_counters(&self) -> &RxCounters {
        self.rx.counters()
    }

    /// Frames queued and not yet absorbed.
    pub fn pending(&self) -> usize {
        self.n_pending
    }

    /// Absorbs the queued frames in the canonical order (step, sender, boot, seq).
    fn flush_pending(&mut self) -> Result<(), DroneError> {
        let n = self.n_pending;
        if let Some(queued) = self.pending.as_mut_slice().get_mut(..n) {
            queued.sort_unstable_by_key(|f| (f.step, f.sender, f.boot, f.seq));
        }
        self.n_pending = 0;
        let mut result = Ok(());
        for k in 0..n {
            let Some(f) = self.pending.as_slice().get(k).cloned() else {
                break;
            };
            if let Err(e) = self.absorb_frame(&f) {
                result = Err(e);
            }
        }
        result
    }

    /// True when `frame`'s camera is the lake's and its cell inside the lake.
    fn fits_lake(&self, frame: &ObservationFrame) -> bool {
        frame.cam_x() as usize == self.lake.cam_x
            && frame.cam_y() as usize == self.lake.cam_y
            && self.lake.contains(frame.cell)
    }

    fn absorb_frame(&mut self, frame: &ObservationFrame) -> Result<usize, DroneError> {
        if !self.fits_lake(frame) {
            return Err(DroneError::BadImage);
        }
        // Inside the window the window's mask decides what is data (a pixel it masks
        // is no-data whatever the frame says); outside it, the frame's own no-data.
        let (ws, mask) = (&self.ws, &self.mask);
        let masked = self
            .to_window(frame.cell)
            .into_iter()
            .flat_map(move |c| ws.footprint(c))
            .map(move |(i, j)| mask.is_no_data(ws.raster.index(i, j)))
            .chain(core::iter::repeat(false));
        let n_pixels = self.lake.image_pixels();
        let values = frame
            .values()
            .zip(masked)
            .map(|(v, no_data)| if no_data { None } else { v });
        let points = self
            .lake
            .image_points(frame.cell, values.clone().map(|v| v.unwrap_or(f64::NAN)))
            .take(n_pixels);
        let n = self.belief.absorb_image(points)?;
        // The measured form's summary takes the values the GP took (data pixels only).
        self.objective.add_measured(values.take(n_pixels).flatten());
        self.images += 1;
        self.base_stale = true;
        Ok(n)
    }

    /// Plans the next cell with POMCPOW from the current belief, searching in `tree`
    /// (reset first; it keeps the search until the next plan). Does not move.
    pub fn plan(&mut self, tree: &mut PlanTree<C>) -> Result<PlanOutcome, DroneError> {
        self.plan_with(tree, NoProbe)
    }

    /// [`Drone::plan`], telling `probe` when each [`Phase`] starts and ends (for a
    /// profiler; the plan is the same, bit for bit).
    pub fn plan_with<P: Probe>(
        &mut self,
        tree: &mut PlanTree<C>,
        mut probe: P,
    ) -> Result<PlanOutcome, DroneError> {
        if self.budget_left == 0 {
            return Err(DroneError::BudgetSpent);
        }
        self.refresh_base(&mut probe)?;
        let depth = self.settings.planner.max_depth;
        let here = self.to_window(self.cell).ok_or(DroneError::BadMove)?;
        self.problem.prepare(here, depth)?;
        let root = self
            .problem
            .root_state(here, self.budget_left, &self.objective);
        let mut view = IppView {
            problem: &mut self.problem,
            gp: self.belief.gp(),
            mask: &self.mask,
            objective: &mut self.objective,
            share: &self.settings.share,
            probe: &mut probe,
        };
        let rng = self.rng.as_mut().ok_or(DroneError::NotReset)?;
        view.probe.enter(Phase::Search);
        let plan = match self.settings.solver {
            Solver::Pomcpow => tree.plan(self.settings.planner, &mut view, &[root], rng),
            Solver::Greedy => crate::greedy::plan_greedy(
                &mut view,
                &root,
                self.settings.planner.tree_queries,
                rng,
            ),
        };
        view.probe.exit(Phase::Search);
        let plan = plan?;
        Ok(PlanOutcome {
            next: self.to_lake(plan.action),
            q: plan.q,
            tree_full: plan.tree_full,
            queries: plan.queries_run,
            steps: self.problem.steps,
            cells: self.problem.misses,
            obs_nodes: plan.obs_nodes,
            action_nodes: plan.action_nodes,
            particles: plan.particles,
        })
    }

    /// Moves one step to `next`, an allowed neighbour, spending one step of budget.
    pub fn move_to(&mut self, next: Cell) -> Result<(), DroneError> {
        if self.budget_left == 0 {
            return Err(DroneError::BudgetSpent);
        }
        let local = self.to_window(next);
        if next.manhattan(self.cell) != 1
            || !local.is_some_and(|c| self.problem.allowed().contains(c))
        {
            return Err(DroneError::BadMove);
        }
        self.cell = next;
        self.budget_left -= 1;
        self.step = self.step.saturating_add(1);
        // The window follows the drone (never on a lake it covers).
        self.follow()?;
        Ok(())
    }

    fn refresh_base(&mut self, probe: &mut impl Probe) -> Result<(), DroneError> {
        if self.n_pending > 0 {
            within(probe, Phase::Frames, || self.flush_pending())?;
        }
        if self.base_stale {
            let gp = self.belief.gp();
            within(probe, Phase::SetBase, || self.objective.set_base(gp))?;
            self.base_stale = false;
        }
        Ok(())
    }

    /// The drone's quantile estimate, the quantiles of its GP mean over the objective
    /// raster, into `out[..|Q|]`; returns |Q|.
    pub fn estimate(&mut self, out: &mut [f64]) -> Result<usize, DroneError> {
        self.refresh_base(&mut NoProbe)?;
        self.objective.mean_quantiles(self.belief.gp(), out)?;
        Ok(self.settings.quantiles.len().min(out.len()))
    }

    /// The drone's posterior estimate with its interval: draws of its belief over the
    /// objective raster ([`crate::estimate::posterior`]), into `out[..|Q|]`; returns the
    /// prior the draws used. `buf` is the caller's (on the firmware: stack the planner no
    /// longer needs at mission end). Changes nothing the planner reads.
    pub fn posterior_estimate<const K: usize, const Q: usize>(
        &mut self,
        settings: &PosteriorSettings,
        buf: &mut DrawBuffer<C::Real, K, Q>,
        out: &mut [Estimate],
    ) -> Result<PriorFit, DroneError> {
        self.refresh_base(&mut NoProbe)?;
        Ok(posterior_estimate(
            self.belief.gp(),
            &mut self.objective,
            settings,
            buf,
            out,
        )?)
    }
}
