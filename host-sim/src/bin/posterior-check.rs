//! Measures the posterior estimate's priors on flown missions (`qipp_sim::posterior_check`):
//! for each field, quantile set, team size, planner and seed, one mission of the paper's
//! settings (budget 15 each, stochastic communication), the team's GP over every value
//! measured, 200 draws under each prior; prints, per prior and centre, the RMSE against
//! the true quantiles beside the pooled estimate's, the share of missions below pooled,
//! the 90 % intervals' coverage and median width, overall and per planner and per cell.
//!
//! ```sh
//! cargo run --release -p qipp-sim --bin posterior-check -- \
//!     --fields st-clair,synthetic-A --seeds 10 --teams 1,4 --planners pomcpow,lawnmower --jobs 2
//! ```

use qipp_core::drone::DroneSettings;
use qipp_core::estimate::posterior::{Center, PosteriorSettings, Prior};
use qipp_core::geometry::{Lake, Workspace};
use qipp_core::quantile::QuantileSet;
use qipp_sim::dataset::{load, LoadOptions};
use qipp_sim::mission::{run_mission, true_quantiles, Comm, MissionConfig, Planner};
use qipp_sim::posterior_check::{measured_points, score, team_posterior};
use qipp_sim::team::BudgetType;
use std::collections::BTreeMap;

/// Name, prior, centre, and whether the GP is over the values' normal scores.
const VARIANTS: [(&str, Prior, Center, bool); 5] = [
    ("as-built median", Prior::AsBuilt, Center::Median, false),
    ("gls median", Prior::Gls, Center::Median, false),
    ("bounded median", Prior::Bounded, Center::Median, false),
    ("bounded mean", Prior::Bounded, Center::Mean, false),
    ("normal scores median", Prior::AsBuilt, Center::Median, true),
];

struct Row {
    cell: String,
    planner: String,
    pooled: f64,
    /// Per variant: RMSE, covered flags, widths.
    scores: Vec<(f64, Vec<bool>, Vec<f64>)>,
}

fn arg(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|k| args.get(k + 1))
        .cloned()
        .unwrap_or_else(|| default.to_string())
}

