//! The `qipp` command line: argument types and dispatch, one module a command. Every
//! failure is one line on stderr naming the file, line or flag and the problem, and a
//! non-zero exit. The only part of the library that knows clap (beyond the settings
//! enums' `ValueEnum`): the commands turn flags into the library's typed settings and
//! the library's typed errors into these lines.

use crate::dataset::{self, DatasetError, LoadOptions};
use crate::mission::{ImagineMode, ObjectiveMode};
use crate::output::OutputError;
use crate::quantile_set::QuantilesError;
use clap::{Args, Parser, Subcommand};
use qipp_core::drone::DroneSettings;
use qipp_core::gp::GpSettings;
use qipp_core::ipp::TeamShare;
use qipp_core::objective::ObjectiveSettings;
use qipp_core::pomcpow::PomcpowSettings;
use qipp_core::quantile::QuantileSet;

mod bench;
mod compare;
pub mod embed;
mod fly;
mod key_page;
mod map;
mod quantiles;
mod run;
mod scale;
mod settings;
mod study;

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

impl From<DatasetError> for CliError {
    fn from(e: DatasetError) -> Self {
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

/// Writes `text` to stdout. A closed stdout (`qipp datasets | head -1`) is not an
/// error: the rest is dropped and the command goes on (its files still written) and
/// ends quietly, as Unix tools do; any other write error is one.
pub(crate) fn say(text: &str) -> CliResult {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            err(format!("cannot write to stdout: {e}"))
        }
        _ => Ok(()),
    }
}

/// Splits `s` at the first `sep` and parses both sides (trimmed): the flags' `WxH`,
/// `D@S`, `A-B` and `I/N`. `None` when either side does not parse.
fn split_pair<A: std::str::FromStr, B: std::str::FromStr>(s: &str, sep: char) -> Option<(A, B)> {
    let (a, b) = s.split_once(sep)?;
    Some((a.trim().parse().ok()?, b.trim().parse().ok()?))
}

/// The lake a mission flies: its size, grid and raster (`qipp run`).
#[derive(clap::Args, Debug, Clone)]
pub struct LakeArgs {
    /// Lake size in metres, WxH: 80x60 (the paper's) unless given. Lakes larger than the
    /// drones' planning window (80x60 m) are flown in a window that follows each drone.
    #[arg(long, default_value = "80x60")]
    pub workspace: String,
    /// Grid cells, CxR; unless given, the paper's 3.2 m x 2.4 m cell:
    /// round(W / 3.2) x round(H / 2.4) (640x480 m: 200x200).
    #[arg(long)]
    pub grid: Option<String>,
    /// Raster pixels, NXxNY, a whole number of camera pixels a cell along each axis (at
    /// most 8); unless given, the paper's 5 x 5 a cell (640x480 m: 1000x1000).
    #[arg(long)]
    pub raster: Option<String>,
    /// The drones' planning window, WxH metres (whole cells of it): the GP's features
    /// span it and the objective is taken over its raster. A lake no larger is flown as
    /// one window, the paper's way (the full objective raster); a larger one in a window
    /// that follows each drone.
    #[arg(long, default_value = "80x60")]
    pub window: String,
}

/// Parses `flag`'s `WxH` metres, both finite and > 0.
fn metres(flag: &str, s: &str, example: &str) -> CliResult<(f64, f64)> {
    split_pair::<f64, f64>(s, 'x')
        .filter(|&(w, h)| w.is_finite() && w > 0.0 && h.is_finite() && h > 0.0)
        .ok_or_else(|| {
            CliError(format!(
                "{flag} '{s}': want WxH metres, both > 0, e.g. {example}"
            ))
        })
}

/// The paper's cell, metres: 80 m / 25 and 60 m / 25.
pub const PAPER_CELL_M: (f64, f64) = (3.2, 2.4);

