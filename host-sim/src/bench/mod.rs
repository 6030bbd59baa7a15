//! `qipp bench`: the time of one planning step of a drone and where it goes.
//!
//! For each seed a drone is set up on the field at a random lake cell and takes
//! `--images` real images along a random walk (the mission state), then `--steps`
//! planning steps are timed, each [`Drone::plan`] followed by the planned move and its
//! image (not timed). One extra step per seed is planned first and not counted (first
//! touch of the tree's memory).
//!
//! The split of a step into parts is measured on the real [`Drone::plan`], side by side:
//! a twin drone, given the same settings, images and moves (so the same state, checked
//! by its plan being the same bit for bit), plans each step with
//! [`Drone::plan_with`] and a `PhaseClock`, the core's [`Probe`] hook, which sums the
//! wall time of each [`Phase`]:
//! * GP: the cell-cache fills (`A^-1 a` and its covariances, [`Phase::CellSolve`]);
//! * objective: the objective of each imagined image ([`Phase::Objective`]) and the
//!   step's one `set_base`;
//! * tree, the rest: the imagined-step path conditioning (the generative steps less the
//!   two parts above) and the search itself (UCB, widening, arena: the search less its
//!   generative steps), and frames absorbed before the search.
//!
//! The parts are CPU times ([`CpuStamp`]: wall time less the waits for a core), so that
//! other jobs on a shared machine do not inflate them: each phase's share of the twin's
//! wall time applied to the twin's CPU time. The headline planning step is the timed
//! drone's, without the probe, in both CPU and wall time. Still noisy: compare medians,
//! and ratios taken in one run.

use crate::cells::Cells;
use crate::dataset::{self, DatasetError, Field, LoadOptions};
use crate::mission::{lake_image, stream, Ground};
use qipp_core::drone::{Drone, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Lake, Move};
use qipp_core::gp::SparseGp;
use qipp_core::pomcpow::SearchTree;
use qipp_core::probe::{Phase, Probe};
use rand_core::RngCore;
use std::hint::black_box;
use std::time::Instant;

pub mod belief;
mod summary;
pub use crate::cpu_clock::CpuStamp;
use crate::cpu_clock::{Span, Stamp};
pub use summary::{Component, Part, Summary};

/// What to time (`qipp bench`).
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Planning steps timed per seed.
    pub steps: usize,
    /// First mission seed.
    pub seed: u64,
    /// Missions (seeds `seed`, `seed + 1`, ...).
    pub seeds: u64,
    /// Dataset spec (built-in name or file).
    pub dataset: String,
    /// How to read it.
    pub load: LoadOptions,
    /// Real images the drone takes (random walk) before the first timed step.
    pub images: usize,
    /// Image absorptions timed per step (on a copy of the belief).
    pub reps: usize,
    /// The drone's settings, quantiles included (its budget is set here).
    pub drone: DroneSettings,
    /// Camera noise added to each pixel, sd in normalised units.
    pub noise_sd: f64,
    /// The lake (`--workspace`, `--grid`, `--raster`): the dataset is loaded on its
    /// raster. One the drone's window covers is flown as a workspace (the paper's by
    /// default, bit for bit as before); a larger one in the drone's planning window
    /// ([`Drone::reset_lake`]).
    pub lake: Lake,
}

/// Where the bench flies: the field on the lake's raster, and how the drone is reset
/// there (the mission's [`Ground`]: on a lake the window covers, its workspace and
/// pixel mask, every cell allowed; on a larger one, the cells whose image is all data).
struct Flight<'a> {
    field: &'a Field,
    lake: Lake,
    ground: Ground,
    allowed: Cells,
    /// The cells every pixel of whose image has data, row-major: where a drone starts.
    data: Vec<Cell>,
}

