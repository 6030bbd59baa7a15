//! The `qipp` command line: argument types and dispatch. Every failure is one line on
//! stderr naming the file, line or flag and the problem, and a non-zero exit.

use crate::dataset::{self, LoadOptions};
use crate::mission::{run_mission, CommKind, ConfigError, ImagineMode, MissionConfig, Planner};
use crate::output::{write_atomic, OutputError};
use crate::quantile_set::{parse_quantiles, QuantilesError};
use crate::team::BudgetType;
use clap::{Args, Parser, Subcommand};
use qipp_core::drone::DroneSettings;
use qipp_core::geometry::{Raster, Workspace};
use qipp_core::gp::{GpSettings, SparseGp};
use qipp_core::objective::ObjectiveSettings;
use qipp_core::pomcpow::PomcpowSettings;
use qipp_core::quantile::{mj_se_sorted, quantile_sorted, QuantileSet};
use std::path::{Path, PathBuf};

/// A one-line error for the user.
#[derive(Debug)]
pub struct CliError(pub String);

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CliError {}

impl From<String> for CliError {
    fn from(s: String) -> Self {
        CliError(s)
    }
}

impl From<OutputError> for CliError {
    fn from(e: OutputError) -> Self {
        CliError(e.to_string())
    }
}

/// A quantile set's error, named by its flags (`--quantiles` of run, study and bench,
/// `--q` of quantiles, the sets of compare-reference).
impl From<QuantilesError> for CliError {
    fn from(e: QuantilesError) -> Self {
        CliError(match &e {
            QuantilesError::Set { spec, reason } => format!(
                "--quantiles/--q '{spec}': {reason} (1 to {} values in (0, 1))",
                qipp_core::config::MAX_QUANTILES
            ),
            _ => format!("--quantiles/--q: {e}"),
        })
    }
}

/// Result of a command.
pub type CliResult<T = ()> = Result<T, CliError>;

fn err<T>(msg: impl Into<String>) -> CliResult<T> {
    Err(CliError(msg.into()))
}

/// qipp: multi-drone quantile estimation over lakes.
#[derive(Parser, Debug)]
#[command(name = "qipp", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Turn a logged flight (x,y,value CSV) into a GP map (x,y,mean,variance CSV).
    Map(MapArgs),
    /// Quantiles and Maritz-Jarrett standard errors of the numbers in a file.
    Quantiles(QuantilesArgs),
    /// Fly one mission and print its RMSE.
    Run(Box<RunArgs>),
    /// List the built-in datasets.
    Datasets,
    /// Run the paper's study (or part of it) and write runs, stats, figures, report.
    Study(Box<crate::study::StudyArgs>),
    /// Join the outputs of study shards and write the stats, figures and report.
    Merge(crate::study::MergeArgs),
    /// Time one planning step and its parts.
    Bench(crate::bench::BenchArgs),
    /// Fly the same missions with the bounded core and the exact reference and compare.
    CompareReference(Box<crate::reference::compare::CompareArgs>),
}

/// `WxH` pair parser.
pub fn parse_pair<T: std::str::FromStr>(s: &str, what: &str) -> CliResult<(T, T)> {
    let bad = || CliError(format!("--{what} '{s}': want WxH, e.g. 80x60"));
    let (a, b) = s.split_once('x').ok_or_else(bad)?;
    Ok((
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ))
}

/// The GP's settings as flags.
#[derive(Args, Debug, Clone)]
pub struct GpArgs {
    /// SE lengthscale, metres.
    #[arg(long, default_value_t = 12.0)]
    pub lengthscale: f64,
    /// Signal variance of the latent field.
    #[arg(long = "signal-var", default_value_t = 1.0)]
    pub signal_var: f64,
    /// Measurement noise standard deviation.
    #[arg(long, default_value_t = 0.05)]
    pub noise: f64,
    /// Constant prior mean.
    #[arg(long = "prior-mean", default_value_t = 0.0)]
    pub prior_mean: f64,
}