impl LakeArgs {
    /// The lake these flags describe, every error naming its flag.
    pub fn lake(&self) -> CliResult<qipp_core::geometry::Lake> {
        use qipp_core::config::{MAX_CAMERA_SIDE, MAX_LAKE_SIDE};
        let (w, h) = metres("--workspace", &self.workspace, "640x480")?;
        let (cols, rows) = match &self.grid {
            Some(g) => split_pair::<usize, usize>(g, 'x')
                .ok_or_else(|| CliError(format!("--grid '{g}': want CxR cells, e.g. 200x200")))?,
            None => (
                (w / PAPER_CELL_M.0).round() as usize,
                (h / PAPER_CELL_M.1).round() as usize,
            ),
        };
        if cols == 0 || rows == 0 || cols > MAX_LAKE_SIDE || rows > MAX_LAKE_SIDE {
            return Err(CliError(format!(
                "--workspace {} --grid {cols}x{rows}: each side must be 1..={MAX_LAKE_SIDE} \
                 cells (cells are named by a byte; at the paper's 3.2 m x 2.4 m cell that is \
                 {:.0} m x {:.0} m)",
                self.workspace,
                MAX_LAKE_SIDE as f64 * PAPER_CELL_M.0,
                MAX_LAKE_SIDE as f64 * PAPER_CELL_M.1
            )));
        }
        let (cam_x, cam_y) = match &self.raster {
            Some(r) => {
                let (nx, ny) = split_pair::<usize, usize>(r, 'x').ok_or_else(|| {
                    CliError(format!("--raster '{r}': want NXxNY pixels, e.g. 1000x1000"))
                })?;
                let side = |n: usize, c: usize| {
                    (n.is_multiple_of(c) && (1..=MAX_CAMERA_SIDE).contains(&(n / c)))
                        .then_some(n / c)
                };
                match (side(nx, cols), side(ny, rows)) {
                    (Some(a), Some(b)) => (a, b),
                    _ => {
                        return Err(CliError(format!(
                            "--raster {r} on a {cols}x{rows} grid: each side must be 1 to \
                             {MAX_CAMERA_SIDE} whole camera pixels a cell"
                        )))
                    }
                }
            }
            None => (5, 5),
        };
        qipp_core::geometry::Lake::new(w, h, cols, rows, cam_x, cam_y).map_err(|e| {
            CliError(format!(
                "--workspace {} --grid/--raster: {}",
                self.workspace,
                crate::core_words::geometry(e)
            ))
        })
    }

    /// The planning window these flags give, over `settings`' defaults.
    pub fn window(
        &self,
        settings: qipp_core::gp::WindowSettings,
    ) -> CliResult<qipp_core::gp::WindowSettings> {
        let (w, h) = metres("--window", &self.window, "80x60")?;
        let window = qipp_core::gp::WindowSettings {
            width_m: w,
            height_m: h,
            ..settings
        };
        window.validate().map_err(|_| {
            CliError(format!(
                "--window {}: each side must exceed twice the {} m margin",
                self.window, settings.margin_m
            ))
        })?;
        Ok(window)
    }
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
    Map(map::MapArgs),
    /// Quantiles and Maritz-Jarrett standard errors of the numbers in a file.
    Quantiles(quantiles::QuantilesArgs),
    /// Fly one mission and print its RMSE.
    Run(Box<run::RunArgs>),
    /// List the built-in datasets.
    Datasets,
    /// Run a study spec (default: the paper's Table I) and write runs, stats, figures, report.
    Study(Box<study::StudyArgs>),
    /// Join the outputs of study shards and write the stats, figures and report.
    Merge(study::MergeArgs),
    /// Time one planning step and its parts.
    Bench(bench::BenchArgs),
    /// Fly the same missions with the bounded core and the exact reference and compare.
    CompareReference(Box<compare::CompareArgs>),
    /// Fly one drone's mission over MAVLink 2 (a companion computer beside PX4 or
    /// ArduPilot) and write RUN.json.
    Fly(Box<fly::FlyArgs>),
    /// Write the key page that provisions a drone's flash with the mission key.
    KeyPage(key_page::KeyPageArgs),
    /// The scale table: lakes of 1 to 64 times the paper's area, teams of 1, 4 and 16,
    /// POMCPOW against random and lawnmower.
    Scale(Box<scale::ScaleArgs>),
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
                Some(c) => Some(c.parse::<dataset::Channel>()?),
                None => None,
            },
            nodata: self.nodata,
            fit: self.fit.parse()?,
            normalise: self.normalise.parse()?,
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
    /// Values the standard errors are over: paper (the GP mean over the objective
    /// raster) | measured (the values measured so far, the imagined image's predicted
    /// means appended; the authors' later code).
    #[arg(long, default_value = "paper")]
    pub objective: ObjectiveMode,
    /// Team share: the reward weight, in [0, 1], of imagined images outside the
    /// Voronoi region of the drone's start among the team's starts; 1 (the paper's
    /// planner) weighs every image the same (README: Teams that share the lake)
    #[arg(long = "share-weight", default_value_t = 1.0)]
    pub share_weight: f64,
    /// Measurement noise added to each pixel (normalised units).
    #[arg(long = "sensor-noise", default_value_t = 0.05)]
    pub sensor_noise: f64,
    /// UCB exploration constant c (on min-max normalised rewards).
    #[arg(long = "ucb-c", default_value_t = std::f64::consts::SQRT_2)]
    pub ucb_c: f64,
    /// Action progressive widening: a new action while children <= k N^alpha.
    #[arg(long = "k-action", default_value_t = 10.0)]
    pub k_action: f64,
    /// Action progressive widening exponent alpha.
    #[arg(long = "alpha-action", default_value_t = 0.1)]
    pub alpha_action: f64,
    /// Observation progressive widening: a new observation while children <= k N^alpha.
    #[arg(long = "k-observation", default_value_t = 5.0)]
    pub k_observation: f64,
    /// Observation progressive widening exponent alpha.
    #[arg(long = "alpha-observation", default_value_t = 1.0 / 15.0)]
    pub alpha_observation: f64,
    /// Compute every imagined image's reward when POMCPOW generates it (POMCPOW.jl's
    /// order) instead of only when a simulation uses it (the default; README: Planner).
    #[arg(long = "eager-rewards")]
    pub eager_rewards: bool,
    #[command(flatten)]
    pub gp: GpArgs,
}

