//! Capacity profiles: settings a profile cannot hold are refused by `Drone::reset` with
//! the capacity named, at exactly the boundary; and a mission that fits two profiles
//! of the same scalar plans and estimates the same in both, bit for bit; the f32 paper
//! profile plans as its f64 twin to rounding.

use qipp_core::capacity::{Capacity, CapacityError, Host, Paper};
use qipp_core::drone::{Drone, DroneError, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::ipp::CellSet;
use qipp_core::objective::ObjectiveSettings;
use qipp_core::pomcpow::{PomcpowSettings, SearchTree};
use qipp_core::quantile::QuantileSet;

qipp_core::profile! {
    /// The paper's sizes computing in `f64`, as the host profile does.
    pub struct PaperF64 {
        real: f64,
        features_x: 14, features_y: 11, quantiles: 3,
        objective_points: 625, objective_side: 25, mj_window: 208,
        grid_side: 25, plan_cells: 41, depth: 4,
        action_nodes: 400, obs_nodes: 101, particles: 400,
        pending: 8, summary_points: 16, lake_side: 25,
    }
}

qipp_core::profile! {
    /// The paper's profile with a smaller objective raster, Maritz-Jarrett window and
    /// tree, to reach the capacities `Paper` cannot (its side bounds its points).
    pub struct Tight {
        real: f32,
        features_x: 14, features_y: 11, quantiles: 3,
        objective_points: 600, objective_side: 25, mj_window: 150,
        grid_side: 25, plan_cells: 41, depth: 4,
        action_nodes: 399, obs_nodes: 101, particles: 400,
        pending: 2, summary_points: 16, lake_side: 25,
    }
}

fn reset<C: Capacity>(settings: &DroneSettings, ws: &Workspace) -> Result<(), DroneError> {
    let mut d: Box<Drone<C>> = Box::new(Drone::EMPTY);
    d.reset(
        settings,
        ws,
        &Mask::all_data(ws.raster.len()),
        &CellSet::ALL,
        Cell::new(3, 3),
        1,
    )
}

fn with_planner(f: impl FnOnce(&mut PomcpowSettings)) -> DroneSettings {
    let mut s = DroneSettings::default();
    f(&mut s.planner);
    s
}

#[test]
fn paper_profile_takes_the_paper_settings_and_refuses_one_more() {
    let ws = Workspace::paper();
    let paper = DroneSettings {
        quantiles: QuantileSet::extrema(),
        ..DroneSettings::default()
    };
    assert_eq!(reset::<Paper>(&paper, &ws), Ok(()));
    let refused = |s: &DroneSettings, ws: &Workspace| reset::<Paper>(s, ws).err();
    let cap = |c| Some(DroneError::Capacity(c));
    // One quantile more than the paper's three.
    let four = DroneSettings {
        quantiles: QuantileSet::from_slice(&[0.1, 0.25, 0.5, 0.75]).unwrap(),
        ..DroneSettings::default()
    };
    assert_eq!(refused(&four, &ws), cap(CapacityError::Quantiles));
    // One level deeper, one query more.
    let deeper = with_planner(|p| p.max_depth = 5);
    assert_eq!(refused(&deeper, &ws), cap(CapacityError::Depth));
    let more = with_planner(|p| p.tree_queries = 101);
    assert_eq!(refused(&more, &ws), cap(CapacityError::ActionNodes));
    let wider = with_planner(|p| {
        p.tree_queries = 101;
        p.max_depth = 3
    });
    assert_eq!(refused(&wider, &ws), cap(CapacityError::ObsNodes));
    // A 26 x 26 grid (of 4 x 4-pixel images: the raster stays within 128).
    let big = Workspace::new(66.6, 50.0, 26, 26, 4, 4).unwrap();
    assert_eq!(
        refused(&DroneSettings::default(), &big),
        cap(CapacityError::GridSide)
    );
    // One feature more along y; a stride that gives a 31 x 31 objective raster.
    let mut features = DroneSettings::default();
    features.gp.features_y = 12;
    assert_eq!(refused(&features, &ws), cap(CapacityError::Features));
    let fine = DroneSettings {
        objective: ObjectiveSettings {
            stride: 4,
            ..ObjectiveSettings::default()
        },
        ..DroneSettings::default()
    };
    assert_eq!(refused(&fine, &ws), cap(CapacityError::ObjectiveSide));
    // The host profile holds all of them.
    for s in [&four, &deeper, &more, &wider, &features, &fine] {
        assert_eq!(reset::<Host>(s, &ws), Ok(()), "{s:?}");
    }
    assert_eq!(reset::<Host>(&DroneSettings::default(), &big), Ok(()));
}

#[test]
fn smaller_profiles_name_the_capacity_they_lack() {
    let ws = Workspace::paper();
    let cap = |c| Err(DroneError::Capacity(c));
    // The tree is one action node short of 100 queries x depth 4; with 99 queries,
    // 625 objective points do not fit in 600, nor a median window of 207 ranks in 150
    // (stride 6: 21 x 21 points); the extrema's windows are narrower and fit.
    assert_eq!(
        reset::<Tight>(&DroneSettings::default(), &ws),
        cap(CapacityError::ActionNodes)
    );
    let fewer = with_planner(|p| p.tree_queries = 99);
    assert_eq!(
        reset::<Tight>(&fewer, &ws),
        cap(CapacityError::ObjectivePoints)
    );
    let coarse = DroneSettings {
        objective: ObjectiveSettings {
            stride: 6,
            ..ObjectiveSettings::default()
        },
        ..fewer.clone()
    };
    assert_eq!(reset::<Tight>(&coarse, &ws), cap(CapacityError::MjWindow));
    let extrema = DroneSettings {
        quantiles: QuantileSet::extrema(),
        ..coarse
    };
    assert_eq!(reset::<Tight>(&extrema, &ws), Ok(()));
    // Depth 4 reaches 41 cells: a profile caching 40 refuses it.
    qipp_core::profile! {
        struct FortyCells {
            real: f32,
            features_x: 14, features_y: 11, quantiles: 3,
            objective_points: 625, objective_side: 25, mj_window: 208,
            grid_side: 25, plan_cells: 40, depth: 4,
            action_nodes: 400, obs_nodes: 101, particles: 400,
            pending: 8, summary_points: 16, lake_side: 25,
        }
    }
    assert_eq!(
        reset::<FortyCells>(&DroneSettings::default(), &ws),
        cap(CapacityError::PlanCells)
    );
    let shallow = with_planner(|p| p.max_depth = 3);
    assert_eq!(reset::<FortyCells>(&shallow, &ws), Ok(()));
    // One particle short of 100 queries x depth 4.
    qipp_core::profile! {
        struct FewParticles {
            real: f32,
            features_x: 14, features_y: 11, quantiles: 3,
            objective_points: 625, objective_side: 25, mj_window: 208,
            grid_side: 25, plan_cells: 41, depth: 4,
            action_nodes: 400, obs_nodes: 101, particles: 399,
            pending: 8, summary_points: 16, lake_side: 25,
        }
    }
    assert_eq!(
        reset::<FewParticles>(&DroneSettings::default(), &ws),
        cap(CapacityError::Particles)
    );
    assert_eq!(reset::<FewParticles>(&fewer, &ws), Ok(()));
}

/// A smooth test field value at pixel (i, j).
fn field(i: usize, j: usize) -> f64 {
    0.5 + 0.3 * ((i as f64) / 20.0).sin() * ((j as f64) / 17.0).cos()
}

/// Flies `steps` planning steps from the same start with the same seed; returns every
/// plan's next cell and Q bits, and the final estimate's bits.
fn fly<C: Capacity>(settings: &DroneSettings, steps: usize, seed: u64) -> Vec<u64> {
    let ws = Workspace::paper();
    // A shoreline: the left 10 raster columns are land.
    let mut mask = Mask::all_data(ws.raster.len());
    for j in 0..ws.raster.ny {
        for i in 0..10 {
            mask.set_no_data(ws.raster.index(i, j), true);
        }
    }
    let mut d: Box<Drone<C>> = Box::new(Drone::EMPTY);
    d.reset(settings, &ws, &mask, &CellSet::ALL, Cell::new(2, 12), seed)
        .unwrap();
    let image = |c: Cell| -> Vec<f64> { ws.footprint(c).map(|(i, j)| field(i, j)).collect() };
    let mut out = Vec::new();
    let mut tree: Box<PlanTree<C>> = Box::new(SearchTree::EMPTY);
    d.observe(&image(d.cell())).unwrap();
    for _ in 0..steps {
        let p = d.plan(&mut tree).unwrap();
        out.extend([p.next.col as u64, p.next.row as u64, p.q.to_bits()]);
        assert!(!p.tree_full);
        d.move_to(p.next).unwrap();
        d.observe(&image(d.cell())).unwrap();
    }
    let mut est = [0.0; 8];
    let q = d.estimate(&mut est).unwrap();
    out.extend(est[..q].iter().map(|v| v.to_bits()));
    out
}

#[test]
fn a_mission_that_fits_two_profiles_of_one_scalar_is_the_same_in_both() {
    for quantiles in [QuantileSet::quartiles(), QuantileSet::extrema()] {
        let s = DroneSettings {
            quantiles,
            ..DroneSettings::default()
        };
        assert_eq!(fly::<PaperF64>(&s, 6, 9), fly::<Host>(&s, 6, 9));
    }
}

/// The paper profile computes in `f32`: its first plan's Q is the `f64` one's to within
/// the search's Monte Carlo noise, and the search fits its tree. The imagined images'
/// draws are `f32` ones (the polar method), not the `f64` draws rounded, so the two
/// searches imagine different images from the same seed, and a single root Q moves by
/// its noise (measured over seeds 0..40: by up to 39 %). Their mean over the
/// 40 seeds is within 6 % (measured: +1.4 % for the quartiles, +3.5 % for the extrema);
/// whether that costs the estimate anything is `docs/results/paper-profile`'s question.
#[test]
fn the_f32_paper_profile_plans_as_the_f64_one_to_monte_carlo_noise() {
    for quantiles in [QuantileSet::quartiles(), QuantileSet::extrema()] {
        let s = DroneSettings {
            quantiles,
            ..DroneSettings::default()
        };
        let (mut sum32, mut sum64) = (0.0, 0.0);
        for seed in 0..40 {
            let (f32_run, f64_run) = (fly::<Paper>(&s, 1, seed), fly::<PaperF64>(&s, 1, seed));
            let (q32, q64) = (f64::from_bits(f32_run[2]), f64::from_bits(f64_run[2]));
            assert!(
                q32 > 0.0 && (q32 - q64).abs() <= 0.5 * q64.abs(),
                "seed {seed}: Q f32 {q32} vs f64 {q64}"
            );
            (sum32, sum64) = (sum32 + q32, sum64 + q64);
        }
        assert!(
            (sum32 - sum64).abs() <= 0.06 * sum64,
            "mean Q f32 {} vs f64 {}",
            sum32 / 40.0,
            sum64 / 40.0
        );
    }
}
