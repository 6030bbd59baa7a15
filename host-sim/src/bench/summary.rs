//! What `qipp bench` reports: the parts of a planning step, the components a call, and
//! the table.

use super::{BenchConfig, StepSample};
use crate::cpu_clock::CpuStamp;
use qipp_core::drone::{Drone, DroneSettings, PlanTree};
use qipp_core::probe::Phase;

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
    pub(super) fn new(
        a: &BenchConfig,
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
    use super::median;

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
    }
}
