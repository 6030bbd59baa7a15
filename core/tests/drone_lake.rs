//! The drone on a lake larger than its planning window (`Drone::reset_lake`): the window
//! follows it, the drone never leaves the lake or its allowed cells, far frames go to
//! the summary only, and on a lake the window covers it is `Drone::reset`, bit for bit.

use qipp_core::capacity::{Capacity, CapacityError, Host};
use qipp_core::drone::{Drone, DroneError, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Lake, Mask, Workspace};
use qipp_core::ipp::CellSet;
use qipp_core::objective::{ObjectiveForm, ObjectiveSettings};
use qipp_core::pomcpow::{PomcpowSettings, SearchTree};
use qipp_core::wire::ObservationFrame;

/// A smooth field over the lake, by metres.
fn field(x: f64, y: f64) -> f64 {
    0.5 + 0.3 * (x / 40.0).sin() * (y / 33.0).cos()
}

/// The image over lake cell `cell`, in footprint order.
fn image(lake: &Lake, cell: Cell) -> Vec<f64> {
    lake.image_points(cell, core::iter::repeat_n(0.0, lake.image_pixels()))
        .map(|(x, y, _)| field(x, y))
        .collect()
}

/// Small searches: the tests check the mechanics, not the planner's quality.
fn settings(id: u8, budget: u16) -> DroneSettings {
    DroneSettings {
        id,
        budget,
        planner: PomcpowSettings {
            tree_queries: 12,
            ..PomcpowSettings::DEFAULT
        },
        policy: qipp_core::wire::Policy::AcceptUnsigned,
        ..DroneSettings::default()
    }
}

/// The paper's cell and camera on a `cols x rows` lake.
fn lake(cols: usize, rows: usize) -> Lake {
    Lake::new(3.2 * cols as f64, 2.4 * rows as f64, cols, rows, 5, 5).unwrap()
}

/// Flies `steps` steps: observe, plan, move. Returns the cells visited and the window
/// corners seen.
fn fly(d: &mut Drone, tree: &mut PlanTree, steps: usize) -> (Vec<Cell>, Vec<Cell>) {
    let lake = *d.lake();
    let (mut cells, mut corners) = (vec![d.cell()], vec![d.window().0]);
    for _ in 0..steps {
        d.observe(&image(&lake, d.cell())).unwrap();
        let plan = d.plan(tree).unwrap();
        d.move_to(plan.next).unwrap();
        cells.push(d.cell());
        corners.push(d.window().0);
    }
    (cells, corners)
}

#[test]
fn on_the_paper_lake_reset_lake_is_reset() {
    let ws = Workspace::paper();
    let s = settings(0, 8);
    let start = Cell::new(12, 12);
    let mut a = Box::new(<Drone>::EMPTY);
    a.reset(
        &s,
        &ws,
        &Mask::all_data(ws.raster.len()),
        &CellSet::ALL,
        start,
        9,
    )
    .unwrap();
    let mut b = Box::new(<Drone>::EMPTY);
    b.reset_lake(&s, &Lake::of_workspace(&ws), |_| true, start, 9)
        .unwrap();
    let mut tree: Box<PlanTree> = Box::new(PlanTree::<Host>::EMPTY);
    let (pa, _) = fly(&mut a, &mut tree, 8);
    let (pb, corners) = fly(&mut b, &mut tree, 8);
    assert_eq!(pa, pb);
    assert!(corners.iter().all(|c| *c == Cell::new(0, 0)));
    let (mut ea, mut eb) = ([0.0; 8], [0.0; 8]);
    let q = a.estimate(&mut ea).unwrap();
    b.estimate(&mut eb).unwrap();
    assert_eq!(ea[..q], eb[..q]);
    for (x, y) in [(5.0, 5.0), (40.0, 30.0), (70.0, 55.0)] {
        assert_eq!(
            a.belief().mean_at(x, y).to_bits(),
            b.belief().mean_at(x, y).to_bits()
        );
    }
}