impl GpArgs {
    /// As core settings, validated.
    pub fn settings(&self) -> CliResult<GpSettings> {
        let s = GpSettings {
            lengthscale_m: self.lengthscale,
            signal_var: self.signal_var,
            noise_sd: self.noise,
            prior_mean: self.prior_mean,
            ..GpSettings::default()
        };
        s.validate().map_err(|_| {
            CliError("--lengthscale, --signal-var and --noise must be finite and > 0, --prior-mean finite".into())
        })?;
        Ok(s)
    }
}

#[derive(Args, Debug)]
struct MapArgs {
    /// Observations: CSV with header x,y,value (metres; value nan = no-data).
    #[arg(long)]
    obs: PathBuf,
    /// Workspace size in metres, WxH.
    #[arg(long, default_value = "80x60")]
    workspace: String,
    /// Raster size in pixels, NXxNY.
    #[arg(long, default_value = "125x125")]
    raster: String,
    /// sparse (the onboard GP) or exact (dense f64 reference).
    #[arg(long, default_value = "sparse")]
    model: Model,
    #[command(flatten)]
    gp: GpArgs,
    /// Output CSV: x,y,mean,variance, one row per pixel centre.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug)]
struct QuantilesArgs {
    /// One number a line; nan = no-data (skipped).
    #[arg(long)]
    values: PathBuf,
    /// Probabilities, comma-separated, each in (0, 1).
    #[arg(long, default_value = "0.25,0.5,0.75")]
    q: String,
}

/// Dataset flags shared by `run` and `study`.
#[derive(Args, Debug, Clone)]
pub struct DatasetArgs {
    /// TIFF: 1-based band (sample or page).
    #[arg(long)]
    pub band: Option<u32>,
    /// PNG: channel r|g|b|a|gray|K.
    #[arg(long)]
    pub channel: Option<String>,
    /// A file value that also means no-data.
    #[arg(long)]
    pub nodata: Option<f64>,
    /// stretch | crop:ROW0,COL0,ROWS,COLS.
    #[arg(long, default_value = "stretch")]
    pub fit: String,
    /// minmax | divide:K | none.
    #[arg(long, default_value = "minmax")]
    pub normalise: String,
}

impl DatasetArgs {
    /// As load options.
    pub fn options(&self) -> CliResult<LoadOptions> {
        Ok(LoadOptions {
            band: self.band,
            channel: match &self.channel {
                Some(c) => Some(
                    c.parse()
                        .map_err(|e: dataset::DatasetError| CliError(e.to_string()))?,
                ),
                None => None,
            },
            nodata: self.nodata,
            fit: self
                .fit
                .parse()
                .map_err(|e: dataset::DatasetError| CliError(e.to_string()))?,
            normalise: self
                .normalise
                .parse()
                .map_err(|e: dataset::DatasetError| CliError(e.to_string()))?,
        })
    }
}

/// Planner flags shared by `run`, `study` and `bench`.
#[derive(Args, Debug, Clone)]
pub struct PlannerArgs {
    /// POMCPOW tree queries per step.
    #[arg(long, default_value_t = 100)]
    pub queries: u32,
    /// Planning depth.
    #[arg(long, default_value_t = 4)]
    pub depth: usize,
    /// Discount.
    #[arg(long, default_value_t = 0.8)]
    pub discount: f64,
    /// Weight c of the variance term of the objective.
    #[arg(long = "variance-weight", default_value_t = qipp_core::objective::DEFAULT_VARIANCE_WEIGHT)]
    pub variance_weight: f64,
    /// Objective raster stride in pixels.
    #[arg(long, default_value_t = 5)]
    pub stride: usize,
    /// sample (draw imagined images) | mean.
    #[arg(long, default_value = "sample")]
    pub imagine: ImagineMode,
    /// Measurement noise added to each pixel (normalised units).
    #[arg(long = "sensor-noise", default_value_t = 0.05)]
    pub sensor_noise: f64,
    #[command(flatten)]
    pub gp: GpArgs,
}

impl PlannerArgs {
    /// Drone settings for quantile set `q`.
    pub fn drone(&self, q: QuantileSet) -> CliResult<DroneSettings> {
        let planner = PomcpowSettings {
            tree_queries: self.queries,
            max_depth: self.depth,
            ..PomcpowSettings::DEFAULT
        };
        planner.validate().map_err(|b| {
            CliError(format!(
                "planner setting out of range ({b:?}): --queries must be >= 1, --depth 1..={}",
                qipp_core::config::MAX_DEPTH
            ))
        })?;
        if !(self.discount.is_finite() && (0.0..=1.0).contains(&self.discount)) {
            return err(format!("--discount {} must be in [0, 1]", self.discount));
        }
        if !(self.variance_weight.is_finite() && self.variance_weight >= 0.0) {
            return err(format!(
                "--variance-weight {} must be finite and >= 0",
                self.variance_weight
            ));
        }
        if self.stride == 0 {
            return err("--stride must be >= 1");
        }
        if !(self.sensor_noise.is_finite() && self.sensor_noise >= 0.0) {
            return err(format!(
                "--sensor-noise {} must be finite and >= 0",
                self.sensor_noise
            ));
        }
        Ok(DroneSettings {
            id: 0,
            gp: self.gp.settings()?,
            objective: ObjectiveSettings {
                variance_weight: self.variance_weight,
                stride: self.stride,
            },
            planner,
            discount: self.discount,
            imagine: self.imagine.imagine(),
            budget: 0,
            quantiles: q,
            ..DroneSettings::default()
        })
    }
}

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

/// The paper's workspace (80 m x 60 m, 25 x 25 cells, 5 x 5 camera).
pub fn paper_workspace() -> Workspace {
    Workspace::paper()
}

/// Parses `D@S` (drone D lost from round S).
pub fn parse_dropout(s: &str) -> CliResult<(u8, u16)> {
    let bad = || CliError(format!("--dropout '{s}': want DRONE@ROUND, e.g. 1@5"));
    let (d, r) = s.split_once('@').ok_or_else(bad)?;
    Ok((
        d.trim().parse().map_err(|_| bad())?,
        r.trim().parse().map_err(|_| bad())?,
    ))
}

/// Parses `A-B` (rounds A to B inclusive).
pub fn parse_blackout(s: &str) -> CliResult<(u16, u16)> {
    let bad = || {
        CliError(format!(
            "--blackout '{s}': want FROM-TO rounds with FROM <= TO, e.g. 3-8"
        ))
    };
    let (a, b) = s.split_once('-').ok_or_else(bad)?;
    let (a, b): (u16, u16) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a > b {
        return Err(bad());
    }
    Ok((a, b))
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

fn run_cmd(a: &RunArgs) -> CliResult {
    let ws = paper_workspace();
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
    let field = dataset::load(&a.dataset, &a.data.options()?, ws.raster.nx, ws.raster.ny)
        .map_err(|e| CliError(e.to_string()))?;
    if let Some(out) = &a.out {
        crate::output::check_writable(out)?;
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
        let json = serde_json::json!({
            "settings": {
                "dataset": a.dataset, "field": field.name, "source": field.source,
                "robots": a.robots, "budget": a.budget, "budget_type": a.budget_type,
                "comm": a.comm, "spread": a.spread, "quantiles": q.as_slice(),
                "planner": a.planner, "model": a.model, "profile": a.profile, "seed": a.seed,
                "queries": a.planner_args.queries, "depth": a.planner_args.depth,
                "discount": a.planner_args.discount, "variance_weight": a.planner_args.variance_weight,
                "stride": a.planner_args.stride, "imagine": a.planner_args.imagine,
                "lengthscale": a.planner_args.gp.lengthscale, "signal_var": a.planner_args.gp.signal_var,
                "noise": a.planner_args.gp.noise, "prior_mean": a.planner_args.gp.prior_mean,
                "sensor_noise": a.planner_args.sensor_noise,
                "workspace_m": [ws.raster.width_m, ws.raster.height_m], "grid": [ws.cols, ws.rows],
                "camera": [ws.cam_x, ws.cam_y], "raster": [ws.raster.nx, ws.raster.ny],
            },
            "true_values": res.true_values,
            "estimated_values": res.estimated_values,
            "rmse": res.rmse,
            "measurements": res.measurements,
            "images": res.images,
            "frames_sent": res.frames_sent,
            "frames_delivered": res.frames_delivered,
            "robots": res.robots,
            "regions": res.regions,
        });
        let text = serde_json::to_string_pretty(&json).map_err(|e| CliError(e.to_string()))?;
        write_atomic(out, text.as_bytes())?;
    }
    Ok(())
}

/// Reads `x,y,value` CSV; errors name the file and line.
pub fn read_obs_csv(path: &Path) -> CliResult<Vec<(f64, f64, f64)>> {
    let name = path.display();
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError(format!("{name}: cannot read: {e}")))?;
    let mut lines = text.lines().enumerate();
    let header = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((_, l)) => break l,
            None => return err(format!("{name}: empty file (want a header x,y,value)")),
        }
    };
    let cols: Vec<String> = header
        .split(',')
        .map(|s| s.trim().to_ascii_lowercase())
        .collect();
    if cols != ["x", "y", "value"] {
        return err(format!("{name}:1: header is '{header}', want 'x,y,value'"));
    }
    let mut out = Vec::new();
    for (k, line) in lines {
        let line_no = k + 1;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 3 {
            return err(format!(
                "{name}:{line_no}: {} fields, want 3 (x,y,value)",
                f.len()
            ));
        }
        let num = |s: &str, what: &str| -> CliResult<f64> {
            s.parse::<f64>()
                .map_err(|_| CliError(format!("{name}:{line_no}: {what} '{s}' is not a number")))
        };
        let (x, y, v) = (num(f[0], "x")?, num(f[1], "y")?, num(f[2], "value")?);
        if !x.is_finite() || !y.is_finite() {
            return err(format!("{name}:{line_no}: x and y must be finite"));
        }
        if v.is_infinite() {
            return err(format!(
                "{name}:{line_no}: value is infinite (use nan for no-data)"
            ));
        }
        out.push((x, y, v));
    }
    Ok(out)
}

