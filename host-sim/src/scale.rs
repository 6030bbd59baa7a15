//! `qipp scale`: how the method scales with the lake. For each lake size and team size,
//! the team flies every dataset (fitted to that lake's raster) and seed with the default
//! planner (POMCPOW), a random walk and the lawnmower; the table gives the drone's RAM,
//! the planning step's median, the RMSE of each planner and one-sided Wilcoxon tests of
//! POMCPOW against each baseline, and the windowed GP's error against the exact GP on
//! the lone drone's flight where the exact GP fits.
//!
//! Budgets grow with the area: the team's total budget is the paper's 15 steps per
//! 80 m x 60 m, shared between the drones (`BudgetType::Shared`), so that the team
//! images the same 2.4 % of the lake's pixels at every size (15 images of 25 pixels of
//! the paper's 15,625).

use crate::dataset::{self, Field, LoadOptions};
use crate::mission::{lake_image, run_lake_mission_with, MissionConfig, MissionError, Planner};
use crate::reference::exact_gp::{ExactGp, ExactGpSettings};
use crate::stats::{lower_error_test, median};
use crate::team::BudgetType;
use qipp_core::capacity::{Host, PaperLake};
use qipp_core::drone::{Drone, PlanTree};
use qipp_core::geometry::{Cell, Lake};
use qipp_core::gp::{WindowSettings, WindowedGp};

/// The paper's lake, square metres: the unit the budget grows by.
pub const PAPER_AREA_M2: f64 = 80.0 * 60.0;

/// The paper's budget per paper-sized area, steps.
pub const PAPER_BUDGET: f64 = 15.0;

/// The planners compared: the default first.
pub const PLANNERS: [Planner; 3] = [Planner::Pomcpow, Planner::Random, Planner::Lawnmower];

/// What to run.
#[derive(Debug, Clone)]
pub struct ScaleConfig {
    /// The lakes (grid and raster as `qipp run --workspace` makes them).
    pub lakes: Vec<Lake>,
    /// Team sizes.
    pub robots: Vec<usize>,
    /// Datasets (built-in names or files).
    pub datasets: Vec<String>,
    /// How they load.
    pub load: LoadOptions,
    /// Seeds `0..seeds`.
    pub seeds: u64,
    /// Every mission's other settings (robots, budget, planner and seed are set here).
    pub mission: MissionConfig,
    /// Most measured points the exact GP is fitted to (its memory is `8 n^2` bytes).
    pub exact_points: usize,
    /// Worker threads.
    pub jobs: usize,
}

/// One row of the table: a lake and a team.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ScaleRow {
    /// Lake width and height, metres.
    pub workspace_m: (f64, f64),
    /// Grid cells.
    pub grid: (usize, usize),
    /// Team size.
    pub robots: usize,
    /// The team's total budget, steps.
    pub budget: u16,
    /// Missions per planner (datasets x seeds).
    pub missions: usize,
    /// Median RMSE of POMCPOW, random, lawnmower.
    pub rmse: [f64; 3],
    /// One-sided Wilcoxon p that POMCPOW's errors are lower than random's, lawnmower's.
    pub p: [f64; 2],
    /// Median wall time of a POMCPOW planning step on this machine, ms.
    pub plan_ms: f64,
    /// The windowed GP's largest |mean difference| from the exact GP near the lone
    /// drone's last cell and along its flight (first dataset, seed 0), and the points
    /// fitted; `None` when the flight measured more than `exact_points`.
    pub gp_error: Option<(f64, f64, usize)>,
}

/// The team's total budget on `lake`: [`PAPER_BUDGET`] per [`PAPER_AREA_M2`].
pub fn budget_for(lake: &Lake) -> u16 {
    let b = (PAPER_BUDGET * lake.width_m * lake.height_m / PAPER_AREA_M2).round();
    b.clamp(1.0, f64::from(u16::MAX)) as u16
}

