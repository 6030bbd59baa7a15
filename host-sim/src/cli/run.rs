//! `qipp run`: fly one mission, print its RMSE, optionally write it all as JSON.

use super::{say, split_pair, CliError, CliResult, DatasetArgs, LakeArgs, PlannerArgs};
use crate::dataset::{self, Field};
use crate::estimates::EstimatorChoice;
use crate::mission::{
    fly, CommKind, ConfigError, MissionConfig, MissionSetup, ObjectiveMode, Planner,
};
use crate::output::{check_writable, write_atomic};
use crate::quantile_set::parse_quantiles;
use crate::team::BudgetType;
use clap::Args;
use std::path::PathBuf;

pub use crate::mission::{Model, Profile};

/// `qipp run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Built-in dataset name (see `qipp datasets`) or a .npy/.tif/.png file.
    #[arg(long, default_value = "synthetic-A")]
    dataset: String,
    #[command(flatten)]
    data: DatasetArgs,
    #[command(flatten)]
    lake: LakeArgs,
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
    /// pomcpow | random | lawnmower | greedy.
    #[arg(long, default_value = "pomcpow")]
    planner: Planner,
    /// The estimate reported as `rmse` / `estimated_values`: pooled (the paper's: quantiles
    /// of every measured pixel) | declustered (pixels weighted by cell declustering over
    /// 4 x 4-cell blocks) | posterior (quantiles of GP posterior draws). RUN.json's
    /// `estimates` records every one computed.
    #[arg(long, default_value = "pooled")]
    estimator: EstimatorChoice,
    /// sparse (the bounded core) | exact (reference: dense GP, a search tree that never fills).
    #[arg(long, default_value = "sparse")]
    model: Model,
    /// The core drones' capacity profile: host (roomy, f64) | paper (the firmware's, sized
    /// exactly for the paper's settings, its hot loops and imagined draws in f32: the same
    /// mission to rounding and Monte Carlo noise, not bit for bit) | paper-lake (the
    /// paper's, for lakes up to 200 x 200 cells).
    #[arg(long, default_value = "host")]
    profile: Profile,
    /// Mission seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Lose drone D from round S on (repeatable, or a comma list), e.g. --dropout 1@5.
    #[arg(long)]
    dropout: Vec<String>,
    /// Drone D loses its RAM at the start of its turn in round R and is rebuilt from its
    /// journal (repeatable, or a comma list), e.g. --reboot 1@5: the mission is the one
    /// without it.
    #[arg(long)]
    reboot: Vec<String>,
    /// No frame gets through in rounds A..=B, e.g. --blackout 3-8.
    #[arg(long)]
    blackout: Option<String>,
    /// Also image each start cell before the first move (B steps give B + 1 images); the
    /// paper images after each move only (README: Images per budget).
    #[arg(long = "start-image")]
    start_image: bool,
    #[command(flatten)]
    planner_args: PlannerArgs,
    /// Write the whole run as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Parses each `D@R` of `--FLAG` values, each value one or a comma-separated list
/// (`1@5,2@7`, as a spec writes it): drone D from round R (`--dropout`) or in round R
/// (`--reboot`). A number too large is named as such, not as a bad form.
fn parse_drone_rounds(flag: &str, values: &[String]) -> CliResult<Vec<(u8, u16)>> {
    let mut out = Vec::new();
    for s in values.iter().flat_map(|v| v.split(',')) {
        let pair = s.split_once('@').and_then(|(d, r)| {
            let all_digits = |t: &str| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit());
            (all_digits(d.trim()) && all_digits(r.trim())).then(|| (d.trim(), r.trim()))
        });
        let Some((d, r)) = pair else {
            return Err(CliError(format!(
                "--{flag} '{s}': want DRONE@ROUND (whole numbers), e.g. 1@5; several as 1@5,2@7"
            )));
        };
        let (Ok(d), Ok(r)) = (d.parse::<u8>(), r.parse::<u16>()) else {
            return Err(CliError(format!(
                "--{flag} '{s}': the drone must be 0 to {} and the round 0 to {}",
                qipp_core::config::MAX_DRONES - 1,
                u16::MAX
            )));
        };
        out.push((d, r));
    }
    Ok(out)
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
        ConfigError::RebootDrone {
            drone,
            round,
            robots,
        } => format!("--reboot {drone}@{round}: drone {drone} is not in a team of {robots}"),
    }
}

impl RunArgs {
    /// The mission these flags describe, validated (the dataset, quantiles and seed
    /// included; the dataset is not loaded). The one place flags become a mission, for
    /// `qipp run` and every mission of a study.
    pub(crate) fn setup(&self) -> CliResult<MissionSetup> {
        let q = parse_quantiles(&self.quantiles)?;
        let config = MissionConfig {
            robots: self.robots,
            budget: self.budget,
            budget_type: self.budget_type,
            comm: self.comm.channel(),
            spread: self.spread,
            planner: self.planner,
            seed: self.seed,
            drone: self.planner_args.drone(q)?,
            noise_sd: self.planner_args.sensor_noise,
            dropouts: parse_drone_rounds("dropout", &self.dropout)?,
            blackout: self.blackout.as_deref().map(parse_blackout).transpose()?,
            reboots: parse_drone_rounds("reboot", &self.reboot)?,
            start_image: self.start_image,
        };
        config.validate().map_err(|e| CliError(flag_error(&e)))?;
        if self.model == Model::Exact && self.planner_args.objective != ObjectiveMode::Paper {
            return Err(CliError(
                "--objective measured runs on the sparse model only (the exact reference \
                 takes the paper's objective): drop --model exact or the flag"
                    .into(),
            ));
        }
        if self.model == Model::Exact && self.planner_args.share_weight != 1.0 {
            return Err(CliError(
                "--share-weight runs on the sparse model only (the exact reference plans \
                 as the paper's drones do): drop --model exact or the flag"
                    .into(),
            ));
        }
        let lake = self.lake.lake()?;
        let mut config = config;
        config.drone.window = self.lake.window(config.drone.window)?;
        if crate::mission::windowed(&lake, &config.drone)
            && self.planner_args.objective != ObjectiveMode::Paper
        {
            return Err(CliError(format!(
                "--objective measured: its values would not survive the planning window's \
                 moves on a --workspace {} lake larger than the --window {}; use the paper's \
                 objective (over the window's raster) or a window that covers the lake",
                self.lake.workspace, self.lake.window
            )));
        }
        match self.model {
            Model::Exact => crate::mission::exact_fits(&lake, &config.drone),
            Model::Sparse => crate::mission::features_fit(&lake, &config.drone),
        }
        .map_err(|e| e.to_string())?;
        Ok(MissionSetup {
            config,
            model: self.model,
            profile: self.profile,
            lake,
            estimator: self.estimator,
        })
    }
}

