//! The windowed onboard GP (`qipp_core::gp::WindowedGp`) against the exact dense GP on
//! lakes larger than its window, after a flight that leaves the window and comes back.
//!
//! The field: a synthetic bloom (`qipp_sim::dataset::synthetic::Lake`) on the paper's
//! 80 m x 60 m, mirrored across its edges to tile the larger lake (continuous, with
//! features 10-25 m across everywhere, shores included as no-data), normalised to [0, 1]
//! by `(ln(v / 2) / 3.5 + 1) / 2`. Images are the paper's, 5 x 5 pixels of 0.64 m x
//! 0.48 m with noise sigma = 0.05, one per 3.2 m x 2.4 m cell of a path: east along a row, north, then back west
//! over the first leg's neighbourhood (so the window's rebuild from its summary is
//! exercised).
//!
//! Compared (variance where the exact one exceeds 1 % of the signal variance):
//! * *near the drone*: 150 points in the rectangle a depth-4 search and its images
//!   reach about the drone's last position (+-14.4 m x +-10.8 m), in the final window, which holds the
//!   recent images pixel by pixel and the older ones through its summary;
//! * *along the flight*: 150 points within 8 m of the flight's images, each in a window
//!   re-centred on it (so its data come from the summary alone, as nine
//!   pseudo-observations an image).
//!
//! Targets: the sparse GP's own (max |mean difference| 0.01, variance relative error
//! 5 %, `sparse_vs_exact.rs`) near the drone, and 0.02 / 5 % along the flight.

use qipp_core::capacity::{Capacity, Host, Paper};
use qipp_core::gp::{GpSettings, SummaryPoint, WindowSettings, WindowedGp, SUMMARY_POINTS};
use qipp_core::rng::{standard_normal, stream, uniform_f64};
use qipp_sim::dataset::synthetic::Lake;
use qipp_sim::dataset::{load_raw, st_clair_raw, LoadOptions, RawGrid};
use qipp_sim::reference::exact_gp::{ExactGp, ExactGpSettings};
use std::path::PathBuf;

/// The mirrored, normalised synthetic field at `(x, y)` metres (NaN on land).
fn mirrored(lake: &Lake, x: f64, y: f64) -> f64 {
    let mirror = |t: f64, p: f64| {
        let m = t.rem_euclid(2.0 * p);
        if m > p {
            2.0 * p - m
        } else {
            m
        }
    };
    let v = lake.value(mirror(x, 80.0), mirror(y, 60.0));
    (libm::log(v / 2.0) / 3.5 + 1.0) / 2.0
}

/// The flight's image centres: `legs` of (cells, dx, dy) from `start`.
fn path(start: (f64, f64), legs: &[(usize, f64, f64)]) -> Vec<(f64, f64)> {
    let mut p = start;
    let mut out = vec![p];
    for &(n, dx, dy) in legs {
        for _ in 0..n {
            p = (p.0 + 3.2 * dx, p.1 + 2.4 * dy);
            out.push(p);
        }
    }
    out
}

/// A field: value at `(x, y)` metres, NaN for no-data.
type FieldFn<'a> = &'a dyn Fn(f64, f64) -> f64;

/// A real grid (first row at the top, max y) stretched over a `lake` by nearest
/// neighbour, normalised min-max over its data to [0, 1].
fn stretched(raw: &RawGrid, lake: (f64, f64)) -> impl Fn(f64, f64) -> f64 + '_ {
    let data = raw.values.iter().copied().filter(|v| v.is_finite());
    let (lo, hi) = data.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    move |x, y| {
        let c = ((x / lake.0) * raw.cols as f64).floor();
        let r = ((1.0 - y / lake.1) * raw.rows as f64).floor();
        if !(c >= 0.0 && r >= 0.0) {
            return f64::NAN;
        }
        (raw.get(r as usize, c as usize) - lo) / (hi - lo)
    }
}

