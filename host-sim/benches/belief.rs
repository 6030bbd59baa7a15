//! Criterion benches of the belief: the onboard sparse GP (`qipp_core::gp::SparseGp`)
//! against the exact dense reference (`qipp_sim::reference::exact_gp::ExactGp`), after
//! 0, 100 and 400 real images on the built-in St. Clair field (paper workspace: 80 m x
//! 60 m, 125 x 125 raster, 5 x 5 images).
//!
//! Groups (bench ids `GROUP/sparse/N`, `GROUP/exact/N` and `GROUP/exact-ref/N`, N = real
//! images absorbed):
//! * `update`: absorb one 25-pixel image. Sparse: `absorb_points` (25 rank-1 updates and
//!   the weight solves). Exact: `add_many` + `fit` (the incremental Cholesky growth by 25
//!   rows, which copies the n x n factor). The copy of the state each iteration starts
//!   from is made outside the timing.
//! * `raster`: the posterior mean and latent variance. Sparse: the mean over the whole
//!   125 x 125 raster (`eval_grid` with axis tables) plus `variance_at` at all 15,625
//!   pixels. Exact: `predict_many` on a fixed sample of [`EXACT_PROBES`] raster pixels,
//!   since the whole raster costs minutes after 100 images; prediction is linear in the
//!   points, so the full-raster time is this one times 15,625 / [`EXACT_PROBES`].
//!   `raster_mean/sparse/N` is the mean alone.
//! * `objective`: the objective of one imagined image (update + d + variance term).
//!   Sparse: the planner's own generative step, `IppView::step` from the root state to a
//!   neighbouring cell (rank-1 footprint-mean update, grid evaluation of the mean change
//!   on the 625-point objective raster, partial sort, Maritz-Jarrett standard errors,
//!   variance term), with the cell cache warm as it is for all but the first visit of a
//!   cell in a search. `objective_depth3/sparse/N` is the same from a state three
//!   imagined images deep. Exact, written plainly: the latent variance and predictive
//!   mean at the image's 25 pixels, an imagined image drawn from them (pixel by pixel; a
//!   joint draw would add one 25 x 25 factorisation), the GP conditioned on it
//!   (`add_many` + `fit`), the mean recomputed on the same 625 objective points
//!   (`predict_many`, which also computes their variances: the reference has no mean-only
//!   call), sort, Maritz-Jarrett standard errors and `d`.
//!   `objective/exact-ref/N` is the exact reference planner's own imagined image
//!   (`reference::ipp::RefIppProblem::step`: a joint draw of the image's pixels and
//!   exact conditioning of the mean over the same 625 points, against covariances that
//!   `prepare` formed once for the step).
//! * `cell_solve/sparse/N`: one cell-cache entry, `g = A^-1 a` (two triangular solves).
//! * `prepare`: the once-a-planning-step work. Sparse: `Objective::set_base` and the
//!   cell-cache solves of the 41 cells a depth-4 search reaches. Exact reference:
//!   `RefIppProblem::prepare` (a fresh Cholesky factor of the data, the posterior mean
//!   and the covariances over the reachable cells), after at most `QIPP_BENCH_REF_MAX`
//!   images (default 100: the unblocked factorisation takes minutes at 400).
//!
//! Times are on-CPU time of the process by default (its CPU clock, not the waits for a core,
//! see `qipp_sim::cpu_clock::CpuStamp`), so that other jobs on a shared machine do not
//! inflate them; the exact GP's `predict_many` uses all cores, and its figure is the work
//! summed over them. `QIPP_BENCH_CLOCK=wall` measures wall time instead.
//!
//! `QIPP_BENCH_STAGES=0,100` limits the image counts. The whole run takes about six
//! minutes, most of it after 400 images (fitting the exact GP's 10,000 observations, then
//! seconds an iteration for the exact raster and objective).
//!
//! Run: `cargo bench -p qipp-sim --bench belief -- --warm-up-time 1 --measurement-time 3`.

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{BatchSize, BenchmarkGroup, Criterion, SamplingMode, Throughput};
use qipp_core::capacity::{Capacity, Host};
use qipp_core::config::MAX_RASTER_SIDE;

