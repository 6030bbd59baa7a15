//! The bounded core against the exact reference: the same missions (field, seed and
//! settings) flown once with [`run_mission`] (sparse GP, rank-one imagined images,
//! bounded tree) and once with [`run_reference_mission`] (exact GP, full 25-pixel
//! imagined images, a search tree that never fills), paired by seed.
//!
//! Reported per field and quantile set: the median RMSE of each, the one-sided
//! Wilcoxon signed-rank p-values for "bounded is worse" ([`lower_error_test`]`(bounded,
//! reference)`: H1 the reference's error is lower) and the reverse, how far the paths
//! agree (identical first moves, moves agreed before the paths part, shared cells as
//! the Jaccard index of the visited cell sets, identical paths), how far the pooled
//! estimates and the drones' own GP-mean estimates differ, and the mean wall time of a
//! planning step of each. The acceptance rule ([`verdict`]): p > 0.05 for "bounded is
//! worse" over all pairs, and in every group after Holm's adjustment for the number of
//! groups.
//!
//! # Baselines
//! The planner is randomised (imagined images are draws), and the two models consume
//! the planner's RNG differently from the first imagined image on, so even identical
//! models would not fly identical paths. To tell model differences from that noise,
//! each mission is also flown by the bounded core with only its planners' seeds
//! changed ([`run_core_mission_salted`]; cheap), and optionally by the reference
//! likewise ([`CompareSpec::reference_baseline`]; doubles the cost): the agreement of
//! those pairs is the floor that "paths mostly agree" can be read against.
//!
//! `qipp compare-reference` and the ignored test
//! `tests/core_vs_reference.rs` run it.

use super::mission::{
    run_core_mission_salted, run_reference_mission, run_reference_mission_salted,
};
use crate::dataset::{self, DatasetError, Field, LoadOptions};
use crate::mission::{
    lake_workspace, run_lake_mission_with, Comm, MissionConfig, MissionError, MissionResult,
    Planner,
};
use crate::quantile_set::quantiles_name;
use crate::stats::{lower_error_test, median};
use crate::team::BudgetType;
use qipp_core::capacity::Host;
use qipp_core::drone::DroneSettings;
use qipp_core::geometry::Lake;
use qipp_core::quantile::QuantileSet;
use std::collections::BTreeSet;
use std::time::Instant;

/// What to compare.
#[derive(Debug, Clone)]
pub struct CompareSpec {
    /// Dataset specs (files or built-in names).
    pub datasets: Vec<String>,
    /// How to read them.
    pub load: LoadOptions,
    /// Mission seeds (the pairing).
    pub seeds: Vec<u64>,
    /// Quantile sets; each is its own group.
    pub quantile_sets: Vec<QuantileSet>,
    /// Team size.
    pub robots: usize,
    /// Total budget.
    pub budget: u16,
    /// Start spread.
    pub spread: f64,
    /// Channel.
    pub comm: Comm,
    /// The drones' settings (the quantiles are set per group).
    pub drone: DroneSettings,
    /// Sensor noise.
    pub noise_sd: f64,
    /// Also fly the reference with other planner seeds (the reference's own noise floor).
    pub reference_baseline: bool,
    /// The lake (the paper's unless `--workspace`). The reference flies it whole, so it
    /// must be one a workspace holds; the bounded core flies it in planning windows when
    /// it is larger than the drones' window.
    pub lake: Lake,
}

/// What one flown mission gave.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Flown {
    /// RMSE over Q.
    pub rmse: f64,
    /// Pooled estimate.
    pub estimate: Vec<f64>,
    /// Robot 0's own GP-mean estimate.
    pub own: Vec<f64>,
    /// Paths, robot by robot, `[col, row]`.
    pub paths: Vec<Vec<[u8; 2]>>,
    /// Mean wall time of a planning step, ms.
    pub plan_ms: f64,
}

