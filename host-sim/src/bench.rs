//! `qipp bench`: the time of one planning step of a drone and where it goes.
//!
//! For each seed a drone is set up on the field at a random lake cell and takes
//! `--images` real images along a random walk (the mission state), then `--steps`
//! planning steps are timed, each [`Drone::plan`] followed by the planned move and its
//! image (not timed). One extra step per seed is planned first and not counted (first
//! touch of the tree's memory).
//!
//! The split of a step into parts is measured side by side on the same state rather than
//! by instrumenting the core: right after the timed `plan`, a replica of the drone's
//! planning problem (same belief, settings and search) runs with its generative step
//! wrapped in a timer, and the components are timed alone over `--reps` calls each:
//! * GP: the cell-cache solves `g = A^-1 a` (`SparseGp::solve`), times the cells the
//!   search cached;
//! * objective: `Objective::se_with_delta` (grid evaluation of the mean change, sort,
//!   Maritz-Jarrett) times the generative steps, plus the step's one `set_base`;
//! * tree, the rest: the imagined-step path conditioning (generative-step time less the
//!   two parts above) and the search itself (UCB, widening, arena; the replica's time
//!   outside the generative step).
//!
//! Timings are wall-clock on a possibly shared machine: compare medians, and ratios taken
//! in one run.

use crate::cli::{parse_quantiles, CliError, CliResult, DatasetArgs, PlannerArgs};
use crate::dataset;
use crate::mission::{camera_image, stream};
use qipp_core::config::MAX_FEATURES;
use qipp_core::drone::{Drone, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Mask, Move, Workspace};
use qipp_core::gp::SparseGp;
use qipp_core::ipp::{CellSet, IppProblem, IppState, IppView};
use qipp_core::objective::Objective;
use qipp_core::pomcpow::{random_rollout, Pomcpow, Problem};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// `qipp bench` flags.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Planning steps timed per seed.
    #[arg(long, default_value_t = 20)]
    pub steps: usize,
    /// First mission seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Missions (seeds seed, seed+1, ...).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Built-in dataset name (see `qipp datasets`) or a .npy/.tif/.png file.
    #[arg(long, default_value = "st-clair")]
    pub dataset: String,
    #[command(flatten)]
    pub data: DatasetArgs,
    /// Real images the drone takes (random walk) before the first timed step.
    #[arg(long, default_value_t = 20)]
    pub images: usize,
    /// Calls per component timing (cell solve, objective evaluation, set_base, absorb).
    #[arg(long, default_value_t = 200)]
    pub reps: usize,
    /// quartiles | extrema | comma-separated probabilities.
    #[arg(long, default_value = "quartiles")]
    pub quantiles: String,
    #[command(flatten)]
    pub planner: PlannerArgs,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Timings of one planning step, seconds.
#[derive(Debug, Clone, Copy, Default)]
struct StepSample {
    /// `Drone::plan`.
    plan: f64,
    /// The replica search, all of it.
    replica: f64,
    /// The replica's generative steps (imagined images), summed.
    generative: f64,
    /// Generative steps and cells cached by the replica.
    steps: u32,
    cells: u32,
    /// The drone's own counts.
    drone_steps: u32,
    drone_cells: u32,
    tree_full: bool,
    /// Component costs, seconds a call.
    solve: f64,
    se: f64,
    set_base: f64,
    absorb: f64,
}

impl StepSample {
    fn gp(&self) -> f64 {
        self.cells as f64 * self.solve
    }
    fn objective(&self) -> f64 {
        self.steps as f64 * self.se + self.set_base
    }
    fn conditioning(&self) -> f64 {
        (self.generative - self.cells as f64 * self.solve - self.steps as f64 * self.se).max(0.0)
    }
    fn search(&self) -> f64 {
        (self.replica - self.generative - self.set_base).max(0.0)
    }
}

/// The drone's problem with its generative step timed (everything else delegated).
struct TimedView<'a> {
    inner: IppView<'a>,
    in_step: Duration,
}

