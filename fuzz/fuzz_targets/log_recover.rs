//! Any bytes as the flash an observation log is opened from: opening never panics,
//! every record it hands over is whole (its payload within the limit, sequence numbers
//! 0, 1, 2, ...), and the log it opens then takes records and gives them all back on
//! the next open: after any power loss or corruption the drone's log goes on.
//!
//! Run: `bash fuzz/run.sh` (every target), or the `log_recover` binary it builds.
#![no_main]

use libfuzzer_sys::fuzz_target;
use qipp_core::observation_log::{LogError, ObservationLog, RamFlash, MAX_PAYLOAD};

/// 4 sectors of 512 bytes, 4-byte words: small enough that inputs cover it.
type Flash = RamFlash<[u8; 2048], 4, 512>;

fuzz_target!(|data: &[u8]| {
    let mut flash = Flash::ERASED;
    let n = data.len().min(2048);
    flash.bytes_mut()[..n].copy_from_slice(&data[..n]);
    let mut seen: Vec<(u32, u8, Vec<u8>)> = Vec::new();
    let (mut log, rec) = ObservationLog::open(flash, |r| {
        assert!(r.payload.len() <= MAX_PAYLOAD);
        seen.push((r.seq, r.kind, r.payload.to_vec()));
    })
    .expect("a RamFlash has the log's geometry");
    assert_eq!(rec.records as usize, seen.len());
    for (i, (seq, _, _)) in seen.iter().enumerate() {
        assert_eq!(*seq as usize, i);
    }
    // The log goes on after whatever it found.
    for k in 0..3u8 {
        let payload = [k; 40];
        match log.append(k, &payload) {
            Ok(seq) => {
                assert_eq!(seq as usize, seen.len());
                seen.push((seq, k, payload.to_vec()));
            }
            Err(LogError::Full) => break,
            Err(e) => panic!("append after recovery: {e:?}"),
        }
    }
    let mut again = Vec::new();
    ObservationLog::open(log.into_flash(), |r| {
        again.push((r.seq, r.kind, r.payload.to_vec()))
    })
    .expect("reopen");
    assert_eq!(again, seen);
});
