//! Any bytes into a drone's radio receive path (`Drone::receive_bytes`): it never panics,
//! and a rejected frame never changes the belief. Frames signed with [`KEY`] by teammate
//! 1 are accepted (seeds in `corpus/frame_decode/`).
//!
//! Run: `cargo +nightly fuzz run drone_receive` in `fuzz/`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use qipp_core::drone::{Drone, DroneSettings};
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::ipp::CellSet;
use qipp_core::wire::MissionKey;
use std::sync::Mutex;

const KEY: MissionKey = MissionKey::new([0x5a; 32]);

static DRONE: Mutex<Option<Box<Drone>>> = Mutex::new(None);

fn fresh() -> Box<Drone> {
    let ws = Workspace::paper();
    let s = DroneSettings {
        id: 0,
        key: Some(KEY.clone()),
        team: 0b11,
        ..DroneSettings::default()
    };
    let mut d = Box::new(<Drone>::EMPTY);
    d.reset(
        &s,
        &ws,
        &Mask::all_data(ws.raster.len()),
        &CellSet::ALL,
        Cell::new(12, 12),
        1,
    )
    .expect("reset");
    d
}

fn fingerprint(d: &mut Drone) -> (u64, u64, usize) {
    let mut est = [0.0; 8];
    let _ = d.estimate(&mut est);
    (
        d.belief().mean_at(40.0, 30.0).to_bits(),
        est[0].to_bits(),
        d.images() as usize,
    )
}

fuzz_target!(|data: &[u8]| {
    let mut slot = DRONE.lock().unwrap_or_else(|e| e.into_inner());
    let d = slot.get_or_insert_with(fresh);
    let before = fingerprint(d);
    if d.receive_bytes(data).is_err() {
        assert_eq!(
            fingerprint(d),
            before,
            "a rejected frame changed the belief"
        );
    } else {
        // Accepted frames accumulate; start over now and then to keep runs fast.
        if d.images() > 64 {
            *d = fresh();
        }
    }
});
