//! The bounded core against the exact reference configuration (exact GP, full imagined
//! images, a search tree that never fills; `qipp_sim::reference`).
//!
//! Both configurations search with the core's POMCPOW (the reference in an arena its
//! settings never fill), so what differs is the model, not the search.
//! * `small_comparison_agrees_loosely_on_*` (CI): 3 seeds, budget 5, one drone, on the
//!   shipped `st-clair` field and, when it is beside the checkout, the first Baltic day.
//! * `full_comparison` (ignored; `cargo test --release -p qipp-tests --test
//!   core_vs_reference -- --ignored --nocapture`): 20 seeds per field on the four Baltic
//!   days, quartiles and extrema, budget 15, one drone, the paper's planner settings;
//!   prints the figures and asserts that the bounded core is not significantly worse
//!   (one-sided Wilcoxon p > 0.05) over all pairs and, Holm-adjusted, on every field
//!   and quantile set ([`verdict`]). `QIPP_COMPARE_SEEDS`
//!   and `QIPP_COMPARE_JOBS` override the seed count and the threads,
//!   `QIPP_COMPARE_FIRST_SEED`, `QIPP_COMPARE_DAYS` (`14,16`) and
//!   `QIPP_COMPARE_QUANTILES` (`quartiles` | `extrema`) narrow it, and
//!   `QIPP_COMPARE_REFERENCE_BASELINE` (set) also flies the reference with other
//!   planner seeds.

use qipp_core::drone::DroneSettings;
use qipp_core::quantile::QuantileSet;
use qipp_sim::dataset::LoadOptions;
use qipp_sim::mission::Comm;
use qipp_sim::reference::compare::{
    markdown, run_pairs, summarise, verdict, verdict_markdown, CompareSpec,
};
use std::path::PathBuf;

/// The four Baltic days, relative to the repository root: our data beside the
/// checkout, not in the repository (a lone clone skips what needs them).
const BALTIC_FIELDS: [&str; 4] = [
    "../shared/data/baltic-chl/chl-2021-04-14.npy",
    "../shared/data/baltic-chl/chl-2021-04-15.npy",
    "../shared/data/baltic-chl/chl-2021-04-16.npy",
    "../shared/data/baltic-chl/chl-2021-04-17.npy",
];

/// The Baltic days present beside the checkout.
fn baltic() -> Vec<String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    BALTIC_FIELDS
        .iter()
        .map(|f| root.join(f))
        .filter(|p| p.exists())
        .map(|p| p.to_string_lossy().into_owned())
        .collect()
}

fn spec(
    datasets: Vec<String>,
    seeds: u64,
    budget: u16,
    quantile_sets: Vec<QuantileSet>,
) -> CompareSpec {
    CompareSpec {
        datasets,
        load: LoadOptions::default(),
        seeds: (0..seeds).collect(),
        quantile_sets,
        robots: 1,
        budget,
        spread: 0.66,
        comm: Comm::PAPER_STOCHASTIC,
        drone: DroneSettings::default(),
        noise_sd: 0.05,
        reference_baseline: false,
        lake: qipp_core::geometry::Lake::of_workspace(&qipp_core::geometry::Workspace::paper()),
    }
}

