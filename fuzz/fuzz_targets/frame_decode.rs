//! Any bytes into the observation-frame decoders: they never panic, and whatever they
//! accept re-encodes to exactly the same bytes and decodes to the same frame.
//!
//! Run: `cargo +nightly fuzz run frame_decode` in `fuzz/` (seeds in
//! `corpus/frame_decode/`, signed with [`KEY`]).
#![no_main]

use libfuzzer_sys::fuzz_target;
use qipp_core::wire::{
    Frame, MissionKey, ObservationFrame, Policy, Receiver, ALL_DRONES, MAX_FRAME_LEN,
};

/// The key the seed corpus is signed with (`0x5a` x 32, as in `core/tests/wire.rs`).
const KEY: MissionKey = MissionKey::new([0x5a; 32]);

fuzz_target!(|data: &[u8]| {
    let _ = ObservationFrame::decode(data);
    for (key, policy) in [
        (Some(&KEY), Policy::RequireSigned),
        (Some(&KEY), Policy::AcceptUnsigned),
        (None, Policy::AcceptUnsigned),
    ] {
        let Ok(frame) = ObservationFrame::decode_verified(data, key, policy) else {
            continue;
        };
        let signed = Frame::new_checked(data)
            .map(|f| f.is_signed())
            .unwrap_or(false);
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = if signed {
            frame.encode_signed(&KEY, &mut buf)
        } else {
            frame.encode(&mut buf)
        }
        .expect("an accepted frame re-encodes");
        assert_eq!(&buf[..n], data, "accepted frames are canonical");
        let again = ObservationFrame::decode_verified(&buf[..n], key, policy)
            .expect("a re-encoded frame decodes");
        assert_eq!(again, frame);
    }
    // The receive path: twice, so the second is a replay whenever the first passed.
    let mut rx = Receiver::new(Some(KEY), Policy::AcceptUnsigned, ALL_DRONES);
    let first = rx.receive(data);
    let second = rx.receive(data);
    assert!(first.is_err() || second.is_err());
    assert_eq!(rx.counters().accepted + rx.counters().dropped(), 2);
});