impl PlannerArgs {
    /// Drone settings for quantile set `q`, validated.
    pub fn drone(&self, q: QuantileSet) -> CliResult<DroneSettings> {
        let planner = PomcpowSettings {
            tree_queries: self.queries,
            max_depth: self.depth,
            defer_rewards: !self.eager_rewards,
            ucb_c: self.ucb_c,
            k_action: self.k_action,
            alpha_action: self.alpha_action,
            k_observation: self.k_observation,
            alpha_observation: self.alpha_observation,
            ..PomcpowSettings::DEFAULT
        };
        planner.validate().map_err(|b| {
            CliError(format!(
                "planner setting out of range ({b:?}): --queries must be >= 1, --depth 1..={}, \
                 --ucb-c and the widening exponents >= 0, the widening k > 0, all finite",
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
                form: self.objective.form(),
            },
            planner,
            discount: self.discount,
            imagine: self.imagine.imagine(),
            budget: 0,
            quantiles: q,
            share: TeamShare::weight_only(self.share_weight as f32)
                .ok()
                .filter(|_| self.share_weight.is_finite())
                .ok_or_else(|| {
                    format!("--share-weight {}: must be in [0, 1]", self.share_weight)
                })?,
            ..DroneSettings::default()
        })
    }
}

fn datasets_cmd() -> CliResult {
    let mut text = String::from("name,description\n");
    for (name, desc) in embed::datasets() {
        text.push_str(&format!("{name},\"{desc}\"\n"));
    }
    say(&text)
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
                return match say(&e.to_string()) {
                    Ok(()) => 0,
                    Err(e) => {
                        eprintln!("qipp: error: {e}");
                        1
                    }
                };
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
        Command::Map(a) => map::map_cmd(a),
        Command::Quantiles(a) => quantiles::quantiles_cmd(a),
        Command::Run(a) => run::run_cmd(a),
        Command::Datasets => datasets_cmd(),
        Command::Study(a) => study::study_cmd(a),
        Command::Merge(a) => study::merge_cmd(a),
        Command::Bench(a) => bench::bench_cmd(a),
        Command::CompareReference(a) => compare::compare_cmd(a),
        Command::Fly(a) => fly::fly_cmd(a),
        Command::KeyPage(a) => key_page::key_page_cmd(a),
        Command::Scale(a) => scale::scale_cmd(a),
    };
    match res {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("qipp: error: {e}");
            1
        }
    }
}
