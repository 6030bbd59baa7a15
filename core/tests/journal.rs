//! A drone rebuilt from its journal after losing its RAM plans and estimates exactly as
//! the drone that never rebooted, wherever the reboot falls; a torn last record, a full
//! log and another mission's log are handled as `journal` documents.

use qipp_core::drone::{Drone, DroneError, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::ipp::CellSet;
use qipp_core::journal::{Journal, JournalError, Mission, BOOT_RESERVE_RECORDS};
use qipp_core::objective::{ObjectiveForm, ObjectiveSettings};
use qipp_core::observation_log::{ObservationLog, RamFlash};
use qipp_core::pomcpow::SearchTree;
use qipp_core::wire::{MissionKey, ObservationFrame, Policy, Receiver, MAX_FRAME_LEN};

const KEY: MissionKey = MissionKey::new([7; 32]);
const SEED: u64 = 42;
const START: Cell = Cell::new(12, 12);
const BUDGET: u16 = 6;

type Flash = RamFlash<[u8; 16384], 4, 1024>;

fn mission() -> Mission {
    Mission {
        seed: SEED,
        id: 0,
        start: START,
        budget: BUDGET,
    }
}

fn fresh_drone() -> Box<Drone> {
    fresh_drone_in(ObjectiveForm::GpMean)
}

fn fresh_drone_in(form: ObjectiveForm) -> Box<Drone> {
    let ws = Workspace::paper();
    let settings = DroneSettings {
        id: 0,
        key: Some(KEY.clone()),
        team: 0b111,
        budget: BUDGET,
        objective: ObjectiveSettings {
            form,
            ..ObjectiveSettings::default()
        },
        ..DroneSettings::default()
    };
    let mut d = Box::new(<Drone>::EMPTY);
    d.reset(
        &settings,
        &ws,
        &Mask::all_data(ws.raster.len()),
        &CellSet::ALL,
        START,
        SEED,
    )
    .unwrap();
    d
}

fn field(i: usize, j: usize) -> f64 {
    0.5 + 0.3 * ((i as f64) / 20.0).sin() * ((j as f64) / 17.0).cos()
}

fn image(cell: Cell) -> Vec<f64> {
    let ws = Workspace::paper();
    ws.footprint(cell).map(|(i, j)| field(i, j)).collect()
}

/// Teammate `sender`'s signed frame of step `k`.
fn teammate_frame(sender: u8, k: usize) -> Vec<u8> {
    let cell = Cell::new(((3 + 5 * k) % 25) as u8, 4 + 6 * sender);
    let f = ObservationFrame::from_values(sender, k as u32, k as u16, cell, 5, 5, &image(cell))
        .unwrap();
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = f.encode_signed(&KEY, &mut buf).unwrap();
    buf[..n].to_vec()
}

/// What one step saw: the plan's cell and Q bits, and the frame the drone sent.
type StepLog = Vec<(Cell, u64, ObservationFrame)>;

/// One step of the mission: a plan, a move, two teammates' frames, every third step an
/// estimate (which absorbs the frames before the drone's own image, where otherwise the
/// next plan absorbs them after it), and an image.
fn step(j: &mut Journal<Flash>, d: &mut Drone, tree: &mut PlanTree, k: usize, log: &mut StepLog) {
    let p = j.plan(d, tree).unwrap();
    j.move_to(d, p.next).unwrap();
    for sender in [1, 2] {
        j.receive_bytes(d, &teammate_frame(sender, k)).unwrap();
    }
    if k % 3 == 2 {
        let mut out = [0.0; 8];
        j.estimate(d, &mut out).unwrap();
    }
    let frame = j.observe(d, &image(p.next)).unwrap();
    log.push((p.next, p.q.to_bits(), frame));
}

/// Signed bytes of the drone's frame, as its teammates receive them.
fn signed(frame: &ObservationFrame) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = frame.encode_signed(&KEY, &mut buf).unwrap();
    buf[..n].to_vec()
}