impl From<&MissionResult> for Flown {
    fn from(m: &MissionResult) -> Self {
        let ms: Vec<f64> = m
            .robots
            .iter()
            .flat_map(|l| l.plan_ms.iter().copied())
            .collect();
        Self {
            rmse: m.rmse,
            estimate: m.estimated_values.clone(),
            own: m
                .robots
                .first()
                .map(|l| l.own_estimate.clone())
                .unwrap_or_default(),
            paths: m.robots.iter().map(|l| l.path.clone()).collect(),
            plan_ms: ms.iter().sum::<f64>() / ms.len().max(1) as f64,
        }
    }
}

/// One mission flown by both (and the baselines).
#[derive(Debug, Clone, serde::Serialize)]
pub struct PairRun {
    /// Field name.
    pub field: String,
    /// Quantile set name.
    pub quantiles: String,
    /// Mission seed.
    pub seed: u64,
    /// The bounded core (`run_mission`).
    pub bounded: Flown,
    /// The reference.
    pub reference: Flown,
    /// The bounded core with other planner seeds.
    pub bounded_alt: Flown,
    /// The reference with other planner seeds, if asked for.
    pub reference_alt: Option<Flown>,
    /// Wall time of the missions, s.
    pub seconds: f64,
}

/// How far two sets of missions (paired by seed) agree.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Agreement {
    /// Fraction of missions whose first move (every robot's) is the same.
    pub first_move: f64,
    /// Mean number of moves agreed before the paths part (per robot).
    pub moves_agreed: f64,
    /// Mean Jaccard index of the visited cell sets (per robot).
    pub shared_cells: f64,
    /// Fraction of missions with identical paths.
    pub identical_paths: f64,
    /// Mean over missions of the mean |difference| of the pooled estimates over Q.
    pub estimate_diff_mean: f64,
    /// Largest |difference| of a pooled estimate.
    pub estimate_diff_max: f64,
    /// Mean over missions of the mean |difference| of robot 0's own GP-mean estimates.
    pub own_estimate_diff_mean: f64,
    /// Mean over missions of |RMSE difference|.
    pub rmse_diff_mean: f64,
}

/// The figures of one field and quantile set.
#[derive(Debug, Clone, serde::Serialize)]
pub struct GroupReport {
    /// Field name.
    pub field: String,
    /// Quantile set name.
    pub quantiles: String,
    /// Paired missions.
    pub seeds: usize,
    /// Median RMSE, bounded core.
    pub median_rmse_bounded: f64,
    /// Median RMSE, reference.
    pub median_rmse_reference: f64,
    /// One-sided Wilcoxon p for "bounded is worse"; `None` when every pair ties.
    pub p_bounded_worse: Option<f64>,
    /// One-sided Wilcoxon p for "reference is worse".
    pub p_reference_worse: Option<f64>,
    /// Bounded against reference.
    pub core_vs_reference: Agreement,
    /// Bounded against bounded with other planner seeds (the noise floor).
    pub core_vs_core: Agreement,
    /// Reference against reference with other planner seeds, if flown.
    pub reference_vs_reference: Option<Agreement>,
    /// Mean wall time of a planning step, ms.
    pub plan_ms_bounded: f64,
    /// Mean wall time of a planning step, ms.
    pub plan_ms_reference: f64,
}

/// The acceptance rule over the whole comparison: the bounded core is not
/// significantly worse than the reference (one-sided Wilcoxon signed-rank, p > 0.05 for
/// "bounded is worse") over all pairs, nor in any field and quantile set once the
/// per-group p-values are Holm-adjusted for the number of groups (eight tests at 0.05
/// would flag at least one group a third of the time when nothing differs).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Verdict {
    /// Pairs over all groups.
    pub pairs: usize,
    /// p for "bounded is worse" over all pairs (`None` when every pair ties).
    pub p_pooled: Option<f64>,
    /// Holm-adjusted p for "bounded is worse", one per group in [`summarise`]'s order
    /// (1 for a group whose pairs all tie).
    pub p_holm: Vec<f64>,
    /// Both tests pass.
    pub bounded_not_worse: bool,
}

