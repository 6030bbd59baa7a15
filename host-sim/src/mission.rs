//! One mission of a team over a field: start cells, budgets, rounds of plan / move /
//! image / broadcast, the simulated channel, and the score.
//!
//! Order: round 0, every drone takes an image at its start cell and broadcasts it.
//! Then in each round every drone with budget left, in id order, plans, moves one cell,
//! takes an image and broadcasts it; frames are delivered at once (or lost). A drone
//! whose budget is spent stays where it is and stops measuring. The mission ends when
//! every budget is spent. The estimate is the quantiles (numpy linear) of every value
//! measured by any drone, pooled; the score is the RMSE over Q against the quantiles of
//! the field's data pixels over the whole raster.

use crate::cells::Cells;
use crate::dataset::Field;
use crate::estimates::{posterior_scored, score, Estimates, EstimatorChoice, Scored};
use crate::flash::HeapFlash;
use crate::team::{budgets, partitions, start_cells, BudgetType};
use qipp_core::capacity::{Capacity, Host};
use qipp_core::drone::{Drone, DroneError, DroneSettings, PlanTree};
use qipp_core::estimate::posterior::PosteriorSettings;
use qipp_core::estimate::{Estimator, Sample};
use qipp_core::geometry::{Cell, Lake, Move, Workspace};
use qipp_core::ipp::{Imagine, TeamShare};
use qipp_core::journal::{Journal, JournalError, Mission as JournalMission};
use qipp_core::objective::ObjectiveForm;
use qipp_core::observation_log::RamFlashError;
use qipp_core::pomcpow::SearchTree;
use qipp_core::quantile::{quantile_sorted, QuantileSet};
use qipp_core::rng::{standard_normal, uniform_f64, uniform_index};
use qipp_core::wire::{ObservationFrame, MAX_FRAME_LEN};
use rand_core::RngCore;
use rand_xoshiro::Xoshiro256PlusPlus;
use std::time::Instant;

/// How drones plan (`--planner`; the same spelling in RUN.json).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Planner {
    /// POMCPOW on the quantile standard-error objective (the paper's).
    #[value(help = None)]
    Pomcpow,
    /// A random walk (uniform over allowed neighbours).
    #[value(help = None)]
    Random,
    /// A boustrophedon sweep: along a row (or column) to the edge or to land, one step
    /// across, back; its orientation and first directions drawn from the seed.
    #[value(help = None)]
    Lawnmower,
    /// One-step lookahead on the same objective (`qipp_core::greedy`): the move whose
    /// next imagined image scores best.
    #[value(help = None)]
    Greedy,
}

impl Planner {
    /// The core solver a drone plans with under this planner (the baselines that do not
    /// plan keep the default).
    pub fn solver(self) -> qipp_core::drone::Solver {
        match self {
            Planner::Greedy => qipp_core::drone::Solver::Greedy,
            _ => qipp_core::drone::Solver::Pomcpow,
        }
    }
}

/// Inter-drone communication.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Comm {
    /// No frames are sent; each drone has its own model.
    None,
    /// Each frame reaches each other drone with probability
    /// `1 / (1 + exp(eta (distance - r)))`, distance in metres between the two drones.
    Stochastic {
        /// Steepness, 1/m. Paper: 0.5.
        eta: f64,
        /// Distance where the success probability is 1/2, m. Paper: 10.
        r: f64,
    },
    /// Every frame reaches every drone at once: one shared model.
    Full,
    /// Each drone is confined to its Voronoi region; no frames.
    Partitioned,
}

impl Comm {
    /// The paper's stochastic channel.
    pub const PAPER_STOCHASTIC: Comm = Comm::Stochastic { eta: 0.5, r: 10.0 };

    /// Its kind, without the channel's parameters.
    pub fn kind(&self) -> CommKind {
        match self {
            Comm::None => CommKind::None,
            Comm::Stochastic { .. } => CommKind::Stochastic,
            Comm::Full => CommKind::Full,
            Comm::Partitioned => CommKind::Partitioned,
        }
    }

    /// Name as in flags and CSV.
    pub fn name(&self) -> &'static str {
        self.kind().name()
    }
}

/// The kind of communication, as a setting: `--comm`, the study's `comm` column and
/// RUN.json spell it `none | stochastic | full | partitioned`. [`Comm`] is the channel
/// itself, with its parameters.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum CommKind {
    /// No frames; each drone has its own model.
    #[value(help = None)]
    None,
    /// The paper's stochastic channel (success 1/2 at 10 m, steepness 0.5/m).
    #[value(help = None)]
    Stochastic,
    /// Every frame reaches every drone: one shared model.
    #[value(help = None)]
    Full,
    /// Each drone confined to its Voronoi region; no frames.
    #[value(help = None)]
    Partitioned,
}

impl CommKind {
    /// The channel of this kind (stochastic: [`Comm::PAPER_STOCHASTIC`]).
    pub fn channel(self) -> Comm {
        match self {
            CommKind::None => Comm::None,
            CommKind::Stochastic => Comm::PAPER_STOCHASTIC,
            CommKind::Full => Comm::Full,
            CommKind::Partitioned => Comm::Partitioned,
        }
    }

    /// Name as in flags and CSV.
    pub fn name(self) -> &'static str {
        match self {
            CommKind::None => "none",
            CommKind::Stochastic => "stochastic",
            CommKind::Full => "full",
            CommKind::Partitioned => "partitioned",
        }
    }

    /// Every kind.
    pub const ALL: [CommKind; 4] = [
        CommKind::None,
        CommKind::Stochastic,
        CommKind::Full,
        CommKind::Partitioned,
    ];

    /// The kind of `name` (as [`CommKind::name`] writes it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// How the planner imagines the images of a simulated path (`--imagine`): the core's
/// [`Imagine`] as flags, RUN.json and the study report spell it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum ImagineMode {
    /// Draw imagined images from the GP's predictive distribution.
    #[value(help = None)]
    Sample,
    /// Imagine the predicted mean.
    #[value(help = None)]
    Mean,
}

impl ImagineMode {
    /// The core's setting.
    pub fn imagine(self) -> Imagine {
        match self {
            ImagineMode::Sample => Imagine::Sample,
            ImagineMode::Mean => Imagine::Mean,
        }
    }

    /// The mode of the core's setting.
    pub fn of(imagine: Imagine) -> Self {
        match imagine {
            Imagine::Sample => ImagineMode::Sample,
            Imagine::Mean => ImagineMode::Mean,
        }
    }

    /// Name as in flags and the report.
    pub fn name(self) -> &'static str {
        match self {
            ImagineMode::Sample => "sample",
            ImagineMode::Mean => "mean",
        }
    }
}

/// Which values the objective's standard errors are over (`--objective`): the core's
/// [`ObjectiveForm`] as flags, RUN.json and the study report spell it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum ObjectiveMode {
    /// The paper's: the GP mean over the objective raster.
    #[value(help = None)]
    Paper,
    /// The authors' later code: the values measured so far, with the imagined image's
    /// predicted means appended.
    #[value(help = None)]
    Measured,
}

impl ObjectiveMode {
    /// The core's setting.
    pub fn form(self) -> ObjectiveForm {
        match self {
            ObjectiveMode::Paper => ObjectiveForm::GpMean,
            ObjectiveMode::Measured => ObjectiveForm::Measured,
        }
    }

    /// The mode of the core's setting.
    pub fn of(form: ObjectiveForm) -> Self {
        match form {
            ObjectiveForm::GpMean => ObjectiveMode::Paper,
            ObjectiveForm::Measured => ObjectiveMode::Measured,
        }
    }

    /// Name as in flags and the report.
    pub fn name(self) -> &'static str {
        match self {
            ObjectiveMode::Paper => "paper",
            ObjectiveMode::Measured => "measured",
        }
    }
}

/// Everything a mission needs besides the field.
#[derive(Debug, Clone)]
pub struct MissionConfig {
    /// Team size.
    pub robots: usize,
    /// Total budget `B_T` (steps).
    pub budget: u16,
    /// How `B_T` is split.
    pub budget_type: BudgetType,
    /// Communication.
    pub comm: Comm,
    /// Start spread alpha in [0, 1].
    pub spread: f64,
    /// How drones plan.
    pub planner: Planner,
    /// Mission seed: starts, noise, channel, planners all derive from it.
    pub seed: u64,
    /// The drones' settings (id and budget are set per drone).
    pub drone: DroneSettings,
    /// Measurement noise standard deviation added to each pixel.
    pub noise_sd: f64,
    /// Drones lost mid-mission: `(drone, round)`: from that round on the drone neither
    /// moves, measures, sends nor receives; what it measured and sent before counts.
    pub dropouts: Vec<(u8, u16)>,
    /// Rounds `[from, to]` (inclusive) in which no frame gets through.
    pub blackout: Option<(u16, u16)>,
    /// Reboots: `(drone, round)`: at the start of its turn in that round the drone loses
    /// its RAM and is rebuilt from its journal (`qipp_core::journal`, on a
    /// [`crate::flash::HeapFlash`]); the mission goes on exactly as without the reboot.
    /// Core drones only.
    pub reboots: Vec<(u8, u16)>,
    /// Also image the start cells before the first move. Off by default: the paper
    /// images after each move, so a budget of `B` steps gives `B` images.
    pub start_image: bool,
}