fn planner(name: &str) -> Result<Planner, String> {
    match name {
        "pomcpow" => Ok(Planner::Pomcpow),
        "lawnmower" => Ok(Planner::Lawnmower),
        "random" => Ok(Planner::Random),
        "greedy" => Ok(Planner::Greedy),
        other => Err(format!(
            "unknown planner {other} (pomcpow, lawnmower, random, greedy)"
        )),
    }
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let fields: Vec<String> = arg(&args, "--fields", "st-clair,synthetic-A")
        .split(',')
        .map(str::to_string)
        .collect();
    let seeds: u64 = arg(&args, "--seeds", "10")
        .parse()
        .map_err(|_| "--seeds takes a count".to_string())?;
    let teams: Vec<usize> = arg(&args, "--teams", "1,4")
        .split(',')
        .map(|t| {
            t.parse()
                .map_err(|_| format!("--teams: {t} is not a count"))
        })
        .collect::<Result<_, _>>()?;
    let planners: Vec<(String, Planner)> = arg(&args, "--planners", "pomcpow,lawnmower")
        .split(',')
        .map(|p| planner(p).map(|k| (p.to_string(), k)))
        .collect::<Result<_, _>>()?;
    let jobs: usize = arg(&args, "--jobs", "1").parse().unwrap_or(1).max(1);
    let ws = Workspace::paper();
    let lake = Lake::of_workspace(&ws);
    let mut tasks = Vec::new();
    for f in &fields {
        let field = load(f, &LoadOptions::default(), ws.raster.nx, ws.raster.ny)
            .map_err(|e| format!("{f}: {e}"))?;
        let field = std::sync::Arc::new(field);
        for (set_name, set) in [
            ("quartiles", QuantileSet::quartiles()),
            ("extrema", QuantileSet::extrema()),
        ] {
            for &team in &teams {
                for (pname, p) in &planners {
                    for seed in 1..=seeds {
                        tasks.push((
                            field.clone(),
                            format!("{f} {set_name} team {team}"),
                            pname.clone(),
                            *p,
                            set.clone(),
                            team,
                            seed,
                        ));
                    }
                }
            }
        }
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let rows: Vec<Result<Row, String>> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some((field, cell, pname, p, set, team, seed)) = tasks.get(k) else {
                            break;
                        };
                        let cfg = MissionConfig {
                            robots: *team,
                            budget: 15,
                            budget_type: BudgetType::Complete,
                            comm: Comm::Stochastic { eta: 0.5, r: 10.0 },
                            spread: 0.5,
                            planner: *p,
                            seed: *seed,
                            drone: DroneSettings {
                                quantiles: set.clone(),
                                ..DroneSettings::default()
                            },
                            noise_sd: 0.05,
                            dropouts: vec![],
                            blackout: None,
                            reboots: vec![],
                            start_image: false,
                        };
                        let row = (|| -> Result<Row, String> {
                            let result =
                                run_mission(field, &ws, &cfg).map_err(|e| e.to_string())?;
                            let points = measured_points(field, &lake, &result, 0.05, *seed, false);
                            let truth = true_quantiles(field, set);
                            let mask = field.mask();
                            let mut scores = Vec::new();
                            for (_, prior, center, normal) in VARIANTS {
                                let settings = PosteriorSettings {
                                    prior,
                                    center,
                                    ..PosteriorSettings::with_seed(*seed)
                                };
                                let (est, fit) = team_posterior(
                                    cfg.drone.gp,
                                    (ws.raster.width_m, ws.raster.height_m),
                                    &points,
                                    (&ws.raster, &mask, cfg.drone.objective.stride),
                                    set,
                                    &settings,
                                    normal,
                                )?;
                                if std::env::var("QIPP_POSTERIOR_VERBOSE").is_ok() {
                                    eprintln!(
                                        "{cell} {pname} seed {seed} {prior:?}: prior {fit:?}, truth {truth:?}, pooled {:?}, posterior {:?}",
                                        result.estimated_values,
                                        est.iter().map(|e| (e.lower, e.value, e.upper)).collect::<Vec<_>>()
                                    );
                                }
                                scores.push(score(&est, &truth));
                            }
                            Ok(Row {
                                cell: cell.clone(),
                                planner: pname.clone(),
                                pooled: result.rmse,
                                scores,
                            })
                        })();
                        done.push((k, row));
                    }
                    done
                })
            })
            .collect();
        let mut all: Vec<(usize, Result<Row, String>)> = workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_default())
            .collect();
        all.sort_by_key(|(k, _)| *k);
        all.into_iter().map(|(_, r)| r).collect()
    });
    let rows: Vec<Row> = rows.into_iter().collect::<Result<_, _>>()?;
    println!("{} missions\n", rows.len());
    println!("| estimate | mean RMSE | pooled's | below pooled | coverage | median width |");
    println!("| --- | --- | --- | --- | --- | --- |");
    let pooled = rows.iter().map(|r| r.pooled).sum::<f64>() / rows.len() as f64;
    for (v, (name, _, _, _)) in VARIANTS.iter().enumerate() {
        print_row(name, &rows.iter().collect::<Vec<_>>(), v, pooled);
    }
    for (title, key) in [("planner", 0), ("cell", 1)] {
        println!("\n| {title} | estimate | mean RMSE | pooled's | below pooled | coverage | median width |");
        println!("| --- | --- | --- | --- | --- | --- | --- |");
        let mut groups: BTreeMap<String, Vec<&Row>> = BTreeMap::new();
        for r in &rows {
            let g = if key == 0 { &r.planner } else { &r.cell };
            groups.entry(g.clone()).or_default().push(r);
        }
        for (g, rs) in &groups {
            let pooled = rs.iter().map(|r| r.pooled).sum::<f64>() / rs.len() as f64;
            for (v, (name, _, _, _)) in VARIANTS.iter().enumerate() {
                if key == 1 && v != 2 && v != 4 {
                    continue;
                }
                print!("| {g} ");
                print_row(name, rs, v, pooled);
            }
        }
    }
    Ok(())
}

fn print_row(name: &str, rows: &[&Row], v: usize, pooled: f64) {
    let n = rows.len() as f64;
    let rmse = rows.iter().map(|r| r.scores[v].0).sum::<f64>() / n;
    let below = rows.iter().filter(|r| r.scores[v].0 < r.pooled).count() as f64 / n;
    let flags: Vec<bool> = rows.iter().flat_map(|r| r.scores[v].1.clone()).collect();
    let coverage = flags.iter().filter(|c| **c).count() as f64 / flags.len().max(1) as f64;
    let mut widths: Vec<f64> = rows.iter().flat_map(|r| r.scores[v].2.clone()).collect();
    widths.sort_by(f64::total_cmp);
    let width = widths.get(widths.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "| {name} | {rmse:.4} | {pooled:.4} | {:.0} % | {:.0} % | {width:.4} |",
        100.0 * below,
        100.0 * coverage
    );
}