/// Three seeds, budget 5, one drone, quartiles on `dataset`: the bounded core and the
/// reference fly the same missions and agree loosely.
fn small_comparison_agrees_loosely(dataset: &str) {
    let s = spec(
        vec![dataset.to_string()],
        3,
        5,
        vec![QuantileSet::quartiles()],
    );
    let runs = run_pairs(&s, 1, &|_| {}).unwrap();
    let groups = summarise(&runs);
    eprintln!("{}", markdown(&groups));
    assert_eq!(groups.len(), 1);
    let g = &groups[0];
    assert_eq!(g.seeds, 3);
    for r in &runs {
        let (b, x) = (&r.bounded, &r.reference);
        assert!(b.rmse.is_finite() && x.rmse.is_finite());
        // Both fly the full budget from the same start: start plus 5 moves.
        assert_eq!((b.paths[0].len(), x.paths[0].len()), (6, 6));
        assert_eq!(b.paths[0][0], x.paths[0][0], "same start cell");
        assert!(x.own.iter().all(|v| v.is_finite()));
    }
    // Loose agreement: the estimates differ by hundredths (the field spans [0, 1]), the
    // errors are of the same order, and the paths overlap. The bounded core with other
    // planner seeds is the yardstick for how far paths differ by chance.
    // After six images the drone's own estimate (its GP mean's quantiles) depends much
    // on the path: it may differ by up to 0.15, or by 1.5 times what the bounded core
    // differs from itself with other planner seeds.
    let cr = &g.core_vs_reference;
    let cc = &g.core_vs_core;
    let loose = |ours: f64, chance: f64| ours < 0.15_f64.max(1.5 * chance);
    assert!(loose(cr.estimate_diff_max, cc.estimate_diff_max), "{g:?}");
    assert!(
        loose(cr.own_estimate_diff_mean, cc.own_estimate_diff_mean),
        "{g:?}"
    );
    assert!(cr.rmse_diff_mean < 0.05, "{g:?}");
    assert!(cr.shared_cells > 0.0, "{g:?}");
    assert!(
        g.median_rmse_bounded < 3.0 * g.median_rmse_reference + 0.02,
        "{g:?}"
    );
    assert!(
        g.median_rmse_reference < 3.0 * g.median_rmse_bounded + 0.02,
        "{g:?}"
    );
}

/// The small comparison on the first Baltic day (data beside the checkout, not shipped).
#[test]
fn small_comparison_agrees_loosely_on_baltic() {
    match baltic().first() {
        Some(f) => small_comparison_agrees_loosely(f),
        None => eprintln!("skipped: ../shared/data/baltic-chl not found beside the checkout"),
    }
}

/// The same property on the real field the repository ships (Lake St. Clair), so a lone
/// clone checks it too.
#[test]
fn small_comparison_agrees_loosely_on_st_clair() {
    small_comparison_agrees_loosely("st-clair");
}

/// An environment knob of the full comparison.
fn knob<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

#[test]
#[ignore = "the full comparison: minutes in a release build"]
fn full_comparison() {
    let fields = baltic();
    assert_eq!(
        fields.len(),
        4,
        "the four Baltic days must be at ../shared/data/baltic-chl"
    );
    // `QIPP_COMPARE_DAYS=14,16` keeps those days only.
    let days: String = knob("QIPP_COMPARE_DAYS", String::new());
    let fields: Vec<String> = fields
        .into_iter()
        .filter(|f| days.is_empty() || days.split(',').any(|d| f.ends_with(&format!("-{d}.npy"))))
        .collect();
    let quantile_sets = match knob("QIPP_COMPARE_QUANTILES", String::new()).as_str() {
        "quartiles" => vec![QuantileSet::quartiles()],
        "extrema" => vec![QuantileSet::extrema()],
        _ => vec![QuantileSet::quartiles(), QuantileSet::extrema()],
    };
    let mut s = spec(fields, knob("QIPP_COMPARE_SEEDS", 20), 15, quantile_sets);
    let first: u64 = knob("QIPP_COMPARE_FIRST_SEED", 0);
    s.seeds.iter_mut().for_each(|x| *x += first);
    s.reference_baseline = std::env::var_os("QIPP_COMPARE_REFERENCE_BASELINE").is_some();
    let t0 = std::time::Instant::now();
    let runs = run_pairs(&s, knob("QIPP_COMPARE_JOBS", 1), &|r| {
        eprintln!(
            "{} {} seed {}: {:.4} vs {:.4}",
            r.field, r.quantiles, r.seed, r.bounded.rmse, r.reference.rmse
        )
    })
    .unwrap();
    let groups = summarise(&runs);
    println!("{}", markdown(&groups));
    println!(
        "{} pairs in {:.0} s",
        runs.len(),
        t0.elapsed().as_secs_f64()
    );
    let v = verdict(&runs, &groups);
    println!("{}", verdict_markdown(&v, &groups));
    assert!(v.bounded_not_worse, "bounded significantly worse: {v:?}");
}
