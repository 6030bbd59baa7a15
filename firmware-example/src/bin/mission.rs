//! One drone's whole mission on a Cortex-M7: the field and the frames its two teammates
//! sent (recorded by host-sim, `fixtures/`) are in flash; it plans every step with
//! POMCPOW on the sparse GP, moves, images, ingests the frames, and logs its path, its
//! quantile estimate, the instructions each planning step took and its memory profile.
//!
//! Lines starting with `@` are for machines (tests/firmware_qemu.rs, profile.sh);
//! f64 values are logged with their exact bits.
#![no_std]
#![no_main]
// The only `unsafe` is inside `cortex_m::singleton!` (the one static Drone); the
// firmware's own `unsafe` lives in the library, each with its justification.
#![deny(unsafe_code)]

use qipp_core::capacity::{Capacity, Paper};
use qipp_core::config::MAX_IMAGE_PIXELS;
use qipp_core::drone::{DroneError, DroneSettings, PlanOutcome, PlanTree};
use qipp_core::estimate::posterior::{DrawBuffer, PosteriorSettings, PriorFit, DRAWS};
use qipp_core::estimate::Estimate;
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::gp::SparseGp;
use qipp_core::ipp::{CellSet, IppProblem};
use qipp_core::journal::Mission;
#[cfg(feature = "reboot")]
use qipp_core::journal::{Journal, JournalError, Resumed};
use qipp_core::objective::Objective;
#[cfg(feature = "reboot")]
use qipp_core::observation_log::RamFlash;
use qipp_core::rng::standard_normal;
use qipp_core::wire::MissionKey;
use qipp_firmware_example::{self as fw, fixture, memory, Counter};
use rand_core::RngCore;

#[cfg(all(feature = "reboot", feature = "phases"))]
compile_error!(
    "features `reboot` and `phases` do not go together (a probed plan is not journaled)"
);

/// The step after which the first life resets the chip (feature `reboot`).
#[cfg(feature = "reboot")]
const REBOOT_AFTER_STEP: u16 = 7;

/// The journal (feature `reboot`): a log in the `.logflash` region, 4-byte words,
/// 4 KiB sectors.
#[cfg(feature = "reboot")]
type Log = Journal<RamFlash<&'static mut [u8; fw::LOG_BYTES], 4, 4096>>;

/// The calls that change the drone: to the drone, or in feature `reboot` through its
/// journal, so that a reset loses nothing.
struct Calls {
    #[cfg(feature = "reboot")]
    journal: Log,
}

/// A journal call's failure as the drone's: only the drone's own refusals come back;
/// the journal writes what it can and never fails a call otherwise.
#[cfg(feature = "reboot")]
fn drone_error<E: defmt::Format>(e: JournalError<E>) -> DroneError {
    match e {
        JournalError::Drone(e) => e,
        other => defmt::panic!("journal: {}", other),
    }
}

impl Calls {
    fn observe(&mut self, drone: &mut Drone, pixels: &[f64]) -> Result<(), DroneError> {
        #[cfg(feature = "reboot")]
        return self
            .journal
            .observe(drone, pixels)
            .map(|_| ())
            .map_err(drone_error);
        #[cfg(not(feature = "reboot"))]
        drone.observe(pixels).map(|_| ())
    }

    fn receive_bytes(&mut self, drone: &mut Drone, bytes: &[u8]) -> Result<(), DroneError> {
        #[cfg(feature = "reboot")]
        return self
            .journal
            .receive_bytes(drone, bytes)
            .map_err(drone_error);
        #[cfg(not(feature = "reboot"))]
        drone.receive_bytes(bytes)
    }

    #[cfg(not(feature = "phases"))]
    fn plan(
        &mut self,
        drone: &mut Drone,
        tree: &mut PlanTree<Paper>,
    ) -> Result<PlanOutcome, DroneError> {
        #[cfg(feature = "reboot")]
        return self.journal.plan(drone, tree).map_err(drone_error);
        #[cfg(not(feature = "reboot"))]
        drone.plan(tree)
    }

    fn move_to(&mut self, drone: &mut Drone, next: Cell) -> Result<(), DroneError> {
        #[cfg(feature = "reboot")]
        return self.journal.move_to(drone, next).map_err(drone_error);
        #[cfg(not(feature = "reboot"))]
        drone.move_to(next)
    }

