//! The team share's reward weights: the Voronoi regions of the team's starts, the
//! weight outside them, the refusals, and that no share plans as the paper's drone.

use qipp_core::config::MAX_DRONES;
use qipp_core::geometry::{Cell, Workspace};
use qipp_core::ipp::{ShareError, TeamShare};

/// The weight of an image at `cell` of the paper's lake (3.2 m x 2.4 m cells).
fn at(share: &TeamShare, col: u8, row: u8) -> f64 {
    share.weight_at(&Workspace::paper(), Cell::new(col, row))
}

#[test]
fn inside_the_own_region_weighs_one_outside_the_weight() {
    let w = TeamShare::weight_only(0.25).unwrap();
    // Two starts 10 cells apart along x: the bisector is the column between, 7.
    let starts = [Cell::new(2, 12), Cell::new(12, 12)];
    let s0 = w.with_team(&starts, 0).unwrap();
    let s1 = w.with_team(&starts, 1).unwrap();
    assert_eq!(at(&s0, 6, 0), 1.0);
    assert_eq!(at(&s0, 8, 24), 0.25);
    assert_eq!(at(&s1, 6, 0), 0.25);
    assert_eq!(at(&s1, 8, 24), 1.0);
    // A tie goes to the lower index, as the partitioned regions' do.
    assert_eq!(at(&s0, 7, 12), 1.0);
    assert_eq!(at(&s1, 7, 12), 0.25);
}

#[test]
fn no_team_or_weight_one_weighs_everything_one() {
    assert_eq!(at(&TeamShare::NONE, 24, 0), 1.0);
    let alone = TeamShare::weight_only(0.0).unwrap();
    assert_eq!(at(&alone, 5, 5), 1.0);
    let one = alone.with_team(&[Cell::new(0, 0)], 0).unwrap();
    assert_eq!(at(&one, 24, 24), 1.0);
    let full = TeamShare::weight_only(1.0)
        .unwrap()
        .with_team(&[Cell::new(0, 0), Cell::new(24, 24)], 0)
        .unwrap();
    assert_eq!(at(&full, 24, 24), 1.0);
}

#[test]
fn bad_weights_and_teams_are_refused() {
    for w in [-0.1, 1.5, f32::NAN, f32::INFINITY] {
        assert_eq!(TeamShare::weight_only(w), Err(ShareError::BadWeight));
    }
    let w = TeamShare::weight_only(0.5).unwrap();
    assert_eq!(w.with_team(&[], 0), Err(ShareError::BadTeam));
    assert_eq!(w.with_team(&[Cell::new(0, 0)], 1), Err(ShareError::BadTeam));
    let too_many = [Cell::new(1, 1); MAX_DRONES + 1];
    assert_eq!(w.with_team(&too_many, 0), Err(ShareError::BadTeam));
    // At capacity: a team of MAX_DRONES is taken, its last drone owns its own start.
    let starts: Vec<Cell> = (0..MAX_DRONES).map(|k| Cell::new(k as u8, 0)).collect();
    let last = w.with_team(&starts, MAX_DRONES - 1).unwrap();
    assert_eq!(at(&last, (MAX_DRONES - 1) as u8, 0), 1.0);
    assert_eq!(at(&last, 0, 0), 0.5);
}

mod flown {
    use qipp_core::drone::{Drone, DroneSettings, PlanTree, Solver};
    use qipp_core::geometry::{Cell, Mask, Workspace};
    use qipp_core::ipp::{CellSet, TeamShare};
    use qipp_core::pomcpow::SearchTree;

    /// A drone of `solver` at the lake's centre with a teammate two cells to its right
    /// (the bisector on the cell between them, which a tie gives to it), `share`
    /// weighted `outside_weight` (`None`: no share at all); the cells it moves to in
    /// `steps` steps over a smooth field.
    fn fly(solver: Solver, outside_weight: Option<f32>, steps: usize) -> Vec<Cell> {
        let ws = Workspace::paper();
        let (me, mate) = (Cell::new(12, 12), Cell::new(14, 12));
        let share = match outside_weight {
            Some(w) => TeamShare::weight_only(w)
                .unwrap()
                .with_team(&[me, mate], 0)
                .unwrap(),
            None => TeamShare::NONE,
        };
        let settings = DroneSettings {
            solver,
            budget: steps as u16,
            share,
            ..DroneSettings::default()
        };
        let mut d = Box::new(<Drone>::EMPTY);
        let mask = Mask::all_data(ws.raster.len());
        d.reset(&settings, &ws, &mask, &CellSet::ALL, me, 7)
            .unwrap();
        let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
        let mut cells = Vec::new();
        for _ in 0..steps {
            let next = d.plan(&mut tree).unwrap().next;
            d.move_to(next).unwrap();
            let img: Vec<f64> = ws
                .footprint(next)
                .map(|(i, j)| 0.5 + 0.3 * (i as f64 / 9.0).sin() * (j as f64 / 7.0).cos())
                .collect();
            d.observe(&img).unwrap();
            cells.push(next);
        }
        cells
    }

    #[test]
    fn a_zero_weight_keeps_a_greedy_drone_in_its_share() {
        let inside = |c: &Cell| c.col <= 13;
        let shared = fly(Solver::Greedy, Some(0.0), 10);
        assert!(shared.iter().all(inside), "left its share: {shared:?}");
        // Without the share the same drone crosses the bisector (so the test can fail).
        let free = fly(Solver::Greedy, Some(1.0), 10);
        assert!(!free.iter().all(inside), "never crossed: {free:?}");
    }

    #[test]
    fn weight_one_plans_as_no_share_bit_for_bit() {
        for solver in [Solver::Greedy, Solver::Pomcpow] {
            assert_eq!(fly(solver, Some(1.0), 6), fly(solver, None, 6));
        }
    }
}