fn map_cmd(a: &MapArgs) -> CliResult {
    let (w, h) = parse_pair::<f64>(&a.workspace, "workspace")?;
    let (nx, ny) = parse_pair::<usize>(&a.raster, "raster")?;
    let raster = Raster::new(w, h, nx, ny).map_err(|e| {
        CliError(format!(
            "--workspace {} / --raster {}: {e:?} (sizes > 0, raster sides 1..={})",
            a.workspace,
            a.raster,
            qipp_core::config::MAX_RASTER_SIDE
        ))
    })?;
    let obs = read_obs_csv(&a.obs)?;
    for (k, &(x, y, _)) in obs.iter().enumerate() {
        if x < 0.0 || y < 0.0 || x > w || y > h {
            return err(format!(
                "{}:{}: point ({x}, {y}) is outside the {w} x {h} m workspace",
                a.obs.display(),
                k + 2
            ));
        }
    }
    let gs = a.gp.settings()?;
    crate::output::check_writable(&a.out)?;
    let pixels: Vec<(f64, f64)> = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| (raster.x_m(i), raster.y_m(j)))
        .collect();
    let mv: Vec<(f64, f64)> = if a.model == Model::Exact {
        use crate::reference::exact_gp::{ExactGp, ExactGpSettings};
        let mut gp = ExactGp::new(ExactGpSettings {
            lengthscale_m: gs.lengthscale_m,
            signal_var: gs.signal_var,
            noise_sd: gs.noise_sd,
            prior_mean: gs.prior_mean,
        })
        .map_err(|e| CliError(format!("exact GP: {e}")))?;
        gp.add_many(obs.iter().copied());
        gp.predict_many(&pixels)
            .map_err(|e| CliError(format!("exact GP: {e}")))?
    } else {
        let mut gp = Box::new(<SparseGp>::EMPTY);
        gp.reset(gs, w, h).map_err(|e| {
            CliError(format!(
                "sparse GP: {e:?} (the inducing grid must be finer than the lengthscale)"
            ))
        })?;
        gp.absorb_points(&obs)
            .map_err(|e| CliError(format!("sparse GP: {e:?}")))?;
        pixels
            .iter()
            .map(|&(x, y)| (gp.mean_at(x, y), gp.variance_at(x, y)))
            .collect()
    };
    let mut text = String::with_capacity(pixels.len() * 48);
    text.push_str("x,y,mean,variance\n");
    for (&(x, y), &(m, v)) in pixels.iter().zip(&mv) {
        text.push_str(&format!("{x},{y},{m},{v}\n"));
    }
    Ok(write_atomic(&a.out, text.as_bytes())?)
}