impl<'a> Flight<'a> {
    fn new(field: &'a Field, lake: Lake, settings: &DroneSettings) -> Result<Self, BenchError> {
        let ground =
            Ground::of(field, &lake, settings).map_err(|e| BenchError::Workspace(e.to_string()))?;
        let data: Vec<Cell> = (0..lake.cells())
            .filter_map(|k| lake.cell_of_index(k))
            .filter(|&c| lake.footprint(c).all(|(i, j)| field.value(i, j).is_some()))
            .collect();
        let allowed = match ground {
            Ground::Workspace(..) => Cells::all(&lake),
            Ground::Lake(_) => {
                let mut a = Cells::none(&lake);
                data.iter().for_each(|&c| a.set(c, true));
                a
            }
        };
        Ok(Self {
            field,
            lake,
            ground,
            allowed,
            data,
        })
    }

    fn reset(
        &self,
        d: &mut Drone,
        settings: &DroneSettings,
        start: Cell,
        seed: u64,
    ) -> Result<(), BenchError> {
        self.ground
            .reset(d, settings, &self.allowed, start, seed)
            .map_err(fail("drone reset"))
    }

    /// The image over `cell` at step `step` ([`lake_image`] of drone 0).
    fn image(&self, cell: Cell, noise_sd: f64, seed: u64, step: u16) -> Vec<f64> {
        lake_image(self.field, &self.lake, cell, noise_sd, seed, 0, step)
    }
}

/// Why the bench could not run.
#[derive(Debug)]
pub enum BenchError {
    /// `steps`, `seeds` or `reps` is zero.
    ZeroCount,
    /// `images + steps` (plus the planning depth) does not fit a drone's budget.
    TooManySteps,
    /// The dataset did not load.
    Dataset(DatasetError),
    /// The field has no cell whose image is all data.
    NoLakeCell(String),
    /// The workspace is not a lake the core can hold (its geometry error).
    Workspace(String),
    /// A core call failed: what was called and the core's error.
    Core(&'static str, String),
    /// The probed twin planned another step than the timed drone.
    TwinDiffers {
        /// Mission seed.
        seed: u64,
        /// Step.
        step: usize,
        /// The twin's next cell and the drone's.
        cells: (Cell, Cell),
    },
}

impl std::fmt::Display for BenchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::ZeroCount => f.write_str("bench: steps, seeds and reps must be >= 1"),
            Self::TooManySteps => f.write_str("bench: images + steps too large"),
            Self::Dataset(e) => write!(f, "{e}"),
            Self::NoLakeCell(name) => write!(f, "bench: {name} has no cell without no-data"),
            Self::Workspace(e) => write!(
                f,
                "bench: --workspace: {e} (at most {} cells of 3.2 m x 2.4 m a side)",
                qipp_core::config::MAX_LAKE_SIDE
            ),
            Self::Core(what, e) => write!(f, "bench: {what}: {e}"),
            Self::TwinDiffers {
                seed,
                step,
                cells: (twin, drone),
            } => write!(
                f,
                "bench: the probed twin planned otherwise at seed {seed} step {step}: {twin:?} vs {drone:?}"
            ),
        }
    }
}

impl std::error::Error for BenchError {}

/// Timings of one planning step. Seconds of CPU time unless said otherwise.
#[derive(Debug, Clone, Copy, Default)]
struct StepSample {
    /// `Drone::plan` of the timed drone.
    plan: Span,
    /// `Drone::plan_with` of its twin, with the phase clock.
    probed: Span,
    /// Wall seconds and calls per [`Phase`] in the twin's step.
    phase_wall: [f64; PHASES],
    phase_calls: [u32; PHASES],
    /// The drone's own counts.
    drone_steps: u32,
    drone_cells: u32,
    tree_full: bool,
    /// CPU seconds to absorb one real image (between steps).
    absorb: f64,
}

impl StepSample {
    /// CPU seconds in `phase`: its share of the twin's wall time applied to its CPU time.
    fn cpu(&self, phase: Phase) -> f64 {
        if self.probed.wall > 0.0 {
            self.phase_wall[phase.index()] / self.probed.wall * self.probed.cpu
        } else {
            0.0
        }
    }
    /// CPU seconds a call of `phase`.
    fn per_call(&self, phase: Phase) -> f64 {
        self.cpu(phase) / self.phase_calls[phase.index()].max(1) as f64
    }
    fn gp(&self) -> f64 {
        self.cpu(Phase::CellSolve)
    }
    fn objective(&self) -> f64 {
        self.cpu(Phase::Objective) + self.cpu(Phase::SetBase)
    }
    fn conditioning(&self) -> f64 {
        (self.cpu(Phase::Imagine) - self.cpu(Phase::CellSolve) - self.cpu(Phase::Objective))
            .max(0.0)
    }
    fn search(&self) -> f64 {
        (self.cpu(Phase::Search) - self.cpu(Phase::Imagine)).max(0.0)
    }
    /// The rest: the twin's step less GP and objective.
    fn tree(&self) -> f64 {
        self.probed.cpu - self.gp() - self.objective()
    }
}