/// One image's 25 noisy pixels around `(cx, cy)`.
fn image(field: FieldFn, cx: f64, cy: f64, t: u64) -> Vec<(f64, f64, f64)> {
    let mut rng = stream(99, t);
    (0..25)
        .map(|k| {
            let x = cx + 0.64 * ((k % 5) as f64 - 2.0);
            let y = cy + 0.48 * ((k / 5) as f64 - 2.0);
            let v = field(x, y);
            (x, y, v + 0.05 * standard_normal(&mut rng))
        })
        .collect()
}

/// (max |mean diff|, max variance relative error) near the drone and elsewhere.
fn compare<C: Capacity, const K: usize>(
    lake_m: (f64, f64),
    seed: u64,
    field: FieldFn,
) -> [(f64, f64); 2] {
    let gs = GpSettings::default();
    let centres = path(
        (20.0, lake_m.1 / 2.0),
        &[(50, 1.0, 0.0), (6, 0.0, 1.0), (45, -1.0, 0.0)],
    );
    let mut w: Box<WindowedGp<C, [SummaryPoint; K]>> = Box::new(WindowedGp::EMPTY);
    w.reset(gs, WindowSettings::default(), lake_m).unwrap();
    let mut exact = ExactGp::new(ExactGpSettings::from(&gs)).unwrap();
    for (t, &(x, y)) in centres.iter().enumerate() {
        w.follow(x, y).unwrap();
        let img = image(field, x, y, t as u64);
        w.absorb_image(img.iter().copied()).unwrap();
        exact.add_many(img);
    }
    assert!(w.moves() >= 4, "the window moved {} times", w.moves());
    let mut rng = stream(seed, 5);
    let along: Vec<(f64, f64)> = {
        (0..150)
            .map(|_| {
                let k = (uniform_f64(&mut rng) * centres.len() as f64) as usize;
                let (cx, cy) = centres[k.min(centres.len() - 1)];
                let dx = 16.0 * (uniform_f64(&mut rng) - 0.5);
                let dy = 16.0 * (uniform_f64(&mut rng) - 0.5);
                (cx + dx, cy + dy)
            })
            .collect()
    };
    // Near the drone: the square a depth-4 search and its images reach (4 cells of
    // 3.2 m and half an image) about its last position.
    let last = centres[centres.len() - 1];
    let reach = (4.0 * 3.2 + 1.6, 4.0 * 2.4 + 1.2);
    let near: Vec<(f64, f64)> = (0..150)
        .map(|_| {
            let dx = 2.0 * reach.0 * (uniform_f64(&mut rng) - 0.5);
            let dy = 2.0 * reach.1 * (uniform_f64(&mut rng) - 0.5);
            (last.0 + dx, last.1 + dy)
        })
        .collect();
    let worst = |probes: &[(f64, f64)], w_at: &mut dyn FnMut(f64, f64) -> (f64, f64)| {
        let ex = exact.clone().predict_many(probes).unwrap();
        let mut worst = (0.0f64, 0.0f64);
        for (&(x, y), &(m, v)) in probes.iter().zip(&ex) {
            let (wm, wv) = w_at(x, y);
            worst.0 = worst.0.max((wm - m).abs());
            if v > 0.01 * gs.signal_var {
                worst.1 = worst.1.max((wv - v).abs() / v);
            }
        }
        worst
    };
    let final_window = w.clone();
    let near_err = worst(&near, &mut |x, y| {
        assert!(
            final_window.covers(x, y),
            "({x}, {y}) outside the final window"
        );
        (final_window.mean_at(x, y), final_window.variance_at(x, y))
    });
    let far_err = worst(&along, &mut |x, y| {
        // The window as a drone at (x, y) would have it: centred there.
        let (ww, wh) = (w.window_m().2, w.window_m().3);
        w.place((x - ww / 2.0, y - wh / 2.0)).unwrap();
        (w.mean_at(x, y), w.variance_at(x, y))
    });
    [near_err, far_err]
}

fn check<C: Capacity, const K: usize>(
    lake_m: (f64, f64),
    seed: u64,
    near: (f64, f64),
    along: (f64, f64),
) {
    let lake = Lake::new(seed);
    let field = |x, y| mirrored(&lake, x, y);
    check_field::<C, K>(
        &format!("synthetic {seed}"),
        &field,
        lake_m,
        seed,
        near,
        along,
    );
}