    fn estimate(&mut self, drone: &mut Drone, out: &mut [f64]) -> Result<usize, DroneError> {
        #[cfg(feature = "reboot")]
        return self.journal.estimate(drone, out).map_err(drone_error);
        #[cfg(not(feature = "reboot"))]
        drone.estimate(out)
    }
}

/// Feature `reboot`: resumes the journal the log region holds for this mission (a
/// second life), or starts one (the first).
#[cfg(feature = "reboot")]
fn boot(
    drone: &mut Drone,
    tree: &mut PlanTree<Paper>,
    mission: Mission,
) -> (Calls, Option<Resumed>) {
    let Some(bytes) = fw::log_flash() else {
        defmt::panic!("log region taken twice")
    };
    let mut flash = RamFlash::<_, 4, 4096>::new(bytes);
    match Journal::holds(&mut flash, mission) {
        Ok(true) => match Journal::resume(flash, mission, drone, tree) {
            Ok((journal, r)) => {
                defmt::info!(
                    "@resumed records {=u32} images {=u32} frames {=u32} plans {=u32} moves {=u32} dropped {=bool} boot {=u16}",
                    r.log.records,
                    r.images,
                    r.frames,
                    r.plans,
                    r.moves,
                    r.log.dropped,
                    r.boot
                );
                (Calls { journal }, Some(r))
            }
            Err(e) => defmt::panic!("resume: {}", e),
        },
        Ok(false) => match Journal::start(flash, mission) {
            Ok(journal) => {
                defmt::info!("@journal started");
                (Calls { journal }, None)
            }
            Err(e) => defmt::panic!("journal start: {}", e),
        },
        Err(e) => defmt::panic!("journal: {}", e),
    }
}

/// The drone this firmware flies: sized exactly for the paper's settings
/// (`qipp_core::capacity::Paper`); `Drone::reset` refuses settings that do not fit it.
type Drone = qipp_core::drone::Drone<Paper>;

/// Longest mission this build logs a path for (budget + 1 cells).
const MAX_PATH: usize = 32;
const _: () = assert!(
    (fixture::BUDGET as usize) < MAX_PATH,
    "raise MAX_PATH for this budget"
);