/// A 640 m x 480 m lake (200 x 200 cells, 1000 x 1000 pixels: 64 times the paper's):
/// the window follows the drone, the drone stays on the lake and off the cells it may
/// not enter, and its belief near it is the field's.
#[test]
fn flies_a_lake_sixty_four_times_the_paper() {
    let lake = lake(200, 200);
    // A no-data island across the drone's way, at cell resolution.
    let island = |c: Cell| (100..104).contains(&c.col) && (90..110).contains(&c.row);
    let mut d = Box::new(<Drone>::EMPTY);
    let start = Cell::new(96, 100);
    d.reset_lake(&settings(0, 60), &lake, |c| !island(c), start, 3)
        .unwrap();
    let (_, ws) = d.window();
    assert_eq!((ws.cols, ws.rows), (25, 25));
    assert_eq!(d.window().0, Cell::new(84, 88));
    let mut tree: Box<PlanTree> = Box::new(PlanTree::<Host>::EMPTY);
    let (cells, corners) = fly(&mut d, &mut tree, 60);
    assert!(cells.iter().all(|c| lake.contains(*c) && !island(*c)));
    assert!(cells.windows(2).all(|w| w[0].manhattan(w[1]) == 1));
    let moves = corners.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(moves >= 1, "the window never moved: {cells:?}");
    assert_eq!(d.windowed().moves() as usize, moves + 1);
    // Where it has been lately, the belief is the field's.
    let last = *cells.last().unwrap();
    let (x, y) = lake.cell_centre_m(last);
    assert!(d.windowed().covers(x, y));
    let err = (d.belief().mean_at(x, y) - field(x, y)).abs();
    assert!(
        err < 0.05,
        "mean {} vs field {}",
        d.belief().mean_at(x, y),
        field(x, y)
    );
    assert_eq!(d.windowed().summary().count(), 60 * 25);
    let mut est = [0.0; 8];
    let q = d.estimate(&mut est).unwrap();
    assert!(est[..q].iter().all(|v| v.is_finite()));
}

/// A teammate's frame from the far side of the lake reaches the summary, not the window.
#[test]
fn far_frames_go_to_the_summary_only() {
    let lake = lake(200, 200);
    let mut d = Box::new(<Drone>::EMPTY);
    d.reset_lake(&settings(0, 5), &lake, |_| true, Cell::new(10, 10), 3)
        .unwrap();
    let far = Cell::new(190, 190);
    let f = ObservationFrame::from_values(1, 0, 0, far, 5, 5, &image(&lake, far)).unwrap();
    let before = d.belief().mean_at(20.0, 20.0).to_bits();
    d.receive(&f).unwrap();
    let mut est = [0.0; 8];
    d.estimate(&mut est).unwrap();
    assert_eq!(d.images(), 1);
    assert_eq!(d.windowed().summary().count(), 25);
    assert_eq!(d.belief().mean_at(20.0, 20.0).to_bits(), before);
    // A cell past the lake is refused.
    let past = ObservationFrame::from_values(1, 1, 0, Cell::new(200, 3), 5, 5, &[0.5; 25]);
    assert_eq!(d.receive(&past.unwrap()), Err(DroneError::BadImage));
}

#[test]
fn refuses_what_it_cannot_fly() {
    let mut d = Box::new(<Drone>::EMPTY);
    let big = Lake::new(900.0, 900.0, 255, 255, 5, 5).unwrap();
    let mut small = Box::new(Drone::<qipp_core::capacity::Paper>::EMPTY);
    let paper_side = qipp_core::capacity::Paper::LAKE_SIDE;
    let beyond = lake(paper_side + 1, 10);
    assert_eq!(
        small.reset_lake(&settings(0, 5), &beyond, |_| true, Cell::new(0, 0), 1),
        Err(DroneError::Capacity(CapacityError::LakeSide))
    );
    // At capacity: a lake of exactly LAKE_SIDE columns.
    let at = lake(paper_side, 10);
    assert_eq!(
        small.reset_lake(&settings(0, 5), &at, |_| true, Cell::new(0, 0), 1),
        Ok(())
    );
    assert!(d
        .reset_lake(&settings(0, 5), &big, |_| true, Cell::new(0, 0), 1)
        .is_ok());
    let lake = lake(200, 200);
    assert_eq!(
        d.reset_lake(&settings(0, 5), &lake, |c| c.col > 0, Cell::new(0, 4), 1),
        Err(DroneError::BadStart)
    );
    let measured = DroneSettings {
        objective: ObjectiveSettings {
            form: ObjectiveForm::Measured,
            ..ObjectiveSettings::default()
        },
        ..settings(0, 5)
    };
    assert_eq!(
        d.reset_lake(&measured, &lake, |_| true, Cell::new(5, 5), 1),
        Err(DroneError::MeasuredOnWindow)
    );
    let mut narrow = settings(0, 5);
    narrow.window.width_m = 44.0; // 14 cells against a 7-cell margin each side
    assert_eq!(
        d.reset_lake(&narrow, &lake, |_| true, Cell::new(5, 5), 1),
        Err(DroneError::WindowTooSmall)
    );
    // 25 cells of an 8-pixel camera: a 200-pixel window raster.
    let wide = Lake::new(640.0, 480.0, 200, 200, 8, 8).unwrap();
    assert_eq!(
        d.reset_lake(&settings(0, 5), &wide, |_| true, Cell::new(5, 5), 1),
        Err(DroneError::WindowTooLarge)
    );
    assert_eq!(
        Lake::new(900.0, 900.0, 256, 10, 5, 5),
        Err(qipp_core::geometry::GeometryError::LakeTooLarge)
    );
}
