//! Reference missions: the one team loop, [`crate::mission::run_team`], flown by
//! host-side reference agents ([`RefDrone`]), each holding an exact GP ([`ExactGp`]) and
//! the core's planner in an arena its settings never fill ([`RefTree`]) over the exact
//! lake problem ([`RefIppProblem`]).
//!
//! So a reference mission differs from [`crate::mission::run_mission`] only in the
//! models: the checks, start cells, budgets and partitions, the RNG streams derived from
//! the mission seed, the images, the channel and its draws, dropouts and blackouts, the
//! frames' quantisation (measured values are the frame's codes, as the core drone
//! ingests them) and the score are the loop's. The planners' seeds can be salted
//! ([`crate::mission::planner_seed`]) to measure how much paths vary from planner
//! randomness alone.
//!
//! Differences: frames go to teammates as decoded frames (no bytes, MAC or replay
//! window; the core drone queues and absorbs them in the same canonical order as after
//! its receive path), so [`crate::mission::RobotLog::received`] stays empty, and only
//! the POMCPOW and greedy planners are offered (random and lawnmower paths do not depend
//! on the model: fly them with `run_mission`).

use super::exact_gp::{ExactGp, ExactGpSettings};
use super::ipp::{RefIppProblem, RefState};
use crate::dataset::Field;
use crate::mission::{
    core_drone, planner_seed, run_team, Agent, Ground, MissionConfig, MissionError, MissionResult,
    Planner,
};
use qipp_core::capacity::Host;
use qipp_core::drone::{DroneSettings, Solver};
use qipp_core::geometry::{Cell, Lake, Mask, Workspace};
use qipp_core::greedy::plan_greedy;
use qipp_core::ipp::CellSet;
use qipp_core::pomcpow::{Plan, SearchError, SearchTree};
use qipp_core::quantile::quantile_sorted;
use qipp_core::wire::ObservationFrame;
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The reference drones' search tree: the core's solver, in an arena that the
/// settings a reference mission accepts never fill (a query adds at most one action
/// node and one particle per level and one observation node), so the search is the
/// unbounded one (POMCPOW's: the core's solver is checked against it on Tiger's exact
/// values in `qipp-core`).
pub type RefTree =
    qipp_core::pomcpow::Tree<RefState, Cell, u32, REF_NODES, REF_OBS_NODES, REF_NODES>;

/// Action nodes and particles of [`RefTree`]: `queries x depth` at most 4,096.
pub const REF_NODES: usize = 4096;
/// Observation nodes of [`RefTree`]: `queries + 1` at most 2,049.
pub const REF_OBS_NODES: usize = 2049;

/// One reference drone: the exact belief (the GP and the data it holds), the exact
/// problem and the core planner in a tree that never fills, and where it is.
pub struct RefDrone {
    id: u8,
    settings: DroneSettings,
    ws: Workspace,
    mask: Mask,
    cell: Cell,
    budget_left: u16,
    step: u16,
    seq: u32,
    gp: ExactGp,
    data: Vec<(f64, f64, f64)>,
    problem: RefIppProblem,
    tree: Box<RefTree>,
    rng: Xoshiro256PlusPlus,
}

/// The exact GP with the core GP's hyper-parameters.
pub fn exact_settings(s: &DroneSettings) -> ExactGpSettings {
    ExactGpSettings::from(&s.gp)
}

impl RefDrone {
    /// A drone at `start` with `settings` (its id and budget included), confined to
    /// `allowed`, whose planner RNG is seeded with `seed` (as [`qipp_core::drone::Drone::reset`]).
    pub fn new(
        settings: &DroneSettings,
        ws: &Workspace,
        mask: &Mask,
        allowed: &CellSet,
        start: Cell,
        seed: u64,
    ) -> Result<Self, String> {
        if !ws.contains(start) || !allowed.contains(start) {
            return Err("start cell outside the grid or its region".into());
        }
        let planner = settings.planner;
        planner
            .validate()
            .map_err(|b| format!("planner setting out of range: {b:?}"))?;
        let nodes = (planner.tree_queries as usize).saturating_mul(planner.max_depth);
        if nodes > REF_NODES || planner.tree_queries as usize + 1 > REF_OBS_NODES {
            return Err(format!(
                "the reference planner holds queries x depth <= {REF_NODES} (and queries < \
                 {REF_OBS_NODES}): {} x {} is too many",
                planner.tree_queries, planner.max_depth
            ));
        }
        let gs = exact_settings(settings);
        let problem = RefIppProblem::new(
            ws,
            mask,
            allowed,
            gs,
            settings.imagine,
            settings.objective.variance_weight,
            settings.objective.stride,
            settings.discount,
            &settings.quantiles,
        )
        .map_err(|e| e.to_string())?;
        Ok(Self {
            id: settings.id,
            settings: settings.clone(),
            ws: *ws,
            mask: mask.clone(),
            cell: start,
            budget_left: settings.budget,
            step: 0,
            seq: 0,
            gp: ExactGp::new(gs).map_err(|e| e.to_string())?,
            data: Vec::new(),
            problem,
            tree: Box::new(RefTree::new()),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        })
    }