/// Estimate and belief bits.
fn fingerprint(d: &mut Drone) -> Vec<u64> {
    let mut est = [0.0; 8];
    let q = d.estimate(&mut est).unwrap();
    let mut out: Vec<u64> = est[..q].iter().map(|v| v.to_bits()).collect();
    for (x, y) in [(5.0, 5.0), (40.0, 30.0), (70.0, 55.0)] {
        out.push(d.belief().mean_at(x, y).to_bits());
        out.push(d.belief().variance_at(x, y).to_bits());
    }
    out.push(d.budget_left() as u64);
    out.push(((d.cell().col as u64) << 8) | d.cell().row as u64);
    out
}

#[test]
fn a_rebuilt_drone_plans_as_the_one_that_never_rebooted() {
    rebuilt_as_never_rebooted(ObjectiveForm::GpMean);
}

/// The same with the measured-values objective: its summary is rebuilt from the
/// journal's frames as the GP is.
#[test]
fn a_rebuilt_drone_with_the_measured_objective_plans_the_same() {
    rebuilt_as_never_rebooted(ObjectiveForm::Measured);
}

fn rebuilt_as_never_rebooted(form: ObjectiveForm) {
    // The drone that never reboots; the flash after each step.
    let mut d = fresh_drone_in(form);
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let mut j = Journal::start(Flash::ERASED, mission()).unwrap();
    j.observe(&mut d, &image(START)).unwrap();
    let (mut plans, mut flashes) = (StepLog::new(), vec![j.log().flash().clone()]);
    for k in 0..BUDGET as usize {
        step(&mut j, &mut d, &mut tree, k, &mut plans);
        flashes.push(j.log().flash().clone());
    }
    assert!(!j.stopped());
    let want = fingerprint(&mut d);

    // A reboot after each step: rebuilt from that flash, then the rest of the mission.
    for (r, flash) in flashes.into_iter().enumerate() {
        let mut again = fresh_drone_in(form);
        let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
        let (mut j, resumed) = Journal::resume(flash, mission(), &mut again, &mut tree).unwrap();
        assert_eq!(
            (resumed.plans, resumed.moves),
            (r as u32, r as u32),
            "reboot after step {r}"
        );
        assert_eq!(
            (resumed.images, resumed.frames),
            (r as u32 + 1, 2 * r as u32)
        );
        assert!(!resumed.log.dropped);
        // Its second life: boot epoch 1, in the drone and in its frames.
        assert_eq!(
            (resumed.boot, again.boot()),
            (1, 1),
            "reboot after step {r}"
        );
        // A frame it took before the reboot is still a replay.
        if r > 0 {
            assert_eq!(
                again.receive_bytes(&teammate_frame(1, 0)),
                Err(DroneError::Wire(qipp_core::wire::WireError::Replayed))
            );
        }
        let mut tail = StepLog::new();
        for k in r..BUDGET as usize {
            step(&mut j, &mut again, &mut tree, k, &mut tail);
        }
        // The same plans and frames as without the reboot, but for the epoch.
        for (got, want) in tail.iter().zip(&plans[r..]) {
            assert_eq!(got.2.boot, 1, "reboot after step {r}");
            assert_eq!((got.0, got.1), (want.0, want.1), "reboot after step {r}");
            assert_eq!(got.2.clone().with_boot(0), want.2, "reboot after step {r}");
        }
        assert_eq!(tail.len(), plans.len() - r);
        assert_eq!(fingerprint(&mut again), want, "reboot after step {r}");

        // A teammate that heard the first life takes every frame of the second, and
        // refuses a replay of any frame of the first.
        let mut mate = Receiver::new(Some(KEY), Policy::RequireSigned, 0b1);
        for (_, _, f) in &plans[..r] {
            mate.receive(&signed(f)).unwrap();
        }
        for (_, _, f) in &tail {
            mate.receive(&signed(f)).unwrap();
        }
        if r < plans.len() {
            for (_, _, f) in &plans {
                assert!(mate.receive(&signed(f)).is_err(), "reboot after step {r}");
            }
            assert_eq!(mate.counters().old_boot as usize, plans.len());
        }
    }
}