/// A mission setting out of range: what [`MissionConfig::validate`] finds.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    /// Team size outside `1..=MAX_DRONES`.
    Robots(usize),
    /// A budget of zero steps.
    Budget,
    /// Start spread outside `[0, 1]`.
    Spread(f64),
    /// A dropout names a drone outside the team.
    DropoutDrone {
        /// The drone lost.
        drone: u8,
        /// From this round.
        round: u16,
        /// Team size.
        robots: usize,
    },
    /// A blackout ends before it starts.
    Blackout(u16, u16),
    /// A reboot names a drone outside the team.
    RebootDrone {
        /// The drone rebooted.
        drone: u8,
        /// In this round.
        round: u16,
        /// Team size.
        robots: usize,
    },
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let max = qipp_core::config::MAX_DRONES;
        match self {
            Self::Robots(n) => write!(f, "robots must be 1 to {max}, got {n}"),
            Self::Budget => f.write_str("the budget must be at least 1 step"),
            Self::Spread(s) => write!(f, "spread must be in [0, 1], got {s}"),
            Self::DropoutDrone {
                drone,
                round,
                robots,
            } => write!(
                f,
                "dropout {drone}@{round}: drone {drone} is not in a team of {robots}"
            ),
            Self::Blackout(a, b) => write!(f, "blackout {a}-{b} ends before it starts"),
            Self::RebootDrone {
                drone,
                round,
                robots,
            } => write!(
                f,
                "reboot {drone}@{round}: drone {drone} is not in a team of {robots}"
            ),
        }
    }
}

impl std::error::Error for ConfigError {}

impl MissionConfig {
    /// Checks the team's settings (the drones' own are checked by `Drone::reset`). The
    /// one check every caller uses: the CLI before it loads anything, the team loops
    /// before they fly.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let n = self.robots;
        if n == 0 || n > qipp_core::config::MAX_DRONES {
            return Err(ConfigError::Robots(n));
        }
        if self.budget == 0 {
            return Err(ConfigError::Budget);
        }
        if !(0.0..=1.0).contains(&self.spread) {
            return Err(ConfigError::Spread(self.spread));
        }
        if let Some(&(drone, round)) = self.dropouts.iter().find(|(d, _)| *d as usize >= n) {
            return Err(ConfigError::DropoutDrone {
                drone,
                round,
                robots: n,
            });
        }
        if let Some((a, b)) = self.blackout.filter(|(a, b)| a > b) {
            return Err(ConfigError::Blackout(a, b));
        }
        if let Some(&(drone, round)) = self.reboots.iter().find(|(d, _)| *d as usize >= n) {
            return Err(ConfigError::RebootDrone {
                drone,
                round,
                robots: n,
            });
        }
        Ok(())
    }
}

/// One drone's log.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RobotLog {
    /// Drone id.
    pub id: u8,
    /// Its budget.
    pub budget: u16,
    /// Cells visited, start first, as `[col, row]`.
    pub path: Vec<[u8; 2]>,
    /// Wall time of each planning step, milliseconds.
    pub plan_ms: Vec<f64>,
    /// Planning steps whose tree filled up.
    pub tree_full_steps: u32,
    /// Frames this drone received, in order: `(own images taken before it, frame bytes)`.
    /// Replaying them at the same points reproduces its mission (the firmware does).
    #[serde(skip)]
    pub received: Vec<(u16, Vec<u8>)>,
    /// Quantile estimate of its own GP mean at the end (the paper's per-robot estimate).
    pub own_estimate: Vec<f64>,
}

/// What a mission produced.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MissionResult {
    /// Quantiles of the field over the raster's data pixels.
    pub true_values: Vec<f64>,
    /// Quantiles of the pooled measured values, or the chosen estimator's
    /// ([`MissionResult::choose`]).
    pub estimated_values: Vec<f64>,
    /// RMSE over the quantiles of [`Self::estimated_values`].
    pub rmse: f64,
    /// Every estimator's values, intervals and scores (RUN.json `estimates`).
    #[serde(skip)]
    pub estimates: Estimates,
    /// Pixel values measured (no-data excluded), all drones.
    pub measurements: usize,
    /// Images taken.
    pub images: usize,
    /// Frames sent and delivered.
    pub frames_sent: usize,
    /// Frames delivered (decoded and absorbed by a receiver).
    pub frames_delivered: usize,
    /// Per-drone logs.
    pub robots: Vec<RobotLog>,
    /// Region of each cell (row-major), when partitioned.
    pub regions: Option<Vec<u8>>,
}

impl MissionResult {
    /// Each drone's second estimate scored: the RMSE of its own estimate (the
    /// quantiles of its GP mean over the objective raster, the paper's
    /// `quantiles(mu(X#))`) to the true quantiles, by id.
    pub fn own_rmse(&self) -> Vec<f64> {
        self.robots
            .iter()
            .map(|r| rmse_of(&r.own_estimate, &self.true_values))
            .collect()
    }

    /// The GP-mean estimate's score for the team: the mean of [`Self::own_rmse`] over
    /// the drones (what one drone's GP-mean estimate scores, on average). The mission's
    /// score stays [`Self::rmse`], the pooled measured values' (the paper's).
    pub fn gp_rmse(&self) -> f64 {
        let own = self.own_rmse();
        own.iter().sum::<f64>() / own.len().max(1) as f64
    }

    /// Makes `estimator`'s values and RMSE the mission's ([`Self::estimated_values`],
    /// [`Self::rmse`]); an estimator not computed is an error naming it.
    /// A mission that measured nothing keeps no estimate (its callers say so in their
    /// own words: `qipp run` names the grid and the camera).
    pub fn choose(&mut self, estimator: EstimatorChoice) -> Result<(), MissionError> {
        if self.measurements == 0 {
            return Ok(());
        }
        let s = self.estimates.of(estimator.core()).ok_or_else(|| {
            MissionError::Config(format!(
                "--estimator {}: not computed for this mission (the posterior estimate is \
                 not made on a lake flown in a window)",
                estimator.name()
            ))
        })?;
        self.estimated_values = s.estimates.iter().map(|e| e.value).collect();
        self.rmse = s.rmse;
        Ok(())
    }

    /// RUN.json (`qipp run --out`, `qipp fly`): `settings` (the command's own), then
    /// the result's fields.
    pub fn run_json(&self, settings: serde_json::Value) -> serde_json::Value {
        serde_json::json!({
            "settings": settings,
            "true_values": self.true_values,
            "estimated_values": self.estimated_values,
            "rmse": self.rmse,
            "estimates": self.estimates.to_json(),
            "gp_rmse": self.gp_rmse(),
            "own_rmse": self.own_rmse(),
            "measurements": self.measurements,
            "images": self.images,
            "frames_sent": self.frames_sent,
            "frames_delivered": self.frames_delivered,
            "robots": self.robots,
            "regions": self.regions,
        })
    }
}

/// Why a mission failed.
#[derive(Debug)]
pub enum MissionError {
    /// A team setting is out of range.
    Setting(ConfigError),
    /// The mission cannot be set up (e.g. the field does not match the workspace).
    Config(String),
    /// A drone call failed.
    Drone(u8, DroneError),
}

impl std::fmt::Display for MissionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MissionError::Setting(e) => write!(f, "{e}"),
            MissionError::Config(s) => f.write_str(s),
            MissionError::Drone(id, DroneError::Capacity(c)) => write!(
                f,
                "drone {id}: the settings do not fit the drone's capacity profile: {c} is too small"
            ),
            MissionError::Drone(id, e) => write!(f, "drone {id}: {}", crate::core_words::drone(*e)),
        }
    }
}

impl std::error::Error for MissionError {}

/// Derives an independent stream for `purpose` from the mission seed (the core's, so
/// that the firmware draws the same).
pub use qipp_core::rng::stream;

/// The simulated team's mission key, derived from the mission seed.
pub fn mission_key(seed: u64) -> qipp_core::wire::MissionKey {
    let mut rng = stream(seed, 5);
    let mut key = [0u8; qipp_core::wire::KEY_LEN];
    for chunk in key.chunks_mut(8) {
        chunk.copy_from_slice(&rng.next_u64().to_le_bytes()[..chunk.len()]);
    }
    qipp_core::wire::MissionKey::new(key)
}

