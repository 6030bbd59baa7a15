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
//! The parts are CPU times ([`CpuStamp`]: wall time less the waits for a core), so that
//! other jobs on a shared machine do not inflate them; the planning step is reported in
//! both CPU and wall time. The generative steps' CPU time is their share of the
//! replica's wall time applied to its CPU time. Still noisy: compare medians, and
//! ratios taken in one run.

use crate::cli::{parse_quantiles, CliError, CliResult, DatasetArgs, PlannerArgs};
use crate::dataset;
use crate::mission::{camera_image, stream};
use qipp_core::capacity::{Capacity, Host};

/// Features of the host profile.
const MAX_FEATURES: usize = Host::FEATURES;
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
    #[arg(long, default_value_t = 30)]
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
    /// Calls per component timing (cell solve, objective of one imagined image; a quarter
    /// as many image absorptions).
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

/// A point in on-CPU time, from Linux's schedstat counters, for timing on a shared
/// machine, where wall time also counts the waits for a core.
///
/// The calling thread's CPU time is its wall time less its run-queue waits (the second
/// field of `/proc/thread-self/schedstat`), exact to the nanosecond provided it does
/// not sleep; its run-time field (the first) is only brought up to date at scheduler
/// ticks and switches. [`CpuStamp::process`] also counts the other threads: when any of
/// them ran in the span (multi-threaded code such as the exact GP's `predict_many`,
/// during which the caller sleeps), the span is the run-time fields summed over all
/// threads (`/proc/self/task/*/schedstat`), exact to a tick.
#[derive(Debug, Clone, Copy)]
pub struct CpuStamp {
    wall: Instant,
    delay_ns: u64,
    /// `(this thread's, the other threads') run-time fields`, for `process`.
    run_ns: Option<(u64, u64)>,
}

/// `(run ns, run-queue wait ns)` of a schedstat file.
fn schedstat(path: impl AsRef<std::path::Path>) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut f = text.split_whitespace().map(|t| t.parse::<u64>().ok());
    Some((f.next()??, f.next()??))
}

/// Run-time fields of the calling thread and of the process's other threads, ns.
fn run_ns() -> Option<(u64, u64)> {
    let own = schedstat("/proc/thread-self/schedstat")?.0;
    Some((own, others_run_ns()?))
}

/// Run time of the process's threads other than the caller, ns.
fn others_run_ns() -> Option<u64> {
    let me = std::fs::read_link("/proc/thread-self").ok()?;
    let me = me.file_name()?.to_owned();
    let mut total = 0;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let task = task.ok()?;
        if task.file_name() != me {
            total += schedstat(task.path().join("schedstat"))?.0;
        }
    }
    Some(total)
}

/// This thread's run-queue wait so far, ns.
fn run_delay_ns() -> Option<u64> {
    Some(schedstat("/proc/thread-self/schedstat")?.1)
}

/// A consistent `(wall, run-queue wait)` pair: no wait was accounted between the two
/// reads around the clock (a wait is accounted when the thread gets a core back).
fn wall_and_delay() -> Option<(Instant, u64)> {
    let mut last = None;
    for _ in 0..4 {
        let before = run_delay_ns()?;
        let wall = Instant::now();
        let after = run_delay_ns()?;
        if before == after {
            return Some((wall, before));
        }
        last = Some((wall, after));
    }
    last
}

impl CpuStamp {
    /// This thread's CPU time from now; `None` where the counters cannot be read.
    pub fn thread() -> Option<Self> {
        let (wall, delay_ns) = wall_and_delay()?;
        Some(Self {
            wall,
            delay_ns,
            run_ns: None,
        })
    }

    /// The whole process's CPU time from now; `None` where the counters cannot be read.
    pub fn process() -> Option<Self> {
        let run_ns = Some(run_ns()?);
        let (wall, delay_ns) = wall_and_delay()?;
        Some(Self {
            wall,
            delay_ns,
            run_ns,
        })
    }

    /// CPU seconds since the stamp (from the thread that took it; wall seconds if the
    /// counters cannot be read any more).
    pub fn elapsed(&self) -> f64 {
        let Some((wall, delay)) = wall_and_delay() else {
            return self.wall.elapsed().as_secs_f64();
        };
        let wall = wall.duration_since(self.wall).as_nanos() as u64;
        let mut ns = wall.saturating_sub(delay.saturating_sub(self.delay_ns));
        if let (Some(before), Some(now)) = (self.run_ns, self.run_ns.and_then(|_| run_ns())) {
            let others = now.1.saturating_sub(before.1);
            if others > 0 {
                ns = now.0.saturating_sub(before.0) + others;
            }
        }
        ns as f64 * 1e-9
    }
}