const MAX_FEATURES: usize = Host::FEATURES;
use qipp_core::geometry::{Cell, Mask, Move, Workspace};
use qipp_core::gp::{AxisTable, GpSettings, SparseGp, MAX_AXIS};
use qipp_core::ipp::{CellSet, Imagine, IppProblem, IppState, IppView};
use qipp_core::objective::{objective_value, Objective, DEFAULT_VARIANCE_WEIGHT};
use qipp_core::pomcpow::Problem;
use qipp_core::probe::NoProbe;
use qipp_core::quantile::{mj_se_sorted, QuantileSet};
use qipp_core::rng::standard_normal;
use qipp_sim::cpu_clock::CpuStamp;
use qipp_sim::dataset::{load, Field, LoadOptions};
use qipp_sim::mission::{camera_image, stream};
use qipp_sim::reference::exact_gp::{ExactGp, ExactGpSettings};
use qipp_sim::reference::ipp::RefIppProblem;
use rand_core::RngCore;
use rand_xoshiro::Xoshiro256PlusPlus;
use std::hint::black_box;
use std::time::Duration;

/// Raster pixels the exact `raster` bench predicts at (one chunk of `predict_many`).
const EXACT_PROBES: usize = 256;
/// Objective-raster stride (the planner's default).
const STRIDE: usize = 5;
const SEED: u64 = 2024;

type Points = Vec<(f64, f64, f64)>;

/// The field, the images and the fixed probe points shared by every bench.
struct World {
    ws: Workspace,
    mask: Mask,
    gs: GpSettings,
    quantiles: QuantileSet,
    /// 400 images at random lake cells, in order.
    images: Vec<Points>,
    /// The drone's cell for the objective benches, and the neighbour it imagines.
    root: Cell,
    next: Cell,
    /// The image bench `update` absorbs (at `next`).
    next_image: Points,
    /// Pixel centres of the image at `next`.
    next_pixels: Vec<(f64, f64)>,
    /// The objective raster's data points (as `Objective::reset` picks them).
    objective_points: Vec<(f64, f64)>,
    /// The exact `raster` bench's pixels.
    probes: Vec<(f64, f64)>,
}

fn points(field: &Field, ws: &Workspace, cell: Cell, step: u16) -> Points {
    let img = camera_image(field, ws, cell, 0.05, SEED, 0, step);
    ws.image_points(cell, img).collect()
}

impl World {
    fn new() -> Self {
        let ws = Workspace::paper();
        let (nx, ny) = (ws.raster.nx, ws.raster.ny);
        let field = load("st-clair", &LoadOptions::default(), nx, ny).expect("st-clair");
        let mask = field.mask();
        let lake = |c: Cell| {
            ws.footprint(c)
                .all(|(i, j)| !mask.is_no_data(ws.raster.index(i, j)))
        };
        let lake_cells: Vec<Cell> = (0..ws.cells())
            .filter_map(|k| ws.cell_of_index(k))
            .filter(|&c| lake(c))
            .collect();
        let mut rng = stream(SEED, 7);
        let mut pick = || lake_cells[(rng.next_u64() % lake_cells.len() as u64) as usize];
        let images = (0..400)
            .map(|t| points(&field, &ws, pick(), t as u16))
            .collect();
        let (root, next) = loop {
            let root = pick();
            let next = Move::ALL
                .iter()
                .filter_map(|&m| ws.step(root, m))
                .find(|&c| lake(c));
            if let Some(next) = next {
                break (root, next);
            }
        };
        let next_image = points(&field, &ws, next, 400);
        let next_pixels = next_image.iter().map(|&(x, y, _)| (x, y)).collect();
        let off = STRIDE / 2;
        let mut objective_points = Vec::new();
        for j in (off..ny).step_by(STRIDE) {
            for i in (off..nx).step_by(STRIDE) {
                if !mask.is_no_data(ws.raster.index(i, j)) {
                    objective_points.push((ws.raster.x_m(i), ws.raster.y_m(j)));
                }
            }
        }
        let probes = (0..EXACT_PROBES)
            .map(|k| {
                let p = k * (nx * ny) / EXACT_PROBES;
                (ws.raster.x_m(p % nx), ws.raster.y_m(p / nx))
            })
            .collect();
        Self {
            ws,
            mask,
            gs: GpSettings::default(),
            quantiles: QuantileSet::quartiles(),
            images,
            root,
            next,
            next_image,
            next_pixels,
            objective_points,
            probes,
        }
    }

    fn sparse(&self, n: usize) -> Box<SparseGp> {
        let mut gp = Box::new(<SparseGp>::EMPTY);
        gp.reset(self.gs, self.ws.raster.width_m, self.ws.raster.height_m)
            .expect("sparse reset");
        for img in &self.images[..n] {
            gp.absorb_points(img).expect("absorb");
        }
        gp
    }

