//! Reference missions: the team loop of [`crate::mission::run_mission`] flown by
//! host-side reference agents, each holding an exact GP ([`ExactGp`]) and the unbounded
//! planner ([`RefPomcpow`]) over the exact lake problem ([`RefIppProblem`]).
//!
//! Shared with `run_mission`, so that a mission differs only in the models: the start
//! cells ([`start_cells`]), budgets and partitions, the RNG streams derived from the
//! mission seed ([`stream`]: channel 3, each planner `100 + k`), the images
//! ([`camera_image`]: same noise per drone and step), the channel model and its draws,
//! dropouts and blackouts, the frames' quantisation (measured values are the frame's
//! codes, as the core drone ingests them), the score ([`true_quantiles`], pooled
//! measurements, RMSE). Duplicated here (small): the loop itself, because `run_mission`
//! is written for the core [`qipp_core::drone::Drone`].
//!
//! Differences: frames go to teammates as decoded values (no bytes, MAC or replay
//! window: the exact posterior does not depend on the order of absorption), so
//! [`RobotLog::received`] stays empty, and only the POMCPOW planner is offered (random
//! and lawnmower paths do not depend on the model: fly them with `run_mission`).

use super::exact_gp::{ExactGp, ExactGpSettings};
use super::ipp::{RefIppProblem, RefState};
use super::pomcpow::RefPomcpow;
use crate::dataset::Field;
use crate::mission::{
    camera_image, stream, true_quantiles, Comm, MissionConfig, MissionError, MissionResult,
    Planner, RobotLog,
};
use crate::team::{budgets, partitions, start_cells};
use qipp_core::drone::DroneSettings;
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

    /// Observations held (data pixels).
    pub fn observations(&self) -> usize {
        self.data.len()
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

/// Runs one mission with the reference agents (see the module docs for what is shared
/// with [`crate::mission::run_mission`]).
pub fn run_reference_mission(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
) -> Result<MissionResult, MissionError> {
    let n = cfg.robots;
    if n == 0 || n > qipp_core::config::MAX_DRONES {
        return Err(MissionError::Config(format!(
            "robots must be 1 to {}, got {n}",
            qipp_core::config::MAX_DRONES
        )));
    }
    if !(0.0..=1.0).contains(&cfg.spread) {
        return Err(MissionError::Config(format!(
            "spread must be in [0, 1], got {}",
            cfg.spread
        )));
    }
    if cfg.planner != Planner::Pomcpow {
        return Err(MissionError::Config(
            "the exact reference plans with POMCPOW only (random and lawnmower paths do not use the model)".into(),
        ));
    }
    if field.nx != ws.raster.nx || field.ny != ws.raster.ny {
        return Err(MissionError::Config(
            "field and workspace rasters differ".into(),
        ));
    }
    let fail =
        |k: usize| move |e: String| MissionError::Config(format!("reference drone {k}: {e}"));
    let mask = field.mask();
    let spread = if cfg.comm == Comm::Partitioned {
        1.0
    } else {
        cfg.spread
    };
    let starts = start_cells(ws, n, spread, &mut stream(cfg.seed, 1));
    let budget = budgets(cfg.budget, n, cfg.budget_type);
    let (allowed, regions) = if cfg.comm == Comm::Partitioned {
        let (sets, owner) = partitions(ws, &starts);
        (sets, Some(owner))
    } else {
        (vec![CellSet::ALL; n], None)
    };
    let mut channel = stream(cfg.seed, 3);
    let mut drones = Vec::with_capacity(n);
    for k in 0..n {
        let mut s = cfg.drone.clone();
        s.id = k as u8;
        s.budget = budget[k];
        let planner_seed = stream(cfg.seed, 100 + k as u64).next_u64();
        drones.push(
            RefDrone::new(&s, ws, &mask, &allowed[k], starts[k], planner_seed).map_err(fail(k))?,
        );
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
            let next = drones[k].plan().map_err(fail(k))?.map(|p| p.action);
            logs[k].plan_ms.push(t0.elapsed().as_secs_f64() * 1e3);
            let Some(next) = next else {
                continue;
            };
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
fn image_and_broadcast(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
    drones: &mut [RefDrone],
    alive: &[bool],
    round: u16,
    k: usize,
    channel: &mut Xoshiro256PlusPlus,
    out: &mut Outcome,
) -> Result<(), MissionError> {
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
    let frame = drones[k]
        .observe(&pixels)
        .map_err(|e| MissionError::Config(format!("reference drone {k}: {e}")))?;
    out.measured.extend(frame.values().flatten());
    out.images += 1;
    let blackout = cfg.blackout.is_some_and(|(a, b)| (a..=b).contains(&round));
    let (sx, sy) = ws.cell_centre_m(cell);
    for m in 0..drones.len() {
        if m == k || !alive[m] {
            continue;
        }
        let deliver = match cfg.comm {
            Comm::None | Comm::Partitioned => false,
            Comm::Full => true,
            Comm::Stochastic { eta, r } => {
                let (rx, ry) = ws.cell_centre_m(drones[m].cell());
                let dist = ((sx - rx).powi(2) + (sy - ry).powi(2)).sqrt();
                let p = 1.0 / (1.0 + (eta * (dist - r)).exp());
                let u = (channel.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                u < p
            }
        };
        if matches!(cfg.comm, Comm::Full | Comm::Stochastic { .. }) {
            out.sent += 1;
        }
        if deliver && !blackout {
            drones[m].absorb(&frame);
            out.delivered += 1;
        }
    }
    Ok(())
}