/// Each reboot moves the epoch on by one, stored in the log: three reboots in a row
/// give epochs 1, 2, 3, and replaying the log sets each one again (the own images of
/// every life replay to the frames first sent).
#[test]
fn each_reboot_is_a_new_boot_epoch() {
    let mut d = fresh_drone();
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let mut j = Journal::start(Flash::ERASED, mission()).unwrap();
    j.observe(&mut d, &image(START)).unwrap();
    let mut plans = StepLog::new();
    let mut flash = j.into_flash();
    for life in 1..=3u16 {
        let mut again = fresh_drone();
        let (mut j, resumed) = Journal::resume(flash, mission(), &mut again, &mut tree).unwrap();
        assert_eq!((resumed.boot, again.boot()), (life, life));
        step(&mut j, &mut again, &mut tree, life as usize - 1, &mut plans);
        assert_eq!(plans.last().unwrap().2.boot, life);
        flash = j.into_flash();
    }
    let epochs: Vec<u16> = plans.iter().map(|p| p.2.boot).collect();
    assert_eq!(epochs, [1, 2, 3]);
}

#[test]
fn a_torn_last_record_is_dropped_and_the_drone_goes_on() {
    let mut d = fresh_drone();
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let mut j = Journal::start(Flash::ERASED, mission()).unwrap();
    j.observe(&mut d, &image(START)).unwrap();
    let mut plans = StepLog::new();
    step(&mut j, &mut d, &mut tree, 0, &mut plans);
    let records = j.log().records();
    let end = j.log().used_bytes() as usize;
    let mut flash = j.into_flash();
    // The last record is the step's own image (84 bytes): power lost in its write.
    flash.bytes_mut()[end - 20..end].fill(0xFF);
    let mut again = fresh_drone();
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let (mut j, resumed) = Journal::resume(flash, mission(), &mut again, &mut tree).unwrap();
    assert!(resumed.log.dropped);
    assert_eq!(resumed.log.records, records - 1);
    assert_eq!((resumed.plans, resumed.moves, resumed.images), (1, 1, 1));
    // The image is taken again (the drone is where it was), and the mission goes on.
    assert_eq!(again.cell(), d.cell());
    let here = again.cell();
    j.observe(&mut again, &image(here)).unwrap();
    assert_eq!(fingerprint(&mut again), fingerprint(&mut d));
    step(&mut j, &mut again, &mut tree, 1, &mut plans);
}

#[test]
fn another_missions_log_is_refused() {
    let mut d = fresh_drone();
    let j = Journal::start(Flash::ERASED, mission()).unwrap();
    let flash = j.into_flash();
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let other = Mission {
        seed: SEED + 1,
        ..mission()
    };
    assert!(matches!(
        Journal::resume(flash.clone(), other, &mut d, &mut tree),
        Err(JournalError::OtherMission)
    ));
    assert!(matches!(
        Journal::resume(Flash::ERASED, mission(), &mut d, &mut tree),
        Err(JournalError::OtherMission)
    ));
    assert!(Journal::resume(flash, mission(), &mut d, &mut tree).is_ok());
}