impl RunArgs {
    /// The field of `--dataset`, or `grid` when given, on a raster of `pixels`.
    pub(crate) fn field(&self, grid: Option<Grid>, pixels: (usize, usize)) -> CliResult<Field> {
        let opts = self.data.options()?;
        Ok(match grid {
            None => dataset::load(&self.dataset, &opts, pixels.0, pixels.1)?,
            Some(g) => {
                let (v, r, c) = (g.values, g.rows, g.cols);
                dataset::load_grid(v, r, c, g.stored_f32, &g.name, &opts, pixels)?
            }
        })
    }

    /// The raster of the lake of `--workspace`, `--grid` and `--raster`.
    pub(crate) fn pixels(&self) -> CliResult<(usize, usize)> {
        Ok(self.lake.lake()?.pixels())
    }
}

pub(super) fn run_cmd(a: &RunArgs) -> CliResult {
    let (rmse, _) = run_value(a, None)?;
    say(&format!("rmse,{rmse}\n"))
}

/// A grid held in memory to fly over instead of `--dataset` (see [`dataset::load_grid`]).
#[derive(Debug, Clone)]
pub struct Grid {
    /// Values, `rows x cols` row-major, row 0 at the top; non-finite = no-data.
    pub values: Vec<f64>,
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// The values were `f32` (so `--nodata` matches in `f32` too).
    pub stored_f32: bool,
    /// Its name in RUN.json's `dataset` and `field`, and in errors.
    pub name: String,
}

/// Flies the mission of `a` over `--dataset`, or over `grid` when given: its RMSE and
/// RUN.json, written to `--out` if given (checked writable before the flight).
pub(crate) fn run_value(a: &RunArgs, grid: Option<Grid>) -> CliResult<(f64, serde_json::Value)> {
    let setup = a.setup()?;
    let lake = setup.lake;
    let windowed = crate::mission::windowed(&lake, &setup.config.drone);
    let q = setup.config.drone.quantiles.clone();
    let (nx, ny) = lake.pixels();
    let dataset = grid.as_ref().map_or(a.dataset.clone(), |g| g.name.clone());
    let field = a.field(grid, (nx, ny))?;
    if let Some(out) = &a.out {
        check_writable(out)?;
    }
    let res = fly(&field, &setup).map_err(|e| CliError(format!("mission failed: {e}")))?;
    if res.measurements == 0 {
        return Err(CliError(format!(
            "the mission measured no pixel (grid {}x{}, camera {}x{} px): its RMSE is not defined; give a finer --grid or a larger --budget",
            lake.cols, lake.rows, lake.cam_x, lake.cam_y
        )));
    }
    let p = &a.planner_args;
    let settings = serde_json::json!({
        "dataset": dataset, "field": field.name, "source": field.source,
        "robots": a.robots, "budget": a.budget, "budget_type": a.budget_type,
        "comm": a.comm, "spread": a.spread, "quantiles": q.as_slice(),
        "planner": a.planner, "estimator": a.estimator, "model": a.model,
        "profile": a.profile, "seed": a.seed,
        "start_image": a.start_image,
        "queries": p.queries, "depth": p.depth,
        "discount": p.discount, "variance_weight": p.variance_weight,
        "share_weight": p.share_weight,
        "stride": p.stride, "imagine": p.imagine, "objective": p.objective,
        "ucb_c": p.ucb_c, "k_action": p.k_action, "alpha_action": p.alpha_action,
        "k_observation": p.k_observation, "alpha_observation": p.alpha_observation,
        "eager_rewards": p.eager_rewards,
        "lengthscale": p.gp.lengthscale, "signal_var": p.gp.signal_var,
        "noise": p.gp.noise, "prior_mean": p.gp.prior_mean,
        "sensor_noise": p.sensor_noise,
        "dropouts": setup.config.dropouts, "blackout": setup.config.blackout,
        "reboots": setup.config.reboots,
        "workspace_m": [lake.width_m, lake.height_m], "grid": [lake.cols, lake.rows],
        "camera": [lake.cam_x, lake.cam_y], "raster": [nx, ny],
        "window_m": [setup.config.drone.window.width_m, setup.config.drone.window.height_m],
        "windowed": windowed,
    });
    let json = res.run_json(settings);
    if let Some(out) = &a.out {
        let text = serde_json::to_string_pretty(&json).map_err(|e| CliError(e.to_string()))?;
        write_atomic(out, text.as_bytes())?;
    }
    Ok((res.rmse, json))
}
