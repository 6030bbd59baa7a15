//! `qipp compare-reference`: the flags of a comparison of the bounded core with the
//! exact reference, its tables on stdout and optionally every pair as JSON.

use super::{say, CliError, CliResult, DatasetArgs, LakeArgs, PlannerArgs};
use crate::mission::CommKind;
use crate::output::{check_writable, write_atomic};
use crate::quantile_set::parse_quantiles;
use crate::reference::compare::{
    markdown, run_pairs, summarise, verdict, verdict_markdown, CompareSpec, PairRun,
    DEFAULT_COMPARE_DATASETS,
};
use clap::Args;
use qipp_core::quantile::QuantileSet;
use std::path::PathBuf;
use std::time::Instant;

/// `qipp compare-reference`: fly the same missions with the bounded core and the exact
/// reference and report how they compare.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The lake (the paper's unless given): the exact reference flies it whole (at
    /// most a workspace: 64 x 64 cells, 128 x 128 pixels), the bounded core in planning
    /// windows when it is larger than --window.
    #[command(flatten)]
    pub lake: LakeArgs,
    /// Datasets, comma-separated (default: the shipped `st-clair`; the committed
    /// 80-seed comparison used the four Baltic days, see docs/results).
    #[arg(long, value_delimiter = ',')]
    pub datasets: Vec<String>,
    #[command(flatten)]
    pub data: DatasetArgs,
    /// Seeds per field and quantile set.
    #[arg(long, default_value_t = 20)]
    pub seeds: u64,
    /// First seed.
    #[arg(long = "first-seed", default_value_t = 0)]
    pub first_seed: u64,
    /// Quantile sets, '+'-separated: quartiles, extrema or a list.
    #[arg(long = "quantile-sets", default_value = "quartiles+extrema")]
    pub quantile_sets: String,
    /// Team size.
    #[arg(long, default_value_t = 1)]
    pub robots: usize,
    /// Total budget B_T.
    #[arg(long, default_value_t = 15)]
    pub budget: u16,
    /// Start spread alpha.
    #[arg(long, default_value_t = 0.66)]
    pub spread: f64,
    /// none | stochastic | full | partitioned.
    #[arg(long, default_value = "stochastic")]
    pub comm: CommKind,
    #[command(flatten)]
    pub planner: PlannerArgs,
    /// Missions flown at once (timings are per planning step, so 1 is the default).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Also fly the reference with other planner seeds (its own noise floor; doubles
    /// the cost).
    #[arg(long = "reference-baseline")]
    pub reference_baseline: bool,
    /// Write every pair and the summary as JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `qipp compare-reference`.
pub(super) fn compare_cmd(a: &CompareArgs) -> CliResult {
    let datasets = if a.datasets.is_empty() {
        DEFAULT_COMPARE_DATASETS
            .iter()
            .map(|s| s.to_string())
            .collect()
    } else {
        a.datasets.clone()
    };
    let quantile_sets = a
        .quantile_sets
        .split('+')
        .map(parse_quantiles)
        .collect::<Result<Vec<_>, _>>()?;
    if a.seeds == 0 || a.budget == 0 {
        return Err(CliError("--seeds and --budget must be at least 1".into()));
    }
    let spec = CompareSpec {
        datasets,
        load: a.data.options()?,
        seeds: (a.first_seed..a.first_seed + a.seeds).collect(),
        quantile_sets,
        robots: a.robots,
        budget: a.budget,
        spread: a.spread,
        comm: a.comm.channel(),
        drone: {
            let mut d = a.planner.drone(QuantileSet::quartiles())?;
            d.window = a.lake.window(d.window)?;
            d
        },
        noise_sd: a.planner.sensor_noise,
        reference_baseline: a.reference_baseline,
        lake: a.lake.lake()?,
    };
    // The reference flies the lake whole: it must be one workspace.
    crate::mission::lake_workspace(&spec.lake).map_err(|e| {
        CliError(format!(
            "--workspace {}: the exact reference flies the lake whole, and {e}",
            a.lake.workspace
        ))
    })?;
    if let Some(out) = &a.out {
        check_writable(out)?;
    }
    let t0 = Instant::now();
    let runs = run_pairs(&spec, a.jobs, &|r: &PairRun| {
        eprintln!(
            "{} {} seed {}: rmse bounded {:.4} reference {:.4}, ms/step {:.1} vs {:.1}",
            r.field,
            r.quantiles,
            r.seed,
            r.bounded.rmse,
            r.reference.rmse,
            r.bounded.plan_ms,
            r.reference.plan_ms
        );
    })
    .map_err(|e| CliError(e.to_string()))?;
    let groups = summarise(&runs);
    let v = verdict(&runs, &groups);
    say(&format!(
        "{}{}total {:.0} s\n",
        markdown(&groups),
        verdict_markdown(&v, &groups),
        t0.elapsed().as_secs_f64()
    ))?;
    if let Some(out) = &a.out {
        let json = serde_json::json!({ "groups": groups, "verdict": v, "runs": runs });
        let text = serde_json::to_string_pretty(&json).map_err(|e| CliError(e.to_string()))?;
        write_atomic(out, text.as_bytes())?;
    }
    Ok(())
}