#[cortex_m_rt::entry]
fn main() -> ! {
    let mut counter = fw::start_counter();
    let (expected, measured) = counter.calibrate(1_000_000);
    defmt::info!(
        "@calibration loop {=u64} instructions, counter {=u64} {=str}",
        expected,
        measured,
        Counter::UNIT
    );
    defmt::info!(
        "mission: dataset {=str}, seed {=u64}, drone {=u8} of {=u8}, budget {=u16}, {=usize} recorded frames",
        fixture::DATASET,
        fixture::SEED,
        fixture::DRONE,
        fixture::TEAM,
        fixture::BUDGET,
        fixture::FRAME_COUNT
    );

    // The drone: one static, all zero bytes (`Drone::EMPTY`), so it sits in .bss and
    // costs no flash.
    let Some(drone) = cortex_m::singleton!(: Drone = Drone::EMPTY) else {
        defmt::panic!("drone taken twice")
    };
    // The search tree the drone plans in: scratch for each plan, a static of its own
    // (all zero bytes too), so that a board may place it in another memory region.
    let Some(tree) = fw::plan_tree() else {
        defmt::panic!("tree taken twice")
    };

    // The mission key comes from the key page written at flash time, never from the
    // program: without one the drone does not fly (it would send unsigned frames).
    let key = match fw::provisioned_key() {
        (at, Ok(key)) => {
            defmt::info!("@key provisioned (key page at {=usize:#x})", at);
            key
        }
        (at, Err(e)) => {
            defmt::error!(
                "@key missing: {} (key page at {=usize:#x}); refusing to fly unsigned",
                e,
                at
            );
            fw::fail()
        }
    };

    let ws = Workspace::paper();
    defmt::info!(
        "@stack before reset: peak {=u32} bytes",
        memory::stack_use().peak
    );
    let mission = setup(drone, &ws, key);
    defmt::info!(
        "@stack after reset: peak {=u32} bytes",
        memory::stack_use().peak
    );
    #[cfg(not(feature = "reboot"))]
    let mut calls = {
        let _ = mission;
        Calls {}
    };
    #[cfg(not(feature = "reboot"))]
    let mut images: u16 = 0;
    #[cfg(feature = "reboot")]
    let (mut calls, resumed) = boot(drone, tree, mission);
    // A second life has taken the images and frames its journal holds.
    #[cfg(feature = "reboot")]
    let mut images: u16 = resumed.map_or(0, |r| r.images as u16);

    let mut frames = fw::frames().peekable();
    while frames.next_if(|&(tag, _)| tag <= images).is_some() {}

    let mut path = [Cell::new(0, 0); MAX_PATH];
    let mut path_len = 0;
    let mut plan_counts = [0u64; MAX_PATH];
    let mut plans = 0;
    let mut received = 0u32;
    loop {
        // Image the current cell (the start cell only with START_IMAGE: the paper images
        // after each move), then take in whatever arrived since the last image.
        let cell = drone.cell();
        if path_len < MAX_PATH {
            path[path_len] = cell;
            path_len += 1;
        }
        if fixture::START_IMAGE || drone.step() > 0 {
            image(drone, &ws, &mut calls);
            images += 1;
        }
        while let Some(&(tag, bytes)) = frames.peek() {
            if tag > images {
                break;
            }
            frames.next();
            // The radio path: decode, authenticate, admit, queue (absorbed in canonical
            // order before the next plan).
            match calls.receive_bytes(drone, bytes) {
                Ok(()) => received += 1,
                // A drone drops what its receive path refuses (counted) and flies on.
                // Here every recorded frame was accepted in host-sim, so a drop means
                // another key was provisioned than the one the frames were signed with.
                Err(e) => defmt::warn!(
                    "@dropped frame tagged {=u16}: {} (provisioned key is not the fixture's?)",
                    tag,
                    e
                ),
            }
        }
        if drone.budget_left() == 0 {
            break;
        }

        if plans == 0 {
            defmt::info!(
                "@stack after first image: peak {=u32} bytes",
                memory::stack_use().peak
            );
        }
        let t0 = counter.read();
        #[cfg(not(feature = "phases"))]
        let outcome = plan(drone, tree, &mut calls);
        #[cfg(feature = "phases")]
        let (outcome, phases) = {
            let mut clock = fw::PhaseClock::new(&mut counter);
            let outcome = plan_probed(drone, tree, &mut clock);
            (outcome, (clock.spent, clock.calls))
        };
        let spent = counter.read() - t0;
        #[cfg(feature = "phases")]
        log_phases(drone.step(), phases);
        let plan = match outcome {
            Ok(p) => p,
            Err(e) => defmt::panic!("plan: {}", e),
        };
        if plans < MAX_PATH {
            plan_counts[plans] = spent;
        }
        defmt::info!(
            "@step {=u16}: cell ({=u8}, {=u8}) -> ({=u8}, {=u8}), plan {=u64} {=str}, q {=f64} bits {=u64:#018x}, tree_full {=bool}, queries {=u32}, steps {=u32}, nodes a{=usize} o{=usize} p{=usize}",
            drone.step(),
            cell.col,
            cell.row,
            plan.next.col,
            plan.next.row,
            spent,
            Counter::UNIT,
            plan.q,
            plan.q.to_bits(),
            plan.tree_full,
            plan.queries,
            plan.steps,
            plan.action_nodes,
            plan.obs_nodes,
            plan.particles
        );
        plans += 1;
        if let Err(e) = calls.move_to(drone, plan.next) {
            defmt::panic!("move: {}", e);
        }
        #[cfg(feature = "reboot")]
        if resumed.is_none() && drone.step() == REBOOT_AFTER_STEP {
            defmt::info!("@reboot after step {=u16}", drone.step());
            fw::software_reset();
        }
    }
    if frames.next().is_some() {
        defmt::panic!("frames left over after the last image");
    }

    let mut est = [0.0; Paper::QUANTILES];
    let q = match estimate(drone, &mut est, &mut calls) {
        Ok(q) => q,
        Err(e) => defmt::panic!("estimate: {}", e),
    };
    let t0 = counter.read();
    let (posterior, fit) = match posterior(drone) {
        Ok(p) => p,
        Err(e) => defmt::panic!("posterior estimate: {}", e),
    };
    let posterior_cost = counter.read() - t0;

    // Results, for the host test.
    defmt::info!(
        "@frames received {=u32}, rx dropped {=u32}",
        received,
        drone.rx_counters().dropped()
    );
    for (k, c) in path[..path_len].iter().enumerate() {
        defmt::info!("@path {=usize} ({=u8}, {=u8})", k, c.col, c.row);
    }
    for (k, (p, v)) in drone
        .settings()
        .quantiles
        .as_slice()
        .iter()
        .zip(&est[..q])
        .enumerate()
    {
        defmt::info!(
            "@estimate {=usize} p {=f64} value {=f64} bits {=u64:#018x}",
            k,
            *p,
            *v,
            v.to_bits()
        );
    }

    for (k, (p, e)) in drone
        .settings()
        .quantiles
        .as_slice()
        .iter()
        .zip(&posterior[..q])
        .enumerate()
    {
        defmt::info!(
            "@posterior {=usize} p {=f64} value {=f64} bits {=u64:#018x} lower bits {=u64:#018x} upper bits {=u64:#018x}",
            k,
            *p,
            e.value,
            e.value.to_bits(),
            e.lower.to_bits(),
            e.upper.to_bits()
        );
    }
    defmt::info!(
        "@posterior-prior mean {=f64} bits {=u64:#018x} scale bits {=u64:#018x} mean-sd bits {=u64:#018x}, draws {=usize}, cost {=u64} {=str}",
        fit.mean,
        fit.mean.to_bits(),
        fit.scale.to_bits(),
        fit.mean_sd.to_bits(),
        DRAWS,
        posterior_cost,
        Counter::UNIT
    );

    // Timing.
    let counts = &mut plan_counts[..plans.min(MAX_PATH)];
    counts.sort_unstable();
    let median = match counts.len() {
        0 => 0,
        n if n % 2 == 1 => counts[n / 2],
        n => (counts[n / 2 - 1] + counts[n / 2]) / 2,
    };
    let max = counts.last().copied().unwrap_or(0);
    let total: u64 = counts.iter().sum();
    defmt::info!(
        "@timing plans {=usize} median {=u64} max {=u64} total {=u64} {=str}",
        counts.len(),
        median,
        max,
        total,
        Counter::UNIT
    );

    // Memory.
    let s = memory::sections();
    let stack = memory::stack_use();
    defmt::info!(
        "@memory flash {=u32} (vectors {=u32} text {=u32} rodata {=u32} data-image {=u32}), static-ram {=u32} (data {=u32} bss {=u32} uninit {=u32} ccm {=u32}), stack-peak {=u32} of {=u32} reserved, drone {=usize}",
        s.flash(),
        s.vectors,
        s.text,
        s.rodata,
        s.data,
        s.static_ram(),
        s.data,
        s.bss,
        s.uninit,
        s.ccm,
        stack.peak,
        stack.reserved,
        core::mem::size_of::<Drone>()
    );
    defmt::info!(
        "@drone-parts tree {=usize} gp {=usize} objective {=usize} ipp {=usize} mask {=usize}",
        core::mem::size_of::<PlanTree<Paper>>(),
        core::mem::size_of::<SparseGp<Paper>>(),
        core::mem::size_of::<Objective<Paper>>(),
        core::mem::size_of::<IppProblem<Paper>>(),
        core::mem::size_of::<Mask>()
    );
    if stack.reached_bottom {
        defmt::panic!("the stack reached the statics: overflow");
    }
    defmt::info!("@done");
    fw::exit()
}