/// True quantiles of a field over its data pixels.
pub fn true_quantiles(field: &Field, q: &QuantileSet) -> Vec<f64> {
    let mut v: Vec<f64> = field
        .values
        .iter()
        .copied()
        .filter(|x| !x.is_nan())
        .collect();
    v.sort_by(f64::total_cmp);
    q.as_slice()
        .iter()
        .map(|&p| quantile_sorted(&v, p).unwrap_or(f64::NAN))
        .collect()
}

/// A team's start cells, per-drone budgets, allowed cells and (partitioned) regions.
pub struct TeamLayout {
    /// Start cell of each drone.
    pub starts: Vec<Cell>,
    /// Steps of each drone.
    pub budget: Vec<u16>,
    /// The cells each drone may enter.
    pub allowed: Vec<Cells>,
    /// The owner of each cell when partitioned.
    pub regions: Option<Vec<u8>>,
}

/// Checks a mission's settings against the field and lays out its team: starts by
/// Lloyd's algorithm (spread 1 when partitioned) from stream 1 of the seed, budgets,
/// and Voronoi regions when partitioned. Shared by every team loop.
pub fn team_layout(
    field: &Field,
    ws: &Lake,
    cfg: &MissionConfig,
) -> Result<TeamLayout, MissionError> {
    cfg.validate().map_err(MissionError::Setting)?;
    let n = cfg.robots;
    if (field.nx, field.ny) != ws.pixels() {
        return Err(MissionError::Config(
            "field and workspace rasters differ".into(),
        ));
    }
    let spread = if cfg.comm == Comm::Partitioned {
        1.0
    } else {
        cfg.spread
    };
    let starts = start_cells(ws, n, spread, &mut stream(cfg.seed, 1));
    let budget = budgets(cfg.budget, n, cfg.budget_type);
    let (allowed, regions) = if cfg.comm == Comm::Partitioned {
        let (sets, owner) = partitions(ws, &starts);
        (sets, Some(owner))
    } else {
        (vec![Cells::all(ws); n], None)
    };
    Ok(TeamLayout {
        starts,
        budget,
        allowed,
        regions,
    })
}

/// Which model the drones carry (`--model` of run, map and a study's settings).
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
    /// The firmware's for larger lakes (`PaperLake`): the paper's, and lakes up to
    /// 200 x 200 cells.
    #[value(name = "paper-lake", help = None)]
    #[serde(rename = "paper-lake")]
    PaperLake,
}

/// A mission as `qipp run` flies it: its settings and which drones fly it.
#[derive(Debug, Clone)]
pub struct MissionSetup {
    /// The settings.
    pub config: MissionConfig,
    /// The drones' model.
    pub model: Model,
    /// The core drones' capacity profile (with the sparse model).
    pub profile: Profile,
    /// The lake (the paper's 80 m x 60 m unless `--workspace`): the field's raster is
    /// its pixels.
    pub lake: Lake,
    /// The estimate the mission reports (every one is recorded).
    pub estimator: EstimatorChoice,
}

/// Flies `setup` with the drones it names (the exact reference, or the core at its
/// capacity profile) over its lake.
pub fn fly(field: &Field, setup: &MissionSetup) -> Result<MissionResult, MissionError> {
    let mut res = fly_team(field, setup)?;
    res.choose(setup.estimator)?;
    finite_score(&res)?;
    Ok(res)
}

/// A mission that measured something has a finite RMSE; else its values overflow a
/// squared difference (`--normalise none` on values near 1e308): an error naming the
/// cause, never an `inf` or `NaN` score in a table.
fn finite_score(res: &MissionResult) -> Result<(), MissionError> {
    if res.measurements == 0 || res.rmse.is_finite() {
        return Ok(());
    }
    let largest = res
        .true_values
        .iter()
        .chain(&res.estimated_values)
        .fold(0.0f64, |m, v| m.max(v.abs()));
    Err(MissionError::Config(format!(
        "the RMSE overflows: the field's quantiles reach {largest:e}, too large to square \
         (values overflow); normalise the dataset (--normalise minmax, the default, or \
         divide:K)"
    )))
}

fn fly_team(field: &Field, setup: &MissionSetup) -> Result<MissionResult, MissionError> {
    let (cfg, lake) = (&setup.config, &setup.lake);
    match (setup.model, setup.profile) {
        (Model::Exact, _) => {
            exact_fits(lake, &cfg.drone)?;
            let ws = lake_workspace(lake)?;
            crate::reference::mission::run_reference_mission(field, &ws, cfg)
        }
        (Model::Sparse, Profile::PaperLake) => {
            run_lake_mission_with::<qipp_core::capacity::PaperLake>(field, lake, cfg)
        }
        (Model::Sparse, Profile::Paper) => {
            run_lake_mission_with::<qipp_core::capacity::Paper>(field, lake, cfg)
        }
        (Model::Sparse, Profile::Host) => run_lake_mission_with::<Host>(field, lake, cfg),
    }
}

/// The exact reference flies only a lake its planning window covers (it has no window
/// that follows a drone).
pub fn exact_fits(lake: &Lake, settings: &DroneSettings) -> Result<(), MissionError> {
    if windowed(lake, settings) {
        return Err(MissionError::Config(format!(
            "--model exact: the dense reference flies lakes up to the planning window \
             ({} m x {} m); this one is {} m x {} m",
            settings.window.width_m, settings.window.height_m, lake.width_m, lake.height_m
        )));
    }
    Ok(())
}

/// The GP's inducing features can represent its kernel over the extent they span (the
/// planning window, or the lake where it is smaller): checked before any mission flies,
/// so a spec axis of lengthscales fails before the first, not in the middle.
pub fn features_fit(lake: &Lake, settings: &DroneSettings) -> Result<(), MissionError> {
    use qipp_core::gp::AxisFactor;
    let (gp, w) = (&settings.gp, &settings.window);
    let extent = (w.width_m.min(lake.width_m), w.height_m.min(lake.height_m));
    AxisFactor::check(gp.features_x, extent.0, gp.lengthscale_m)
        .and_then(|()| AxisFactor::check(gp.features_y, extent.1, gp.lengthscale_m))
        .map_err(|e| {
            MissionError::Config(format!(
                "--lengthscale {}: {}",
                gp.lengthscale_m,
                crate::core_words::gp(e)
            ))
        })
}

/// True when drones with `settings` fly `lake` in a window that follows them
/// ([`Drone::reset_lake`]): the lake is larger than the planning window along an axis,
/// or than a workspace can hold. Else the window is the lake ([`Drone::reset`] with the
/// field's pixel mask: the paper's mission).
pub fn windowed(lake: &Lake, settings: &DroneSettings) -> bool {
    // A centimetre of slack: a window of whole cells may round the lake's metres.
    let (w, h) = (
        settings.window.width_m + 0.01,
        settings.window.height_m + 0.01,
    );
    lake.width_m > w
        || lake.height_m > h
        || lake.cols > qipp_core::config::MAX_GRID_SIDE
        || lake.rows > qipp_core::config::MAX_GRID_SIDE
        || lake.pixels().0 > qipp_core::config::MAX_RASTER_SIDE
        || lake.pixels().1 > qipp_core::config::MAX_RASTER_SIDE
}

/// The workspace of a lake a workspace holds (its whole window).
pub fn lake_workspace(lake: &Lake) -> Result<Workspace, MissionError> {
    lake.window(0, 0, lake.cols, lake.rows).map_err(|_| {
        let (nx, ny) = lake.pixels();
        MissionError::Config(format!(
            "the lake ({} x {} cells, {nx} x {ny} pixels) is larger than one workspace holds \
             ({} x {} cells, {} x {} pixels: --grid, --raster)",
            lake.cols,
            lake.rows,
            qipp_core::config::MAX_GRID_SIDE,
            qipp_core::config::MAX_GRID_SIDE,
            qipp_core::config::MAX_RASTER_SIDE,
            qipp_core::config::MAX_RASTER_SIDE
        ))
    })
}

/// Runs one mission.
pub fn run_mission(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
) -> Result<MissionResult, MissionError> {
    run_mission_with::<Host>(field, ws, cfg)
}

/// [`run_mission`] with drones of capacity profile `C` (`Paper` checks that a mission
/// fits the firmware's drone and flies it as the firmware does; profiles of the same
/// scalar fly a mission that fits both the same, bit for bit).
pub fn run_mission_with<C: Capacity>(
    field: &Field,
    ws: &Workspace,
    cfg: &MissionConfig,
) -> Result<MissionResult, MissionError> {
    run_lake_mission_with::<C>(field, &Lake::of_workspace(ws), cfg)
}

