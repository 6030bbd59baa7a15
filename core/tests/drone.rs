//! The onboard agent: the receive path (forged, replayed, bit-flipped, duplicated and
//! reordered frames), planning determinism, the GP at capacity and under abuse.

use proptest::prelude::*;
use qipp_core::capacity::{Capacity, Host};
use qipp_core::drone::{Drone, DroneError, DroneSettings, PlanTree};
use qipp_core::pomcpow::SearchTree;

const MAX_PENDING: usize = Host::PENDING;
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::gp::{GpError, GpSettings, SparseGp};
use qipp_core::ipp::CellSet;
use qipp_core::wire::{MissionKey, ObservationFrame, Policy, WireError, MAX_FRAME_LEN};

const KEY: MissionKey = MissionKey::new([7; 32]);

fn settings(id: u8) -> DroneSettings {
    DroneSettings {
        id,
        key: Some(KEY.clone()),
        team: 0b111,
        budget: 15,
        ..DroneSettings::default()
    }
}

fn drone(id: u8) -> Box<Drone> {
    let ws = Workspace::paper();
    let mut d = Box::new(<Drone>::EMPTY);
    d.reset(
        &settings(id),
        &ws,
        &Mask::all_data(ws.raster.len()),
        &CellSet::ALL,
        Cell::new(12, 12),
        42,
    )
    .unwrap();
    d
}

/// A smooth test field value at pixel (i, j).
fn field(i: usize, j: usize) -> f64 {
    0.5 + 0.3 * ((i as f64) / 20.0).sin() * ((j as f64) / 17.0).cos()
}

fn image(ws: &Workspace, cell: Cell) -> Vec<f64> {
    ws.footprint(cell).map(|(i, j)| field(i, j)).collect()
}

/// Frames from teammate `sender` at cells along a row, signed with `key`.
fn frames(sender: u8, n: usize, key: &MissionKey) -> Vec<Vec<u8>> {
    let ws = Workspace::paper();
    (0..n)
        .map(|k| {
            let cell = Cell::new(((3 + 2 * k) % 25) as u8, 4 + sender);
            let f = ObservationFrame::from_values(
                sender,
                k as u32,
                k as u16,
                cell,
                5,
                5,
                &image(&ws, cell),
            )
            .unwrap();
            let mut buf = [0u8; MAX_FRAME_LEN];
            let len = f.encode_signed(key, &mut buf).unwrap();
            buf[..len].to_vec()
        })
        .collect()
}

/// A fingerprint of the belief: the bits of the drone's estimate and of the mean at a
/// few points.
fn fingerprint(d: &mut Drone) -> Vec<u64> {
    let mut est = [0.0; 8];
    let q = d.estimate(&mut est).unwrap();
    let mut out: Vec<u64> = est[..q].iter().map(|v| v.to_bits()).collect();
    for (x, y) in [(5.0, 5.0), (40.0, 30.0), (70.0, 55.0)] {
        out.push(d.belief().mean_at(x, y).to_bits());
        out.push(d.belief().variance_at(x, y).to_bits());
    }
    out
}

#[test]
fn duplicates_and_reordering_change_nothing() {
    let (a, b) = (frames(1, 5, &KEY), frames(2, 5, &KEY));
    let mut in_order = drone(0);
    for f in a.iter().chain(&b) {
        in_order.receive_bytes(f).unwrap();
    }
    let reference = fingerprint(&mut in_order);

    let mut shuffled = drone(0);
    let order = [7, 2, 9, 0, 4, 1, 8, 3, 6, 5];
    let all: Vec<&Vec<u8>> = a.iter().chain(&b).collect();
    for &k in &order {
        shuffled.receive_bytes(all[k]).unwrap();
        // Every frame a second time: the replay window drops it and counts it.
        assert_eq!(
            shuffled.receive_bytes(all[k]),
            Err(DroneError::Wire(WireError::Replayed))
        );
    }
    assert_eq!(shuffled.rx_counters().replayed, 10);
    assert_eq!(
        fingerprint(&mut shuffled),
        reference,
        "reordered + duplicated delivery differs"
    );
}

