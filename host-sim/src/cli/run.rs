//! `qipp run`: fly one mission, print its RMSE, optionally write it all as JSON.

use super::{split_pair, CliError, CliResult, DatasetArgs, PlannerArgs};
use crate::dataset;
use crate::mission::{run_mission, CommKind, ConfigError, MissionConfig, Planner};
use crate::output::{check_writable, write_atomic};
use crate::quantile_set::parse_quantiles;
use crate::team::BudgetType;
use clap::Args;
use qipp_core::geometry::Workspace;
use std::path::PathBuf;

/// Which model the drones carry (`--model` of run and map).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// The bounded core: sparse GP, rank-one imagined images, bounded tree.
    #[value(help = None)]
    Sparse,
    /// The reference: dense f64 GP, a search tree that never fills.
    #[value(help = None)]
    Exact,
}

/// The core drones' capacity profile (`--profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// Roomy, f64.
    #[value(help = None)]
    Host,
    /// The firmware's: sized for the paper's settings, hot loops in f32.
    #[value(help = None)]
    Paper,
}

/// `qipp run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Built-in dataset name (see `qipp datasets`) or a .npy/.tif/.png file.
    #[arg(long, default_value = "synthetic-A")]
    dataset: String,
    #[command(flatten)]
    data: DatasetArgs,
    /// Team size.
    #[arg(long, default_value_t = 1)]
    robots: usize,
    /// Total budget B_T (steps).
    #[arg(long, default_value_t = 15)]
    budget: u16,
    /// complete | shared.
    #[arg(long = "budget-type", default_value = "complete")]
    budget_type: BudgetType,
    /// none | stochastic | full | partitioned.
    #[arg(long, default_value = "stochastic")]
    comm: CommKind,
    /// Start spread alpha in [0, 1].
    #[arg(long, default_value_t = 0.66)]
    spread: f64,
    /// quartiles | extrema | 0.1,0.5,...
    #[arg(long, default_value = "quartiles")]
    quantiles: String,
    /// pomcpow | random | lawnmower.
    #[arg(long, default_value = "pomcpow")]
    planner: Planner,
    /// sparse (the bounded core) | exact (reference: dense GP, a search tree that never fills).
    #[arg(long, default_value = "sparse")]
    model: Model,
    /// The core drones' capacity profile: host (roomy, f64) | paper (the firmware's, sized
    /// exactly for the paper's settings, its hot loops in f32: the same mission to
    /// rounding, not bit for bit).
    #[arg(long, default_value = "host")]
    profile: Profile,
    /// Mission seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Lose drone D from round S on (repeatable), e.g. --dropout 1@5.
    #[arg(long)]
    dropout: Vec<String>,
    /// No frame gets through in rounds A..=B, e.g. --blackout 3-8.
    #[arg(long)]
    blackout: Option<String>,
    #[command(flatten)]
    planner_args: PlannerArgs,
    /// Write the whole run as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Parses `D@S` (drone D lost from round S).
fn parse_dropout(s: &str) -> CliResult<(u8, u16)> {
    split_pair(s, '@')
        .ok_or_else(|| CliError(format!("--dropout '{s}': want DRONE@ROUND, e.g. 1@5")))
}

/// Parses `A-B` (rounds A to B inclusive).
fn parse_blackout(s: &str) -> CliResult<(u16, u16)> {
    split_pair(s, '-').filter(|(a, b)| a <= b).ok_or_else(|| {
        CliError(format!(
            "--blackout '{s}': want FROM-TO rounds with FROM <= TO, e.g. 3-8"
        ))
    })
}

/// A mission setting's error, named by its flag.
fn flag_error(e: &ConfigError) -> String {
    match e {
        ConfigError::Robots(n) => format!(
            "--robots {n}: must be 1 to {}",
            qipp_core::config::MAX_DRONES
        ),
        ConfigError::Budget => "--budget 0: the budget must be at least 1 step".into(),
        ConfigError::Spread(s) => format!("--spread {s}: must be in [0, 1]"),
        ConfigError::DropoutDrone {
            drone,
            round,
            robots,
        } => format!("--dropout {drone}@{round}: drone {drone} is not in a team of {robots}"),
        ConfigError::Blackout(a, b) => format!("--blackout {a}-{b}: ends before it starts"),
    }
}

pub(super) fn run_cmd(a: &RunArgs) -> CliResult {
    let ws = Workspace::paper();
    let q = parse_quantiles(&a.quantiles)?;
    let cfg = MissionConfig {
        robots: a.robots,
        budget: a.budget,
        budget_type: a.budget_type,
        comm: a.comm.channel(),
        spread: a.spread,
        planner: a.planner,
        seed: a.seed,
        drone: a.planner_args.drone(q.clone())?,
        noise_sd: a.planner_args.sensor_noise,
        dropouts: a
            .dropout
            .iter()
            .map(|d| parse_dropout(d))
            .collect::<CliResult<_>>()?,
        blackout: a.blackout.as_deref().map(parse_blackout).transpose()?,
    };
    cfg.validate().map_err(|e| CliError(flag_error(&e)))?;
    let field = dataset::load(&a.dataset, &a.data.options()?, ws.raster.nx, ws.raster.ny)?;
    if let Some(out) = &a.out {
        check_writable(out)?;
    }
    let res = match (a.model, a.profile) {
        (Model::Exact, _) => crate::reference::mission::run_reference_mission(&field, &ws, &cfg),
        (Model::Sparse, Profile::Paper) => {
            crate::mission::run_mission_with::<qipp_core::capacity::Paper>(&field, &ws, &cfg)
        }
        (Model::Sparse, Profile::Host) => run_mission(&field, &ws, &cfg),
    }
    .map_err(|e| CliError(format!("mission failed: {e}")))?;
    println!("rmse,{}", res.rmse);
    if let Some(out) = &a.out {
        let p = &a.planner_args;
        let settings = serde_json::json!({
            "dataset": a.dataset, "field": field.name, "source": field.source,
            "robots": a.robots, "budget": a.budget, "budget_type": a.budget_type,
            "comm": a.comm, "spread": a.spread, "quantiles": q.as_slice(),
            "planner": a.planner, "model": a.model, "profile": a.profile, "seed": a.seed,
            "queries": p.queries, "depth": p.depth,
            "discount": p.discount, "variance_weight": p.variance_weight,
            "stride": p.stride, "imagine": p.imagine, "eager_rewards": p.eager_rewards,
            "lengthscale": p.gp.lengthscale, "signal_var": p.gp.signal_var,
            "noise": p.gp.noise, "prior_mean": p.gp.prior_mean,
            "sensor_noise": p.sensor_noise,
            "workspace_m": [ws.raster.width_m, ws.raster.height_m], "grid": [ws.cols, ws.rows],
            "camera": [ws.cam_x, ws.cam_y], "raster": [ws.raster.nx, ws.raster.ny],
        });
        let json = res.run_json(settings);
        let text = serde_json::to_string_pretty(&json).map_err(|e| CliError(e.to_string()))?;
        write_atomic(out, text.as_bytes())?;
    }
    Ok(())
}