/// Phases of a planning step.
const PHASES: usize = Phase::ALL.len();

/// A [`Probe`] that sums the wall time of each phase (`Instant`, cheap enough to read
/// some thousand times a step: about 2 % of it).
#[derive(Debug, Default)]
struct PhaseClock {
    open: [Option<Instant>; PHASES],
    wall: [f64; PHASES],
    calls: [u32; PHASES],
}

impl Probe for PhaseClock {
    fn enter(&mut self, phase: Phase) {
        self.open[phase.index()] = Some(Instant::now());
    }
    fn exit(&mut self, phase: Phase) {
        let k = phase.index();
        if let Some(t) = self.open[k].take() {
            self.wall[k] += t.elapsed().as_secs_f64();
            self.calls[k] += 1;
        }
    }
}

/// `map_err` for the core's errors.
fn fail<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> BenchError {
    move |e| BenchError::Core(what, format!("{e:?}"))
}

/// CPU seconds to absorb `image` into a copy of `gp`, a call, over `reps` calls.
fn absorb_time(gp: &SparseGp, image: &[(f64, f64, f64)], reps: usize) -> Result<f64, BenchError> {
    let mut copy = Box::new(gp.clone());
    let mut total = 0.0;
    for _ in 0..reps {
        copy.as_mut().clone_from(gp);
        let t = Stamp::now();
        copy.absorb_points(black_box(image))
            .map_err(fail("absorb"))?;
        total += t.elapsed().cpu;
    }
    Ok(total / reps.max(1) as f64)
}