#[test]
fn forged_replayed_and_bit_flipped_frames_are_rejected_and_change_nothing() {
    let mut d = drone(0);
    let prior = fingerprint(&mut d);
    let good = frames(1, 1, &KEY).remove(0);
    // Forged: a stranger's key.
    let forged = frames(1, 1, &MissionKey::new([9; 32])).remove(0);
    assert_eq!(
        d.receive_bytes(&forged),
        Err(DroneError::Wire(WireError::BadMac))
    );
    // Every single-bit flip of a good frame.
    for bit in 0..good.len() * 8 {
        let mut f = good.clone();
        f[bit / 8] ^= 1 << (bit % 8);
        assert!(
            d.receive_bytes(&f).is_err(),
            "bit {bit} flipped was accepted"
        );
    }
    // Unknown sender (not in the team mask 0b111).
    let stranger = frames(5, 1, &KEY).remove(0);
    assert_eq!(
        d.receive_bytes(&stranger),
        Err(DroneError::Wire(WireError::UnknownSender))
    );
    assert_eq!(
        fingerprint(&mut d),
        prior,
        "a rejected frame changed the belief"
    );
    let c = *d.rx_counters();
    assert_eq!(c.accepted, 0);
    assert_eq!(c.bad_mac, 1);
    assert!(c.bad_crc >= (good.len() * 8 - 64) as u32, "{c:?}");
    // The good one, then its replay.
    d.receive_bytes(&good).unwrap();
    assert_eq!(
        d.receive_bytes(&good),
        Err(DroneError::Wire(WireError::Replayed))
    );
    assert_ne!(fingerprint(&mut d), prior);
}

#[test]
fn unsigned_frames_only_by_explicit_setting() {
    let ws = Workspace::paper();
    let cell = Cell::new(3, 3);
    let f = ObservationFrame::from_values(1, 0, 0, cell, 5, 5, &image(&ws, cell)).unwrap();
    let mut buf = [0u8; MAX_FRAME_LEN];
    let len = f.encode(&mut buf).unwrap();
    let mut d = drone(0);
    assert_eq!(
        d.receive_bytes(&buf[..len]),
        Err(DroneError::Wire(WireError::Unsigned))
    );
    let mut open = Box::new(<Drone>::EMPTY);
    let s = DroneSettings {
        key: None,
        policy: Policy::AcceptUnsigned,
        team: 0b11,
        ..DroneSettings::default()
    };
    open.reset(
        &s,
        &ws,
        &Mask::all_data(ws.raster.len()),
        &CellSet::ALL,
        Cell::new(0, 0),
        1,
    )
    .unwrap();
    open.receive_bytes(&buf[..len]).unwrap();
    assert_eq!(open.rx_counters().accepted, 1);
}

#[test]
fn a_full_pending_queue_is_absorbed_not_lost() {
    let mut d = drone(0);
    let fs = frames(1, MAX_PENDING + 3, &KEY);
    for f in &fs {
        d.receive_bytes(f).unwrap();
    }
    assert_eq!(d.pending(), 3);
    let mut est = [0.0; 8];
    d.estimate(&mut est).unwrap();
    assert_eq!(d.pending(), 0);
    assert_eq!(d.images(), (MAX_PENDING + 3) as u32);
}

#[test]
fn planning_is_deterministic_and_moves_to_a_neighbour() {
    let ws = Workspace::paper();
    let run = || {
        let mut d = drone(0);
        let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
        let mut path = vec![d.cell()];
        d.observe(&image(&ws, d.cell())).unwrap();
        while d.budget_left() > 10 {
            let p = d.plan(&mut tree).unwrap();
            assert_eq!(p.next.manhattan(d.cell()), 1);
            d.move_to(p.next).unwrap();
            d.observe(&image(&ws, d.cell())).unwrap();
            path.push(d.cell());
        }
        (path, fingerprint(&mut d))
    };
    assert_eq!(run(), run());
}

#[test]
fn moves_and_budget_are_checked() {
    let mut d = drone(0);
    assert_eq!(d.move_to(Cell::new(14, 12)), Err(DroneError::BadMove));
    assert_eq!(d.observe(&[0.5; 3]), Err(DroneError::BadImage));
    let ws = Workspace::paper();
    let mut one = Box::new(<Drone>::EMPTY);
    let s = DroneSettings {
        budget: 1,
        ..settings(0)
    };
    one.reset(
        &s,
        &ws,
        &Mask::all_data(ws.raster.len()),
        &CellSet::ALL,
        Cell::new(0, 0),
        1,
    )
    .unwrap();
    one.move_to(Cell::new(1, 0)).unwrap();
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    assert_eq!(one.plan(&mut tree), Err(DroneError::BudgetSpent));
    assert_eq!(one.move_to(Cell::new(2, 0)), Err(DroneError::BudgetSpent));
    let mut bad = Box::new(<Drone>::EMPTY);
    assert_eq!(
        bad.reset(
            &s,
            &ws,
            &Mask::all_data(ws.raster.len()),
            &CellSet::ALL,
            Cell::new(30, 0),
            1
        ),
        Err(DroneError::BadStart)
    );
}

