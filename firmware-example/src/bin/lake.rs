//! A drone flies a lake 64 times the paper's on a Cortex-M: `Drone<PaperLake>` (the
//! paper's planner, 100 queries of depth 4, in a planning window of 25 x 25 cells that
//! follows it, its belief the windowed GP with a 64-point summary, its no-data mask one
//! bit a cell) over a 640 m x 480 m lake (200 x 200 cells, 1000 x 1000 pixels), and logs
//! its path, its estimate, the instructions each planning step and each move take, and
//! its memory.
//!
//! The lake is 640 m x 480 m unless `QIPP_LAKE_M=WxH` (metres) is set when it is built;
//! its grid follows the paper's 3.2 m x 2.4 m cell. The mission (the same as host-sim's
//! check of it, `tests/firmware_qemu.rs`): start at cell (3 cols / 10, rows / 2), budget
//! [`BUDGET`], an island of land the drone may not enter at cells
//! `[33 cols / 100, 36 cols / 100) x [48 rows / 100, 54 rows / 100)` (on 640 m x 480 m:
//! start (60, 100), island 66..72 x 96..108); each image 5 x 5 pixels valued
//! `0.5 + 0.3 sin(x / 25) cos(y / 30)` at the pixel centre, plus noise `0.05 N(0, 1)`
//! from `qipp_core::rng::stream(99, step)`.
//!
//! Made for the STM32F405 build (`./run-netduinoplus2.sh --release --bin lake`): the
//! drone and the stack in the 128 KiB SRAM, the tree in the 64 KiB core-coupled RAM, as
//! the paper's mission there. Lines starting with `@` are for machines.
#![no_std]
#![no_main]
// The only `unsafe` is inside `cortex_m::singleton!` (the one static drone) and the
// tree's function (`plan_tree_fn!`).
#![deny(unsafe_code)]

use qipp_core::capacity::PaperLake;
use qipp_core::drone::{Drone, DroneSettings};
use qipp_core::geometry::{Cell, Lake};
use qipp_core::rng::{standard_normal, stream};
use qipp_core::wire::Policy;
use qipp_firmware_example::{self as fw, memory, plan_tree_fn, Counter};

/// Steps the drone flies.
const BUDGET: u16 = 40;

plan_tree_fn! {
    /// The drone's search tree.
    fn plan_tree() -> PaperLake
}

/// The lake, metres: `QIPP_LAKE_M` at build time, else 640 x 480.
fn lake_m() -> (f64, f64) {
    // Whole metres, `WxH`; anything else is the default.
    let parse = |s: &str| -> Option<f64> {
        let mut v: u32 = 0;
        for b in s.bytes() {
            v = v
                .checked_mul(10)?
                .checked_add(u32::from(b.checked_sub(b'0').filter(|d| *d < 10)?))?;
        }
        (v > 0).then_some(f64::from(v))
    };
    option_env!("QIPP_LAKE_M")
        .and_then(|s| s.split_once('x'))
        .and_then(|(w, h)| Some((parse(w)?, parse(h)?)))
        .unwrap_or((640.0, 480.0))
}

/// True for the island's cells on a `cols x rows` grid.
fn island(c: Cell, cols: usize, rows: usize) -> bool {
    let (col, row) = (c.col as usize, c.row as usize);
    (cols * 33 / 100..cols * 36 / 100).contains(&col)
        && (rows * 48 / 100..rows * 54 / 100).contains(&row)
}

/// The field at `(x, y)` metres.
fn field(x: f64, y: f64) -> f64 {
    0.5 + 0.3 * libm::sin(x / 25.0) * libm::cos(y / 30.0)
}