/// [`run_mission_with`] over a lake of any size ([`windowed`] says how it is flown).
pub fn run_lake_mission_with<C: Capacity>(
    field: &Field,
    lake: &Lake,
    cfg: &MissionConfig,
) -> Result<MissionResult, MissionError> {
    let ground = Ground::of(field, lake, &cfg.drone)?;
    run_team(field, lake, cfg, core_drone::<C>(&ground, cfg, 0))
}

/// How a core drone is reset on the mission's lake.
#[derive(Clone)]
pub enum Ground {
    /// A lake the window covers: its workspace and the field's pixel mask
    /// ([`Drone::reset`], the paper's mission).
    Workspace(Workspace, Box<qipp_core::geometry::Mask>),
    /// A larger lake ([`Drone::reset_lake`]): the drone may enter its allowed cells
    /// (on such a lake [`run_team`] allows water cells only).
    Lake(Lake),
}

impl Ground {
    /// How drones with `settings` are reset on `lake` ([`windowed`] decides).
    pub fn of(field: &Field, lake: &Lake, settings: &DroneSettings) -> Result<Self, MissionError> {
        Ok(if windowed(lake, settings) {
            Self::Lake(*lake)
        } else {
            Self::Workspace(lake_workspace(lake)?, Box::new(field.mask()))
        })
    }

    /// Resets `d` for the mission: on its allowed cells, at `start`, its planner seeded
    /// with `seed`.
    pub fn reset<C: Capacity>(
        &self,
        d: &mut Drone<C>,
        s: &DroneSettings,
        allowed: &Cells,
        start: Cell,
        seed: u64,
    ) -> Result<(), DroneError> {
        match self {
            Self::Workspace(ws, mask) => d.reset(s, ws, mask, &allowed.to_cell_set(), start, seed),
            Self::Lake(lake) => d.reset_lake(s, lake, |c| allowed.contains(c), start, seed),
        }
    }
}

/// The cell of `set` nearest `from` (cell centres, Euclidean; ties to the lower
/// row-major index): `from` itself when it is in the set.
fn nearest_cell(lake: &Lake, set: &Cells, from: Cell) -> Option<Cell> {
    let (fx, fy) = lake.cell_centre_m(from);
    (0..lake.cells())
        .filter_map(|i| lake.cell_of_index(i))
        .filter(|c| set.contains(*c))
        .map(|c| {
            let (x, y) = lake.cell_centre_m(c);
            ((x - fx).powi(2) + (y - fy).powi(2), c)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c)
}

/// The lake cells whose image holds at least one data pixel.
pub fn water_cells(field: &Field, lake: &Lake) -> Cells {
    let mut w = Cells::none(lake);
    for k in 0..lake.cells() {
        if let Some(c) = lake.cell_of_index(k) {
            w.set(
                c,
                lake.footprint(c).any(|(i, j)| field.value(i, j).is_some()),
            );
        }
    }
    w
}

/// What the team loop needs of a drone: the core [`Drone`] (frames travel as its signed
/// bytes) or a host-side reference agent.
pub trait Agent {
    /// What a sent frame travels as.
    type Message;
    /// Why a call failed.
    type Error;
    /// Where it is.
    fn cell(&self) -> Cell;
    /// Steps it may still take.
    fn budget_left(&self) -> u16;
    /// Moves made so far (the image stream's step).
    fn step(&self) -> u16;
    /// Plans the next cell: `(cell, tree_full)`, `None` when there is no move.
    fn plan(&mut self) -> Result<Option<(Cell, bool)>, Self::Error>;
    /// Moves to an allowed neighbour.
    fn move_to(&mut self, next: Cell) -> Result<(), Self::Error>;
    /// Takes its own image (footprint order, NaN = no-data): the frame and what it is
    /// sent as.
    fn observe(&mut self, pixels: &[f64])
        -> Result<(ObservationFrame, Self::Message), Self::Error>;
    /// Takes in a teammate's message; returns what its log records of it (the core
    /// drone: its own images so far and the bytes, as the firmware fixture replays them).
    fn receive(&mut self, msg: &Self::Message) -> Result<Option<(u16, Vec<u8>)>, Self::Error>;
    /// Its own quantile estimate (quantiles of its GP mean over the objective raster).
    fn estimate(&mut self) -> Result<Vec<f64>, Self::Error>;
    /// Loses its RAM and rebuilds itself from what it kept (a reboot).
    fn reboot(&mut self) -> Result<(), Self::Error>;
    /// The mission's error for drone `k`'s `e`.
    fn fail(k: usize, e: Self::Error) -> MissionError;
}

/// A core drone as a team member: the drone and the tree it plans in.
pub struct CoreDrone<C: Capacity> {
    /// The drone.
    pub drone: Box<Drone<C>>,
    /// Its search tree (scratch for each plan).
    pub tree: Box<PlanTree<C>>,
    /// Its journal, for a drone that reboots in the mission.
    pub journal: Option<Box<Rebootable>>,
}

/// Sectors of a simulated drone's journal: 16 MiB, room for the longest mission (about
/// 1 KiB a step for a team of 8).
const JOURNAL_SECTORS: usize = 4096;

/// What a drone keeps across a reboot: its journal, and what it is reset with (its
/// mission settings, from its configuration, on a real drone).
pub struct Rebootable {
    /// `None` only while a reboot replays it.
    journal: Option<Journal<HeapFlash>>,
    mission: JournalMission,
    settings: DroneSettings,
    ground: Ground,
    allowed: Cells,
}

impl<C: Capacity> CoreDrone<C> {
    /// Calls `f` with the drone and, when it journals, its journal.
    fn journaled<T>(
        &mut self,
        f: impl FnOnce(
            &mut Drone<C>,
            &mut PlanTree<C>,
            Option<&mut Journal<HeapFlash>>,
        ) -> Result<T, JournalError<RamFlashError>>,
    ) -> Result<T, DroneError> {
        let journal = self.journal.as_mut().and_then(|r| r.journal.as_mut());
        f(&mut self.drone, &mut self.tree, journal).map_err(journal_error)
    }
}

/// A journal's error as the drone's: a journal call fails only when the drone refuses.
fn journal_error(e: JournalError<RamFlashError>) -> DroneError {
    match e {
        JournalError::Drone(e) => e,
        // The journal's own failures (a resume that diverged, a log of another mission)
        // are those of a drone that could not come back: its calls are refused.
        _ => DroneError::NotReset,
    }
}

impl<C: Capacity> Agent for CoreDrone<C> {
    type Message = Vec<u8>;
    type Error = DroneError;
    fn cell(&self) -> Cell {
        self.drone.cell()
    }
    fn budget_left(&self) -> u16 {
        self.drone.budget_left()
    }
    fn step(&self) -> u16 {
        self.drone.step()
    }
    fn plan(&mut self) -> Result<Option<(Cell, bool)>, DroneError> {
        let planned = self.journaled(|d, t, j| match j {
            Some(j) => j.plan(d, t),
            None => Ok(d.plan(t)?),
        });
        match planned {
            Ok(p) => Ok(Some((p.next, p.tree_full))),
            Err(DroneError::Search(qipp_core::pomcpow::SearchError::NoActions)) => Ok(None),
            Err(e) => Err(e),
        }
    }
    fn move_to(&mut self, next: Cell) -> Result<(), DroneError> {
        self.journaled(|d, _, j| match j {
            Some(j) => j.move_to(d, next),
            None => Ok(d.move_to(next)?),
        })
    }
    fn observe(&mut self, pixels: &[f64]) -> Result<(ObservationFrame, Vec<u8>), DroneError> {
        let frame = self.journaled(|d, _, j| match j {
            Some(j) => j.observe(d, pixels),
            None => Ok(d.observe(pixels)?),
        })?;
        let mut buf = [0u8; MAX_FRAME_LEN];
        let len = self.drone.encode(&frame, &mut buf)?;
        Ok((frame, buf[..len].to_vec()))
    }
    fn receive(&mut self, bytes: &Vec<u8>) -> Result<Option<(u16, Vec<u8>)>, DroneError> {
        // What a drone learns from another it learns by decoding and authenticating the
        // frame's bytes.
        self.journaled(|d, _, j| match j {
            Some(j) => j.receive_bytes(d, bytes),
            None => Ok(d.receive_bytes(bytes)?),
        })?;
        let tag = u16::try_from(self.drone.images_own()).unwrap_or(u16::MAX);
        Ok(Some((tag, bytes.clone())))
    }
    fn estimate(&mut self) -> Result<Vec<f64>, DroneError> {
        let mut est = [0.0; qipp_core::config::MAX_QUANTILES];
        let q = self.journaled(|d, _, j| match j {
            Some(j) => j.estimate(d, &mut est),
            None => Ok(d.estimate(&mut est)?),
        })?;
        Ok(est[..q].to_vec())
    }
    fn reboot(&mut self) -> Result<(), DroneError> {
        // A drone without a journal has nothing to come back from.
        let r = self.journal.as_mut().ok_or(DroneError::NotReset)?;
        let journal = r.journal.take().ok_or(DroneError::NotReset)?;
        // The RAM is gone: a new drone and tree, reset as at power-on, then the journal.
        *self.drone = Drone::EMPTY;
        *self.tree = SearchTree::EMPTY;
        let m = r.mission;
        r.ground
            .reset(&mut self.drone, &r.settings, &r.allowed, m.start, m.seed)?;
        let (journal, _) =
            Journal::resume(journal.into_flash(), m, &mut self.drone, &mut self.tree)
                .map_err(journal_error)?;
        r.journal = Some(journal);
        Ok(())
    }
    fn fail(k: usize, e: DroneError) -> MissionError {
        MissionError::Drone(k as u8, e)
    }
}

/// The seed of drone `k`'s planner: stream `100 + k` of the mission seed at salt 0 (what
/// every mission uses), an independent one per other salt (to measure how much paths
/// vary from planner randomness alone).
pub fn planner_seed(seed: u64, k: usize, salt: u64) -> u64 {
    let purpose = 100 + k as u64 + salt * (1 << 20);
    stream(seed, purpose).next_u64()
}

/// Builds core drone `k` for a mission: the team's key and membership, the planner seed
/// of `salt`, reset on `ground`.
pub fn core_drone<'a, C: Capacity>(
    ground: &'a Ground,
    cfg: &'a MissionConfig,
    salt: u64,
) -> impl Fn(usize, &DroneSettings, &Cells, Cell) -> Result<CoreDrone<C>, MissionError> + 'a {
    move |k, s, allowed, start| {
        let mut s = s.clone();
        s.team = (1u32 << cfg.robots) - 1;
        if s.key.is_none() {
            s.key = Some(mission_key(cfg.seed));
        }
        let seed = planner_seed(cfg.seed, k, salt);
        let mut d: Box<Drone<C>> = Box::new(Drone::EMPTY);
        ground
            .reset(&mut d, &s, allowed, start, seed)
            .map_err(|e| MissionError::Drone(k as u8, e))?;
        let journal = if cfg.reboots.iter().any(|&(r, _)| r as usize == k) {
            let mission = JournalMission {
                seed,
                id: s.id,
                start,
                budget: s.budget,
            };
            let journal = Journal::start(crate::flash::erased(JOURNAL_SECTORS), mission)
                .map_err(|e| MissionError::Config(format!("drone {k}'s journal: {e:?}")))?;
            Some(Box::new(Rebootable {
                journal: Some(journal),
                mission,
                settings: s.clone(),
                ground: ground.clone(),
                allowed: allowed.clone(),
            }))
        } else {
            None
        };
        Ok(CoreDrone {
            drone: d,
            tree: Box::new(SearchTree::EMPTY),
            journal,
        })
    }
}