/// Builds the no-data mask from the field, derives the planner seed and resets the
/// drone at its start cell with the paper's settings, signing its frames with the
/// team's key and accepting only signed frames from teammates (the drone's receive
/// path checks MAC, team and replay window). Out of line, so that the mask and the
/// settings are off the stack before the mission starts.
#[inline(never)]
fn setup(drone: &mut Drone, ws: &Workspace, key: MissionKey) -> Mission {
    let settings = DroneSettings {
        id: fixture::DRONE,
        budget: fixture::BUDGET,
        key: Some(key),
        team: (1u32 << fixture::TEAM) - 1,
        ..DroneSettings::default()
    };
    if (ws.raster.nx, ws.raster.ny) != (fixture::NX, fixture::NY) {
        defmt::panic!(
            "fixture raster {=usize} x {=usize} is not the paper's",
            fixture::NX,
            fixture::NY
        );
    }
    let mut mask = Mask::all_data(ws.raster.len());
    for j in 0..ws.raster.ny {
        for i in 0..ws.raster.nx {
            if fw::field_value(i, j).is_none() {
                mask.set_no_data(ws.raster.index(i, j), true);
            }
        }
    }
    defmt::info!(
        "field: {=usize} of {=usize} pixels with data",
        mask.data_count(),
        mask.len()
    );
    let planner_seed = fw::stream(fixture::SEED, 100 + u64::from(fixture::DRONE)).next_u64();
    if planner_seed != fixture::PLANNER_SEED {
        defmt::panic!(
            "planner seed {=u64:#x} differs from host-sim's {=u64:#x}",
            planner_seed,
            fixture::PLANNER_SEED
        );
    }
    let start = Cell::new(fixture::START_COL, fixture::START_ROW);
    if let Err(e) = drone.reset(&settings, ws, &mask, &CellSet::ALL, start, planner_seed) {
        defmt::panic!("reset: {}", e);
    }
    Mission {
        seed: planner_seed,
        id: fixture::DRONE,
        start,
        budget: fixture::BUDGET,
    }
}