#[cortex_m_rt::entry]
fn main() -> ! {
    let mut counter = fw::start_counter();
    let Some(drone) = cortex_m::singleton!(: Drone<PaperLake> = Drone::EMPTY) else {
        defmt::panic!("drone taken twice")
    };
    let Some(tree) = plan_tree() else {
        defmt::panic!("tree taken twice")
    };
    let (w, h) = lake_m();
    let (cols, rows) = (libm::round(w / 3.2) as usize, libm::round(h / 2.4) as usize);
    let lake = match Lake::new(w, h, cols, rows, 5, 5) {
        Ok(l) => l,
        Err(e) => defmt::panic!("lake: {}", e),
    };
    let settings = DroneSettings {
        budget: BUDGET,
        policy: Policy::AcceptUnsigned,
        ..DroneSettings::default()
    };
    let start = Cell::new((cols * 3 / 10) as u8, (rows / 2) as u8);
    defmt::info!(
        "@lake {=f64} x {=f64} m, {=usize} x {=usize} cells, start ({=u8}, {=u8})",
        w,
        h,
        cols,
        rows,
        start.col,
        start.row
    );
    let enter = |c: Cell| !island(c, cols, rows);
    if let Err(e) = drone.reset_lake(&settings, &lake, enter, start, 7) {
        defmt::panic!("reset: {}", e)
    }
    let (mut plans, mut moves) = ([0u64; BUDGET as usize], [0u64; BUDGET as usize]);
    let mut n = 0;
    loop {
        let mut rng = stream(99, u64::from(drone.step()));
        let mut pixels = [0.0; 25];
        for (p, (x, y, _)) in pixels
            .iter_mut()
            .zip(lake.image_points(drone.cell(), core::iter::repeat_n(0.0, 25)))
        {
            *p = field(x, y) + 0.05 * standard_normal(&mut rng);
        }
        if let Err(e) = drone.observe(&pixels) {
            defmt::panic!("observe: {}", e)
        }
        if drone.budget_left() == 0 {
            break;
        }
        let t0 = counter.read();
        let plan = match drone.plan(tree) {
            Ok(p) => p,
            Err(e) => defmt::panic!("plan: {}", e),
        };
        let t1 = counter.read();
        if let Err(e) = drone.move_to(plan.next) {
            defmt::panic!("move: {}", e)
        }
        let t2 = counter.read();
        plans[n] = t1 - t0;
        moves[n] = t2 - t1;
        n += 1;
        let (corner, _) = drone.window();
        defmt::info!(
            "@step {=usize} -> ({=u8}, {=u8}) q bits {=u64:#018x} window ({=u8}, {=u8})",
            n,
            plan.next.col,
            plan.next.row,
            plan.q.to_bits(),
            corner.col,
            corner.row
        );
    }
    let mut est = [0.0; 3];
    let q = match drone.estimate(&mut est) {
        Ok(q) => q,
        Err(e) => defmt::panic!("estimate: {}", e),
    };
    for v in &est[..q] {
        defmt::info!("@estimate {=f64} bits {=u64:#018x}", *v, v.to_bits());
    }
    let (plan_max, move_max) = (
        plans[..n].iter().copied().max().unwrap_or(0),
        moves[..n].iter().copied().max().unwrap_or(0),
    );
    defmt::info!(
        "@timing plans {=usize} median {=u64} max {=u64}; moves median {=u64} max {=u64}; window moves {=u32} {=str}",
        n,
        fw::median(&mut plans[..n]),
        plan_max,
        fw::median(&mut moves[..n]),
        move_max,
        drone.windowed().moves(),
        Counter::UNIT
    );
    let s = memory::sections();
    let stack = memory::stack_use();
    defmt::info!(
        "@memory flash {=u32}, static-ram {=u32} (ccm {=u32}), stack-peak {=u32} of {=u32} reserved, drone {=usize}, tree {=usize}",
        s.flash(),
        s.static_ram(),
        s.ccm,
        stack.peak,
        stack.reserved,
        core::mem::size_of::<Drone<PaperLake>>(),
        core::mem::size_of::<qipp_core::drone::PlanTree<PaperLake>>()
    );
    defmt::info!("@done");
    fw::exit()
}