    fn exact(&self, n: usize) -> ExactGp {
        let mut gp = ExactGp::new(ExactGpSettings {
            lengthscale_m: self.gs.lengthscale_m,
            signal_var: self.gs.signal_var,
            noise_sd: self.gs.noise_sd,
            prior_mean: self.gs.prior_mean,
        })
        .expect("exact settings");
        for img in &self.images[..n] {
            gp.add_many(img.iter().copied());
        }
        gp.fit().expect("exact fit");
        gp
    }

    /// Maritz-Jarrett standard errors of the quantiles of `means` (sorted in place).
    fn se(&self, means: &mut [f64]) -> Vec<f64> {
        means.sort_unstable_by(f64::total_cmp);
        self.quantiles
            .as_slice()
            .iter()
            .map(|&p| mj_se_sorted(means, p).expect("mj"))
            .collect()
    }
}

/// The exact objective of one imagined image at the world's `next` cell, written plainly.
fn exact_objective(
    w: &World,
    gp: &mut ExactGp,
    se_before: &[f64],
    rng: &mut Xoshiro256PlusPlus,
) -> f64 {
    let noise_var = w.gs.noise_sd * w.gs.noise_sd;
    let at_pixels = gp.predict_many(&w.next_pixels).expect("predict pixels");
    let variance_sum: f64 = at_pixels.iter().map(|p| p.1).sum();
    let imagined = w
        .next_pixels
        .iter()
        .zip(&at_pixels)
        .map(|(&(x, y), &(m, v))| (x, y, m + (v + noise_var).sqrt() * standard_normal(rng)));
    gp.add_many(imagined);
    let mut means: Vec<f64> = gp
        .predict_many(&w.objective_points)
        .expect("predict objective")
        .into_iter()
        .map(|p| p.0)
        .collect();
    let se_after = w.se(&mut means);
    objective_value(se_before, &se_after, variance_sum, DEFAULT_VARIANCE_WEIGHT)
}

/// The sparse planner's objective state for a drone at `w.root` holding `gp`.
struct Planner {
    objective: Box<Objective>,
    problem: Box<IppProblem>,
    root: IppState,
}

impl Planner {
    fn new(w: &World, gp: &SparseGp) -> Self {
        let mut objective = Box::new(<Objective>::EMPTY);
        objective
            .reset(
                &w.ws.raster,
                &w.mask,
                STRIDE,
                qipp_core::objective::ObjectiveForm::GpMean,
                gp,
                &w.quantiles,
            )
            .expect("objective reset");
        let mut problem = Box::new(<IppProblem>::EMPTY);
        problem
            .configure(
                &w.ws,
                &CellSet::ALL,
                Imagine::Sample,
                DEFAULT_VARIANCE_WEIGHT,
                0.8,
                gp,
            )
            .expect("configure");
        problem.prepare(w.root, 4).expect("prepare");
        let root = problem.root_state(w.root, 15, &objective);
        Self {
            objective,
            problem,
            root,
        }
    }

    fn view<'a>(&'a mut self, w: &'a World, gp: &'a SparseGp) -> IppView<'a> {
        IppView {
            problem: &mut self.problem,
            gp,
            mask: &w.mask,
            objective: &mut self.objective,
            share: &qipp_core::ipp::TeamShare::NONE,
            probe: NoProbe,
        }
    }
}

