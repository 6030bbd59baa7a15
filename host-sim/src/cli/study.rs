//! `qipp study` and `qipp merge`: the flags of a study, parsed into a
//! [`StudyConfig`] or [`MergeConfig`].

use super::{split_pair, CliError, CliResult, DatasetArgs, PlannerArgs};
use crate::dataset;
use crate::quantile_set::{parse_quantiles, NamedQuantiles};
use crate::study::{self, Experiment, FlightSettings, MergeConfig, StudyConfig, StudyError};
use qipp_core::quantile::QuantileSet;
use std::path::PathBuf;

/// `qipp study` flags.
#[derive(clap::Args, Debug, Clone)]
pub struct StudyArgs {
    /// spread | budget | budget-type | comm | all.
    #[arg(long, default_value = "all")]
    pub experiment: String,
    /// Comma-separated datasets (built-in names or files); default: every built-in.
    #[arg(long)]
    pub datasets: Option<String>,
    /// Comma-separated quantile sets: quartiles, extrema.
    #[arg(long, default_value = "quartiles,extrema")]
    pub quantiles: String,
    /// Seeds per setting.
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder (created if missing).
    #[arg(long, default_value = "study-out")]
    pub out: PathBuf,
    /// Run only slice I of N (1-based), e.g. 3/8, for cluster job arrays.
    #[arg(long)]
    pub shard: Option<String>,
    /// Skip figures and report (runs and stats only).
    #[arg(long)]
    pub no_figures: bool,
    #[command(flatten)]
    pub planner: PlannerArgs,
    #[command(flatten)]
    pub data: DatasetArgs,
}

/// `qipp merge` flags.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// Output folder for the merged runs, stats, figures and report.
    #[arg(long)]
    pub out: PathBuf,
    /// Shard folders written by `qipp study --shard`.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Skip figures and report.
    #[arg(long)]
    pub no_figures: bool,
    #[command(flatten)]
    pub planner: PlannerArgs,
    #[command(flatten)]
    pub data: DatasetArgs,
}

/// A study's error as the user reads it.
impl From<StudyError> for CliError {
    fn from(e: StudyError) -> Self {
        CliError(e.to_string())
    }
}

/// The missions' shared settings from the planner flags (validated).
fn flight(planner: &PlannerArgs) -> CliResult<FlightSettings> {
    Ok(FlightSettings {
        drone: planner.drone(QuantileSet::quartiles())?,
        noise_sd: planner.sensor_noise,
    })
}

/// Parses `I/N` with `1 <= I <= N`.
fn parse_shard(s: &str) -> CliResult<(usize, usize)> {
    split_pair(s, '/')
        .filter(|&(i, n)| 1 <= i && i <= n)
        .ok_or_else(|| {
            CliError(format!(
                "--shard '{s}': want I/N with 1 <= I <= N, e.g. 2/8"
            ))
        })
}

/// Parses `all` or a comma-separated list of experiments.
fn experiments_of(s: &str) -> CliResult<Vec<Experiment>> {
    if s == "all" {
        return Ok(Experiment::ALL.to_vec());
    }
    let mut out = Vec::new();
    for part in s.split(',') {
        match Experiment::from_name(part.trim()) {
            Some(e) => out.push(e),
            None => {
                return Err(CliError(format!(
                    "--experiment '{part}': want spread, budget, budget-type, comm or all"
                )))
            }
        }
    }
    Ok(out)
}

/// The comma-separated datasets, or every built-in.
fn datasets_of(s: &Option<String>) -> Vec<String> {
    match s {
        Some(s) => s
            .split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect(),
        None => dataset::builtin_names()
            .iter()
            .map(|(n, _)| n.to_string())
            .collect(),
    }
}

/// The quantile sets' names: `;`-separated sets, or a comma-separated list of named
/// ones (`quartiles,extrema`).
fn qsets_of(s: &str) -> CliResult<Vec<NamedQuantiles>> {
    let mut out = Vec::new();
    for part in s.split(';').flat_map(|p| {
        if p.contains("quartiles") || p.contains("extrema") {
            p.split(',').map(str::to_string).collect::<Vec<_>>()
        } else {
            vec![p.to_string()]
        }
    }) {
        out.push(NamedQuantiles::new(parse_quantiles(part.trim())?));
    }
    Ok(out)
}

pub(super) fn study_cmd(a: &StudyArgs) -> CliResult {
    let experiments = experiments_of(&a.experiment)?;
    let datasets = datasets_of(&a.datasets);
    if datasets.is_empty() {
        return Err(CliError("--datasets is empty".into()));
    }
    let quantile_sets = qsets_of(&a.quantiles)?;
    if a.seeds == 0 {
        return Err(CliError("--seeds 0: at least one seed".into()));
    }
    if a.jobs == Some(0) {
        return Err(CliError("--jobs 0: at least one worker".into()));
    }
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    let flight = flight(&a.planner)?;
    let cfg = StudyConfig {
        experiments,
        datasets,
        load: a.data.options()?,
        quantile_sets,
        seeds: a.seeds,
        jobs: a.jobs,
        out: a.out.clone(),
        shard,
        figures: !a.no_figures,
        flight,
    };
    Ok(study::run(&cfg)?)
}

pub(super) fn merge_cmd(a: &MergeArgs) -> CliResult {
    let cfg = MergeConfig {
        out: a.out.clone(),
        dirs: a.dirs.clone(),
        figures: !a.no_figures,
        load: a.data.options()?,
        flight: flight(&a.planner)?,
    };
    Ok(study::merge(&cfg)?)
}