/// A point in wall and this thread's CPU time.
#[derive(Debug, Clone, Copy)]
struct Stamp {
    wall: Instant,
    cpu: Option<CpuStamp>,
}

/// A span of wall and CPU time, seconds (CPU = wall where CPU time cannot be read).
#[derive(Debug, Clone, Copy, Default)]
struct Span {
    wall: f64,
    cpu: f64,
}

impl Stamp {
    fn now() -> Self {
        Self {
            cpu: CpuStamp::thread(),
            wall: Instant::now(),
        }
    }

    fn elapsed(&self) -> Span {
        let wall = self.wall.elapsed().as_secs_f64();
        let cpu = self.cpu.map_or(wall, |c| c.elapsed());
        Span { wall, cpu }
    }
}

/// Timings of one planning step. Seconds of CPU time unless said otherwise.
#[derive(Debug, Clone, Copy, Default)]
struct StepSample {
    /// `Drone::plan`.
    plan: Span,
    /// The replica search, all of it (its `set_base` included).
    replica: Span,
    /// Wall time inside the replica's generative steps (imagined images), summed.
    generative_wall: f64,
    /// Generative steps and cells cached by the replica.
    steps: u32,
    cells: u32,
    /// The drone's own counts.
    drone_steps: u32,
    drone_cells: u32,
    tree_full: bool,
    /// Component costs, a call each: cell-cache solve, objective of one imagined image,
    /// `set_base`, absorbing one real image.
    solve: f64,
    se: f64,
    set_base: f64,
    absorb: f64,
}

impl StepSample {
    /// CPU time in the generative steps: their share of the replica's wall time.
    fn generative(&self) -> f64 {
        if self.replica.wall > 0.0 {
            self.generative_wall / self.replica.wall * self.replica.cpu
        } else {
            0.0
        }
    }
    fn gp(&self) -> f64 {
        self.cells as f64 * self.solve
    }
    fn objective(&self) -> f64 {
        self.steps as f64 * self.se + self.set_base
    }
    fn conditioning(&self) -> f64 {
        (self.generative() - self.gp() - self.steps as f64 * self.se).max(0.0)
    }
    fn search(&self) -> f64 {
        (self.replica.cpu - self.generative() - self.set_base).max(0.0)
    }
    /// The rest: the replica's time less GP and objective.
    fn tree(&self) -> f64 {
        self.replica.cpu - self.gp() - self.objective()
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
            objective: Box::new(<Objective>::EMPTY),
            problem: Box::new(<IppProblem>::EMPTY),
            tree: Box::new(<PlanTree>::new()),
        }
    }
}

/// `map_err` for the core's errors.
fn fail<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> CliError + '_ {
    move |e| CliError(format!("bench: {what}: {e:?}"))
}

/// CPU seconds a call of `f`, over `reps` calls.
fn per_call(reps: usize, mut f: impl FnMut()) -> f64 {
    let t = Stamp::now();
    for _ in 0..reps {
        f();
    }
    t.elapsed().cpu / reps.max(1) as f64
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

/// Times the parts of a planning step on the drone's current state (see the module docs).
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
    r.objective
        .reset(
            &ws.raster,
            mask,
            settings.objective.stride,
            gp,
            &settings.quantiles,
        )
        .map_err(fail("objective"))?;
    r.problem
        .configure(
            ws,
            &CellSet::ALL,
            settings.imagine,
            settings.objective.variance_weight,
            settings.discount,
            gp,
        )
        .map_err(fail("problem"))?;
    // The replica: set_base (as the drone's plan does after an image), then the search.
    let t0 = Stamp::now();
    r.objective.set_base(gp).map_err(fail("set_base"))?;
    r.problem
        .prepare(drone.cell(), settings.planner.max_depth)
        .map_err(fail("prepare"))?;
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
    let mut planner = Pomcpow::new(settings.planner, &mut r.tree).map_err(fail("planner"))?;
    planner
        .plan(&mut view, &[root], &mut rng)
        .map_err(fail("replica plan"))?;
    sample.replica = t0.elapsed();
    sample.generative_wall = view.in_step.as_secs_f64();
    sample.steps = r.problem.steps;
    sample.cells = r.problem.misses;

    // The components alone, on the same belief, at the neighbour with the most data.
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
    // The weight change of an imagined image one predictive sd above its prediction at
    // depth 0, as `IppProblem` forms it: sqrt(s2) g / sqrt(a^T g + sigma^2 / n).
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
    sample.set_base = per_call(reps.div_ceil(4), || {
        if let Err(e) = objective.set_base(gp) {
            err = Some(e);
        }
    });
    if let Some(e) = err {
        return Err(fail("objective")(e));
    }
    let mut copy = Box::new(gp.clone());
    let absorb_reps = reps.div_ceil(4);
    let mut total = 0.0;
    for _ in 0..absorb_reps {
        copy.as_mut().clone_from(gp);
        let t = Stamp::now();
        copy.absorb_points(black_box(next_image))
            .map_err(fail("absorb"))?;
        total += t.elapsed().cpu;
    }
    sample.absorb = total / absorb_reps as f64;
    Ok(())
}