fn stages() -> Vec<usize> {
    std::env::var("QIPP_BENCH_STAGES")
        .ok()
        .map(|s| s.split(',').filter_map(|t| t.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![0, 100, 400])
        .into_iter()
        .filter(|&n| n <= 400)
        .collect()
}

/// The slow exact benches: ten flat samples, at least one iteration each.
fn slow<M: Measurement>(g: &mut BenchmarkGroup<'_, M>) {
    g.sample_size(10).sampling_mode(SamplingMode::Flat);
}

fn benches<M: Measurement>(c: &mut Criterion<M>) {
    let w = World::new();
    let (nx, ny) = (w.ws.raster.nx, w.ws.raster.ny);
    for n in stages() {
        let sparse = w.sparse(n);
        eprintln!("[belief] fitting the exact GP on {n} images ...");
        let t0 = std::time::Instant::now();
        let mut exact = w.exact(n);
        eprintln!(
            "[belief] exact GP: {} observations, fitted in {:.1} s",
            exact.len(),
            t0.elapsed().as_secs_f64()
        );
        // Copies of the exact state are made outside the timing, one a batch: several
        // while they are small, one at a time after images (80 MB at 100, 800 MB at 400).
        let exact_batch = if n == 0 {
            BatchSize::NumIterations(16)
        } else {
            BatchSize::PerIteration
        };
        let mut g = c.benchmark_group("update");
        g.bench_function(format!("sparse/{n}"), |b| {
            b.iter_batched_ref(
                || sparse.clone(),
                |gp| gp.absorb_points(black_box(&w.next_image)).expect("absorb"),
                BatchSize::NumIterations(16),
            )
        });
        if n > 0 {
            slow(&mut g);
        }
        g.bench_function(format!("exact/{n}"), |b| {
            b.iter_batched(
                || exact.clone(),
                |mut gp| {
                    gp.add_many(w.next_image.iter().copied());
                    gp.fit().expect("fit");
                    gp
                },
                exact_batch,
            )
        });
        g.finish();

        let mut tx = Box::new(AxisTable::<[f64; MAX_RASTER_SIDE * MAX_AXIS]>::EMPTY);
        let mut ty = Box::new(AxisTable::<[f64; MAX_RASTER_SIDE * MAX_AXIS]>::EMPTY);
        tx.fill(sparse.axis_x(), (0..nx).map(|i| w.ws.raster.x_m(i)))
            .expect("tx");
        ty.fill(sparse.axis_y(), (0..ny).map(|j| w.ws.raster.y_m(j)))
            .expect("ty");
        let mut grid = vec![0.0; nx * ny];
        let mut g = c.benchmark_group("raster_mean");
        g.bench_function(format!("sparse/{n}"), |b| {
            b.iter(|| {
                sparse
                    .eval_grid(
                        sparse.mean_weights(),
                        sparse.settings().prior_mean,
                        &tx,
                        &ty,
                        &mut grid,
                    )
                    .expect("grid");
                black_box(grid[nx * ny / 2])
            })
        });
        g.finish();
        let mut g = c.benchmark_group("raster");
        g.sample_size(20);
        g.bench_function(format!("sparse/{n}"), |b| {
            b.iter(|| {
                sparse
                    .eval_grid(
                        sparse.mean_weights(),
                        sparse.settings().prior_mean,
                        &tx,
                        &ty,
                        &mut grid,
                    )
                    .expect("grid");
                let mut var_sum = 0.0;
                for j in 0..ny {
                    for i in 0..nx {
                        var_sum += sparse.variance_at(w.ws.raster.x_m(i), w.ws.raster.y_m(j));
                    }
                }
                black_box((grid[nx * ny / 2], var_sum))
            })
        });
        if n > 0 {
            slow(&mut g);
        }
        g.bench_function(format!("exact/{n}"), |b| {
            b.iter(|| black_box(exact.predict_many(&w.probes).expect("predict")))
        });
        g.finish();

        let mut g = c.benchmark_group("cell_solve");
        let mut a = [0.0; MAX_FEATURES];
        let (cx, cy) = w.ws.cell_centre_m(w.next);
        sparse.feature_vector(cx, cy, &mut a).expect("phi");
        g.bench_function(format!("sparse/{n}"), |b| {
            b.iter(|| {
                let mut v = black_box(a);
                sparse.solve(&mut v);
                black_box(v[0])
            })
        });
        g.finish();

        let mut planner = Planner::new(&w, &sparse);
        let root = planner.root;
        let mut rng = stream(SEED, 11);
        let mut g = c.benchmark_group("objective");
        g.bench_function(format!("sparse/{n}"), |b| {
            let mut view = planner.view(&w, &sparse);
            b.iter(|| black_box(view.step(&root, w.next, &mut rng)))
        });
        let se_before = {
            let mut means: Vec<f64> = exact
                .predict_many(&w.objective_points)
                .expect("base")
                .into_iter()
                .map(|p| p.0)
                .collect();
            w.se(&mut means)
        };
        if n > 0 {
            slow(&mut g);
        }
        g.bench_function(format!("exact/{n}"), |b| {
            b.iter_batched(
                || exact.clone(),
                |mut gp| {
                    let f = exact_objective(&w, &mut gp, &se_before, &mut rng);
                    (gp, f)
                },
                exact_batch,
            )
        });
        g.finish();

        let mut g = c.benchmark_group("objective_depth3");
        g.bench_function(format!("sparse/{n}"), |b| {
            let mut view = planner.view(&w, &sparse);
            let s1 = view.step(&root, w.next, &mut rng).0;
            let s2 = view.step(&s1, w.root, &mut rng).0;
            let s3 = view.step(&s2, w.next, &mut rng).0;
            assert_eq!(s3.depth, 3);
            b.iter(|| black_box(view.step(&s3, w.root, &mut rng)))
        });
        g.finish();

        // Once a planning step. Sparse: set_base and the cell-cache solves of the 41
        // cells a depth-4 search can reach.
        let diamond: Vec<[f64; MAX_FEATURES]> = (0..w.ws.cells())
            .filter_map(|k| w.ws.cell_of_index(k))
            .filter(|c| c.manhattan(w.root) <= 4)
            .map(|c| {
                let (x, y) = w.ws.cell_centre_m(c);
                let mut a = [0.0; MAX_FEATURES];
                sparse.feature_vector(x, y, &mut a).expect("phi");
                a
            })
            .collect();
        let mut g = c.benchmark_group("prepare");
        g.bench_function(format!("sparse/{n}"), |b| {
            b.iter(|| {
                planner.objective.set_base(&sparse).expect("set_base");
                for a in &diamond {
                    let mut v = *a;
                    sparse.solve(&mut v);
                    black_box(v[0]);
                }
            })
        });
        if n > ref_max() {
            g.finish();
            continue;
        }
        // The exact reference planner's problem: `prepare` factorises the data afresh
        // (O(n^3)) and forms the covariances over the reachable cells; each imagined
        // image after it is a small joint draw and an |O| x m product.
        let data: Points = w.images[..n]
            .iter()
            .flatten()
            .filter(|p| !p.2.is_nan())
            .copied()
            .collect();
        let mut reference = RefIppProblem::new(
            &w.ws,
            &w.mask,
            &CellSet::ALL,
            *exact.settings(),
            Imagine::Sample,
            DEFAULT_VARIANCE_WEIGHT,
            STRIDE,
            0.8,
            &w.quantiles,
        )
        .expect("reference problem");
        if n > 0 {
            slow(&mut g);
        }
        g.bench_function(format!("exact-ref/{n}"), |b| {
            b.iter(|| {
                reference
                    .prepare(&data, w.root, 4, &w.mask)
                    .expect("prepare")
            })
        });
        g.finish();
        reference
            .prepare(&data, w.root, 4, &w.mask)
            .expect("prepare");
        let ref_root = reference.root_state(w.root, 15);
        let mut g = c.benchmark_group("objective");
        g.bench_function(format!("exact-ref/{n}"), |b| {
            b.iter(|| black_box(reference.step(&ref_root, w.next, &mut rng)))
        });
        g.finish();
    }
}

/// Largest image count for the exact reference planner's benches (its `prepare`
/// factorises the data unblocked: minutes at 400 images). `QIPP_BENCH_REF_MAX`.
fn ref_max() -> usize {
    std::env::var("QIPP_BENCH_REF_MAX")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100)
}

