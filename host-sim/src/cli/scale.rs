//! `qipp scale`: the scale table (`crate::scale`).

use super::{say, CliError, CliResult, DatasetArgs, LakeArgs, PlannerArgs};
use crate::mission::{Comm, MissionConfig, Planner};
use crate::output::{check_writable, write_atomic};
use crate::quantile_set::parse_quantiles;
use crate::scale::{self, ScaleConfig};
use crate::team::BudgetType;
use clap::Args;
use std::path::PathBuf;

/// `qipp scale`.
#[derive(Args, Debug)]
pub struct ScaleArgs {
    /// Lakes, WxH metres, comma-separated (grid and raster from the paper's cell and
    /// pixel, as `qipp run --workspace`).
    #[arg(long, default_value = "80x60,160x120,320x240,640x480")]
    workspaces: String,
    /// Team sizes, comma-separated.
    #[arg(long, default_value = "1,4,16")]
    robots: String,
    /// Datasets, comma-separated (built-in names or files).
    #[arg(long, default_value = "st-clair,synthetic-A")]
    datasets: String,
    #[command(flatten)]
    data: DatasetArgs,
    /// Seeds 0 to N-1 per dataset.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// quartiles | extrema | 0.1,0.5,...
    #[arg(long, default_value = "quartiles")]
    quantiles: String,
    /// Most measured points the exact GP is fitted to for the windowed GP's error (its
    /// memory is 8 n^2 bytes: 3,000 points, 72 MB).
    #[arg(long = "exact-points", default_value_t = 3000)]
    exact_points: usize,
    /// Worker threads (the table is the same, bit for bit, with any).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    #[command(flatten)]
    planner: PlannerArgs,
    /// Write the table (markdown) here as well as to stdout.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the rows as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

pub(super) fn scale_cmd(a: &ScaleArgs) -> CliResult {
    let lakes = a
        .workspaces
        .split(',')
        .map(|w| {
            LakeArgs {
                workspace: w.trim().to_string(),
                grid: None,
                raster: None,
                window: "80x60".into(),
            }
            .lake()
            .map_err(|e| CliError(format!("--workspaces: {}", e.0)))
        })
        .collect::<CliResult<Vec<_>>>()?;
    let robots = a
        .robots
        .split(',')
        .map(|r| {
            r.trim()
                .parse::<usize>()
                .ok()
                .filter(|&n| (1..=qipp_core::config::MAX_DRONES).contains(&n))
                .ok_or_else(|| {
                    CliError(format!(
                        "--robots '{}': want team sizes 1 to {}, comma-separated",
                        a.robots,
                        qipp_core::config::MAX_DRONES
                    ))
                })
        })
        .collect::<CliResult<Vec<_>>>()?;
    if a.seeds == 0 {
        return Err(CliError("--seeds must be at least 1".into()));
    }
    for p in [&a.out, &a.json].into_iter().flatten() {
        check_writable(p)?;
    }
    let drone = a.planner.drone(parse_quantiles(&a.quantiles)?)?;
    let datasets: Vec<String> = a
        .datasets
        .split(',')
        .map(|d| d.trim().to_string())
        .collect();
    let cfg = ScaleConfig {
        lakes,
        robots,
        datasets: datasets.clone(),
        load: a.data.options()?,
        seeds: a.seeds,
        mission: MissionConfig {
            robots: 1,
            budget: 1,
            budget_type: BudgetType::Shared,
            comm: Comm::PAPER_STOCHASTIC,
            spread: 0.66,
            planner: Planner::Pomcpow,
            seed: 0,
            drone,
            noise_sd: a.planner.sensor_noise,
            dropouts: vec![],
            blackout: None,
            reboots: vec![],
            start_image: false,
        },
        exact_points: a.exact_points,
        jobs: a.jobs,
    };
    let rows = scale::run(&cfg).map_err(|e| CliError(format!("scale: {e}")))?;
    let table = scale::markdown(&rows, &datasets, a.seeds);
    say(&table)?;
    if let Some(out) = &a.out {
        write_atomic(out, table.as_bytes())?;
    }
    if let Some(json) = &a.json {
        let text = serde_json::to_string_pretty(&rows).map_err(|e| CliError(e.to_string()))?;
        write_atomic(json, text.as_bytes())?;
    }
    Ok(())
}