#[test]
fn gp_after_ten_thousand_images_is_correct_and_the_same_size() {
    // A drone flying for hours: 10,000 images at random cells of a smooth field. The
    // posterior mean must converge to the field, variances stay in [0, s2], and the
    // type's size is what it was (memory fixed at compile time).
    let ws = Workspace::paper();
    let size_before = core::mem::size_of::<SparseGp>();
    let mut gp = Box::new(<SparseGp>::EMPTY);
    gp.reset(
        GpSettings {
            prior_mean: 0.5,
            ..GpSettings::default()
        },
        80.0,
        60.0,
    )
    .unwrap();
    let mut state = 12345u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for _ in 0..10_000 {
        let cell = Cell::new((next() % 25) as u8, (next() % 25) as u8);
        let pts: Vec<(f64, f64, f64)> = ws
            .footprint(cell)
            .map(|(i, j)| (ws.raster.x_m(i), ws.raster.y_m(j), field(i, j)))
            .collect();
        gp.absorb_points(&pts).unwrap();
    }
    assert_eq!(gp.absorbed(), 250_000);
    assert_eq!(core::mem::size_of::<SparseGp>(), size_before);
    let mut worst = 0.0f64;
    for j in (0..125).step_by(7) {
        for i in (0..125).step_by(7) {
            let (x, y) = (ws.raster.x_m(i), ws.raster.y_m(j));
            worst = worst.max((gp.mean_at(x, y) - field(i, j)).abs());
            let v = gp.variance_at(x, y);
            assert!((0.0..1e-3).contains(&v), "variance {v} at ({x}, {y})");
        }
    }
    assert!(worst < 0.01, "mean error {worst} after 10,000 images");
}

#[test]
fn gp_handles_near_duplicates_and_rejects_extremes() {
    let mut gp = Box::new(<SparseGp>::EMPTY);
    gp.reset(GpSettings::default(), 80.0, 60.0).unwrap();
    // 1,000 measurements of nearly the same point: the information form stays SPD.
    let pts: Vec<(f64, f64, f64)> = (0..1000)
        .map(|k| (40.0 + 1e-12 * k as f64, 30.0, 0.7))
        .collect();
    gp.absorb_points(&pts).unwrap();
    assert!((gp.mean_at(40.0, 30.0) - 0.7).abs() < 1e-3);
    assert!(gp.variance_at(40.0, 30.0) >= 0.0);
    let before = (gp.mean_at(10.0, 10.0).to_bits(), gp.absorbed());
    for bad in [
        (f64::NAN, 1.0, 0.5),
        (1.0, f64::INFINITY, 0.5),
        (1.0, 1.0, f64::INFINITY),
    ] {
        assert_eq!(
            gp.absorb_points(&[(1.0, 1.0, 0.5), bad]),
            Err(GpError::NotFinite)
        );
    }
    assert_eq!(
        gp.absorb_points(&[(1.0, 1.0, 1e300)]),
        Err(GpError::OutOfRange)
    );
    assert_eq!(
        gp.absorb_points(&[(1e300, 1.0, 0.5)]),
        Err(GpError::OutOfRange)
    );
    assert_eq!(
        (gp.mean_at(10.0, 10.0).to_bits(), gp.absorbed()),
        before,
        "a rejected batch changed the belief"
    );
    // NaN values are no-data: skipped, not errors.
    assert_eq!(gp.absorb_points(&[(1.0, 1.0, f64::NAN)]), Ok(0));
    // Settings that cannot work are typed errors.
    assert_eq!(
        gp.reset(
            GpSettings {
                lengthscale_m: 2.0,
                ..GpSettings::default()
            },
            80.0,
            60.0
        ),
        Err(GpError::SpacingTooCoarse)
    );
    assert_eq!(
        gp.reset(
            GpSettings {
                noise_sd: 0.0,
                ..GpSettings::default()
            },
            80.0,
            60.0
        ),
        Err(GpError::BadSettings)
    );
    assert_eq!(
        gp.reset(
            GpSettings {
                features_x: 99,
                ..GpSettings::default()
            },
            80.0,
            60.0
        ),
        Err(GpError::TooManyFeatures)
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// The receive path on arbitrary bytes (and on mutations of a valid frame) never
    /// panics and never changes the belief unless it accepts a frame.
    #[test]
    fn receive_path_never_panics_or_changes_on_garbage(bytes in proptest::collection::vec(any::<u8>(), 0..200), flips in proptest::collection::vec((0usize..74, any::<u8>()), 0..4)) {
        let mut d = drone(0);
        let before = fingerprint(&mut d);
        let r = d.receive_bytes(&bytes);
        prop_assert!(r.is_err());
        let original = frames(1, 1, &KEY).remove(0);
        let mut good = original.clone();
        for (at, x) in &flips {
            if let Some(b) = good.get_mut(*at) {
                *b ^= x;
            }
        }
        // Two flips of one byte by the same value cancel: compare the bytes.
        let changed = good != original;
        let r = d.receive_bytes(&good);
        if changed {
            prop_assert!(r.is_err());
            prop_assert_eq!(fingerprint(&mut d), before);
        }
    }
}
