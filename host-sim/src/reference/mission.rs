//! Reference missions: the team loop of [`crate::mission::run_mission`] flown by
//! host-side reference agents, each holding an exact GP ([`ExactGp`]) and the unbounded
//! planner ([`RefPomcpow`]) over the exact lake problem ([`RefIppProblem`]).
//!
//! Shared with `run_mission`, so that a mission differs only in the models: the checks,
//! start cells, budgets and partitions ([`team_layout`]), the RNG streams derived from
//! the mission seed ([`stream`]: channel 3, each planner `100 + k`), the images
//! ([`camera_image`]: same noise per drone and step), the channel model and its draws
//! ([`channel_delivers`]), dropouts and blackouts, the frames' quantisation (measured
//! values are the frame's codes, as the core drone ingests them), the score
//! ([`true_quantiles`], pooled measurements, RMSE).
//!
//! Duplicated here (small): the loop itself, [`run_team`], because `run_mission` is
//! written for the core drone. It is generic over an [`Agent`], and the core
//! [`Drone`] is an agent too, so a test checks that `run_team` with core drones gives
//! `run_mission`'s result bit for bit; the same hook lets the comparison re-fly a
//! mission with only the planners' seeds changed (`planner_salt`), which measures how
//! much paths vary from planner randomness alone.
//!
//! Differences: frames go to teammates as decoded frames (no bytes, MAC or replay
//! window; the core drone queues and absorbs them in the same canonical order as after
//! its receive path), so [`RobotLog::received`] stays empty, and only the POMCPOW
//! planner is offered (random and lawnmower paths do not depend on the model: fly them
//! with `run_mission`).

use super::exact_gp::{ExactGp, ExactGpSettings};
use super::ipp::{RefIppProblem, RefState};
use super::pomcpow::RefPomcpow;
use crate::dataset::Field;
use crate::mission::{
    camera_image, channel_delivers, stream, team_layout, true_quantiles, Comm, MissionConfig,
    MissionError, MissionResult, Planner, RobotLog, TeamLayout,
};
use qipp_core::drone::{Drone, DroneError, DroneSettings};
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::ipp::CellSet;
use qipp_core::pomcpow::{Plan, SearchError};
use qipp_core::quantile::quantile_sorted;
use qipp_core::wire::ObservationFrame;
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::time::Instant;

/// One reference drone: the exact belief (the GP and the data it holds), the exact
/// problem and the unbounded planner, and where it is.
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
    planner: RefPomcpow<RefState, Cell, u32>,
    rng: Xoshiro256PlusPlus,
}

