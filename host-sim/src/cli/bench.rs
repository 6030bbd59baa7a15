//! `qipp bench`: the flags of the planning-step bench, its table or JSON on stdout.

use super::{CliError, CliResult, DatasetArgs, LakeArgs, PlannerArgs};
use crate::bench::{self, BenchConfig, BenchError};
use crate::quantile_set::parse_quantiles;
use std::io::Write;

/// `qipp bench` flags.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Planning steps timed per seed.
    #[arg(long, default_value_t = 30)]
    pub steps: usize,
    /// First mission seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Missions (seeds seed, seed+1, ...).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Built-in dataset name (see `qipp datasets`) or a .npy/.tif/.png file.
    #[arg(long, default_value = "st-clair")]
    pub dataset: String,
    #[command(flatten)]
    pub data: DatasetArgs,
    /// Real images the drone takes (random walk) before the first timed step (with
    /// --belief: the flight's images).
    #[arg(long, default_value_t = 20)]
    pub images: usize,
    /// Image absorptions timed per step (on a copy of the belief).
    #[arg(long, default_value_t = 50)]
    pub reps: usize,
    /// quartiles | extrema | comma-separated probabilities.
    #[arg(long, default_value = "quartiles")]
    pub quantiles: String,
    #[command(flatten)]
    pub planner: PlannerArgs,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Time the belief instead of a planning step: the windowed GP of a lake of
    /// --workspace, per image, window move and prediction, beside the sparse GP.
    #[arg(long)]
    pub belief: bool,
    /// The lake: the dataset is loaded on its raster; one larger than the window is
    /// flown in the drone's planning window (`Drone::reset_lake`). With --belief, only
    /// --workspace counts.
    #[command(flatten)]
    pub lake: LakeArgs,
}

/// The bench's error as the user reads it (its counts named by their flags).
impl From<BenchError> for CliError {
    fn from(e: BenchError) -> Self {
        CliError(match e {
            BenchError::ZeroCount => "bench: --steps, --seeds and --reps must be >= 1".into(),
            BenchError::TooManySteps => "bench: --images + --steps too large".into(),
            e => e.to_string(),
        })
    }
}

/// Runs the bench and prints its table (or JSON).
pub(super) fn bench_cmd(a: &BenchArgs) -> CliResult {
    let lake = a.lake.lake()?;
    if a.belief {
        let size = (lake.width_m, lake.height_m);
        let b = bench::belief::run(size, a.images, a.reps).map_err(CliError)?;
        let text = if a.json {
            let mut t = serde_json::to_string_pretty(&b).map_err(|e| CliError(e.to_string()))?;
            t.push('\n');
            t
        } else {
            b.table()
        };
        return print(&text);
    }
    let cfg = BenchConfig {
        steps: a.steps,
        seed: a.seed,
        seeds: a.seeds,
        dataset: a.dataset.clone(),
        load: a.data.options()?,
        images: a.images,
        reps: a.reps,
        drone: {
            let mut d = a.planner.drone(parse_quantiles(&a.quantiles)?)?;
            d.window = a.lake.window(d.window)?;
            d
        },
        noise_sd: a.planner.sensor_noise,
        lake,
    };
    let summary = bench::run(&cfg)?;
    let text = if a.json {
        let mut t = serde_json::to_string_pretty(&summary).map_err(|e| CliError(e.to_string()))?;
        t.push('\n');
        t
    } else {
        summary.table()
    };
    print(&text)
}

/// Writes `text` to stdout.
fn print(text: &str) -> CliResult {
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        // A closed pipe (`qipp bench | head`) is not an error of the bench.
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(CliError(format!("bench: stdout: {e}")))
        }
        _ => Ok(()),
    }
}