/// One planning step. Out of line (as are [`image`] and [`estimate`]), so that the
/// planner's stack frames do not merge with `main`'s: each phase's stack is its own.
#[cfg(not(feature = "phases"))]
#[inline(never)]
fn plan(
    drone: &mut Drone,
    tree: &mut PlanTree<Paper>,
    calls: &mut Calls,
) -> Result<PlanOutcome, DroneError> {
    calls.plan(drone, tree)
}

/// [`plan`] with its phases counted by `clock` (feature `phases`).
#[cfg(feature = "phases")]
#[inline(never)]
fn plan_probed(
    drone: &mut Drone,
    tree: &mut PlanTree<Paper>,
    clock: &mut fw::PhaseClock,
) -> Result<PlanOutcome, DroneError> {
    drone.plan_with(tree, clock)
}

/// One `@phases` line: the counts and calls of each phase of a planning step.
#[cfg(feature = "phases")]
fn log_phases(step: u16, (spent, calls): ([u64; 6], [u32; 6])) {
    use qipp_core::probe::Phase;
    for (phase, (s, c)) in Phase::ALL.iter().zip(spent.iter().zip(calls)) {
        defmt::info!(
            "@phases {=u16}: {} {=u64} {=str} in {=u32} calls",
            step,
            phase,
            s,
            Counter::UNIT,
            c
        );
    }
}

/// The drone's quantile estimate into `out`; returns how many.
#[inline(never)]
fn estimate(drone: &mut Drone, out: &mut [f64], calls: &mut Calls) -> Result<usize, DroneError> {
    calls.estimate(drone, out)
}

/// The drone's posterior estimate with its 90 % intervals ([`DRAWS`] draws of its
/// belief, the mission's seed). Out of line, at mission end: its draw buffer
/// (`DRAWS x 3` `f32`) and vectors take stack the planning steps used and no longer
/// need, so the estimate adds no RAM.
#[inline(never)]
fn posterior(drone: &mut Drone) -> Result<([Estimate; Paper::QUANTILES], PriorFit), DroneError> {
    let mut buf: DrawBuffer<f32, DRAWS, { Paper::QUANTILES }> = DrawBuffer::EMPTY;
    let mut out = [Estimate::NAN; Paper::QUANTILES];
    let fit = drone.posterior_estimate(
        &PosteriorSettings::with_seed(fixture::SEED),
        &mut buf,
        &mut out,
    )?;
    Ok((out, fit))
}

/// Takes the drone's own image at its cell and absorbs it (the frame it returns is what
/// a real drone would broadcast). Out of line: the image is off the stack while planning.
#[inline(never)]
fn image(drone: &mut Drone, ws: &Workspace, calls: &mut Calls) {
    let mut pixels = [f64::NAN; MAX_IMAGE_PIXELS];
    let n = camera(ws, drone.cell(), drone.step(), &mut pixels);
    if let Err(e) = calls.observe(drone, &pixels[..n]) {
        defmt::panic!("observe: {}", e);
    }
}

/// The drone's own image over `cell` at its step `step`, as host-sim's `camera_image`
/// computes it: the field plus `NOISE_SD` times a standard normal from the image's own
/// stream, drawn for data pixels only; NaN for no-data. Returns the pixel count.
fn camera(ws: &Workspace, cell: Cell, step: u16, out: &mut [f64; MAX_IMAGE_PIXELS]) -> usize {
    let mut noise = fw::stream(fixture::SEED, fw::image_stream(fixture::DRONE, step));
    let mut n = 0;
    for ((i, j), px) in ws.footprint(cell).zip(out.iter_mut()) {
        *px = match fw::field_value(i, j) {
            Some(v) => v + fixture::NOISE_SD * standard_normal(&mut noise),
            None => f64::NAN,
        };
        n += 1;
    }
    n
}