/// Drone `k`'s share of the lake: `weight`'s outside weight over the Voronoi regions
/// of the team's `starts`.
pub(crate) fn team_share(
    weight: &TeamShare,
    starts: &[Cell],
    k: usize,
) -> Result<TeamShare, MissionError> {
    weight
        .with_team(starts, k)
        .map_err(|_| MissionError::Config(format!("drone {k}: a team of 1 to 16 drones")))
}

/// The team loop, over any [`Agent`]; `make(k, settings, allowed, start)` builds drone
/// `k` (its id and budget are set in `settings`). Round 0 images the start cells if
/// `cfg.start_image`; each
/// round every drone still alive and with budget plans (by `cfg.planner`), moves,
/// images and broadcasts; the loop ends when no drone moves.
pub fn run_team<A: Agent>(
    field: &Field,
    ws: &Lake,
    cfg: &MissionConfig,
    mut make: impl FnMut(usize, &DroneSettings, &Cells, Cell) -> Result<A, MissionError>,
) -> Result<MissionResult, MissionError> {
    let TeamLayout {
        mut starts,
        budget,
        mut allowed,
        regions,
    } = team_layout(field, ws, cfg)?;
    // On a lake flown in a window the drones enter water cells only (their no-data
    // mask is one bit a cell), and so do the baselines; a start on land moves to the
    // nearest water cell the drone may enter.
    if windowed(ws, &cfg.drone) {
        let water = water_cells(field, ws);
        for (k, (a, start)) in allowed.iter_mut().zip(&mut starts).enumerate() {
            for i in 0..ws.cells() {
                if let Some(c) = ws.cell_of_index(i) {
                    a.set(c, a.contains(c) && water.contains(c));
                }
            }
            *start = nearest_cell(ws, a, *start).ok_or_else(|| {
                MissionError::Config(format!("drone {k}: no water cell it may enter"))
            })?;
        }
    }
    let n = cfg.robots;
    let mut flight = Flight {
        field,
        ws,
        cfg,
        channel: stream(cfg.seed, 3),
        measured: Vec::new(),
        samples: Vec::new(),
        oracle: Vec::new(),
        points: Vec::new(),
        stats: (0, 0, 0),
    };
    let mut walk = stream(cfg.seed, 4);
    let mut drones: Vec<A> = Vec::with_capacity(n);
    for k in 0..n {
        let mut s = cfg.drone.clone();
        s.id = k as u8;
        s.budget = budget[k];
        s.solver = cfg.planner.solver();
        s.share = team_share(&s.share, &starts, k)?;
        drones.push(make(k, &s, &allowed[k], starts[k])?);
    }
    let mut logs: Vec<RobotLog> = (0..n)
        .map(|k| RobotLog {
            id: k as u8,
            budget: budget[k],
            path: vec![[starts[k].col, starts[k].row]],
            plan_ms: vec![],
            tree_full_steps: 0,
            received: vec![],
            own_estimate: vec![],
        })
        .collect();
    // Each drone's sweep, drawn in id order from its own stream (6).
    let mut sweeps = stream(cfg.seed, 6);
    let mut sweep: Vec<Sweep> = (0..n).map(|_| Sweep::draw(&mut sweeps)).collect();
    let water = |c: Cell| ws.footprint(c).any(|(i, j)| field.value(i, j).is_some());
    let mut round: u16 = 0;
    let mut alive = vec![true; n];
    let lost = |k: usize, round: u16| {
        cfg.dropouts
            .iter()
            .any(|&(d, r)| d as usize == k && round >= r)
    };
    let reboots = |k: usize, round: u16| {
        cfg.reboots
            .iter()
            .filter(|&&(d, r)| d as usize == k && r == round)
            .count()
    };
    // Round 0: the start cells (imaged only with `start_image`).
    for k in 0..n {
        alive[k] = !lost(k, 0);
        if alive[k] {
            for _ in 0..reboots(k, 0) {
                drones[k].reboot().map_err(|e| A::fail(k, e))?;
            }
            if cfg.start_image {
                flight.image_and_broadcast(&mut drones, &mut logs, &alive, round, k)?;
            }
        }
    }
    loop {
        round += 1;
        let mut moved = false;
        for k in 0..n {
            alive[k] = alive[k] && !lost(k, round);
            if !alive[k] {
                continue;
            }
            for _ in 0..reboots(k, round) {
                drones[k].reboot().map_err(|e| A::fail(k, e))?;
            }
            if drones[k].budget_left() == 0 {
                continue;
            }
            let t0 = Instant::now();
            let next = match cfg.planner {
                Planner::Pomcpow | Planner::Greedy => {
                    match drones[k].plan().map_err(|e| A::fail(k, e))? {
                        Some((next, full)) => {
                            if full {
                                logs[k].tree_full_steps += 1;
                            }
                            Some(next)
                        }
                        None => None,
                    }
                }
                Planner::Random => random_neighbour(ws, &allowed[k], drones[k].cell(), &mut walk),
                Planner::Lawnmower => {
                    lawnmower_next(ws, &allowed[k], &water, drones[k].cell(), &mut sweep[k])
                }
            };
            logs[k].plan_ms.push(t0.elapsed().as_secs_f64() * 1e3);
            let Some(next) = next else {
                continue;
            };
            drones[k].move_to(next).map_err(|e| A::fail(k, e))?;
            logs[k].path.push([next.col, next.row]);
            moved = true;
            flight.image_and_broadcast(&mut drones, &mut logs, &alive, round, k)?;
        }
        if !moved {
            break;
        }
    }
    for (k, (d, log)) in drones.iter_mut().zip(logs.iter_mut()).enumerate() {
        log.own_estimate = d.estimate().map_err(|e| A::fail(k, e))?;
    }
    let Flight {
        mut measured,
        samples,
        oracle,
        points,
        stats,
        ..
    } = flight;
    let true_values = true_quantiles(field, &cfg.drone.quantiles);
    let (estimated_values, rmse) =
        pooled_estimate(&mut measured, &cfg.drone.quantiles, &true_values);
    let mut estimates = score(
        &samples,
        &oracle,
        cfg.drone.quantiles.as_slice(),
        &true_values,
        cfg.seed,
    );
    if let Some(s) = team_posterior_of(field, ws, cfg, &points, &true_values) {
        estimates.set(Estimator::Posterior, s);
    }
    Ok(MissionResult {
        true_values,
        estimated_values,
        rmse,
        estimates,
        measurements: measured.len(),
        images: stats.0,
        frames_sent: stats.1,
        frames_delivered: stats.2,
        robots: logs,
        regions,
    })
}

