//! The windowed belief of a lake larger than the paper's on a Cortex-M: a
//! `WindowedGp<Paper>` (the paper's 14 x 11-feature sparse GP over an 80 m x 60 m window,
//! a 256-point summary) follows a 102-image flight over a 640 m x 480 m lake (64 times the
//! paper's area), and logs the instructions an image, a window move and a prediction
//! take, and its memory.
//!
//! The flight (the same as host-sim's check of these numbers, `tests/firmware_qemu.rs`):
//! from (20, 240) m, 50 cells east, 6 north, 45 west, cells of 3.2 m x 2.4 m; each image
//! 5 x 5 pixels of 0.64 m x 0.48 m, valued `0.5 + 0.3 sin(x / 25) cos(y / 30)` plus
//! noise `0.05 N(0, 1)` from `qipp_core::rng::stream(99, image)`.
//!
//! Lines starting with `@` are for machines; f64 values are logged with their exact
//! bits.
#![no_std]
#![no_main]
// The only `unsafe` is inside `cortex_m::singleton!` (the one static belief).
#![deny(unsafe_code)]

use qipp_core::capacity::Paper;
use qipp_core::gp::{GpSettings, WindowSettings, WindowedGp};
use qipp_core::rng::{standard_normal, stream};
use qipp_firmware_example::{self as fw, memory, Counter};

/// The belief: the paper's sparse GP over a window and the default summary.
type Belief = WindowedGp<Paper>;

/// The lake, metres: 200 x 200 cells of the paper's 3.2 m x 2.4 m.
const LAKE_M: (f64, f64) = (640.0, 480.0);

/// Images in the flight.
const IMAGES: usize = 102;

/// The flight's image centres, metres.
fn centre(t: usize) -> (f64, f64) {
    let (x0, y0) = (20.0, 240.0);
    match t {
        0..=50 => (x0 + 3.2 * t as f64, y0),
        51..=56 => (x0 + 3.2 * 50.0, y0 + 2.4 * (t - 50) as f64),
        _ => (x0 + 3.2 * (50 - (t - 56)) as f64, y0 + 2.4 * 6.0),
    }
}

/// Image `t`'s pixel `k` (row-major 5 x 5) with its noisy value.
fn pixel(t: usize, k: usize, noise: f64) -> (f64, f64, f64) {
    let (cx, cy) = centre(t);
    let x = cx + 0.64 * ((k % 5) as f64 - 2.0);
    let y = cy + 0.48 * ((k / 5) as f64 - 2.0);
    let v = 0.5 + 0.3 * libm::sin(x / 25.0) * libm::cos(y / 30.0);
    (x, y, v + 0.05 * noise)
}

#[cortex_m_rt::entry]
fn main() -> ! {
    let mut counter = fw::start_counter();
    let Some(belief) = cortex_m::singleton!(: Belief = Belief::EMPTY) else {
        defmt::panic!("belief taken twice")
    };
    if let Err(e) = belief.reset(GpSettings::default(), WindowSettings::default(), LAKE_M) {
        defmt::panic!("reset: {}", e)
    }
    let (mut absorb, mut moves) = ([0u64; IMAGES], [0u64; IMAGES]);
    let (mut n_absorb, mut n_moves) = (0, 0);
    for t in 0..IMAGES {
        let (x, y) = centre(t);
        let before = counter.read();
        let moved = match belief.follow(x, y) {
            Ok(m) => m,
            Err(e) => defmt::panic!("follow: {}", e),
        };
        let after_move = counter.read();
        if moved {
            moves[n_moves] = after_move - before;
            n_moves += 1;
        }
        let mut noise = [0.0; 25];
        let mut rng = stream(99, t as u64);
        noise
            .iter_mut()
            .for_each(|n| *n = standard_normal(&mut rng));
        let points = (0..25).map(|k| pixel(t, k, noise[k]));
        let start = counter.read();
        if let Err(e) = belief.absorb_image(points) {
            defmt::panic!("absorb: {}", e)
        }
        absorb[n_absorb] = counter.read() - start;
        n_absorb += 1;
    }
    let (x, y) = centre(IMAGES - 1);
    let start = counter.read();
    let mean = belief.mean_at(x, y);
    let mean_count = counter.read() - start;
    let start = counter.read();
    let var = belief.variance_at(x, y);
    let var_count = counter.read() - start;
    defmt::info!(
        "@window moves {=u32} summary {=usize} points, {=u32} coarsenings",
        belief.moves(),
        belief.summary().points().len(),
        belief.summary().coarsenings()
    );
    defmt::info!(
        "@result mean {=f64} bits {=u64:#018x} variance {=f64} bits {=u64:#018x}",
        mean,
        mean.to_bits(),
        var,
        var.to_bits()
    );
    let move_max = moves[..n_moves].iter().copied().max().unwrap_or(0);
    let absorb_max = absorb[..n_absorb].iter().copied().max().unwrap_or(0);
    defmt::info!(
        "@timing image median {=u64} max {=u64}; move median {=u64} max {=u64} ({=usize}); mean {=u64} variance {=u64} {=str}",
        fw::median(&mut absorb[..n_absorb]),
        absorb_max,
        fw::median(&mut moves[..n_moves]),
        move_max,
        n_moves,
        mean_count,
        var_count,
        Counter::UNIT
    );
    let s = memory::sections();
    let stack = memory::stack_use();
    defmt::info!(
        "@memory flash {=u32}, static-ram {=u32}, stack-peak {=u32} of {=u32} reserved, belief {=usize}",
        s.flash(),
        s.static_ram(),
        stack.peak,
        stack.reserved,
        core::mem::size_of::<Belief>()
    );
    fw::exit()
}