/// Reads one number a line (`nan` = no-data); errors name the file and line.
pub fn read_values(path: &Path) -> CliResult<Vec<f64>> {
    let name = path.display();
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError(format!("{name}: cannot read: {e}")))?;
    let mut out = Vec::new();
    let mut lines = 0;
    for (k, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        lines += 1;
        let v: f64 = t
            .parse()
            .map_err(|_| CliError(format!("{name}:{}: '{t}' is not a number", k + 1)))?;
        if v.is_infinite() {
            return err(format!("{name}:{}: value is infinite", k + 1));
        }
        if !v.is_nan() {
            out.push(v);
        }
    }
    if lines == 0 {
        return err(format!("{name}: empty file (want one number a line)"));
    }
    if out.is_empty() {
        return err(format!("{name}: every value is nan (no data)"));
    }
    Ok(out)
}

fn quantiles_cmd(a: &QuantilesArgs) -> CliResult {
    let q = parse_quantiles(&a.q)?;
    let mut v = read_values(&a.values)?;
    v.sort_by(f64::total_cmp);
    println!("q,value,se");
    for &p in q.as_slice() {
        let val = quantile_sorted(&v, p)
            .map_err(|e| CliError(format!("{}: {e:?}", a.values.display())))?;
        let se =
            mj_se_sorted(&v, p).map_err(|e| CliError(format!("{}: {e:?}", a.values.display())))?;
        println!("{p},{val},{se}");
    }
    Ok(())
}