/// The team's posterior estimate, scored against `true_values`: the team's GP (the
/// drones' settings) over every value measured by every drone (`points`, lake metres),
/// drawn with the defaults ([`PosteriorSettings::with_seed`] of the mission seed: `K`
/// draws from the seed's stream `DRAW_STREAM`, the `Bounded` prior, the draws' median)
/// over the objective raster. `None` when nothing was measured, on a lake flown in a
/// window (no one objective raster covers it), or when the estimate fails.
fn team_posterior_of(
    field: &Field,
    lake: &Lake,
    cfg: &MissionConfig,
    points: &[(f64, f64, f64)],
    true_values: &[f64],
) -> Option<Scored> {
    if points.is_empty() || windowed(lake, &cfg.drone) {
        return None;
    }
    let ws = lake_workspace(lake).ok()?;
    let mask = field.mask();
    let (est, _) = crate::posterior_check::team_posterior(
        cfg.drone.gp,
        (ws.raster.width_m, ws.raster.height_m),
        points,
        (&ws.raster, &mask, cfg.drone.objective.stride),
        &cfg.drone.quantiles,
        &PosteriorSettings::with_seed(cfg.seed),
        false,
    )
    .ok()?;
    Some(posterior_scored(est, true_values))
}

/// The team's estimate, the quantiles (numpy linear) of every measured value pooled
/// (`measured` is sorted in place), and its RMSE over the quantiles against
/// `true_values`.
pub fn pooled_estimate(
    measured: &mut [f64],
    q: &QuantileSet,
    true_values: &[f64],
) -> (Vec<f64>, f64) {
    measured.sort_by(f64::total_cmp);
    let estimated: Vec<f64> = q
        .as_slice()
        .iter()
        .map(|&p| quantile_sorted(measured, p).unwrap_or(f64::NAN))
        .collect();
    let rmse = rmse_of(&estimated, true_values);
    (estimated, rmse)
}

/// Root mean squared difference of two quantile vectors (NaN when `estimated` has none).
pub fn rmse_of(estimated: &[f64], true_values: &[f64]) -> f64 {
    if estimated.len() != true_values.len() {
        return f64::NAN;
    }
    (true_values
        .iter()
        .zip(estimated)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / true_values.len().max(1) as f64)
        .sqrt()
}

/// Whether the channel carries a frame sent from `from` to a drone at `to`: never without
/// communication, always with full communication, and stochastically with probability
/// `1 / (1 + exp(eta (distance - r)))` at the cells' centre distance (metres), one draw
/// from `channel` per attempt.
pub fn channel_delivers(
    comm: &Comm,
    ws: &Lake,
    from: Cell,
    to: Cell,
    channel: &mut Xoshiro256PlusPlus,
) -> bool {
    match *comm {
        Comm::None | Comm::Partitioned => false,
        Comm::Full => true,
        Comm::Stochastic { eta, r } => {
            let (sx, sy) = ws.cell_centre_m(from);
            let (rx, ry) = ws.cell_centre_m(to);
            let dist = ((sx - rx).powi(2) + (sy - ry).powi(2)).sqrt();
            let p = 1.0 / (1.0 + (eta * (dist - r)).exp());
            uniform_f64(channel) < p
        }
    }
}

/// What a mission shares across its rounds: the field, the settings, the channel's draws
/// and what has been measured and sent so far.
struct Flight<'a> {
    field: &'a Field,
    ws: &'a Lake,
    cfg: &'a MissionConfig,
    channel: Xoshiro256PlusPlus,
    measured: Vec<f64>,
    /// The measured values with their cell and image (the image's number in the
    /// mission), for the estimators.
    samples: Vec<Sample>,
    /// The noise-free field at each sample's pixel, same order.
    oracle: Vec<f64>,
    /// The measured values at their pixels, `(x m, y m, value)`, same order: the
    /// team's GP absorbs them for the posterior estimate.
    points: Vec<(f64, f64, f64)>,
    /// Images taken, frames sent, frames delivered.
    stats: (usize, usize, usize),
}

impl Flight<'_> {
    /// Drone `k` images its cell, absorbs it, and the channel carries the frame to others.
    // The receivers are indexed: the sender `k` is borrowed from the same slice.
    #[allow(clippy::needless_range_loop)]
    fn image_and_broadcast<A: Agent>(
        &mut self,
        drones: &mut [A],
        logs: &mut [RobotLog],
        alive: &[bool],
        round: u16,
        k: usize,
    ) -> Result<(), MissionError> {
        let Self {
            field,
            ws,
            cfg,
            channel,
            measured,
            samples,
            oracle,
            points,
            stats,
        } = self;
        let (field, ws, cfg) = (*field, *ws, *cfg);
        let cell = drones[k].cell();
        let pixels = lake_image(
            field,
            ws,
            cell,
            cfg.noise_sd,
            cfg.seed,
            k as u8,
            drones[k].step(),
        );
        let (frame, msg) = drones[k].observe(&pixels).map_err(|e| A::fail(k, e))?;
        measured.extend(frame.values().flatten());
        for ((i, j), v) in ws.footprint(cell).zip(frame.values()) {
            if let Some(v) = v {
                samples.push(Sample::new(v, cell.col, cell.row, stats.0 as u32));
                oracle.push(field.value(i, j).unwrap_or(f64::NAN));
                points.push((ws.x_m(i), ws.y_m(j), v));
            }
        }
        stats.0 += 1;
        let blackout = cfg.blackout.is_some_and(|(a, b)| (a..=b).contains(&round));
        for m in 0..drones.len() {
            if m == k || !alive[m] {
                continue;
            }
            let deliver = channel_delivers(&cfg.comm, ws, cell, drones[m].cell(), channel);
            if matches!(cfg.comm, Comm::Full | Comm::Stochastic { .. }) {
                stats.1 += 1;
            }
            if deliver && !blackout {
                if let Some(record) = drones[m].receive(&msg).map_err(|e| A::fail(m, e))? {
                    logs[m].received.push(record);
                }
                stats.2 += 1;
            }
        }
        Ok(())
    }
}

/// The image drone `drone` takes over `cell` at its mission step `step`: the field's
/// values plus N(0, noise_sd^2) noise drawn from the stream of (seed, drone, step), so
/// an image does not depend on what other drones did (the firmware replays it).
pub fn camera_image(
    field: &Field,
    ws: &Workspace,
    cell: Cell,
    noise_sd: f64,
    seed: u64,
    drone: u8,
    step: u16,
) -> Vec<f64> {
    lake_image(
        field,
        &Lake::of_workspace(ws),
        cell,
        noise_sd,
        seed,
        drone,
        step,
    )
}

/// [`camera_image`] on a lake of any size (the field's raster is the lake's pixels).
pub fn lake_image(
    field: &Field,
    lake: &Lake,
    cell: Cell,
    noise_sd: f64,
    seed: u64,
    drone: u8,
    step: u16,
) -> Vec<f64> {
    let mut noise = stream(seed, image_stream(drone, step));
    lake.footprint(cell)
        .map(|(i, j)| match field.value(i, j) {
            Some(v) => v + noise_sd * standard_normal(&mut noise),
            None => f64::NAN,
        })
        .collect()
}

/// The stream purpose of drone `drone`'s image at step `step`.
pub fn image_stream(drone: u8, step: u16) -> u64 {
    (1 << 32) | (u64::from(drone) << 16) | u64::from(step)
}

fn random_neighbour(
    ws: &Lake,
    allowed: &Cells,
    cell: Cell,
    rng: &mut Xoshiro256PlusPlus,
) -> Option<Cell> {
    let options: Vec<Cell> = Move::ALL
        .iter()
        .filter_map(|&m| ws.step(cell, m))
        .filter(|c| allowed.contains(*c))
        .collect();
    if options.is_empty() {
        return None;
    }
    Some(options[uniform_index(rng, options.len())])
}