    /// Where it is.
    pub fn cell(&self) -> Cell {
        self.cell
    }

    /// Steps it may still take.
    pub fn budget_left(&self) -> u16 {
        self.budget_left
    }

    /// Moves made so far.
    pub fn step(&self) -> u16 {
        self.step
    }

    /// Takes its own image (`pixels` in footprint order, NaN = no-data) through the
    /// frame's quantisation; returns the frame for the channel.
    pub fn observe(&mut self, pixels: &[f64]) -> Result<ObservationFrame, String> {
        let frame = ObservationFrame::from_values(
            self.id,
            self.seq,
            self.step,
            self.cell,
            self.ws.cam_x as u8,
            self.ws.cam_y as u8,
            pixels,
        )
        .map_err(|e| format!("{e:?}"))?;
        self.seq = self.seq.wrapping_add(1);
        self.absorb(&frame);
        Ok(frame)
    }

    /// Absorbs a frame's values at its cell's data pixels.
    pub fn absorb(&mut self, frame: &ObservationFrame) {
        let r = self.ws.raster;
        for ((i, j), v) in self.ws.footprint(frame.cell).zip(frame.values()) {
            if let Some(v) = v.filter(|_| !self.mask.is_no_data(r.index(i, j))) {
                let (x, y) = (r.x_m(i), r.y_m(j));
                if self.gp.add(x, y, v) {
                    self.data.push((x, y, v));
                }
            }
        }
    }

    /// Plans the next cell (does not move); `None` when there is no move to make.
    pub fn plan(&mut self) -> Result<Option<Plan<Cell>>, String> {
        let depth = self.settings.planner.max_depth;
        self.problem
            .prepare(&self.data, self.cell, depth, &self.mask)
            .map_err(|e| e.to_string())?;
        let root = self.problem.root_state(self.cell, self.budget_left);
        let planner = self.settings.planner;
        let plan = match self.settings.solver {
            Solver::Pomcpow => self
                .tree
                .plan(planner, &mut self.problem, &[root], &mut self.rng),
            Solver::Greedy => plan_greedy(
                &mut self.problem,
                &root,
                planner.tree_queries,
                &mut self.rng,
            ),
        };
        match plan {
            Ok(p) => Ok(Some(p)),
            Err(SearchError::NoActions) => Ok(None),
            Err(e) => Err(e.to_string()),
        }
    }

    /// Moves to an allowed neighbour, spending one step.
    pub fn move_to(&mut self, next: Cell) -> Result<(), String> {
        if self.budget_left == 0
            || next.manhattan(self.cell) != 1
            || !self.problem.allowed().contains(next)
        {
            return Err(format!("bad move to {next:?}"));
        }
        self.cell = next;
        self.budget_left -= 1;
        self.step += 1;
        Ok(())
    }

    /// Quantiles of the exact GP mean over the objective raster (the per-robot estimate).
    pub fn estimate(&mut self) -> Result<Vec<f64>, String> {
        let mut mean: Vec<f64> = self
            .gp
            .predict_many(self.problem.objective_points())
            .map_err(|e| e.to_string())?
            .iter()
            .map(|m| m.0)
            .collect();
        mean.sort_by(f64::total_cmp);
        Ok(self
            .settings
            .quantiles
            .as_slice()
            .iter()
            .map(|&p| quantile_sorted(&mean, p).unwrap_or(f64::NAN))
            .collect())
    }
}

impl Agent for RefDrone {
    type Message = ObservationFrame;
    type Error = String;
    fn cell(&self) -> Cell {
        self.cell
    }
    fn budget_left(&self) -> u16 {
        self.budget_left
    }
    fn step(&self) -> u16 {
        self.step
    }
    fn plan(&mut self) -> Result<Option<(Cell, bool)>, String> {
        Ok(RefDrone::plan(self)?.map(|p| (p.action, false)))
    }
    fn move_to(&mut self, next: Cell) -> Result<(), String> {
        RefDrone::move_to(self, next)
    }
    fn observe(&mut self, pixels: &[f64]) -> Result<(ObservationFrame, ObservationFrame), String> {
        let frame = RefDrone::observe(self, pixels)?;
        Ok((frame.clone(), frame))
    }
    fn receive(&mut self, frame: &ObservationFrame) -> Result<Option<(u16, Vec<u8>)>, String> {
        self.absorb(frame);
        Ok(None)
    }
    fn estimate(&mut self) -> Result<Vec<f64>, String> {
        RefDrone::estimate(self)
    }
    fn reboot(&mut self) -> Result<(), String> {
        Err("the exact reference model keeps no journal: --reboot needs --model sparse".into())
    }
    fn fail(k: usize, e: String) -> MissionError {
        MissionError::Config(format!("drone {k}: {e}"))
    }
}