/// Criterion measurement: on-CPU nanoseconds of the process ([`CpuStamp::process`]),
/// so that the other jobs of a shared machine do not inflate the figures. The exact
/// GP's `predict_many` runs on all cores: its figure is the work summed over threads.
struct Cpu;

struct Nanoseconds;

impl ValueFormatter for Nanoseconds {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = match typical {
            t if t < 1e3 => (1.0, "ns"),
            t if t < 1e6 => (1e-3, "us"),
            t if t < 1e9 => (1e-6, "ms"),
            _ => (1e-9, "s"),
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }

    fn scale_throughputs(&self, _typical: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let n = match t {
            Throughput::Bytes(n) | Throughput::BytesDecimal(n) | Throughput::Elements(n) => *n,
        };
        values.iter_mut().for_each(|v| *v = n as f64 * 1e9 / *v);
        "/s"
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for Cpu {
    type Intermediate = Option<CpuStamp>;
    type Value = f64;

    fn start(&self) -> Option<CpuStamp> {
        CpuStamp::process()
    }

    fn end(&self, start: Option<CpuStamp>) -> f64 {
        start.map_or(f64::NAN, |s| s.elapsed() * 1e9)
    }

    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }

    fn zero(&self) -> f64 {
        0.0
    }

    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }

    fn formatter(&self) -> &dyn ValueFormatter {
        &Nanoseconds
    }
}

fn config<M: Measurement>(c: Criterion<M>) -> Criterion<M> {
    c.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .nresamples(20_000)
        .configure_from_args()
}

/// CPU time unless `QIPP_BENCH_CLOCK=wall` (or the counters cannot be read).
fn main() {
    let wall = std::env::var("QIPP_BENCH_CLOCK").is_ok_and(|v| v == "wall");
    if wall || CpuStamp::process().is_none() {
        eprintln!("[belief] clock: wall time");
        let mut c = config(Criterion::default());
        benches(&mut c);
        c.final_summary();
    } else {
        eprintln!("[belief] clock: on-CPU time of the process");
        let mut c = config(Criterion::default().with_measurement(Cpu));
        benches(&mut c);
        c.final_summary();
    }
}