/// numpy's median (`stats::median`), NaN when there is none.
fn median(v: &[f64]) -> f64 {
    crate::stats::median(v).unwrap_or(f64::NAN)
}

fn med(samples: &[StepSample], f: impl Fn(&StepSample) -> f64) -> f64 {
    median(&samples.iter().map(f).collect::<Vec<_>>())
}

fn max(samples: &[StepSample], f: impl Fn(&StepSample) -> f64) -> f64 {
    samples.iter().map(f).fold(0.0, f64::max)
}

/// Runs the bench and prints its table (or JSON).
pub fn bench_cmd(a: &BenchArgs) -> CliResult {
    use std::io::Write;
    let summary = run(a)?;
    let text = if a.json {
        let mut t = serde_json::to_string_pretty(&summary).map_err(|e| CliError(e.to_string()))?;
        t.push('\n');
        t
    } else {
        summary.table()
    };
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        // A closed pipe (`qipp bench | head`) is not an error of the bench.
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(CliError(format!("bench: stdout: {e}")))
        }
        _ => Ok(()),
    }
}

/// Runs the bench.
pub fn run(a: &BenchArgs) -> CliResult<Summary> {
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
    // Enough budget that every timed step plans to the full depth.
    let budget = a.images + a.steps + settings.planner.max_depth + 1;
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
    let mut drone = Box::new(<Drone>::EMPTY);
    let mut replica = Replica::new();
    for seed in a.seed..a.seed.saturating_add(a.seeds) {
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
            .map_err(fail("drone reset"))?;
        let mut step: u16 = 0;
        let image = |drone: &mut Drone, step: &mut u16| -> CliResult {
            let pixels = camera_image(&field, &ws, drone.cell(), noise, seed, 0, *step);
            drone.observe(&pixels).map_err(fail("observe"))?;
            *step += 1;
            Ok(())
        };
        for k in 0..a.images {
            if k > 0 {
                let options: Vec<Cell> = Move::ALL
                    .iter()
                    .filter_map(|&m| ws.step(drone.cell(), m))
                    .collect();
                let next = options[(rng.next_u64() % options.len() as u64) as usize];
                drone.move_to(next).map_err(fail("move"))?;
            }
            image(&mut drone, &mut step)?;
        }
        // Step 0 warms the tree's memory and is not counted.
        for k in 0..=a.steps {
            let t = Stamp::now();
            let out = drone.plan().map_err(fail("plan"))?;
            let plan = t.elapsed();
            if k > 0 {
                let mut s = StepSample {
                    plan,
                    drone_steps: out.steps,
                    drone_cells: out.cells,
                    tree_full: out.tree_full,
                    ..StepSample::default()
                };
                let next_pixels = camera_image(&field, &ws, out.next, noise, seed, 0, step);
                let next_image = ws
                    .image_points(out.next, next_pixels.iter().copied())
                    .collect::<Vec<_>>();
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
            drone.move_to(out.next).map_err(fail("move"))?;
            image(&mut drone, &mut step)?;
        }
    }
    let wall = started.elapsed().as_secs_f64();
    Ok(Summary::new(a, &settings, &field.name, &samples, wall))
}

/// One part of a planning step.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Part {
    /// Short key.
    pub key: &'static str,
    /// What it is.
    pub name: &'static str,
    /// Median CPU milliseconds a planning step.
    pub median_ms: f64,
    /// Share of the replica search's CPU time, over all steps.
    pub share: f64,
}

