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
//! [`Drone::plan_with`] and a [`PhaseClock`], the core's [`Probe`] hook, which sums the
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

use crate::cli::{parse_quantiles, CliError, CliResult, DatasetArgs, PlannerArgs};
use crate::dataset;
use crate::mission::{camera_image, stream};
use qipp_core::drone::{Drone, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Move, Workspace};
use qipp_core::gp::SparseGp;
use qipp_core::ipp::CellSet;
use qipp_core::probe::{Phase, Probe};
use rand_core::RngCore;
use std::hint::black_box;
use std::time::Instant;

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
    /// Image absorptions timed per step (on a copy of the belief).
    #[arg(long, default_value_t = 50)]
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
fn fail<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> CliError + '_ {
    move |e| CliError(format!("bench: {what}: {e:?}"))
}

/// CPU seconds to absorb `image` into a copy of `gp`, a call, over `reps` calls.
fn absorb_time(gp: &SparseGp, image: &[(f64, f64, f64)], reps: usize) -> CliResult<f64> {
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
    // The timed drone and its twin: the same settings, images and moves, so the same
    // state each step; only the twin plans with the phase clock.
    let mut drone = Box::new(<Drone>::EMPTY);
    let mut twin = Box::new(<Drone>::EMPTY);
    for seed in a.seed..a.seed.saturating_add(a.seeds) {
        let mut rng = stream(seed, 1);
        let start = lake[(rng.next_u64() % lake.len() as u64) as usize];
        let planner_seed = stream(seed, 100).next_u64();
        for d in [&mut drone, &mut twin] {
            d.reset(&settings, &ws, &mask, &CellSet::ALL, start, planner_seed)
                .map_err(fail("drone reset"))?;
        }
        let mut step: u16 = 0;
        let image = |drones: [&mut Drone; 2], step: &mut u16| -> CliResult {
            let pixels = camera_image(&field, &ws, drones[0].cell(), noise, seed, 0, *step);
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
                    .filter_map(|&m| ws.step(drone.cell(), m))
                    .collect();
                let next = options[(rng.next_u64() % options.len() as u64) as usize];
                for d in [&mut drone, &mut twin] {
                    d.move_to(next).map_err(fail("move"))?;
                }
            }
            image([&mut drone, &mut twin], &mut step)?;
        }
        // Step 0 warms the trees' memory and is not counted.
        for k in 0..=a.steps {
            let t = Stamp::now();
            let out = drone.plan().map_err(fail("plan"))?;
            let plan = t.elapsed();
            let mut clock = PhaseClock::default();
            let t = Stamp::now();
            let twin_out = twin.plan_with(&mut clock).map_err(fail("plan"))?;
            let probed = t.elapsed();
            if (twin_out.next, twin_out.q.to_bits()) != (out.next, out.q.to_bits()) {
                return Err(CliError(format!(
                    "bench: the probed twin planned otherwise at seed {seed} step {k}: {:?} vs {:?}",
                    twin_out.next, out.next
                )));
            }
            if k > 0 {
                let next_pixels = camera_image(&field, &ws, out.next, noise, seed, 0, step);
                let next_image: Vec<_> = ws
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

/// One part of a planning step.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Part {
    /// Short key.
    pub key: &'static str,
    /// What it is.
    pub name: &'static str,
    /// Median CPU milliseconds a planning step.
    pub median_ms: f64,
    /// Share of the probed planning step's CPU time, over all steps.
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
    /// The probed twin's planning step, CPU ms, median (the phase clock's cost in).
    pub probed_cpu_ms_median: f64,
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
        let total: f64 = samples.iter().map(|s| s.probed.cpu).sum();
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
            probed_cpu_ms_median: med(samples, |s| s.probed.cpu) * 1e3,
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
                component("cell_solve", "cell-cache fill g = A^-1 a (mean)", |s| {
                    s.per_call(Phase::CellSolve)
                }),
                component(
                    "se_with_delta",
                    "objective of one imagined image (mean)",
                    |s| s.per_call(Phase::Objective),
                ),
                component("generative_step", "generative step (mean)", |s| {
                    s.per_call(Phase::Imagine)
                }),
                component("set_base", "set_base (once a planning step)", |s| {
                    s.per_call(Phase::SetBase)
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
            "part (the probed twin, same state)",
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
            "probed planning step in all", self.probed_cpu_ms_median, 100.0
        );
        let _ = writeln!(t);
        let _ = writeln!(
            t,
            "{:<50} {:>14}",
            "component, a call (median over steps)",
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