impl Problem for TimedView<'_> {
    type State = IppState;
    type Action = Cell;
    type Obs = f32;

    fn discount(&self) -> f64 {
        self.inner.discount()
    }

    fn is_terminal(&self, s: &IppState) -> bool {
        self.inner.is_terminal(s)
    }

    fn actions(&self, s: &IppState, out: &mut [Cell]) -> usize {
        self.inner.actions(s, out)
    }

    fn step(
        &mut self,
        s: &IppState,
        a: Cell,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (IppState, f32, f64) {
        let t = Instant::now();
        let out = self.inner.step(s, a, rng);
        self.in_step += t.elapsed();
        out
    }

    fn obs_weight(&self, s: &IppState, a: Cell, sp: &IppState, o: &f32) -> f64 {
        self.inner.obs_weight(s, a, sp, o)
    }

    // The same leaf estimate as `IppView`'s, but through the timed step.
    fn estimate_value(&mut self, s: &IppState, depth: usize, rng: &mut Xoshiro256PlusPlus) -> f64 {
        random_rollout(self, s, depth, rng)
    }

    fn obs_equal(&self, a: &f32, b: &f32) -> bool {
        self.inner.obs_equal(a, b)
    }
}

/// The replica of a drone's planning state, rebuilt from its belief each step.
struct Replica {
    objective: Box<Objective>,
    problem: Box<IppProblem>,
    tree: Box<PlanTree>,
}

impl Replica {
    fn new() -> Self {
        Self {
            objective: Box::new(Objective::EMPTY),
            problem: Box::new(IppProblem::EMPTY),
            tree: Box::new(PlanTree::new()),
        }
    }
}

fn fail(what: &str) -> impl Fn(&dyn std::fmt::Debug) -> CliError + '_ {
    move |e| CliError(format!("bench: {what}: {e:?}"))
}

/// Seconds a call of `f`, over `reps` calls.
fn per_call(reps: usize, mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    t.elapsed().as_secs_f64() / reps.max(1) as f64
}

/// The footprint-mean feature vector of `cell` (data pixels only), its data-pixel count.
fn footprint_features(
    gp: &SparseGp,
    ws: &Workspace,
    mask: &Mask,
    cell: Cell,
) -> ([f64; MAX_FEATURES], usize) {
    let mut a = [0.0; MAX_FEATURES];
    let mut phi = [0.0; MAX_FEATURES];
    let mut n = 0;
    for (i, j) in ws.footprint(cell) {
        if mask.is_no_data(ws.raster.index(i, j)) {
            continue;
        }
        if gp
            .feature_vector(ws.raster.x_m(i), ws.raster.y_m(j), &mut phi)
            .is_ok()
        {
            a.iter_mut().zip(&phi).for_each(|(o, p)| *o += p);
            n += 1;
        }
    }
    a.iter_mut().for_each(|o| *o /= n.max(1) as f64);
    (a, n)
}