/// A boustrophedon sweep's state: the axis it sweeps along and its directions along and
/// across it (each +1 or -1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sweep {
    /// Rows along x (else columns along y).
    pub along_x: bool,
    /// Direction along the sweep axis.
    pub along: i8,
    /// Direction across it (where the next row goes).
    pub across: i8,
}

impl Sweep {
    /// Drawn from `rng`: each of the 8 orientations and first directions equally likely,
    /// so that a lawnmower's score is the method's, not the luck of one fixed path.
    pub fn draw(rng: &mut Xoshiro256PlusPlus) -> Self {
        let b = uniform_index(rng, 8);
        let sign = |bit: usize| if b & bit == 0 { 1 } else { -1 };
        Sweep {
            along_x: b & 1 == 0,
            along: sign(2),
            across: sign(4),
        }
    }

    fn mv(along_x: bool, d: i8) -> Move {
        match (along_x, d > 0) {
            (true, true) => Move::PlusX,
            (true, false) => Move::MinusX,
            (false, true) => Move::PlusY,
            (false, false) => Move::MinusY,
        }
    }
}

/// The lawnmower's next cell: on along its row while the next cell is open (in the grid,
/// allowed, and its footprint holds data); at an edge or at land one step across and turn
/// back; at the last row the across direction turns around. Boxed in by land, it takes
/// any allowed neighbour in the order along, across, back, so it never stops while it can
/// move.
fn lawnmower_next(
    ws: &Lake,
    allowed: &Cells,
    water: &impl Fn(Cell) -> bool,
    cell: Cell,
    sweep: &mut Sweep,
) -> Option<Cell> {
    let step = |along_x: bool, d: i8| {
        ws.step(cell, Sweep::mv(along_x, d))
            .filter(|c| allowed.contains(*c))
    };
    let open = |c: Option<Cell>| c.filter(|c| water(*c));
    if let Some(c) = open(step(sweep.along_x, sweep.along)) {
        return Some(c);
    }
    for _ in 0..2 {
        if let Some(c) = open(step(!sweep.along_x, sweep.across)) {
            sweep.along = -sweep.along;
            return Some(c);
        }
        sweep.across = -sweep.across;
    }
    sweep.along = -sweep.along;
    if let Some(c) = open(step(sweep.along_x, sweep.along)) {
        return Some(c);
    }
    [
        step(sweep.along_x, sweep.along),
        step(!sweep.along_x, sweep.across),
        step(!sweep.along_x, -sweep.across),
        step(sweep.along_x, -sweep.along),
    ]
    .into_iter()
    .flatten()
    .next()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(robots: usize) -> MissionConfig {
        let mut drone = DroneSettings::default();
        drone.planner.tree_queries = 10;
        MissionConfig {
            robots,
            budget: 6,
            budget_type: BudgetType::Complete,
            comm: Comm::Full,
            spread: 0.66,
            planner: Planner::Pomcpow,
            seed: 4,
            drone,
            noise_sd: 0.05,
            dropouts: vec![],
            blackout: None,
            reboots: vec![],
            start_image: false,
        }
    }

    #[test]
    fn names_are_the_flags_and_the_files() {
        use clap::ValueEnum;
        let flag = |v: clap::builder::PossibleValue| v.get_name().to_string();
        assert_eq!(CommKind::value_variants(), CommKind::ALL);
        for c in CommKind::value_variants() {
            assert_eq!(flag(c.to_possible_value().unwrap()), c.name());
            assert_eq!(serde_json::to_value(c).unwrap(), c.name());
            assert_eq!(CommKind::from_name(c.name()), Some(*c));
            assert_eq!(c.channel().kind(), *c);
        }
        for m in ObjectiveMode::value_variants() {
            assert_eq!(ObjectiveMode::of(m.form()), *m);
            assert_eq!(ObjectiveMode::from_str(m.name(), false), Ok(*m));
        }
        for m in ImagineMode::value_variants() {
            assert_eq!(flag(m.to_possible_value().unwrap()), m.name());
            assert_eq!(serde_json::to_value(m).unwrap(), m.name());
            assert_eq!(ImagineMode::of(m.imagine()), *m);
        }
        for (p, name) in [
            (Planner::Pomcpow, "pomcpow"),
            (Planner::Random, "random"),
            (Planner::Lawnmower, "lawnmower"),
            (Planner::Greedy, "greedy"),
        ] {
            assert_eq!(flag(p.to_possible_value().unwrap()), name);
            assert_eq!(serde_json::to_value(p).unwrap(), name);
        }
    }

    #[test]
    fn validate_takes_the_edges_and_refuses_one_past() {
        let max = qipp_core::config::MAX_DRONES;
        let ok = |c: &MissionConfig| assert_eq!(c.validate(), Ok(()));
        let bad = |c: &MissionConfig, e: ConfigError| assert_eq!(c.validate(), Err(e));
        ok(&cfg(1));
        ok(&cfg(max));
        bad(&cfg(0), ConfigError::Robots(0));
        bad(&cfg(max + 1), ConfigError::Robots(max + 1));
        let mut c = cfg(2);
        c.budget = 0;
        bad(&c, ConfigError::Budget);
        for (spread, valid) in [(0.0, true), (1.0, true), (1.0001, false), (f64::NAN, false)] {
            let c = MissionConfig { spread, ..cfg(2) };
            if valid {
                ok(&c);
            } else {
                assert!(
                    matches!(c.validate(), Err(ConfigError::Spread(_))),
                    "{spread}"
                );
            }
        }
        let c = MissionConfig {
            dropouts: vec![(1, 3), (2, 4)],
            ..cfg(2)
        };
        bad(
            &c,
            ConfigError::DropoutDrone {
                drone: 2,
                round: 4,
                robots: 2,
            },
        );
        ok(&MissionConfig {
            blackout: Some((3, 3)),
            ..cfg(2)
        });
        bad(
            &MissionConfig {
                blackout: Some((4, 3)),
                ..cfg(2)
            },
            ConfigError::Blackout(4, 3),
        );
    }

    /// Every orientation and first direction is as likely: 8,000 draws put 1,000 +- 15 %
    /// in each of the 8 (a bias of 1.5 times that has p < 1e-6 under the uniform).
    #[test]
    fn a_sweep_orientation_is_drawn_uniformly() {
        let mut rng = stream(9, 6);
        let mut counts = std::collections::HashMap::new();
        for _ in 0..8000 {
            let s = Sweep::draw(&mut rng);
            *counts.entry((s.along_x, s.along, s.across)).or_insert(0) += 1;
        }
        assert_eq!(counts.len(), 8);
        for (k, n) in &counts {
            assert!((850..=1150).contains(n), "{k:?}: {n}");
        }
    }

    /// On open water the sweep runs its row to the edge, steps across and turns back; at
    /// land it turns as at an edge; boxed in by land it still moves.
    #[test]
    fn the_lawnmower_turns_at_the_edge_and_at_land() {
        let ws = Lake::of_workspace(&Workspace::paper());
        let all = Cells::all(&ws);
        let mut sweep = Sweep {
            along_x: true,
            along: 1,
            across: 1,
        };
        let water = |_: Cell| true;
        let mut cell = Cell::new(22, 3);
        let mut path = vec![];
        for _ in 0..5 {
            cell = lawnmower_next(&ws, &all, &water, cell, &mut sweep).unwrap();
            path.push((cell.col, cell.row));
        }
        assert_eq!(path, [(23, 3), (24, 3), (24, 4), (23, 4), (22, 4)]);
        // Land from column 20 on: the sweep along +x turns at column 19.
        let land = |c: Cell| c.col < 20;
        let mut sweep = Sweep {
            along_x: true,
            along: 1,
            across: -1,
        };
        let mut cell = Cell::new(18, 10);
        let mut path = vec![];
        for _ in 0..4 {
            cell = lawnmower_next(&ws, &all, &land, cell, &mut sweep).unwrap();
            path.push((cell.col, cell.row));
        }
        assert_eq!(path, [(19, 10), (19, 9), (18, 9), (17, 9)]);
        // Along y: columns instead of rows; at the bottom edge the across turns.
        let mut sweep = Sweep {
            along_x: false,
            along: -1,
            across: 1,
        };
        let mut cell = Cell::new(5, 1);
        let mut path = vec![];
        for _ in 0..3 {
            cell = lawnmower_next(&ws, &all, &water, cell, &mut sweep).unwrap();
            path.push((cell.col, cell.row));
        }
        assert_eq!(path, [(5, 0), (6, 0), (6, 1)]);
        // An island cell of water in land: it still moves (onto land).
        let island = |c: Cell| c == Cell::new(12, 12);
        let mut cell = Cell::new(12, 12);
        let next = lawnmower_next(&ws, &all, &island, cell, &mut sweep).unwrap();
        assert_eq!(next.manhattan(cell), 1);
        cell = next;
        assert!(lawnmower_next(&ws, &all, &island, cell, &mut sweep).is_some());
    }

    /// The greedy planner flies the budget, the same path for the same seed, another than
    /// POMCPOW's, and the exact reference plans greedy too.
    #[test]
    fn the_greedy_planner_flies_deterministically() {
        let ws = Workspace::paper();
        let field = crate::dataset::builtin("st-clair", ws.raster.nx, ws.raster.ny).unwrap();
        let greedy = MissionConfig {
            planner: Planner::Greedy,
            ..cfg(1)
        };
        let a = run_mission(&field, &ws, &greedy).unwrap();
        let b = run_mission(&field, &ws, &greedy).unwrap();
        assert_eq!(a.robots[0].path, b.robots[0].path);
        assert_eq!(a.rmse.to_bits(), b.rmse.to_bits());
        assert_eq!(a.robots[0].path.len(), 1 + greedy.budget as usize);
        let pomcpow = run_mission(&field, &ws, &cfg(1)).unwrap();
        assert_ne!(a.robots[0].path, pomcpow.robots[0].path);
        let exact = crate::reference::mission::run_reference_mission(&field, &ws, &greedy);
        assert_eq!(exact.unwrap().robots[0].path.len(), a.robots[0].path.len());
    }

    #[test]
    fn a_lost_drone_stops_but_its_measurements_count() {
        let ws = Workspace::paper();
        let field = crate::dataset::load("synthetic-A", &Default::default(), 125, 125).unwrap();
        let full = run_mission(&field, &ws, &cfg(3)).unwrap();
        let mut c = cfg(3);
        c.dropouts = vec![(1, 2)];
        let lost = run_mission(&field, &ws, &c).unwrap();
        // Drone 1 moved and imaged in round 1 (no start image: the paper's rule), then
        // was lost at round 2.
        assert_eq!(lost.robots[1].path.len(), 2);
        assert_eq!(lost.robots[0].path.len(), 7);
        assert_eq!(lost.images, full.images - 5);
        assert!(lost.rmse.is_finite());
        // Full communication: the others received its one image.
        assert_eq!(
            lost.robots[0]
                .received
                .iter()
                .filter(|(_, f)| f[2] == 1)
                .count(),
            1
        );
    }

    #[test]
    fn a_blackout_stops_every_frame_in_its_rounds() {
        let ws = Workspace::paper();
        let field = crate::dataset::load("synthetic-A", &Default::default(), 125, 125).unwrap();
        let mut c = cfg(2);
        c.blackout = Some((0, 6));
        let dark = run_mission(&field, &ws, &c).unwrap();
        assert_eq!(dark.frames_delivered, 0);
        c.blackout = Some((2, 3));
        let part = run_mission(&field, &ws, &c).unwrap();
        // 2 drones x 6 images (one a move, none at the start), each to 1 receiver, less
        // rounds 2 and 3.
        assert_eq!(part.frames_delivered, 12 - 4);
    }
}