/// Runs one mission with the reference agents (see the module docs for what is shared
/// with [`crate::mission::run_mission`]).
pub fn run_reference_mission(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
) -> Result<MissionResult, MissionError> {
    run_reference_mission_salted(field, ws, cfg, 0)
}

/// [`run_reference_mission`] with the planners seeded by [`planner_seed`]`(.., salt)`.
pub fn run_reference_mission_salted(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
    salt: u64,
) -> Result<MissionResult, MissionError> {
    if !cfg.reboots.is_empty() {
        return Err(MissionError::Config(
            "--reboot needs --model sparse (the exact reference keeps no journal)".into(),
        ));
    }
    if !matches!(cfg.planner, Planner::Pomcpow | Planner::Greedy) {
        return Err(MissionError::Config(
            "the reference model plans with POMCPOW or greedy only (random and lawnmower \
             paths do not use the model: fly them with the sparse model)"
                .into(),
        ));
    }
    let mask = field.mask();
    run_team(
        field,
        &Lake::of_workspace(ws),
        cfg,
        |k, s, allowed, start| {
            RefDrone::new(
                s,
                ws,
                &mask,
                &allowed.to_cell_set(),
                start,
                planner_seed(cfg.seed, k, salt),
            )
            .map_err(|e| RefDrone::fail(k, e))
        },
    )
}

/// The core drones with the planners seeded by [`planner_seed`]`(.., salt)`:
/// `run_mission`'s result at salt 0.
pub fn run_core_mission_salted(
    field: &Field,
    lake: &Lake,
    cfg: &MissionConfig,
    salt: u64,
) -> Result<MissionResult, MissionError> {
    let ground = Ground::of(field, lake, &cfg.drone)?;
    run_team(field, lake, cfg, core_drone::<Host>(&ground, cfg, salt))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Comm;
    use qipp_core::pomcpow::PomcpowSettings;

    fn config(robots: usize, comm: Comm, seed: u64) -> MissionConfig {
        let drone = DroneSettings {
            planner: PomcpowSettings {
                tree_queries: 30,
                ..PomcpowSettings::DEFAULT
            },
            ..DroneSettings::default()
        };
        MissionConfig {
            robots,
            budget: 4,
            budget_type: crate::team::BudgetType::Complete,
            comm,
            spread: 0.66,
            planner: Planner::Pomcpow,
            seed,
            drone,
            noise_sd: 0.05,
            // Drone 1 is lost at round 3 (a team of one has no drone 1).
            dropouts: if robots > 1 { vec![(1, 3)] } else { vec![] },
            blackout: Some((2, 2)),
            reboots: vec![],
            start_image: false,
        }
    }

    #[test]
    fn reference_team_flies_its_budgets() {
        let ws = Workspace::paper();
        let field = crate::dataset::load("synthetic-A", &Default::default(), 125, 125).unwrap();
        let cfg = config(2, Comm::Full, 1);
        let r = run_reference_mission(&field, &ws, &cfg).unwrap();
        assert!(r.rmse.is_finite());
        // Drone 1 is lost from round 3: start + 2 moves; drone 0 flies all 4. An image
        // after each move (none at the start): 4 + 2.
        assert_eq!((r.robots[0].path.len(), r.robots[1].path.len()), (5, 3));
        assert_eq!(r.images, 6);
        let salted = run_reference_mission_salted(&field, &ws, &cfg, 1).unwrap();
        assert_eq!(salted.robots[0].path[0], r.robots[0].path[0]);
    }

    /// The arena holds `queries x depth` up to `REF_NODES`: at the bound a reference
    /// drone is built, one query past it refused by name.
    #[test]
    fn reference_tree_takes_its_bound_and_refuses_one_more() {
        let ws = Workspace::paper();
        let mask = Mask::all_data(ws.raster.len());
        let with = |queries: u32| {
            let mut s = DroneSettings::default();
            s.planner.tree_queries = queries;
            s.planner.max_depth = 4;
            RefDrone::new(&s, &ws, &mask, &CellSet::ALL, Cell::new(3, 3), 1)
        };
        assert!(with((REF_NODES / 4) as u32).is_ok());
        let e = with((REF_NODES / 4) as u32 + 1).err().unwrap();
        assert!(e.contains("queries x depth <= 4096"), "{e}");
    }
}