/// Runs the bench.
pub fn run(a: &BenchConfig) -> Result<Summary, BenchError> {
    if a.steps == 0 || a.seeds == 0 || a.reps == 0 {
        return Err(BenchError::ZeroCount);
    }
    let (nx, ny) = a.lake.pixels();
    let field = dataset::load(&a.dataset, &a.load, nx, ny).map_err(BenchError::Dataset)?;
    let flight = Flight::new(&field, a.lake, &a.drone)?;
    let mut settings = a.drone.clone();
    // Enough budget that every timed step plans to the full depth.
    let budget = a.images + a.steps + settings.planner.max_depth + 1;
    settings.budget = u16::try_from(budget).map_err(|_| BenchError::TooManySteps)?;
    let noise = a.noise_sd;
    let lake = &flight.data;
    if lake.is_empty() {
        return Err(BenchError::NoLakeCell(field.name.clone()));
    }
    let started = Instant::now();
    let mut samples: Vec<StepSample> = Vec::new();
    // The timed drone and its twin: the same settings, images and moves, so the same
    // state each step; only the twin plans with the phase clock.
    let mut drone = Box::new(<Drone>::EMPTY);
    let mut twin = Box::new(<Drone>::EMPTY);
    for seed in a.seed..a.seed.saturating_add(a.seeds) {
        let mut rng = stream(seed, 1);
        let start = lake[(rng.next_u64() % lake.len() as u64) as usize];
        let planner_seed = stream(seed, 100).next_u64();
        for d in [&mut drone, &mut twin] {
            flight.reset(d, &settings, start, planner_seed)?;
        }
        let mut step: u16 = 0;
        let image = |drones: [&mut Drone; 2], step: &mut u16| -> Result<(), BenchError> {
            let pixels = flight.image(drones[0].cell(), noise, seed, *step);
            for d in drones {
                d.observe(&pixels).map_err(fail("observe"))?;
            }
            *step += 1;
            Ok(())
        };
        for k in 0..a.images {
            if k > 0 {
                let options: Vec<Cell> = Move::ALL
                    .iter()
                    .filter_map(|&m| flight.lake.step(drone.cell(), m))
                    // On a larger lake the drone enters data cells only.
                    .filter(|c| flight.allowed.contains(*c))
                    .collect();
                let next = options[(rng.next_u64() % options.len() as u64) as usize];
                for d in [&mut drone, &mut twin] {
                    d.move_to(next).map_err(fail("move"))?;
                }
            }
            image([&mut drone, &mut twin], &mut step)?;
        }
        // Step 0 warms the trees' memory and is not counted.
        let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
        let mut twin_tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
        for k in 0..=a.steps {
            let t = Stamp::now();
            let out = drone.plan(&mut tree).map_err(fail("plan"))?;
            let plan = t.elapsed();
            let mut clock = PhaseClock::default();
            let t = Stamp::now();
            let twin_out = twin
                .plan_with(&mut twin_tree, &mut clock)
                .map_err(fail("plan"))?;
            let probed = t.elapsed();
            if (twin_out.next, twin_out.q.to_bits()) != (out.next, out.q.to_bits()) {
                return Err(BenchError::TwinDiffers {
                    seed,
                    step: k,
                    cells: (twin_out.next, out.next),
                });
            }
            if k > 0 {
                let next_pixels = flight.image(out.next, noise, seed, step);
                let next_image: Vec<_> = flight
                    .lake
                    .image_points(out.next, next_pixels.iter().copied())
                    .collect();
                samples.push(StepSample {
                    plan,
                    probed,
                    phase_wall: clock.wall,
                    phase_calls: clock.calls,
                    drone_steps: out.steps,
                    drone_cells: out.cells,
                    tree_full: out.tree_full,
                    absorb: absorb_time(drone.belief(), &next_image, a.reps)?,
                });
            }
            for d in [&mut drone, &mut twin] {
                d.move_to(out.next).map_err(fail("move"))?;
            }
            image([&mut drone, &mut twin], &mut step)?;
        }
    }
    let wall = started.elapsed().as_secs_f64();
    Ok(Summary::new(a, &settings, &field.name, &samples, wall))
}

#[cfg(test)]
mod tests {
    use super::*;
    use qipp_core::drone::PlanTree;

    fn config() -> BenchConfig {
        let mut drone = DroneSettings::default();
        drone.planner.tree_queries = 8;
        BenchConfig {
            steps: 2,
            seed: 1,
            seeds: 2,
            dataset: "synthetic-A".into(),
            load: LoadOptions::default(),
            images: 3,
            reps: 3,
            drone,
            noise_sd: 0.05,
            lake: Lake::of_workspace(&qipp_core::geometry::Workspace::paper()),
        }
    }

    #[test]
    fn small_bench_reports_every_part() {
        let s = run(&config()).unwrap();
        assert_eq!(s.samples, 4);
        assert_eq!((s.queries, s.depth), (8, 4));
        assert_eq!(s.tree_bytes, core::mem::size_of::<PlanTree>());
        assert_eq!(s.drone_bytes, core::mem::size_of::<Drone>());
        let keys: Vec<_> = s.parts.iter().map(|p| p.key).collect();
        assert_eq!(keys, ["gp", "objective", "tree", "conditioning", "search"]);
        // GP, objective and tree split the probed step's time (by construction).
        let split: f64 = s.parts[..3].iter().map(|p| p.share).sum();
        assert!((split - 1.0).abs() < 1e-9, "{split}");
        assert!(s
            .parts
            .iter()
            .all(|p| p.share.is_finite() && p.median_ms.is_finite()));
        assert!(s.generative_steps_median >= 8.0);
        assert!(s.cells_cached_median >= 1.0);
        let json: serde_json::Value = serde_json::to_value(&s).unwrap();
        assert_eq!(json["parts"][1]["key"], "objective");
        assert!(s.table().contains("objective (grid eval + sort + MJ)"));
    }

    #[test]
    fn bad_counts_are_refused() {
        let a = BenchConfig {
            steps: 0,
            ..config()
        };
        assert!(matches!(run(&a), Err(BenchError::ZeroCount)));
    }
}