/// Times the parts of a planning step on the drone's current state.
#[allow(clippy::too_many_arguments)]
fn measure_parts(
    drone: &Drone,
    settings: &DroneSettings,
    ws: &Workspace,
    mask: &Mask,
    replica: &mut Replica,
    reps: usize,
    next_image: &[(f64, f64, f64)],
    seed: u64,
    sample: &mut StepSample,
) -> CliResult {
    let gp = drone.belief();
    let r = replica;
    let t = Instant::now();
    r.objective
        .reset(
            &ws.raster,
            mask,
            settings.objective.stride,
            gp,
            &settings.quantiles,
        )
        .map_err(|e| fail("objective")(&e))?;
    let _ = t;
    r.problem
        .configure(
            ws,
            &CellSet::ALL,
            settings.imagine,
            settings.objective.variance_weight,
            settings.discount,
            gp,
        )
        .map_err(|e| fail("problem")(&e))?;
    // The replica search: set_base (as the drone's plan does after an image), then POMCPOW.
    let t0 = Instant::now();
    r.objective.set_base(gp).map_err(|e| fail("set_base")(&e))?;
    let t_base = t0.elapsed();
    r.problem
        .prepare(drone.cell(), settings.planner.max_depth)
        .map_err(|e| fail("prepare")(&e))?;
    let root = r
        .problem
        .root_state(drone.cell(), drone.budget_left(), &r.objective);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut view = TimedView {
        inner: IppView {
            problem: &mut r.problem,
            gp,
            mask,
            objective: &mut r.objective,
        },
        in_step: Duration::ZERO,
    };
    let mut planner =
        Pomcpow::new(settings.planner, &mut r.tree).map_err(|e| fail("planner")(&e))?;
    planner
        .plan(&mut view, &[root], &mut rng)
        .map_err(|e| fail("replica plan")(&e))?;
    let elapsed = t0.elapsed();
    sample.replica = elapsed.as_secs_f64();
    sample.generative = view.in_step.as_secs_f64();
    sample.steps = r.problem.steps;
    sample.cells = r.problem.misses;

    // Components alone, on the same belief.
    let cell = Move::ALL
        .iter()
        .filter_map(|&m| ws.step(drone.cell(), m))
        .max_by_key(|&c| footprint_features(gp, ws, mask, c).1)
        .unwrap_or(drone.cell());
    let (a, n) = footprint_features(gp, ws, mask, cell);
    let d = gp.features();
    sample.solve = per_call(reps, || {
        let mut g = black_box(a);
        gp.solve(&mut g);
        black_box(g[0]);
    });
    // The mean change of an imagined image one sd above its prediction (as imagine_at).
    let mut g = a;
    gp.solve(&mut g);
    let var_mean: f64 = g[..d].iter().zip(&a[..d]).map(|(x, y)| x * y).sum();
    let noise = gp.settings().noise_sd;
    let s_pred = var_mean.max(0.0) + noise * noise / n.max(1) as f64;
    let scale = gp.settings().signal_var.sqrt() / s_pred.sqrt();
    let delta: Vec<f64> = g[..d].iter().map(|x| x * scale).collect();
    let q = settings.quantiles.len();
    let mut se = [0.0; qipp_core::config::MAX_QUANTILES];
    let objective = &mut r.objective;
    let mut err = None;
    sample.se = per_call(reps, || {
        if let Err(e) = objective.se_with_delta(gp, black_box(&delta), &mut se[..q]) {
            err = Some(e);
        }
        black_box(se[0]);
    });
    if let Some(e) = err {
        return Err(fail("se_with_delta")(&e));
    }
    let base_reps = reps.div_ceil(4);
    sample.set_base = per_call(base_reps, || {
        if let Err(e) = objective.set_base(gp) {
            err = Some(e);
        }
    });
    if let Some(e) = err {
        return Err(fail("set_base")(&e));
    }
    // Prefer the component cost over the one-off measurement of set_base above, which
    // is a single cold call; keep the cold one if it was cheaper (never in practice).
    sample.set_base = sample
        .set_base
        .min(t_base.as_secs_f64().max(sample.set_base));
    let mut copy = Box::new(gp.clone());
    let absorb_reps = reps.div_ceil(4);
    let mut total = Duration::ZERO;
    for _ in 0..absorb_reps {
        copy.clone_from(gp);
        let t = Instant::now();
        copy.absorb_points(black_box(next_image))
            .map_err(|e| fail("absorb")(&e))?;
        total += t.elapsed();
    }
    sample.absorb = total.as_secs_f64() / absorb_reps as f64;
    Ok(())
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_unstable_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

fn med(samples: &[StepSample], f: impl Fn(&StepSample) -> f64) -> f64 {
    median(&mut samples.iter().map(f).collect::<Vec<_>>())
}

/// The image at `cell` as absorbable points (metres, value; NaN = no-data).
fn image_points(ws: &Workspace, pixels: &[f64], cell: Cell) -> Vec<(f64, f64, f64)> {
    ws.footprint(cell)
        .zip(pixels)
        .map(|((i, j), &v)| (ws.raster.x_m(i), ws.raster.y_m(j), v))
        .collect()
}

/// Runs the bench.
pub fn bench_cmd(a: &BenchArgs) -> CliResult {
    if a.steps == 0 || a.seeds == 0 || a.reps == 0 {
        return Err(CliError(
            "bench: --steps, --seeds and --reps must be >= 1".into(),
        ));
    }
    let ws = Workspace::paper();
    let field = dataset::load(&a.dataset, &a.data.options()?, ws.raster.nx, ws.raster.ny)
        .map_err(|e| CliError(e.to_string()))?;
    let mask = field.mask();
    let mut settings = a.planner.drone(parse_quantiles(&a.quantiles)?)?;
    let depth = settings.planner.max_depth;
    let budget = a.images + a.steps + depth + 1;
    settings.budget = u16::try_from(budget)
        .map_err(|_| CliError("bench: --images + --steps too large".into()))?;
    let noise = a.planner.sensor_noise;
    let lake: Vec<Cell> = (0..ws.cells())
        .filter_map(|k| ws.cell_of_index(k))
        .filter(|&c| {
            ws.footprint(c)
                .all(|(i, j)| !mask.is_no_data(ws.raster.index(i, j)))
        })
        .collect();
    if lake.is_empty() {
        return Err(CliError(format!(
            "bench: {} has no cell without no-data",
            field.name
        )));
    }
    let started = Instant::now();
    let mut samples: Vec<StepSample> = Vec::new();
    let mut drone = Box::new(Drone::EMPTY);
    let mut replica = Replica::new();
    for seed in a.seed..a.seed + a.seeds {
        let mut rng = stream(seed, 1);
        let start = lake[(rng.next_u64() % lake.len() as u64) as usize];
        drone
            .reset(
                &settings,
                &ws,
                &mask,
                &CellSet::ALL,
                start,
                stream(seed, 100).next_u64(),
            )
            .map_err(|e| fail("drone reset")(&e))?;
        let mut step: u16 = 0;
        let mut image = |drone: &mut Drone, step: &mut u16| -> CliResult<Vec<f64>> {
            let pixels = camera_image(&field, &ws, drone.cell(), noise, seed, 0, *step);
            drone.observe(&pixels).map_err(|e| fail("observe")(&e))?;
            *step += 1;
            Ok(pixels)
        };
        for k in 0..a.images {
            if k > 0 {
                let options: Vec<Cell> = Move::ALL
                    .iter()
                    .filter_map(|&m| ws.step(drone.cell(), m))
                    .collect();
                let next = options[(rng.next_u64() % options.len() as u64) as usize];
                drone.move_to(next).map_err(|e| fail("move")(&e))?;
            }
            image(&mut drone, &mut step)?;
        }
        for k in 0..=a.steps {
            let t = Instant::now();
            let out = drone.plan().map_err(|e| fail("plan")(&e))?;
            let plan = t.elapsed().as_secs_f64();
            if k > 0 {
                let mut s = StepSample {
                    plan,
                    drone_steps: out.steps,
                    drone_cells: out.cells,
                    tree_full: out.tree_full,
                    ..StepSample::default()
                };
                let next_pixels = camera_image(&field, &ws, out.next, noise, seed, 0, step);
                let next_image = image_points(&ws, &next_pixels, out.next);
                measure_parts(
                    &drone,
                    &settings,
                    &ws,
                    &mask,
                    &mut replica,
                    a.reps,
                    &next_image,
                    stream(seed, 200 + k as u64).next_u64(),
                    &mut s,
                )?;
                samples.push(s);
            }
            drone.move_to(out.next).map_err(|e| fail("move")(&e))?;
            image(&mut drone, &mut step)?;
        }
    }
    report(
        a,
        &settings,
        &field.name,
        &samples,
        started.elapsed().as_secs_f64(),
    )
}

fn report(
    a: &BenchArgs,
    settings: &DroneSettings,
    dataset: &str,
    samples: &[StepSample],
    wall: f64,
) -> CliResult {
    let ms = 1e3;
    let us = 1e6;
    let plan_med = med(samples, |s| s.plan);
    let plan_max = samples.iter().map(|s| s.plan).fold(0.0, f64::max);
    let replica_med = med(samples, |s| s.replica);
    let sum = |f: &dyn Fn(&StepSample) -> f64| samples.iter().map(f).sum::<f64>();
    let total = sum(&|s| s.replica).max(f64::MIN_POSITIVE);
    let parts: [(&str, &str, f64, f64); 5] = [
        (
            "gp",
            "GP (cell-cache solves)",
            med(samples, StepSample::gp),
            sum(&StepSample::gp) / total,
        ),
        (
            "objective",
            "objective (grid eval + sort + MJ)",
            med(samples, StepSample::objective),
            sum(&StepSample::objective) / total,
        ),
        (
            "tree",
            "tree (the rest)",
            med(samples, |s| s.conditioning() + s.search()),
            sum(&|s| s.conditioning() + s.search()) / total,
        ),
        (
            "conditioning",
            "  imagined-step conditioning",
            med(samples, StepSample::conditioning),
            sum(&StepSample::conditioning) / total,
        ),
        (
            "search",
            "  search (UCB, widening, arena)",
            med(samples, StepSample::search),
            sum(&StepSample::search) / total,
        ),
    ];
    let tree_bytes = core::mem::size_of::<PlanTree>();
    let drone_bytes = core::mem::size_of::<Drone>();
    let steps_med = med(samples, |s| s.drone_steps as f64);
    let cells_med = med(samples, |s| s.drone_cells as f64);
    let full = samples.iter().filter(|s| s.tree_full).count();
    let gen_med = med(samples, |s| s.generative / s.steps.max(1) as f64);
    let comp = [
        (
            "cell_solve_us",
            "cell-cache solve (A^-1 a)",
            med(samples, |s| s.solve) * us,
        ),
        (
            "se_with_delta_us",
            "objective of one imagined image (se_with_delta)",
            med(samples, |s| s.se) * us,
        ),
        (
            "generative_step_us",
            "whole generative step (mean over the search)",
            gen_med * us,
        ),
        (
            "set_base_us",
            "set_base (once a step)",
            med(samples, |s| s.set_base) * us,
        ),
        (
            "absorb_image_us",
            "absorb one real image (not in the step)",
            med(samples, |s| s.absorb) * us,
        ),
    ];
    if a.json {
        let mut json = serde_json::json!({
            "dataset": dataset,
            "seeds": a.seeds,
            "first_seed": a.seed,
            "steps_per_seed": a.steps,
            "images_before": a.images,
            "queries": settings.planner.tree_queries,
            "depth": settings.planner.max_depth,
            "samples": samples.len(),
            "plan_ms": { "median": plan_med * ms, "max": plan_max * ms },
            "replica_ms_median": replica_med * ms,
            "generative_steps_median": steps_med,
            "cells_cached_median": cells_med,
            "tree_full_steps": full,
            "tree_bytes": tree_bytes,
            "drone_bytes": drone_bytes,
            "wall_s": wall,
        });
        for (key, _, m, share) in parts {
            json[format!("{key}_ms_median")] = serde_json::json!(m * ms);
            json[format!("{key}_share")] = serde_json::json!(share);
        }
        for (key, _, v) in comp {
            json[key] = serde_json::json!(v);
        }
        let text = serde_json::to_string_pretty(&json).map_err(|e| CliError(e.to_string()))?;
        println!("{text}");
        return Ok(());
    }
    println!(
        "qipp bench: {dataset}, {} seed(s) x {} planning steps after {} images; {} queries, depth {}",
        a.seeds, a.steps, a.images, settings.planner.tree_queries, settings.planner.max_depth
    );
    println!(
        "planning step (Drone::plan): median {:.2} ms, max {:.2} ms over {} steps",
        plan_med * ms,
        plan_max * ms,
        samples.len()
    );
    println!(
        "per step (median): {steps_med:.0} imagined images, {cells_med:.0} cells cached; tree full in {full} of {} steps",
        samples.len()
    );
    println!();
    println!(
        "{:<36} {:>12} {:>7}",
        "part (replica, same state)", "median ms", "share"
    );
    for (_, name, m, share) in parts {
        println!("{:<36} {:>12.3} {:>6.1}%", name, m * ms, share * 100.0);
    }
    println!(
        "{:<36} {:>12.3} {:>6.1}%",
        "total (replica search)",
        replica_med * ms,
        100.0
    );
    println!();
    println!("{:<52} {:>10}", "component (median over steps)", "us/call");
    for (_, name, v) in comp {
        println!("{name:<52} {v:>10.2}");
    }
    println!();
    println!("memory: PlanTree {tree_bytes} B, Drone {drone_bytes} B");
    println!("wall time {wall:.1} s");
    Ok(())
}