/// The verdict over `runs` and their `groups` (from [`summarise`]).
pub fn verdict(runs: &[PairRun], groups: &[GroupReport]) -> Verdict {
    let b: Vec<f64> = runs.iter().map(|r| r.bounded.rmse).collect();
    let r: Vec<f64> = runs.iter().map(|r| r.reference.rmse).collect();
    let p_pooled = lower_error_test(&b, &r).ok().map(|w| w.p_value);
    let raw: Vec<f64> = groups
        .iter()
        .map(|g| g.p_bounded_worse.unwrap_or(1.0))
        .collect();
    let p_holm = crate::stats::holm_adjust(&raw);
    let bounded_not_worse = p_pooled.is_none_or(|p| p > 0.05) && p_holm.iter().all(|&p| p > 0.05);
    Verdict {
        pairs: runs.len(),
        p_pooled,
        p_holm,
        bounded_not_worse,
    }
}

/// The verdict as Markdown lines.
pub fn verdict_markdown(v: &Verdict, groups: &[GroupReport]) -> String {
    let p = |v: Option<f64>| v.map_or("ties".to_string(), |p| format!("{p:.3}"));
    let mut s = format!(
        "\nBounded worse than the reference? All {} pairs: p = {}. Per group, Holm-adjusted \
         over {} groups:",
        v.pairs,
        p(v.p_pooled),
        groups.len()
    );
    for (g, adj) in groups.iter().zip(&v.p_holm) {
        s.push_str(&format!(
            " {} {} {} -> {:.3};",
            g.field,
            g.quantiles,
            p(g.p_bounded_worse),
            adj
        ));
    }
    s.push_str(if v.bounded_not_worse {
        " not significantly worse.\n"
    } else {
        " SIGNIFICANTLY WORSE.\n"
    });
    s
}

/// The mission config of one pair.
pub fn mission_config(spec: &CompareSpec, q: &QuantileSet, seed: u64) -> MissionConfig {
    let mut drone = spec.drone.clone();
    drone.quantiles = q.clone();
    MissionConfig {
        robots: spec.robots,
        budget: spec.budget,
        budget_type: BudgetType::Complete,
        comm: spec.comm,
        spread: spec.spread,
        planner: Planner::Pomcpow,
        seed,
        drone,
        noise_sd: spec.noise_sd,
        dropouts: vec![],
        blackout: None,
        reboots: vec![],
        start_image: false,
    }
}