#[cfg(test)]
mod reboot_tests {
    use super::*;
    use crate::dataset::builtin;

    /// A team of 4 on Lake St. Clair with `comm`, budget 6, 10 queries.
    fn cfg(comm: Comm, reboots: Vec<(u8, u16)>) -> MissionConfig {
        let drone = DroneSettings {
            planner: qipp_core::pomcpow::PomcpowSettings {
                tree_queries: 10,
                ..qipp_core::pomcpow::PomcpowSettings::DEFAULT
            },
            ..DroneSettings::default()
        };
        MissionConfig {
            robots: 4,
            budget: 6,
            budget_type: BudgetType::Complete,
            comm,
            spread: 0.66,
            planner: Planner::Pomcpow,
            seed: 11,
            drone,
            noise_sd: 0.05,
            dropouts: vec![(3, 4)],
            blackout: None,
            reboots,
            start_image: false,
        }
    }

    /// On a lake larger than the planning window (320 m x 240 m, 100 x 100 cells) the
    /// team flies in windows, every drone and baseline on water cells only, and a
    /// drone that reboots mid-mission flies the mission it would have flown, bit for bit.
    #[test]
    fn a_lake_past_the_window_flies_on_water_and_survives_a_reboot() {
        let lake = Lake::new(320.0, 240.0, 100, 100, 5, 5).unwrap();
        let (nx, ny) = lake.pixels();
        let field = crate::dataset::load("st-clair", &Default::default(), nx, ny).unwrap();
        let water = water_cells(&field, &lake);
        let mut c = cfg(Comm::Full, vec![]);
        c.budget = 16;
        c.dropouts.clear();
        assert!(windowed(&lake, &c.drone));
        let strip = |r: &MissionResult| {
            let mut r = r.clone();
            r.robots.iter_mut().for_each(|l| l.plan_ms.clear());
            serde_json::to_string(&r.run_json(serde_json::json!({}))).unwrap()
        };
        let plain = run_lake_mission_with::<Host>(&field, &lake, &c).unwrap();
        for log in &plain.robots {
            assert!(log
                .path
                .iter()
                .all(|&[col, row]| water.contains(Cell::new(col, row))));
        }
        c.reboots = vec![(1, 5), (2, 9)];
        let rebooted = run_lake_mission_with::<Host>(&field, &lake, &c).unwrap();
        assert_eq!(strip(&rebooted), strip(&plain));
        for planner in [Planner::Random, Planner::Lawnmower] {
            c.planner = planner;
            c.reboots.clear();
            let r = run_lake_mission_with::<Host>(&field, &lake, &c).unwrap();
            for log in &r.robots {
                assert_eq!(log.path.len(), 17, "{planner:?}");
                assert!(log
                    .path
                    .iter()
                    .all(|&[col, row]| water.contains(Cell::new(col, row))));
            }
        }
    }

    /// Reboots in the first round, mid-mission, twice in one round, after the drone's
    /// budget is spent and of a drone that is lost: in every communication mode the
    /// mission (paths, frames, estimates, RMSE) is the one without them, bit for bit.
    #[test]
    fn a_rebooted_drone_flies_the_mission_it_would_have_flown() {
        let ws = Workspace::paper();
        let field = builtin("st-clair", ws.raster.nx, ws.raster.ny).unwrap();
        let stochastic = Comm::Stochastic { eta: 0.1, r: 30.0 };
        let reboots = vec![(0, 0), (1, 1), (1, 3), (2, 3), (2, 3), (0, 6), (3, 5)];
        for comm in [Comm::None, stochastic, Comm::Full, Comm::Partitioned] {
            let plain = run_mission(&field, &ws, &cfg(comm, vec![])).unwrap();
            let rebooted = run_mission(&field, &ws, &cfg(comm, reboots.clone())).unwrap();
            let json = |r: &MissionResult| {
                serde_json::to_string(&r.run_json(serde_json::json!({}))).unwrap()
            };
            // Plan times differ from run to run; everything else must not.
            let strip = |r: &MissionResult| {
                let mut r = r.clone();
                r.robots.iter_mut().for_each(|l| l.plan_ms.clear());
                json(&r)
            };
            assert_eq!(strip(&rebooted), strip(&plain), "{comm:?}");
            assert!(
                plain.robots.iter().any(|l| !l.received.is_empty())
                    || matches!(comm, Comm::None | Comm::Partitioned)
            );
            // The frames received are those of the run without reboots but for the
            // sender's boot epoch, which counts its reboots so far.
            let mut newer = 0;
            for (p, r) in plain.robots.iter().zip(&rebooted.robots) {
                assert_eq!(p.received.len(), r.received.len(), "{comm:?}");
                for ((_, pb), (_, rb)) in p.received.iter().zip(&r.received) {
                    let pf = qipp_core::wire::ObservationFrame::decode(pb).unwrap();
                    let rf = qipp_core::wire::ObservationFrame::decode(rb).unwrap();
                    assert_eq!(pf.boot, 0);
                    let of_sender = reboots.iter().filter(|(d, _)| *d == rf.sender).count();
                    assert!(rf.boot as usize <= of_sender, "{comm:?}: {rf:?}");
                    newer += (rf.boot > 0) as usize;
                    assert_eq!(rf.with_boot(0), pf, "{comm:?}");
                }
            }
            assert!(newer > 0 || matches!(comm, Comm::None | Comm::Partitioned));
        }
    }

    #[test]
    fn a_reboot_of_a_drone_outside_the_team_is_refused() {
        assert_eq!(
            cfg(Comm::None, vec![(4, 2)]).validate(),
            Err(ConfigError::RebootDrone {
                drone: 4,
                round: 2,
                robots: 4
            })
        );
    }
}
