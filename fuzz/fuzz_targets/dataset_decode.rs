//! Any bytes into the dataset readers (NumPy `.npy`, TIFF, PNG, as `qipp` reads a file):
//! each returns a grid or an error, never panics (the TIFF and PNG decoders are not
//! ours; their panics must come back as errors), and a grid it returns fits onto the
//! paper's raster without a panic.
//!
//! Run: `bash fuzz/run.sh` (every target). Seeds: the readers' test fixtures
//! (`corpus/dataset_decode/seed-*`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use qipp_sim::dataset::{fit, read_npy, read_png, read_tiff, Channel, Fit};

fuzz_target!(|data: &[u8]| {
    // The readers turn a decoder's panic into an error (catch_unwind); the default
    // hook would print each such panic, so keep the log quiet. A panic anywhere else
    // still reaches the fuzzer, which catches it as a crash.
    std::panic::set_hook(Box::new(|_| {}));
    let grids = [
        read_npy(data, "fuzz.npy", None),
        read_npy(data, "fuzz.npy", Some(0.0)),
        read_tiff(data, "fuzz.tif", None, None),
        read_tiff(data, "fuzz.tif", Some(2), Some(-9999.0)),
        read_png(data, "fuzz.png", None, None),
        read_png(data, "fuzz.png", Some(Channel::R), Some(0.0)),
    ];
    for raw in grids.into_iter().flatten() {
        let window = Fit::Crop {
            row0: 1,
            col0: 1,
            rows: 3,
            cols: 3,
        };
        for how in [Fit::Stretch, window] {
            let _ = fit(&raw, 125, 125, how);
        }
    }
});