#[test]
fn a_full_log_stops_the_journal_not_the_drone() {
    // 1 KiB: the mission, an image and the first steps, then full.
    let mut d = fresh_drone();
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let mut j = Journal::start(RamFlash::<[u8; 1024], 4, 512>::ERASED, mission()).unwrap();
    j.observe(&mut d, &image(START)).unwrap();
    let mut k = 0;
    while d.budget_left() > 0 {
        for sender in [1, 2] {
            j.receive_bytes(&mut d, &teammate_frame(sender, k)).unwrap();
        }
        let p = j.plan(&mut d, &mut tree).unwrap();
        j.move_to(&mut d, p.next).unwrap();
        j.observe(&mut d, &image(p.next)).unwrap();
        k += 1;
    }
    assert!(j.stopped());
    let records = j.log().records();
    // The rebuild replays what the log holds, and no more.
    let mut again = fresh_drone();
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let full = j.into_flash();
    let (_, resumed) = Journal::resume(full.clone(), mission(), &mut again, &mut tree).unwrap();
    assert_eq!(resumed.log.records, records);
    assert!(resumed.moves < BUDGET as u32);
    assert_eq!(again.budget_left(), BUDGET - resumed.moves as u16);

    // The reserve at the log's end keeps the epoch moving at each of at least
    // BOOT_RESERVE_RECORDS reboots after the log filled; then it stays where it is,
    // and the drone still resumes.
    let mut flash = full;
    let mut epochs = Vec::new();
    for _ in 0..60 {
        let mut again = fresh_drone();
        let (j, resumed) = Journal::resume(flash, mission(), &mut again, &mut tree).unwrap();
        assert_eq!(again.budget_left(), BUDGET - resumed.moves as u16);
        epochs.push(resumed.boot);
        flash = j.into_flash();
    }
    let moving = BOOT_RESERVE_RECORDS as usize + 1;
    assert_eq!(
        epochs[..moving],
        (1..=moving as u16).collect::<Vec<_>>()[..]
    );
    assert!(epochs.windows(2).all(|w| w[1] == w[0] || w[1] == w[0] + 1));
    assert_eq!(epochs[58], epochs[59], "the reserve ran out: {epochs:?}");
}

/// The record sizes core/README.md gives: the mission 28 bytes, an own 25-pixel image
/// 84, a signed teammate's frame 88, a plan and a move 16 each, a boot 16.
#[test]
fn record_sizes_are_as_documented() {
    let mut d = fresh_drone();
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let mut j = Journal::start(Flash::ERASED, mission()).unwrap();
    let mut used = j.log().used_bytes();
    assert_eq!(used, 28);
    let mut grew = |j: &Journal<Flash>| {
        let now = j.log().used_bytes();
        let d = now - used;
        used = now;
        d
    };
    j.observe(&mut d, &image(START)).unwrap();
    assert_eq!(grew(&j), 84);
    j.receive_bytes(&mut d, &teammate_frame(1, 0)).unwrap();
    assert_eq!(grew(&j), 88);
    let p = j.plan(&mut d, &mut tree).unwrap();
    assert_eq!(grew(&j), 16);
    j.move_to(&mut d, p.next).unwrap();
    assert_eq!(grew(&j), 16);
    let mut again = fresh_drone();
    let (j, _) = Journal::resume(j.into_flash(), mission(), &mut again, &mut tree).unwrap();
    assert_eq!(grew(&j), 16);
}

/// At epoch `u16::MAX` the epoch cannot move on: the drone resumes in it, the journal
/// says it stopped (as when the reserve is used up), and a later resume stays there.
#[test]
fn the_last_boot_epoch_is_kept_and_the_drone_still_resumes() {
    type Big = RamFlash<Vec<u8>, 4, 4096>;
    let j = Journal::start(Big::new(vec![0xFF; 1 << 21]), mission()).unwrap();
    // The log as 65,535 reboots leave it: boot records (the journal's kind 8, the
    // epoch as u16 LE) 1 to u16::MAX after the mission.
    let (mut log, _) = ObservationLog::open(j.into_flash(), |_| {}).unwrap();
    for epoch in 1..=u16::MAX {
        log.append(8, &epoch.to_le_bytes()).unwrap();
    }
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let mut flash = log.into_flash();
    for _ in 0..2 {
        let mut d = fresh_drone();
        let (j, resumed) = Journal::resume(flash, mission(), &mut d, &mut tree).unwrap();
        assert_eq!((resumed.boot, d.boot()), (u16::MAX, u16::MAX));
        assert!(j.stopped());
        flash = j.into_flash();
    }
}
