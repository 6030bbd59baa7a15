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
//! # Capacity
//! Everything the drone stores is sized by its profile `C` ([`crate::capacity`]):
//! `Drone<Paper>` for the paper's settings on a small chip, `Drone<Host>` (the default)
//! for the simulator. [`Drone::reset`] refuses settings the profile cannot hold with
//! [`DroneError::Capacity`].

use crate::capacity::{Capacity, CapacityError, Host, Storage};
use crate::geometry::{Cell, Mask, Workspace};
use crate::gp::{GpError, GpSettings, SparseGp};
use crate::ipp::{CellSet, Imagine, IppError, IppProblem, IppView};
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
    ws: Workspace,
    mask: Mask,
    gp: SparseGp<C>,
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
        },
        ws: Workspace::ZERO,
        mask: Mask::EMPTY,
        gp: SparseGp::EMPTY,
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
    /// must be reset again before use.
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
        settings
            .planner
            .validate()
            .map_err(|b| DroneError::Search(SearchError::BadSettings(b)))?;
        Self::fits(settings, ws)?;
        self.gp
            .reset(settings.gp, ws.raster.width_m, ws.raster.height_m)?;
        self.objective.reset(
            &ws.raster,
            mask,
            settings.objective.stride,
            settings.objective.form,
            &self.gp,
            &settings.quantiles,
        )?;
        self.problem.configure(
            ws,
            allowed,
            settings.imagine,
            settings.objective.variance_weight,
            settings.discount,
            &self.gp,
        )?;
        self.settings = settings.clone();
        self.ws = *ws;
        self.mask = mask.clone();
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
        .expect_camera(ws.cam_x as u8, ws.cam_y as u8);
        self.n_pending = 0;
        Ok(())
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

    /// Its belief (read only).
    pub fn belief(&self) -> &SparseGp<C> {
        &self.gp
    }

    /// Its settings.
    pub fn settings(&self) -> &DroneSettings {
        &self.settings
    }

    /// Takes in its own image at its current cell: `pixels` are the footprint's values
    /// in [`Workspace::footprint`] order, NaN for no-data. Returns the frame to send.
    pub fn observe(&mut self, pixels: &[f64]) -> Result<ObservationFrame, DroneError> {
        if pixels.len() != self.ws.image_pixels() {
            return Err(DroneError::BadImage);
        }
        let frame = ObservationFrame::from_values(
            self.settings.id,
            self.seq,
            self.step,
            self.cell,
            self.ws.cam_x as u8,
            self.ws.cam_y as u8,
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
        if frame.cam_x() as usize != self.ws.cam_x
            || frame.cam_y() as usize != self.ws.cam_y
            || !self.ws.contains(frame.cell)
        {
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

    fn absorb_frame(&mut self, frame: &ObservationFrame) -> Result<usize, DroneError> {
        if frame.cam_x() as usize != self.ws.cam_x
            || frame.cam_y() as usize != self.ws.cam_y
            || !self.ws.contains(frame.cell)
        {
            return Err(DroneError::BadImage);
        }
        let (raster, mask) = (self.ws.raster, &self.mask);
        let points = self
            .ws
            .footprint(frame.cell)
            .zip(frame.values())
            .map(move |((i, j), v)| {
                let value = if mask.is_no_data(raster.index(i, j)) {
                    f64::NAN
                } else {
                    v.unwrap_or(f64::NAN)
                };
                (raster.x_m(i), raster.y_m(j), value)
            })
            .take(self.ws.image_pixels());
        let n = self.gp.absorb_iter(points)?;
        // The measured form's summary takes the values the GP took (data pixels only).
        let values = self
            .ws
            .footprint(frame.cell)
            .zip(frame.values())
            .filter(|((i, j), _)| !mask.is_no_data(raster.index(*i, *j)))
            .filter_map(|(_, v)| v)
            .take(self.ws.image_pixels());
        self.objective.add_measured(values);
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
        self.problem.prepare(self.cell, depth)?;
        let root = self
            .problem
            .root_state(self.cell, self.budget_left, &self.objective);
        let mut view = IppView {
            problem: &mut self.problem,
            gp: &self.gp,
            mask: &self.mask,
            objective: &mut self.objective,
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
            next: plan.action,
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
        if next.manhattan(self.cell) != 1
            || !self.ws.contains(next)
            || !self.problem.allowed().contains(next)
        {
            return Err(DroneError::BadMove);
        }
        self.cell = next;
        self.budget_left -= 1;
        self.step = self.step.saturating_add(1);
        Ok(())
    }

    fn refresh_base(&mut self, probe: &mut impl Probe) -> Result<(), DroneError> {
        if self.n_pending > 0 {
            within(probe, Phase::Frames, || self.flush_pending())?;
        }
        if self.base_stale {
            within(probe, Phase::SetBase, || self.objective.set_base(&self.gp))?;
            self.base_stale = false;
        }
        Ok(())
    }

    /// The drone's quantile estimate, the quantiles of its GP mean over the objective
    /// raster, into `out[..|Q|]`; returns |Q|.
    pub fn estimate(&mut self, out: &mut [f64]) -> Result<usize, DroneError> {
        self.refresh_base(&mut NoProbe)?;
        self.objective.mean_quantiles(&self.gp, out)?;
        Ok(self.settings.quantiles.len().min(out.len()))
    }
}