/// Flies one mission with both models and the baselines.
pub fn fly_pair(
    field: &Field,
    lake: &Lake,
    cfg: &MissionConfig,
    reference_baseline: bool,
) -> Result<PairRun, MissionError> {
    let t0 = Instant::now();
    let ws = lake_workspace(lake)?;
    let bounded = Flown::from(&run_lake_mission_with::<Host>(field, lake, cfg)?);
    let reference = Flown::from(&run_reference_mission(field, &ws, cfg)?);
    let bounded_alt = Flown::from(&run_core_mission_salted(field, lake, cfg, 1)?);
    let reference_alt = if reference_baseline {
        Some(Flown::from(&run_reference_mission_salted(
            field, &ws, cfg, 1,
        )?))
    } else {
        None
    };
    Ok(PairRun {
        field: field.name.clone(),
        quantiles: quantiles_name(&cfg.drone.quantiles),
        seed: cfg.seed,
        bounded,
        reference,
        bounded_alt,
        reference_alt,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Why a comparison could not be flown.
#[derive(Debug)]
pub enum CompareError {
    /// A dataset did not load.
    Dataset(DatasetError),
    /// A mission failed.
    Mission {
        /// Field name.
        field: String,
        /// Mission seed.
        seed: u64,
        /// Why.
        source: MissionError,
    },
    /// The worker pool could not be built.
    ThreadPool(String),
}

impl std::fmt::Display for CompareError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Dataset(e) => write!(f, "{e}"),
            Self::Mission {
                field,
                seed,
                source,
            } => write!(f, "{field} seed {seed}: {source}"),
            Self::ThreadPool(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for CompareError {}

/// Flies every pair of `spec` (fields x quantile sets x seeds) on `jobs` threads,
/// calling `progress` after each.
pub fn run_pairs(
    spec: &CompareSpec,
    jobs: usize,
    progress: &(dyn Fn(&PairRun) + Sync),
) -> Result<Vec<PairRun>, CompareError> {
    let (nx, ny) = spec.lake.pixels();
    let mut fields = Vec::new();
    for d in &spec.datasets {
        fields.push(dataset::load(d, &spec.load, nx, ny).map_err(CompareError::Dataset)?);
    }
    let mut work = Vec::new();
    for (f, _) in fields.iter().enumerate() {
        for q in &spec.quantile_sets {
            for &s in &spec.seeds {
                work.push((f, q.clone(), s));
            }
        }
    }
    let fly = |(f, q, s): &(usize, QuantileSet, u64)| -> Result<PairRun, CompareError> {
        let field: &Field = &fields[*f];
        let cfg = mission_config(spec, q, *s);
        let run = fly_pair(field, &spec.lake, &cfg, spec.reference_baseline).map_err(|source| {
            CompareError::Mission {
                field: field.name.clone(),
                seed: *s,
                source,
            }
        })?;
        progress(&run);
        Ok(run)
    };
    if jobs <= 1 {
        return work.iter().map(fly).collect();
    }
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| CompareError::ThreadPool(e.to_string()))?;
    pool.install(|| work.par_iter().map(fly).collect())
}

/// A drone's path, `[col, row]` per cell.
type CellPath = [[u8; 2]];

/// Moves agreed before two paths part (the start cell is not a move).
fn moves_agreed(a: &CellPath, b: &CellPath) -> usize {
    a.iter().zip(b).skip(1).take_while(|(x, y)| x == y).count()
}

/// Jaccard index of the cells two paths visit.
fn jaccard(a: &CellPath, b: &CellPath) -> f64 {
    let (sa, sb): (BTreeSet<_>, BTreeSet<_>) = (a.iter().collect(), b.iter().collect());
    let union = sa.union(&sb).count();
    sa.intersection(&sb).count() as f64 / union.max(1) as f64
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n.max(1) as f64
}

fn mean_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    mean(a.iter().zip(b).map(|(x, y)| (x - y).abs()))
}

/// How far the missions `a[i]` and `b[i]` agree.
pub fn agreement(pairs: &[(&Flown, &Flown)]) -> Agreement {
    let per_robot = |f: &dyn Fn(&CellPath, &CellPath) -> f64| {
        mean(
            pairs
                .iter()
                .flat_map(|(a, b)| a.paths.iter().zip(&b.paths).map(|(x, y)| f(x, y))),
        )
    };
    let first = |a: &Flown, b: &Flown| {
        a.paths
            .iter()
            .zip(&b.paths)
            .all(|(x, y)| x.get(1) == y.get(1))
    };
    let frac = |f: &dyn Fn(&Flown, &Flown) -> bool| {
        mean(pairs.iter().map(|(a, b)| f64::from(u8::from(f(a, b)))))
    };
    Agreement {
        first_move: frac(&first),
        moves_agreed: per_robot(&|x, y| moves_agreed(x, y) as f64),
        shared_cells: per_robot(&jaccard),
        identical_paths: frac(&|a, b| a.paths == b.paths),
        estimate_diff_mean: mean(
            pairs
                .iter()
                .map(|(a, b)| mean_abs_diff(&a.estimate, &b.estimate)),
        ),
        estimate_diff_max: pairs
            .iter()
            .flat_map(|(a, b)| {
                a.estimate
                    .iter()
                    .zip(&b.estimate)
                    .map(|(x, y)| (x - y).abs())
            })
            .fold(0.0, f64::max),
        own_estimate_diff_mean: mean(pairs.iter().map(|(a, b)| mean_abs_diff(&a.own, &b.own))),
        rmse_diff_mean: mean(pairs.iter().map(|(a, b)| (a.rmse - b.rmse).abs())),
    }
}

/// The figures of each (field, quantile set) group, in first-seen order.
pub fn summarise(runs: &[PairRun]) -> Vec<GroupReport> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in runs {
        let k = (r.field.clone(), r.quantiles.clone());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(field, quantiles)| {
            let g: Vec<&PairRun> = runs
                .iter()
                .filter(|r| r.field == field && r.quantiles == quantiles)
                .collect();
            let b: Vec<f64> = g.iter().map(|r| r.bounded.rmse).collect();
            let r: Vec<f64> = g.iter().map(|r| r.reference.rmse).collect();
            let cr: Vec<(&Flown, &Flown)> = g.iter().map(|p| (&p.bounded, &p.reference)).collect();
            let cc: Vec<(&Flown, &Flown)> =
                g.iter().map(|p| (&p.bounded, &p.bounded_alt)).collect();
            let rr: Option<Vec<(&Flown, &Flown)>> = g
                .iter()
                .map(|p| p.reference_alt.as_ref().map(|alt| (&p.reference, alt)))
                .collect();
            GroupReport {
                seeds: g.len(),
                median_rmse_bounded: median(&b).unwrap_or(f64::NAN),
                median_rmse_reference: median(&r).unwrap_or(f64::NAN),
                p_bounded_worse: lower_error_test(&b, &r).ok().map(|w| w.p_value),
                p_reference_worse: lower_error_test(&r, &b).ok().map(|w| w.p_value),
                core_vs_reference: agreement(&cr),
                core_vs_core: agreement(&cc),
                reference_vs_reference: rr.filter(|v| !v.is_empty()).map(|v| agreement(&v)),
                plan_ms_bounded: mean(g.iter().map(|p| p.bounded.plan_ms)),
                plan_ms_reference: mean(g.iter().map(|p| p.reference.plan_ms)),
                field,
                quantiles,
            }
        })
        .collect()
}

/// The groups as Markdown tables: errors and timing, then agreement.
pub fn markdown(groups: &[GroupReport]) -> String {
    let p = |v: Option<f64>| v.map_or("ties".to_string(), |p| format!("{p:.3}"));
    let mut s = String::from(
        "| field | Q | seeds | median RMSE bounded | median RMSE reference | p(bounded worse) \
         | p(reference worse) | ms/step bounded | ms/step reference |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for g in groups {
        s.push_str(&format!(
            "| {} | {} | {} | {:.4} | {:.4} | {} | {} | {:.1} | {:.1} |\n",
            g.field,
            g.quantiles,
            g.seeds,
            g.median_rmse_bounded,
            g.median_rmse_reference,
            p(g.p_bounded_worse),
            p(g.p_reference_worse),
            g.plan_ms_bounded,
            g.plan_ms_reference,
        ));
    }
    s.push_str(
        "\n| field | Q | pair | same first move | moves agreed | shared cells | same path \
         | mean abs est. diff | max abs est. diff | mean abs own-est. diff | mean abs RMSE diff |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for g in groups {
        let rows = [
            ("bounded vs reference", Some(&g.core_vs_reference)),
            ("bounded vs bounded'", Some(&g.core_vs_core)),
            ("reference vs reference'", g.reference_vs_reference.as_ref()),
        ];
        for (name, a) in rows {
            let Some(a) = a else { continue };
            s.push_str(&format!(
                "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.4} | {:.4} | {:.4} | {:.4} |\n",
                g.field,
                g.quantiles,
                name,
                a.first_move,
                a.moves_agreed,
                a.shared_cells,
                a.identical_paths,
                a.estimate_diff_mean,
                a.estimate_diff_max,
                a.own_estimate_diff_mean,
                a.rmse_diff_mean,
            ));
        }
    }
    s
}

/// What `qipp compare-reference` flies without `--datasets`: the real field the
/// repository ships, so the default works on any clone.
pub const DEFAULT_COMPARE_DATASETS: [&str; 1] = ["st-clair"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_agreement_measures() {
        let a = [[1, 1], [2, 1], [3, 1], [3, 2]];
        let b = [[1, 1], [2, 1], [2, 2], [3, 2]];
        assert_eq!(moves_agreed(&a, &b), 1);
        assert_eq!(moves_agreed(&a, &a), 3);
        assert!((jaccard(&a, &b) - 3.0 / 5.0).abs() < 1e-12);
    }
}