/// The exact GP with the core GP's hyper-parameters.
pub fn exact_settings(s: &DroneSettings) -> ExactGpSettings {
    ExactGpSettings {
        lengthscale_m: s.gp.lengthscale_m,
        signal_var: s.gp.signal_var,
        noise_sd: s.gp.noise_sd,
        prior_mean: s.gp.prior_mean,
    }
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
            planner: RefPomcpow::new(settings.planner).map_err(|e| e.to_string())?,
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
        match self.planner.plan(&mut self.problem, &[root], &mut self.rng) {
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

/// What the team loop needs of a drone.
pub trait Agent {
    /// Where it is.
    fn cell(&self) -> Cell;
    /// Steps it may still take.
    fn budget_left(&self) -> u16;
    /// Moves made so far (the image stream's step).
    fn step(&self) -> u16;
    /// Plans the next cell: `(cell, tree_full)`, `None` when there is no move.
    fn plan(&mut self) -> Result<Option<(Cell, bool)>, String>;
    /// Moves to an allowed neighbour.
    fn move_to(&mut self, next: Cell) -> Result<(), String>;
    /// Takes its own image (footprint order, NaN = no-data); returns the frame.
    fn observe(&mut self, pixels: &[f64]) -> Result<ObservationFrame, String>;
    /// Takes in a teammate's frame.
    fn receive(&mut self, frame: &ObservationFrame) -> Result<(), String>;
    /// Its own quantile estimate (quantiles of its GP mean over the objective raster).
    fn estimate(&mut self) -> Result<Vec<f64>, String>;
}

impl Agent for RefDrone {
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
    fn observe(&mut self, pixels: &[f64]) -> Result<ObservationFrame, String> {
        RefDrone::observe(self, pixels)
    }
    fn receive(&mut self, frame: &ObservationFrame) -> Result<(), String> {
        self.absorb(frame);
        Ok(())
    }
    fn estimate(&mut self) -> Result<Vec<f64>, String> {
        RefDrone::estimate(self)
    }
}

impl Agent for Box<Drone> {
    fn cell(&self) -> Cell {
        Drone::cell(self)
    }
    fn budget_left(&self) -> u16 {
        Drone::budget_left(self)
    }
    fn step(&self) -> u16 {
        Drone::step(self)
    }
    fn plan(&mut self) -> Result<Option<(Cell, bool)>, String> {
        match Drone::plan(self) {
            Ok(p) => Ok(Some((p.next, p.tree_full))),
            Err(DroneError::Search(SearchError::NoActions)) => Ok(None),
            Err(e) => Err(format!("{e:?}")),
        }
    }
    fn move_to(&mut self, next: Cell) -> Result<(), String> {
        Drone::move_to(self, next).map_err(|e| format!("{e:?}"))
    }
    fn observe(&mut self, pixels: &[f64]) -> Result<ObservationFrame, String> {
        Drone::observe(self, pixels).map_err(|e| format!("{e:?}"))
    }
    fn receive(&mut self, frame: &ObservationFrame) -> Result<(), String> {
        Drone::receive(self, frame).map_err(|e| format!("{e:?}"))
    }
    fn estimate(&mut self) -> Result<Vec<f64>, String> {
        let mut est = [0.0; qipp_core::config::MAX_QUANTILES];
        let q = Drone::estimate(self, &mut est).map_err(|e| format!("{e:?}"))?;
        Ok(est[..q].to_vec())
    }
}

/// The seed of drone `k`'s planner: `run_mission`'s at salt 0, an independent one per
/// other salt.
pub fn planner_seed(seed: u64, k: usize, salt: u64) -> u64 {
    let purpose = 100 + k as u64 + salt * (1 << 20);
    stream(seed, purpose).next_u64()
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
    let mask = field.mask();
    run_team(field, ws, cfg, |k, s, allowed, start| {
        RefDrone::new(
            s,
            ws,
            &mask,
            allowed,
            start,
            planner_seed(cfg.seed, k, salt),
        )
    })
}

/// The core drones flown by [`run_team`], the planners seeded by
/// [`planner_seed`]`(.., salt)`: `run_mission`'s result at salt 0.
pub fn run_core_mission_salted(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
    salt: u64,
) -> Result<MissionResult, MissionError> {
    let mask = field.mask();
    let n = cfg.robots;
    run_team(field, ws, cfg, |k, s, allowed, start| {
        let mut s = s.clone();
        s.team = (1u32 << n) - 1;
        if s.key.is_none() {
            s.key = Some(crate::mission::mission_key(cfg.seed));
        }
        let mut d = Box::new(<Drone>::EMPTY);
        d.reset(
            &s,
            ws,
            &mask,
            allowed,
            start,
            planner_seed(cfg.seed, k, salt),
        )
        .map_err(|e| format!("{e:?}"))?;
        Ok(d)
    })
}

/// The team loop of `run_mission` over any [`Agent`]; `make(k, settings, allowed,
/// start)` builds drone `k` (its id and budget are set in `settings`).
pub fn run_team<A: Agent>(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
    mut make: impl FnMut(usize, &DroneSettings, &CellSet, Cell) -> Result<A, String>,
) -> Result<MissionResult, MissionError> {
    if cfg.planner != Planner::Pomcpow {
        return Err(MissionError::Config(
            "the reference loop plans with POMCPOW only (random and lawnmower paths do not \
             use the model: fly them with the sparse model)"
                .into(),
        ));
    }
    let TeamLayout {
        starts,
        budget,
        allowed,
        regions,
    } = team_layout(field, ws, cfg)?;
    let n = cfg.robots;
    let fail = |k: usize| move |e: String| MissionError::Config(format!("drone {k}: {e}"));
    let mut channel = stream(cfg.seed, 3);
    let mut drones = Vec::with_capacity(n);
    for k in 0..n {
        let mut s = cfg.drone.clone();
        s.id = k as u8;
        s.budget = budget[k];
        drones.push(make(k, &s, &allowed[k], starts[k]).map_err(fail(k))?);
    }
    let mut logs: Vec<RobotLog> = (0..n)
        .map(|k| RobotLog {
            id: k as u8,
            budget: budget[k],
            path: vec![[starts[k].col, starts[k].row]],
            plan_ms: vec![],
            tree_full_steps: 0,
            received: vec![],
            own_estimate: vec![],
        })
        .collect();
    let mut out = Outcome::default();
    let lost = |k: usize, round: u16| {
        cfg.dropouts
            .iter()
            .any(|&(d, r)| d as usize == k && round >= r)
    };
    let mut alive = vec![true; n];
    let mut round: u16 = 0;
    for k in 0..n {
        alive[k] = !lost(k, 0);
        if alive[k] {
            image_and_broadcast(
                field,
                ws,
                cfg,
                &mut drones,
                &alive,
                round,
                k,
                &mut channel,
                &mut out,
            )?;
        }
    }
    loop {
        round += 1;
        let mut moved = false;
        for k in 0..n {
            alive[k] = alive[k] && !lost(k, round);
            if !alive[k] || drones[k].budget_left() == 0 {
                continue;
            }
            let t0 = Instant::now();
            let next = drones[k].plan().map_err(fail(k))?;
            logs[k].plan_ms.push(t0.elapsed().as_secs_f64() * 1e3);
            let Some((next, full)) = next else {
                continue;
            };
            if full {
                logs[k].tree_full_steps += 1;
            }
            drones[k].move_to(next).map_err(fail(k))?;
            logs[k].path.push([next.col, next.row]);
            moved = true;
            image_and_broadcast(
                field,
                ws,
                cfg,
                &mut drones,
                &alive,
                round,
                k,
                &mut channel,
                &mut out,
            )?;
        }
        if !moved {
            break;
        }
    }
    for (k, (d, log)) in drones.iter_mut().zip(logs.iter_mut()).enumerate() {
        log.own_estimate = d.estimate().map_err(fail(k))?;
    }
    let true_values = true_quantiles(field, &cfg.drone.quantiles);
    out.measured.sort_by(f64::total_cmp);
    let estimated_values: Vec<f64> = cfg
        .drone
        .quantiles
        .as_slice()
        .iter()
        .map(|&p| quantile_sorted(&out.measured, p).unwrap_or(f64::NAN))
        .collect();
    let rmse = (true_values
        .iter()
        .zip(&estimated_values)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / true_values.len().max(1) as f64)
        .sqrt();
    Ok(MissionResult {
        true_values,
        estimated_values,
        rmse,
        measurements: out.measured.len(),
        images: out.images,
        frames_sent: out.sent,
        frames_delivered: out.delivered,
        robots: logs,
        regions,
    })
}

#[derive(Default)]
struct Outcome {
    measured: Vec<f64>,
    images: usize,
    sent: usize,
    delivered: usize,
}

/// Drone `k` images its cell and the channel carries the frame to the others, with the
/// same draws as `run_mission`'s channel.
#[allow(clippy::too_many_arguments)]
fn image_and_broadcast<A: Agent>(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
    drones: &mut [A],
    alive: &[bool],
    round: u16,
    k: usize,
    channel: &mut Xoshiro256PlusPlus,
    out: &mut Outcome,
) -> Result<(), MissionError> {
    let fail = |k: usize| move |e: String| MissionError::Config(format!("drone {k}: {e}"));
    let cell = drones[k].cell();
    let pixels = camera_image(
        field,
        ws,
        cell,
        cfg.noise_sd,
        cfg.seed,
        k as u8,
        drones[k].step(),
    );
    let frame = drones[k].observe(&pixels).map_err(fail(k))?;
    out.measured.extend(frame.values().flatten());
    out.images += 1;
    let blackout = cfg.blackout.is_some_and(|(a, b)| (a..=b).contains(&round));
    for m in 0..drones.len() {
        if m == k || !alive[m] {
            continue;
        }
        let deliver = channel_delivers(&cfg.comm, ws, cell, drones[m].cell(), channel);
        if matches!(cfg.comm, Comm::Full | Comm::Stochastic { .. }) {
            out.sent += 1;
        }
        if deliver && !blackout {
            drones[m].receive(&frame).map_err(fail(m))?;
            out.delivered += 1;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::run_mission;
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
        }
    }

    /// The duplicated loop is `run_mission`'s: with core drones it gives the same
    /// result bit for bit (paths, channel counts, estimates).
    #[test]
    fn run_team_with_core_drones_is_run_mission() {
        let ws = Workspace::paper();
        let field = crate::dataset::load("synthetic-A", &Default::default(), 125, 125).unwrap();
        for (robots, comm, seed) in [
            (1, Comm::None, 3),
            (3, Comm::PAPER_STOCHASTIC, 4),
            (2, Comm::Full, 5),
        ] {
            let cfg = config(robots, comm, seed);
            let a = run_mission(&field, &ws, &cfg).unwrap();
            let b = run_core_mission_salted(&field, &ws, &cfg, 0).unwrap();
            assert_eq!(a.rmse.to_bits(), b.rmse.to_bits());
            assert_eq!(a.estimated_values, b.estimated_values);
            assert_eq!(
                (a.images, a.frames_sent, a.frames_delivered),
                (b.images, b.frames_sent, b.frames_delivered)
            );
            for (x, y) in a.robots.iter().zip(&b.robots) {
                assert_eq!(x.path, y.path);
                assert_eq!(x.own_estimate, y.own_estimate);
            }
        }
    }

    #[test]
    fn reference_team_flies_its_budgets() {
        let ws = Workspace::paper();
        let field = crate::dataset::load("synthetic-A", &Default::default(), 125, 125).unwrap();
        let cfg = config(2, Comm::Full, 1);
        let r = run_reference_mission(&field, &ws, &cfg).unwrap();
        assert!(r.rmse.is_finite());
        // Drone 1 is lost from round 3: start + 2 moves; drone 0 flies all 4.
        assert_eq!((r.robots[0].path.len(), r.robots[1].path.len()), (5, 3));
        assert_eq!(r.images, 8);
        let salted = run_reference_mission_salted(&field, &ws, &cfg, 1).unwrap();
        assert_eq!(salted.robots[0].path[0], r.robots[0].path[0]);
    }
}