/// One component timed alone.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Component {
    /// Short key.
    pub key: &'static str,
    /// What it is.
    pub name: &'static str,
    /// Median CPU microseconds a call.
    pub median_us: f64,
}

/// What `qipp bench` reports (the `--json` output).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    /// Dataset name.
    pub dataset: String,
    /// First seed and number of seeds.
    pub first_seed: u64,
    /// Missions.
    pub seeds: u64,
    /// Timed planning steps per seed.
    pub steps_per_seed: usize,
    /// Real images before the first timed step.
    pub images_before: usize,
    /// Tree queries a step.
    pub queries: u32,
    /// Planning depth.
    pub depth: usize,
    /// Timed steps in all.
    pub samples: usize,
    /// Whether CPU times are the thread's on-CPU time (else wall time).
    pub cpu_clock: bool,
    /// `Drone::plan`, CPU ms: median and max.
    pub plan_cpu_ms_median: f64,
    /// See `plan_cpu_ms_median`.
    pub plan_cpu_ms_max: f64,
    /// `Drone::plan`, wall ms: median and max.
    pub plan_wall_ms_median: f64,
    /// See `plan_wall_ms_median`.
    pub plan_wall_ms_max: f64,
    /// The replica search, CPU ms, median.
    pub replica_cpu_ms_median: f64,
    /// Generative steps (imagined images) a planning step, median.
    pub generative_steps_median: f64,
    /// Cells cached a planning step, median.
    pub cells_cached_median: f64,
    /// Steps whose tree filled up.
    pub tree_full_steps: usize,
    /// The parts of a planning step: GP, objective, tree (and tree's two sub-parts).
    pub parts: Vec<Part>,
    /// The components timed alone.
    pub components: Vec<Component>,
    /// `size_of::<PlanTree>()`.
    pub tree_bytes: usize,
    /// `size_of::<Drone>()`.
    pub drone_bytes: usize,
    /// Wall seconds of the whole bench.
    pub wall_s: f64,
}

impl Summary {
    fn new(
        a: &BenchArgs,
        settings: &DroneSettings,
        dataset: &str,
        samples: &[StepSample],
        wall: f64,
    ) -> Self {
        let total: f64 = samples.iter().map(|s| s.replica.cpu).sum();
        let share = |f: fn(&StepSample) -> f64| {
            samples.iter().map(f).sum::<f64>() / total.max(f64::MIN_POSITIVE)
        };
        let part = |key, name, f: fn(&StepSample) -> f64| Part {
            key,
            name,
            median_ms: med(samples, f) * 1e3,
            share: share(f),
        };
        let component = |key, name, f: fn(&StepSample) -> f64| Component {
            key,
            name,
            median_us: med(samples, f) * 1e6,
        };
        Self {
            dataset: dataset.to_string(),
            first_seed: a.seed,
            seeds: a.seeds,
            steps_per_seed: a.steps,
            images_before: a.images,
            queries: settings.planner.tree_queries,
            depth: settings.planner.max_depth,
            samples: samples.len(),
            cpu_clock: CpuStamp::thread().is_some(),
            plan_cpu_ms_median: med(samples, |s| s.plan.cpu) * 1e3,
            plan_cpu_ms_max: max(samples, |s| s.plan.cpu) * 1e3,
            plan_wall_ms_median: med(samples, |s| s.plan.wall) * 1e3,
            plan_wall_ms_max: max(samples, |s| s.plan.wall) * 1e3,
            replica_cpu_ms_median: med(samples, |s| s.replica.cpu) * 1e3,
            generative_steps_median: med(samples, |s| s.drone_steps as f64),
            cells_cached_median: med(samples, |s| s.drone_cells as f64),
            tree_full_steps: samples.iter().filter(|s| s.tree_full).count(),
            parts: vec![
                part("gp", "GP (cell-cache solves)", StepSample::gp),
                part(
                    "objective",
                    "objective (grid eval + sort + MJ)",
                    StepSample::objective,
                ),
                part("tree", "tree (the rest)", StepSample::tree),
                part(
                    "conditioning",
                    "  of which imagined-path conditioning",
                    StepSample::conditioning,
                ),
                part(
                    "search",
                    "  of which search (UCB, widening, arena)",
                    StepSample::search,
                ),
            ],
            components: vec![
                component("cell_solve", "cell-cache solve g = A^-1 a", |s| s.solve),
                component(
                    "se_with_delta",
                    "objective of one imagined image (se_with_delta)",
                    |s| s.se,
                ),
                component(
                    "generative_step",
                    "generative step, mean over a search",
                    |s| s.generative() / s.steps.max(1) as f64,
                ),
                component("set_base", "set_base (once a planning step)", |s| {
                    s.set_base
                }),
                component(
                    "absorb_image",
                    "absorb one real 25-pixel image (between steps)",
                    |s| s.absorb,
                ),
            ],
            tree_bytes: core::mem::size_of::<PlanTree>(),
            drone_bytes: core::mem::size_of::<Drone>(),
            wall_s: wall,
        }
    }