fn check_field<C: Capacity, const K: usize>(
    name: &str,
    field: FieldFn,
    lake_m: (f64, f64),
    seed: u64,
    near: (f64, f64),
    along: (f64, f64),
) {
    let [(nm, nv), (fm, fv)] = compare::<C, K>(lake_m, seed, field);
    let what = format!(
        "{} summary of {K} lake {} x {} m {name}: near the drone max|dmean|={nm:.2e} var rel err={nv:.2e}; \
         along the flight max|dmean|={fm:.2e} var rel err={fv:.2e}",
        C::NAME,
        lake_m.0,
        lake_m.1
    );
    eprintln!("{what}");
    assert!(nm <= near.0 && nv <= near.1, "{what}");
    assert!(fm <= along.0 && fv <= along.1, "{what}");
}

#[test]
fn windowed_matches_exact_on_a_larger_lake() {
    for seed in [1, 2] {
        check::<Host, SUMMARY_POINTS>((320.0, 240.0), seed, (0.01, 0.05), (0.01, 0.05));
        check::<Paper, SUMMARY_POINTS>((640.0, 480.0), seed, (0.01, 0.05), (0.01, 0.05));
    }
}

/// At capacity: summaries of 96 and 48 points for the flight's 102 images coarsen
/// (tiles of 3.2 m, then 6.4 m, ...) away from the window, whose images it keeps whole
/// while they fill at most a quarter of it; a merged tile is four pseudo-observations
/// (level and slopes). The images since the last move are in the window pixel by
/// pixel; the older ones are known per tile, and the error grows as the tiles do.
/// Measured (seeds 1, 2): at 96 points max |mean difference| 0.080 / 0.079 near the
/// drone and 0.094 / 0.072 along the flight; at 48 points 0.087 / 0.087 and 0.14 /
/// 0.088 (merging the window's images too: 0.22 / 0.28 and 0.27 / 0.18). Held to
/// bounds with some room: a summary should hold a mission's images.
#[test]
fn windowed_at_summary_capacity() {
    for seed in [1, 2] {
        check::<Paper, 96>((640.0, 480.0), seed, (0.12, 0.3), (0.15, 0.6));
        check::<Paper, 48>((640.0, 480.0), seed, (0.15, 0.5), (0.2, 3.0));
    }
}

/// Real fields stretched over the larger lakes: St. Clair (shipped) and, where
/// `../shared` is beside the checkout, the four Baltic days. Their grids (85 to 88
/// cells a side) stretched by nearest neighbour over 320 m x 240 m and 640 m x 480 m
/// are blocky (steps every 4 to 7 m) and have shores. Measured (`Paper`): max |mean
/// difference| near the drone 0.010 to 0.023 (St. Clair 640 m the largest), along the
/// flight 0.003 to 0.024; variance within 1.8 %. Most of it is the window's own
/// sparse GP at these steps, not the summary: the same window absorbing every raw
/// pixel is 0.008 to 0.019 from the exact GP, and within 0.006 of the windowed one
/// (St. Clair, measured while writing this test). Held to 0.03 / 5 %.
#[test]
fn windowed_matches_exact_on_real_fields() {
    let mut grids = vec![("st-clair".to_string(), st_clair_raw().unwrap())];
    for day in ["14", "15", "16", "17"] {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!(
            "../../shared/data/baltic-chl/chl-2021-04-{day}.npy"
        ));
        if p.exists() {
            grids.push((
                format!("baltic 04-{day}"),
                load_raw(&p, &LoadOptions::default()).unwrap(),
            ));
        }
    }
    if grids.len() == 1 {
        eprintln!(
            "skipped the Baltic days: ../shared/data/baltic-chl not found beside the checkout"
        );
    }
    for (name, raw) in &grids {
        for lake in [(320.0, 240.0), (640.0, 480.0)] {
            let field = stretched(raw, lake);
            check_field::<Paper, SUMMARY_POINTS>(name, &field, lake, 3, (0.03, 0.05), (0.03, 0.05));
        }
    }
}