/// Runs the table.
pub fn run(cfg: &ScaleConfig) -> Result<Vec<ScaleRow>, String> {
    let mut fields: Vec<Vec<Field>> = Vec::new();
    for lake in &cfg.lakes {
        let (nx, ny) = lake.pixels();
        let mut per = Vec::new();
        for d in &cfg.datasets {
            per.push(dataset::load(d, &cfg.load, nx, ny).map_err(|e| e.to_string())?);
        }
        fields.push(per);
    }
    // Every mission, in a fixed order: lake, team, dataset, seed, planner.
    let mut work = Vec::new();
    for (l, _) in cfg.lakes.iter().enumerate() {
        for &n in &cfg.robots {
            for d in 0..cfg.datasets.len() {
                for seed in 0..cfg.seeds {
                    for (p, _) in PLANNERS.iter().enumerate() {
                        work.push((l, n, d, seed, p));
                    }
                }
            }
        }
    }
    let fly = |&(l, n, d, seed, p): &(usize, usize, usize, u64, usize)| {
        let lake = &cfg.lakes[l];
        let mut c = cfg.mission.clone();
        c.robots = n;
        c.budget = budget_for(lake);
        c.budget_type = BudgetType::Shared;
        c.planner = PLANNERS[p];
        c.seed = seed;
        run_lake_mission_with::<Host>(&fields[l][d], lake, &c)
            .map_err(|e: MissionError| format!("{}: {e}", cfg.datasets[d]))
    };
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.jobs.max(1))
        .build()
        .map_err(|e| e.to_string())?;
    let results = pool.install(|| work.par_iter().map(fly).collect::<Vec<_>>());
    let mut results = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    let mut rows = Vec::new();
    let per_row = cfg.datasets.len() * cfg.seeds as usize * PLANNERS.len();
    for (l, lake) in cfg.lakes.iter().enumerate() {
        for &n in &cfg.robots {
            let chunk: Vec<_> = results.drain(..per_row).collect();
            let of = |p: usize| -> Vec<f64> {
                chunk
                    .iter()
                    .skip(p)
                    .step_by(PLANNERS.len())
                    .map(|r| r.rmse)
                    .collect()
            };
            let (pomcpow, random, lawnmower) = (of(0), of(1), of(2));
            let p = |base: &[f64]| lower_error_test(base, &pomcpow).map_or(f64::NAN, |w| w.p_value);
            let plan_ms: Vec<f64> = chunk
                .iter()
                .step_by(PLANNERS.len())
                .flat_map(|r| r.robots.iter().flat_map(|log| log.plan_ms.iter().copied()))
                .collect();
            let gp_error = if n == 1 {
                let path: Vec<Cell> = chunk[0].robots[0]
                    .path
                    .iter()
                    .map(|&[c, r]| Cell::new(c, r))
                    .collect();
                windowed_error(&fields[l][0], lake, &cfg.mission, &path, cfg.exact_points)?
            } else {
                None
            };
            rows.push(ScaleRow {
                workspace_m: (lake.width_m, lake.height_m),
                grid: (lake.cols, lake.rows),
                robots: n,
                budget: budget_for(lake),
                missions: pomcpow.len(),
                rmse: [
                    median(&pomcpow).unwrap_or(f64::NAN),
                    median(&random).unwrap_or(f64::NAN),
                    median(&lawnmower).unwrap_or(f64::NAN),
                ],
                p: [p(&random), p(&lawnmower)],
                plan_ms: median(&plan_ms).unwrap_or(f64::NAN),
                gp_error,
            });
        }
    }
    Ok(rows)
}