    /// The human-readable report.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let clock = if self.cpu_clock { "CPU" } else { "wall" };
        let mut t = String::new();
        let _ = writeln!(
            t,
            "qipp bench: {}, {} seed(s) from {} x {} planning steps after {} images; {} queries, depth {}",
            self.dataset,
            self.seeds,
            self.first_seed,
            self.steps_per_seed,
            self.images_before,
            self.queries,
            self.depth
        );
        let _ = writeln!(
            t,
            "planning step (Drone::plan), {} steps: {clock} median {:.2} ms, max {:.2} ms; wall median {:.2} ms, max {:.2} ms",
            self.samples,
            self.plan_cpu_ms_median,
            self.plan_cpu_ms_max,
            self.plan_wall_ms_median,
            self.plan_wall_ms_max
        );
        let _ = writeln!(
            t,
            "a step (median): {:.0} imagined images, {:.0} cells cached; tree full in {} of {} steps",
            self.generative_steps_median,
            self.cells_cached_median,
            self.tree_full_steps,
            self.samples
        );
        let _ = writeln!(t);
        let _ = writeln!(
            t,
            "{:<42} {:>14} {:>7}",
            "part (replica on the same state)",
            format!("{clock} ms/step"),
            "share"
        );
        for p in &self.parts {
            let _ = writeln!(
                t,
                "{:<42} {:>14.3} {:>6.1}%",
                p.name,
                p.median_ms,
                p.share * 100.0
            );
        }
        let _ = writeln!(
            t,
            "{:<42} {:>14.3} {:>6.1}%",
            "replica search in all", self.replica_cpu_ms_median, 100.0
        );
        let _ = writeln!(t);
        let _ = writeln!(
            t,
            "{:<50} {:>14}",
            "component, alone (median)",
            format!("{clock} us/call")
        );
        for c in &self.components {
            let _ = writeln!(t, "{:<50} {:>14.2}", c.name, c.median_us);
        }
        let _ = writeln!(t);
        let _ = writeln!(
            t,
            "memory: PlanTree {} B, Drone {} B",
            self.tree_bytes, self.drone_bytes
        );
        let _ = writeln!(t, "bench wall time {:.1} s", self.wall_s);
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        bench: BenchArgs,
    }

    fn args() -> BenchArgs {
        let base = ["qipp", "--steps", "2", "--seeds", "2", "--images", "3"];
        let more = ["--reps", "3", "--queries", "8", "--dataset", "synthetic-A"];
        Cmd::parse_from(base.iter().chain(&more)).bench
    }

    #[test]
    fn small_bench_reports_every_part() {
        let s = run(&args()).unwrap();
        assert_eq!(s.samples, 4);
        assert_eq!((s.queries, s.depth), (8, 4));
        assert_eq!(s.tree_bytes, core::mem::size_of::<PlanTree>());
        assert_eq!(s.drone_bytes, core::mem::size_of::<Drone>());
        let keys: Vec<_> = s.parts.iter().map(|p| p.key).collect();
        assert_eq!(keys, ["gp", "objective", "tree", "conditioning", "search"]);
        // GP, objective and tree split the replica's time (by construction).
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
        let mut a = args();
        a.steps = 0;
        let e = run(&a).unwrap_err();
        assert!(e.0.contains("--steps"), "{}", e.0);
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
    }
}
