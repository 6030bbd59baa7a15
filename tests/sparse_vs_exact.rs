//! The sparse onboard GP against the exact dense GP on the real Baltic fields, at the
//! densities a mission reaches (1 to 120 images of 25 pixels).
//!
//! Targets (issue 2): max |mean difference| <= 0.01, and latent variance relative error
//! <= 5 % wherever the exact variance exceeds 1 % of the signal variance. The pixels
//! compared are a fixed pseudo-random sample of 600 of the raster's 15,625 (the exact
//! variance at every pixel would cost minutes in a debug build).
//!
//! Both profiles are held to the targets: the host's (`f64`) and the paper's, whose
//! factor, weights and features are `f32` (the firmware's).

use qipp_core::capacity::{Capacity, Host, Paper};
use qipp_core::geometry::{Cell, Workspace};
use qipp_core::gp::{GpSettings, SparseGp};
use qipp_sim::dataset::{load, LoadOptions};
use qipp_sim::mission::{camera_image, stream};
use qipp_sim::reference::exact_gp::{ExactGp, ExactGpSettings};
use rand_core::RngCore;
use std::path::PathBuf;

fn baltic(day: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!(
        "../../shared/data/baltic-chl/chl-2021-04-{day}.npy"
    ));
    p.exists().then_some(p)
}

/// Per profile (host, paper): (max |mean diff|, max variance relative error) after
/// `images` random images.
fn compare(dataset: &str, images: usize, seed: u64) -> [(f64, f64); 2] {
    let ws = Workspace::paper();
    let field = load(dataset, &LoadOptions::default(), 125, 125).unwrap();
    let gs = GpSettings::default();
    let mut host = Box::new(SparseGp::<Host>::EMPTY);
    host.reset(gs, 80.0, 60.0).unwrap();
    let mut paper = Box::new(SparseGp::<Paper>::EMPTY);
    paper.reset(gs, 80.0, 60.0).unwrap();
    let mut exact = ExactGp::new(ExactGpSettings::from(&gs)).unwrap();
    let mut rng = stream(seed, 7);
    for t in 0..images {
        let cell = Cell::new((rng.next_u64() % 25) as u8, (rng.next_u64() % 25) as u8);
        let img = camera_image(&field, &ws, cell, 0.05, seed, 0, t as u16);
        let pts: Vec<(f64, f64, f64)> = ws.image_points(cell, img).collect();
        host.absorb_points(&pts).unwrap();
        paper.absorb_points(&pts).unwrap();
        exact.add_many(pts.iter().copied());
    }
    let probes: Vec<(f64, f64)> = (0..600)
        .map(|_| {
            let k = (rng.next_u64() % (125 * 125)) as usize;
            (ws.raster.x_m(k % 125), ws.raster.y_m(k / 125))
        })
        .collect();
    let ex = exact.predict_many(&probes).unwrap();
    [worst(&host, &probes, &ex), worst(&paper, &probes, &ex)]
}

/// (max |mean diff|, max variance relative error) of `sparse` against the exact
/// `(mean, variance)` at `probes`.
fn worst<C: Capacity>(
    sparse: &SparseGp<C>,
    probes: &[(f64, f64)],
    ex: &[(f64, f64)],
) -> (f64, f64) {
    let signal_var = sparse.settings().signal_var;
    let mut worst = (0.0f64, 0.0f64);
    for (&(x, y), &(m, v)) in probes.iter().zip(ex) {
        worst.0 = worst.0.max((sparse.mean_at(x, y) - m).abs());
        if v > 0.01 * signal_var {
            worst.1 = worst.1.max((sparse.variance_at(x, y) - v).abs() / v);
        }
    }
    worst
}

/// Checks the targets on each dataset at 1, 10, 40 and 120 images.
fn check_targets(datasets: &[String]) {
    let mut report = Vec::new();
    for (k, dataset) in datasets.iter().enumerate() {
        for images in [1, 10, 40, 120] {
            let both = compare(dataset, images, 11 + k as u64);
            for (profile, (dm, dv)) in ["host", "paper"].iter().zip(both) {
                report.push(format!(
                    "{dataset} images={images} {profile}: max|dmean|={dm:.2e} max var rel err={dv:.2e}"
                ));
                assert!(dm <= 0.01, "{}", report.last().unwrap());
                assert!(dv <= 0.05, "{}", report.last().unwrap());
            }
        }
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn sparse_matches_exact_on_the_baltic_fields() {
    let days: Vec<String> = ["14", "15", "16", "17"]
        .iter()
        .filter_map(|d| baltic(d))
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if days.is_empty() {
        eprintln!("skipped: ../shared/data/baltic-chl not found beside the checkout");
        return;
    }
    check_targets(&days);
}

/// The same targets on the fields the repository ships (a real one and two synthetic
/// blooms), so a lone clone checks them too.
#[test]
fn sparse_matches_exact_on_the_shipped_fields() {
    check_targets(&[
        "st-clair".into(),
        "synthetic-A".into(),
        "synthetic-B".into(),
    ]);
}