/// The lone drone's flight replayed into a windowed GP (the drone's default window,
/// following it) and the exact GP: the largest |mean difference| near the last cell
/// (the cells a depth-4 search reaches) and at every cell of the flight (the window
/// placed on each), and the points fitted; `None` past `max_points`. Seed 0, drone 0:
/// the images are the mission's (`lake_image` of its seed, drone and step).
fn windowed_error(
    field: &Field,
    lake: &Lake,
    mission: &MissionConfig,
    path: &[Cell],
    max_points: usize,
) -> Result<Option<(f64, f64, usize)>, String> {
    let images: Vec<Vec<(f64, f64, f64)>> = path
        .iter()
        .enumerate()
        .skip(usize::from(!mission.start_image))
        .map(|(step, &c)| {
            let px = lake_image(field, lake, c, mission.noise_sd, 0, 0, step as u16);
            lake.image_points(c, px.into_iter()).collect()
        })
        .collect();
    let points: usize = images.iter().flatten().filter(|p| !p.2.is_nan()).count();
    if points > max_points || points == 0 {
        return Ok(None);
    }
    let gp_words = crate::core_words::gp;
    let gs = mission.drone.gp;
    let mut w: Box<WindowedGp<Host>> = Box::new(WindowedGp::EMPTY);
    w.reset(gs, WindowSettings::default(), (lake.width_m, lake.height_m))
        .map_err(|e| format!("windowed GP: {}", gp_words(e)))?;
    let mut exact = ExactGp::new(ExactGpSettings::from(&gs)).map_err(|e| format!("{e:?}"))?;
    for (img, &c) in images
        .iter()
        .zip(path.iter().skip(usize::from(!mission.start_image)))
    {
        let (x, y) = lake.cell_centre_m(c);
        w.follow(x, y).map_err(gp_words)?;
        w.absorb_image(img.iter().copied()).map_err(gp_words)?;
        exact.add_many(img.iter().copied().filter(|p| !p.2.is_nan()));
    }
    let last = lake.cell_centre_m(*path.last().unwrap_or(&Cell::new(0, 0)));
    let cell = lake.cell_m();
    let near: Vec<(f64, f64)> = (-4i32..=4)
        .flat_map(|i| (-4i32..=4).map(move |j| (i, j)))
        .filter(|(i, j)| i.abs() + j.abs() <= 4)
        .map(|(i, j)| {
            (
                last.0 + f64::from(i) * cell.0,
                last.1 + f64::from(j) * cell.1,
            )
        })
        .filter(|&(x, y)| x > 0.0 && y > 0.0 && x < lake.width_m && y < lake.height_m)
        .collect();
    let worst = |exact: &mut ExactGp, probes: &[(f64, f64)], w: &WindowedGp<Host>| {
        let ex = exact.predict_many(probes).map_err(|e| format!("{e:?}"))?;
        Ok::<f64, String>(
            probes
                .iter()
                .zip(&ex)
                .map(|(&(x, y), &(m, _))| (w.mean_at(x, y) - m).abs())
                .fold(0.0, f64::max),
        )
    };
    let near_err = worst(&mut exact, &near, &w)?;
    let mut along_err: f64 = 0.0;
    let (ww, wh) = (w.window_m().2, w.window_m().3);
    for &c in path {
        let (x, y) = lake.cell_centre_m(c);
        w.place((x - ww / 2.0, y - wh / 2.0)).map_err(gp_words)?;
        along_err = along_err.max(worst(&mut exact, &[(x, y)], &w)?);
    }
    Ok(Some((near_err, along_err, points)))
}

/// The drone's RAM, bytes: the host's `Drone<Host>` and the firmware's
/// `Drone<PaperLake>` with its tree (this machine's word size; the Cortex-M's is a few
/// hundred bytes less). The same at every lake: the profile fixes it.
pub fn drone_ram() -> (usize, usize) {
    (
        std::mem::size_of::<Drone<Host>>(),
        std::mem::size_of::<Drone<PaperLake>>() + std::mem::size_of::<PlanTree<PaperLake>>(),
    )
}

/// The table as markdown.
pub fn markdown(rows: &[ScaleRow], datasets: &[String], seeds: u64) -> String {
    let (host, fw) = drone_ram();
    let mut t = format!(
        "Datasets {}; seeds 0 to {}; a team's total budget 15 steps per 80 m x 60 m, shared. \
         Drone RAM at every size: `Drone<Host>` {host} B, `Drone<PaperLake>` + tree {fw} B.\n\n",
        datasets.join(", "),
        seeds.saturating_sub(1)
    );
    t.push_str(
        "| workspace (m) | grid | robots | budget | missions | RMSE POMCPOW | RMSE random | \
         RMSE lawnmower | p (< random) | p (< lawnmower) | plan step median (host, ms) | \
         windowed GP vs exact: near / along (points) |\n",
    );
    t.push_str("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
    for r in rows {
        let gp = match r.gp_error {
            Some((near, along, n)) => format!("{near:.4} / {along:.4} ({n})"),
            None if r.robots == 1 => "exact does not fit".into(),
            None => "-".into(),
        };
        t.push_str(&format!(
            "| {} x {} | {} x {} | {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} | {:.2} | {} |\n",
            r.workspace_m.0,
            r.workspace_m.1,
            r.grid.0,
            r.grid.1,
            r.robots,
            r.budget,
            r.missions,
            r.rmse[0],
            r.rmse[1],
            r.rmse[2],
            r.p[0],
            r.p[1],
            r.plan_ms,
            gp
        ));
    }
    t
}
