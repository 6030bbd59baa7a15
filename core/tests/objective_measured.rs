//! The measured-values objective ([`ObjectiveForm::Measured`]): its summary holds every
//! value below capacity, halves as documented at capacity, its standard errors are
//! Maritz-Jarrett's over the values (scaled when thinned), and an imagined image appends
//! the GP's means at the image's data pixels. The paper's objective is untouched.

use qipp_core::capacity::{Capacity, Host, Paper};
use qipp_core::drone::{Drone, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Mask, PixelRect, Workspace};
use qipp_core::gp::{GpSettings, SparseGp};
use qipp_core::ipp::CellSet;
use qipp_core::objective::{Objective, ObjectiveError, ObjectiveForm, ObjectiveSettings};
use qipp_core::pomcpow::SearchTree;
use qipp_core::quantile::{mj_se_sorted, QuantileSet};
use qipp_core::real::Real;

/// A deterministic stream of values in [0, 1).
fn stream(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn gp(ws: &Workspace) -> Box<SparseGp> {
    let mut gp = Box::new(<SparseGp>::EMPTY);
    gp.reset(
        GpSettings {
            prior_mean: 0.3,
            ..GpSettings::default()
        },
        ws.raster.width_m,
        ws.raster.height_m,
    )
    .unwrap();
    gp
}

fn objective(ws: &Workspace, mask: &Mask, gp: &SparseGp, q: &QuantileSet) -> Box<Objective> {
    let mut o = Box::new(<Objective>::EMPTY);
    o.reset(&ws.raster, mask, 5, ObjectiveForm::Measured, gp, q)
        .unwrap();
    o
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

#[test]
fn below_capacity_the_summary_is_every_value_and_its_se_is_maritz_jarretts() {
    let ws = Workspace::paper();
    let mask = Mask::all_data(ws.raster.len());
    let gp = gp(&ws);
    let q = QuantileSet::quartiles();
    let mut o = objective(&ws, &mask, &gp, &q);
    // No values yet: standard errors 0 (the first image then gains the most).
    assert_eq!(o.se_base(), &[0.0; 3]);
    let mut next = stream(9);
    let mut all = Vec::new();
    for image in 0..15 {
        let mut values: Vec<f64> = (0..25).map(|_| next()).collect();
        // Land pixels reach the summary as NaN and are skipped.
        values[image] = f64::NAN;
        all.extend(values.iter().copied().filter(|v| v.is_finite()));
        o.add_measured(values);
    }
    o.set_base(&gp).unwrap();
    assert_eq!(o.measured(), (15 * 24, 1));
    let all = sorted(all);
    for (se, &p) in o.se_base().iter().zip(q.as_slice()) {
        let want = mj_se_sorted(&all, p).unwrap();
        assert!((se - want).abs() < 1e-12, "p {p}: {se} against {want}");
    }
}

#[test]
fn at_capacity_the_summary_halves_and_its_scaled_se_tracks_the_full_set() {
    let ws = Workspace::paper();
    let mask = Mask::all_data(ws.raster.len());
    let gp = gp(&ws);
    let q = QuantileSet::extrema();
    let mut o = objective(&ws, &mask, &gp, &q);
    let cap = Objective::<Host>::MEASURED_CAPACITY;
    assert_eq!(cap, 1024 - 64);
    let mut next = stream(3);
    let mut all = Vec::new();
    let mut thin_seen = 0;
    // 8 drones x 30 images: 6,000 values, three halvings.
    for _ in 0..240 {
        let values: Vec<f64> = (0..25).map(|_| next() * next()).collect();
        all.extend(values.iter().copied());
        o.add_measured(values);
        let (n, w) = o.measured();
        assert!(n <= cap, "{n} values over the capacity {cap}");
        assert!(w >= thin_seen, "the weight never falls");
        assert!(w <= 2 * thin_seen.max(1), "one halving at a time");
        thin_seen = w;
        // Every value stands for w: the summary covers what was measured.
        assert!((n as u64 * w).abs_diff(all.len() as u64) <= 2 * w);
    }
    assert_eq!(o.measured().1, 8);
    o.set_base(&gp).unwrap();
    let all = sorted(all);
    for (se, &p) in o.se_base().iter().zip(q.as_slice()) {
        let full = mj_se_sorted(&all, p).unwrap();
        assert!(
            (se / full - 1.0).abs() < 0.25,
            "p {p}: scaled summary se {se} against the full set's {full}"
        );
    }
}

/// An imagined image that changes the mean's weights by `delta` (here: the change
/// real data at a neighbouring cell would make) appends the means *after* the change at
/// its data pixels, land skipped: checked against `mean_at` of the changed belief, in
/// the profile's precision (`tol`).
fn imagined_image_appends_the_changed_means<C: Capacity>(tol: f64) {
    let ws = Workspace::paper();
    let mut mask = Mask::all_data(ws.raster.len());
    let cell = Cell::new(7, 9);
    let land: Vec<(usize, usize)> = ws.footprint(cell).take(4).collect();
    for &(i, j) in &land {
        mask.set_no_data(ws.raster.index(i, j), true);
    }
    let settings = GpSettings {
        prior_mean: 0.3,
        features_y: C::FEATURES_Y.min(14),
        ..GpSettings::default()
    };
    let mut gp = Box::new(SparseGp::<C>::EMPTY);
    gp.reset(settings, ws.raster.width_m, ws.raster.height_m)
        .unwrap();
    let mut next = stream(5);
    let mut image_at = |c: Cell| -> Vec<(f64, f64, f64)> {
        ws.footprint(c)
            .map(|(i, j)| (ws.raster.x_m(i), ws.raster.y_m(j), 0.4 + 0.2 * next()))
            .collect()
    };
    let mut measured = Vec::new();
    for c in [Cell::new(6, 9), Cell::new(12, 12)] {
        let pts = image_at(c);
        measured.extend(pts.iter().map(|p| p.2));
        gp.absorb_points(&pts).unwrap();
    }
    let mut changed = gp.clone();
    changed.absorb_points(&image_at(Cell::new(8, 9))).unwrap();
    let delta: Vec<C::Real> = changed
        .mean_weights()
        .iter()
        .zip(gp.mean_weights())
        .map(|(&a, &b)| a - b)
        .collect();
    let q = QuantileSet::quartiles();
    let mut o = Box::new(Objective::<C>::EMPTY);
    o.reset(&ws.raster, &mask, 5, ObjectiveForm::Measured, &gp, &q)
        .unwrap();
    o.add_measured(measured.iter().copied());
    o.set_base(&gp).unwrap();
    let mut se = [0.0; 3];
    o.se_after(&gp, &delta, ws.footprint_rect(cell), &mask, &mut se)
        .unwrap();
    // The values as the profile stores them, then the changed means at 21 data pixels.
    let mut want: Vec<f64> = measured
        .iter()
        .map(|&v| C::Real::from_f64(v).to_f64())
        .collect();
    for (i, j) in ws.footprint(cell).filter(|p| !land.contains(p)) {
        want.push(changed.mean_at(ws.raster.x_m(i), ws.raster.y_m(j)));
    }
    assert_eq!(want.len(), 50 + 21);
    let want = sorted(want);
    for (s, &p) in se.iter().zip(q.as_slice()) {
        let w = mj_se_sorted(&want, p).unwrap();
        assert!((s - w).abs() < tol, "p {p}: {s} against {w}");
    }
    // The change matters: without it the standard errors differ by more than the
    // tolerance (so the check above
    // sees the changed means, not the current ones).
    let zero = vec![C::Real::from_f64(0.0); delta.len()];
    let mut se0 = [0.0; 3];
    o.se_after(&gp, &zero, ws.footprint_rect(cell), &mask, &mut se0)
        .unwrap();
    assert!(
        se.iter().zip(&se0).any(|(a, b)| (a - b).abs() > 2.0 * tol),
        "{se:?} against {se0:?} without the change"
    );
    // The imagined image leaves the summary as it was; a footprint off the raster is
    // an error, not a panic.
    assert_eq!(o.measured(), (50, 1));
    let off = PixelRect {
        i0: 123,
        ..ws.footprint_rect(cell)
    };
    assert_eq!(
        o.se_after(&gp, &delta, off, &mask, &mut se),
        Err(ObjectiveError::OutsideRaster)
    );
}

#[test]
fn an_imagined_image_appends_the_gp_means_at_its_data_pixels() {
    imagined_image_appends_the_changed_means::<Host>(1e-9);
}

#[test]
fn an_imagined_image_appends_the_gp_means_in_the_paper_profile() {
    imagined_image_appends_the_changed_means::<Paper>(2e-5);
}

#[test]
fn a_drone_plans_with_the_measured_objective_deterministically() {
    let ws = Workspace::paper();
    let mask = Mask::all_data(ws.raster.len());
    let settings = DroneSettings {
        budget: 6,
        objective: ObjectiveSettings {
            form: ObjectiveForm::Measured,
            ..ObjectiveSettings::default()
        },
        ..DroneSettings::default()
    };
    let fly_in = |form: ObjectiveForm| {
        let settings = DroneSettings {
            objective: ObjectiveSettings {
                form,
                ..settings.objective
            },
            ..settings.clone()
        };
        let mut d = Box::new(<Drone>::EMPTY);
        let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
        d.reset(&settings, &ws, &mask, &CellSet::ALL, Cell::new(12, 12), 7)
            .unwrap();
        let mut path = vec![];
        let mut seen = vec![];
        while d.budget_left() > 0 {
            let next = d.plan(&mut tree).unwrap().next;
            d.move_to(next).unwrap();
            let pixels: Vec<f64> = ws
                .footprint(next)
                .map(|(i, j)| 0.2 + 0.5 * ((i + 2 * j) as f64 / 300.0))
                .collect();
            d.observe(&pixels).unwrap();
            path.push(next);
            seen.push(d.images());
        }
        let mut est = [0.0; 3];
        d.estimate(&mut est).unwrap();
        (path, seen, est)
    };
    let fly = || fly_in(ObjectiveForm::Measured);
    let (a, b) = (fly(), fly());
    // The form is flown, not ignored: the paper's plans another path here.
    assert_ne!(fly_in(ObjectiveForm::GpMean).0, a.0);
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, [1, 2, 3, 4, 5, 6]);
    assert_eq!(a.2.map(f64::to_bits), b.2.map(f64::to_bits));
    // The estimate is the GP mean's (the measured form keeps no base mean): finite, ordered.
    assert!(a.2.iter().all(|v| v.is_finite()) && a.2[0] <= a.2[1] && a.2[1] <= a.2[2]);
}

qipp_core::profile! {
    /// The smallest objective raster: 64 points, so the measured summary holds none.
    struct NoRoom {
        real: f64,
        features_x: 14, features_y: 11, quantiles: 3,
        objective_points: 64, objective_side: 8, mj_window: 64,
        grid_side: 25, plan_cells: 41, depth: 4,
        action_nodes: 400, obs_nodes: 101, particles: 400, pending: 8, summary_points: 16, lake_side: 25,
    }
}

/// At the last limit: a summary with no room halves up to `2^24` values per kept one,
/// then drops what comes; no panic, and the standard errors are those of no values.
#[test]
fn a_summary_without_room_drops_values_after_24_halvings() {
    assert_eq!(Objective::<NoRoom>::MEASURED_CAPACITY, 0);
    let ws = Workspace::paper();
    let mask = Mask::all_data(ws.raster.len());
    let mut gp = Box::new(SparseGp::<NoRoom>::EMPTY);
    gp.reset(GpSettings::default(), ws.raster.width_m, ws.raster.height_m)
        .unwrap();
    let q = QuantileSet::quartiles();
    let mut o = Box::new(Objective::<NoRoom>::EMPTY);
    // Stride 25: 5 x 5 raster points.
    o.reset(&ws.raster, &mask, 25, ObjectiveForm::Measured, &gp, &q)
        .unwrap();
    o.add_measured([0.1, 0.5, 0.9]);
    assert_eq!(o.measured(), (0, 1 << 24));
    o.add_measured([0.2; 25]);
    assert_eq!(o.measured(), (0, 1 << 24));
    o.set_base(&gp).unwrap();
    assert_eq!(o.se_base(), &[0.0; 3]);
}