fn datasets_cmd() -> CliResult {
    println!("name,description");
    for (name, desc) in dataset::builtin_names() {
        println!("{name},\"{desc}\"");
    }
    println!("synthetic:SEED,\"a seeded synthetic lake for any u64 SEED\"");
    Ok(())
}

/// A clap error as one line: its first, and the values a flag takes when clap lists
/// them on a line of their own.
fn one_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let first = text.lines().next().unwrap_or("bad arguments");
    let first = first.trim_start_matches("error: ");
    match text
        .lines()
        .map(str::trim)
        .find(|l| l.starts_with("[possible values:"))
    {
        Some(values) => format!("{first} {values}"),
        None => first.to_string(),
    }
}

/// Parses and runs; returns the process exit code.
pub fn main_with_args(args: impl IntoIterator<Item = std::ffi::OsString>) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                print!("{e}");
                return 0;
            }
            if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                eprint!("{e}");
                return 2;
            }
            eprintln!("qipp: {}", one_line(&e));
            return 2;
        }
    };
    let res = match &cli.command {
        Command::Map(a) => map_cmd(a),
        Command::Quantiles(a) => quantiles_cmd(a),
        Command::Run(a) => run_cmd(a),
        Command::Datasets => datasets_cmd(),
        Command::Study(a) => crate::study::study_cmd(a),
        Command::Merge(a) => crate::study::merge_cmd(a),
        Command::Bench(a) => crate::bench::bench_cmd(a),
        Command::CompareReference(a) => crate::reference::compare::compare_cmd(a),
    };
    match res {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("qipp: error: {e}");
            1
        }
    }
}
