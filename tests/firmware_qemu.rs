//! The firmware example under QEMU against host-sim: builds `firmware-example/`, runs
//! its mission on QEMU's mps2-an500 (Cortex-M7) and, built for a Cortex-M4F, on
//! mps2-an386, and on an STM32F405 (QEMU netduinoplus2, the part's memory map) (through `run-qemu.sh`, which decodes the defmt log with `defmt-print`), and checks that the firmware's path, per-step Q values and
//! quantile estimate equal, bit for bit, what host-sim computes when it replays the
//! same fixture (field, seed, start, frames). It also checks that the committed
//! `expected.json` is what this host-sim computes (else the fixture is stale).
//!
//! Skipped, with a message, when `qemu-system-arm`, `defmt-print` or the
//! `thumbv7em-none-eabihf` target is missing, unless `QIPP_REQUIRE_FIRMWARE=1`, when
//! that is a failure. RAM (160 KiB, statics plus peak stack; also the linker's RAM
//! region), flash (256 KiB) and instructions (60 M at most a planning step and 40 M
//! the median on the M7; 100 M at most on the M4F boards, whose `f64` is software) fail
//! the test when exceeded; the goals (RAM 128 KiB; the median 40 M on the M4F boards)
//! are reported, and fail it too under `QIPP_ENFORCE_FIRMWARE_TARGETS=1`.

use qipp_sim::fixture;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Printed past libtest's output capture (a skip must be visible in CI logs).
fn say(msg: &str) {
    let _ = writeln!(std::io::stderr(), "{msg}");
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn tool_runs(cmd: &str, arg: &str) -> bool {
    Command::new(cmd)
        .arg(arg)
        .output()
        .is_ok_and(|o| o.status.success())
}

fn thumb_target_installed() -> bool {
    let Ok(out) = Command::new("rustc")
        .args(["--print", "sysroot"])
        .current_dir(repo().join("firmware-example"))
        .output()
    else {
        return false;
    };
    let sysroot = String::from_utf8_lossy(&out.stdout).trim().to_string();
    Path::new(&sysroot)
        .join("lib/rustlib/thumbv7em-none-eabihf/lib")
        .is_dir()
}

/// What is missing to run the firmware, if anything.
fn missing_prerequisites() -> Vec<&'static str> {
    let mut missing = vec![];
    if !tool_runs("qemu-system-arm", "--version") {
        missing.push("qemu-system-arm (apt-get install qemu-system-arm)");
    }
    if !tool_runs("defmt-print", "--version") {
        missing.push("defmt-print (cargo install defmt-print --locked --version 1.2.0)");
    }
    if !thumb_target_installed() {
        missing.push("the thumbv7em-none-eabihf target (rustup target add thumbv7em-none-eabihf)");
    }
    missing
}

/// What the firmware logged (`@` lines of the decoded defmt log).
#[derive(Debug, Default)]
struct FirmwareLog {
    path: Vec<(u8, u8)>,
    estimate_bits: Vec<u64>,
    /// The posterior estimate: value, lower and upper bits of each quantile in turn.
    posterior_bits: Vec<u64>,
    /// Instructions the posterior estimate took.
    posterior_cost: u64,
    q_bits: Vec<u64>,
    tree_full: Vec<bool>,
    plan_counts: Vec<u64>,
    median: u64,
    max: u64,
    flash: u64,
    /// Of `static_ram`, the bytes in the STM32F405's core-coupled RAM (0 elsewhere).
    ccm: u64,
    static_ram: u64,
    stack_peak: u64,
    done: bool,
}

/// The text after `key ` in `line`, up to the next space or comma.
fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    let at = line.find(&format!("{key} "))? + key.len() + 1;
    let rest = &line[at..];
    Some(rest.split([' ', ',', ')']).next().unwrap_or(rest))
}

fn hex(s: &str) -> Option<u64> {
    u64::from_str_radix(s.strip_prefix("0x")?, 16).ok()
}

fn num(line: &str, key: &str) -> Option<u64> {
    field(line, key)?.parse().ok()
}

fn parse_log(log: &str) -> Result<FirmwareLog, String> {
    let mut f = FirmwareLog::default();
    for line in log.lines() {
        let Some(at) = line.find('@') else { continue };
        let l = &line[at..];
        let bad = || format!("unparsable firmware log line: {line}");
        if let Some(rest) = l.strip_prefix("@path ") {
            // "@path K (C, R)"
            let inner = rest
                .split_once('(')
                .and_then(|(_, r)| r.split_once(')'))
                .ok_or_else(bad)?
                .0;
            let (c, r) = inner.split_once(',').ok_or_else(bad)?;
            f.path.push((
                c.trim().parse().map_err(|_| bad())?,
                r.trim().parse().map_err(|_| bad())?,
            ));
        } else if l.starts_with("@posterior ") {
            for key in ["bits", "lower bits", "upper bits"] {
                f.posterior_bits
                    .push(field(l, key).and_then(hex).ok_or_else(bad)?);
            }
        } else if l.starts_with("@posterior-prior ") {
            f.posterior_cost = num(l, "cost").ok_or_else(bad)?;
        } else if l.starts_with("@estimate ") {
            f.estimate_bits
                .push(field(l, "bits").and_then(hex).ok_or_else(bad)?);
        } else if l.starts_with("@step ") {
            f.q_bits
                .push(field(l, "bits").and_then(hex).ok_or_else(bad)?);
            f.tree_full
                .push(field(l, "tree_full").ok_or_else(bad)? == "true");
            f.plan_counts.push(num(l, "plan").ok_or_else(bad)?);
        } else if l.starts_with("@timing ") {
            f.median = num(l, "median").ok_or_else(bad)?;
            f.max = num(l, "max").ok_or_else(bad)?;
        } else if l.starts_with("@memory ") {
            f.flash = num(l, "flash").ok_or_else(bad)?;
            f.static_ram = num(l, "static-ram").ok_or_else(bad)?;
            f.stack_peak = num(l, "stack-peak").ok_or_else(bad)?;
            f.ccm = num(l, "ccm").unwrap_or(0);
        } else if l.starts_with("@done") {
            f.done = true;
        }
    }
    Ok(f)
}

/// A QEMU board the firmware runs on, unchanged in its mission code.
struct Board {
    /// For messages.
    name: &'static str,
    /// `qemu-system-arm -machine` / `-cpu`.
    machine: &'static str,
    cpu: &'static str,
    /// `RUSTFLAGS` replacing the crate's `.cargo/config.toml` ones (None: those), and the
    /// target directory below `firmware-example/target`.
    rustflags: Option<&'static str>,
    target_subdir: &'static str,
    /// Cargo features and the linker layout (`QIPP_MEMORY_X`; None: memory-qemu.x).
    features: &'static str,
    memory_x: Option<&'static str>,
    /// Most instructions a planning step may take (the test fails above it).
    max_instructions: u64,
    /// The must for the median step (40 M), enforced on the boards that meet it
    /// (the M7); reported on the others (the M4F's `f64` is software).
    median_enforced: bool,
    /// The part's SRAM and core-coupled RAM, when the layout splits the statics between
    /// them (the linker enforces both; the test reports them).
    sram_ccm: Option<(u64, u64)>,
}

/// QEMU's mps2-an500: a Cortex-M7 with a double-precision FPU (the crate's default).
const CORTEX_M7: Board = Board {
    name: "mps2-an500 (Cortex-M7)",
    machine: "mps2-an500",
    cpu: "cortex-m7",
    rustflags: None,
    target_subdir: "",
    features: "",
    memory_x: None,
    max_instructions: 60_000_000,
    median_enforced: true,
    sram_ccm: None,
};

/// QEMU's mps2-an386: a Cortex-M4F, single-precision FPU only (`run-cortex-m4f.sh`).
const CORTEX_M4F: Board = Board {
    name: "mps2-an386 (Cortex-M4F)",
    machine: "mps2-an386",
    cpu: "cortex-m4",
    rustflags: Some(
        "-C target-cpu=cortex-m4 -C link-arg=-Tlink.x -C link-arg=-Tdefmt.x -C link-arg=--nmagic",
    ),
    target_subdir: "cortex-m4f",
    features: "",
    memory_x: None,
    max_instructions: 100_000_000,
    median_enforced: true,
    sram_ccm: None,
};

/// QEMU's netduinoplus2: an STM32F405 (Cortex-M4F) with the part's 128 KiB SRAM and
/// 64 KiB core-coupled RAM (`run-netduinoplus2.sh`, memory-netduinoplus2.x): the tree
/// in CCM, the drone and the stack in SRAM.
const STM32F405: Board = Board {
    name: "netduinoplus2 (STM32F405)",
    machine: "netduinoplus2",
    cpu: "cortex-m4",
    rustflags: CORTEX_M4F.rustflags,
    target_subdir: "netduinoplus2",
    features: "ccm",
    memory_x: Some("memory-netduinoplus2.x"),
    max_instructions: 100_000_000,
    median_enforced: true,
    sram_ccm: Some((128 * 1024, 64 * 1024)),
};

/// Builds the firmware for `board` and runs it under QEMU with the fixture's key
/// provisioned in its key page; returns the decoded log (the run must succeed).
fn run_firmware(board: &Board) -> String {
    let out = run_firmware_with(board, KeyPage::Fixture);
    let log = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "the firmware exited with {:?} under QEMU {}\n--- log\n{log}\n--- stderr\n{}",
        out.status.code(),
        board.name,
        String::from_utf8_lossy(&out.stderr)
    );
    log
}

/// What the key page of a run holds.
enum KeyPage {
    /// The fixture's mission key, in a page this test writes (host-sim's encoder).
    Fixture,
    /// Nothing: the flash sector is left erased.
    None,
}

/// The ELF of program `bin` built for `board`.
fn elf_of(board: &Board, bin: &str) -> PathBuf {
    repo()
        .join("firmware-example/target")
        .join(board.target_subdir)
        .join("thumbv7em-none-eabihf/release")
        .join(bin)
}

/// Builds the mission firmware for `board` and runs it under QEMU; returns QEMU's
/// output.
fn run_firmware_with(board: &Board, key_page: KeyPage) -> std::process::Output {
    run_program(board, "mission", key_page)
}

/// Builds firmware program `bin` for `board` and runs it under QEMU; returns QEMU's
/// output.
fn run_program(board: &Board, bin: &str, key_page: KeyPage) -> std::process::Output {
    let dir = repo().join("firmware-example");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let target_dir = dir.join("target").join(board.target_subdir);
    // Made here, before cargo runs: the boards' target directories nest in
    // firmware-example/target, and a cargo that creates its own directory does so by
    // renaming a fresh one into place, which on a new checkout could replace the
    // (still empty) parent another board's cargo had just made, and its work in it.
    std::fs::create_dir_all(&target_dir)
        .unwrap_or_else(|e| panic!("creating {}: {e}", target_dir.display()));
    // Run from the crate's directory so its .cargo/config.toml (target, rustflags,
    // runner) applies; drop the host build's flags and target directory.
    let mut build = Command::new(&cargo);
    build
        .args(["build", "--release", "--bin", bin])
        .current_dir(&dir)
        .env("CARGO_TARGET_DIR", &target_dir)
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("QIPP_MEMORY_X");
    if let Some(flags) = board.rustflags {
        build.env("RUSTFLAGS", flags);
    }
    if !board.features.is_empty() {
        build.args(["--features", board.features]);
    }
    if let Some(layout) = board.memory_x {
        build.env("QIPP_MEMORY_X", layout);
    }
    let status = build
        .status()
        .expect("running cargo build for firmware-example");
    assert!(
        status.success(),
        "building firmware-example for {} failed",
        board.name
    );
    let elf = elf_of(board, bin);
    let page = match key_page {
        KeyPage::Fixture => {
            let stored = fixture::read(&dir.join("fixtures")).expect("reading the fixture");
            let path = target_dir.join("keypage-test.bin");
            qipp_sim::mission_key::write_key_page(&path, &stored.key).expect("key page");
            path.display().to_string()
        }
        KeyPage::None => String::new(),
    };
    Command::new(dir.join("run-qemu.sh"))
        .arg(&elf)
        .current_dir(&dir)
        .env("QIPP_QEMU_MACHINE", board.machine)
        .env("QIPP_QEMU_CPU", board.cpu)
        .env("QIPP_KEY_PAGE", page)
        .output()
        .expect("running run-qemu.sh")
}

/// The mission key is not in the program: the ELF holds no 8 bytes of it in a row,
/// and with its key page erased the firmware refuses to fly (no plan, exit 1).
#[test]
fn firmware_without_a_provisioned_key_refuses_to_fly() {
    if !can_run() {
        return;
    }
    let board = Board {
        name: "mps2-an500 (Cortex-M7), no key page",
        target_subdir: "nokey",
        ..CORTEX_M7
    };
    let out = run_firmware_with(&board, KeyPage::None);
    let log = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(out.status.code(), Some(1), "--- log\n{log}");
    assert!(
        log.contains(
            "@key missing: NotProvisioned (key page at 0x1e0000); refusing to fly unsigned"
        ),
        "--- log\n{log}"
    );
    assert!(
        !log.contains("@step"),
        "it planned without a key\n--- log\n{log}"
    );
    let stored = fixture::read(&repo().join("firmware-example/fixtures")).unwrap();
    let elf = std::fs::read(elf_of(&board, "mission")).expect("reading the ELF");
    for piece in stored.key.windows(8) {
        assert!(
            !elf.windows(8).any(|w| w == piece),
            "8 bytes of the mission key are in the ELF"
        );
    }
}

/// The windowed belief of a 640 m x 480 m lake (`firmware-example/src/bin/windowed.rs`)
/// on the Cortex-M7 equals host-sim's `WindowedGp<Paper>` on the same flight, bit for
/// bit (mean and variance where the flight ends, the window's moves), and fits the
/// RAM region of the paper's drone; it prints what an image, a move and a prediction
/// cost there.
#[test]
fn windowed_belief_on_a_cortex_m7_equals_host_sim() {
    use qipp_core::capacity::Paper;
    use qipp_core::gp::{GpSettings, WindowSettings, WindowedGp};
    use qipp_core::rng::{standard_normal, stream};
    if !can_run() {
        return;
    }
    let out = run_program(&CORTEX_M7, "windowed", KeyPage::None);
    let log = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "windowed exited {:?}\n{log}",
        out.status
    );
    for line in log
        .lines()
        .filter(|l| l.contains("@timing") || l.contains("@memory"))
    {
        say(line.trim());
    }
    // The same flight on the host (the program's module docs give it).
    let centre = |t: usize| -> (f64, f64) {
        match t {
            0..=50 => (20.0 + 3.2 * t as f64, 240.0),
            51..=56 => (180.0, 240.0 + 2.4 * (t - 50) as f64),
            _ => (20.0 + 3.2 * (50 - (t - 56)) as f64, 240.0 + 2.4 * 6.0),
        }
    };
    let mut w: Box<WindowedGp<Paper>> = Box::new(WindowedGp::EMPTY);
    w.reset(
        GpSettings::default(),
        WindowSettings::default(),
        (640.0, 480.0),
    )
    .unwrap();
    for t in 0..102 {
        let (cx, cy) = centre(t);
        w.follow(cx, cy).unwrap();
        let mut rng = stream(99, t as u64);
        let noise: Vec<f64> = (0..25).map(|_| standard_normal(&mut rng)).collect();
        w.absorb_image((0..25).map(|k| {
            let x = cx + 0.64 * ((k % 5) as f64 - 2.0);
            let y = cy + 0.48 * ((k / 5) as f64 - 2.0);
            let v = 0.5 + 0.3 * libm::sin(x / 25.0) * libm::cos(y / 30.0);
            (x, y, v + 0.05 * noise[k])
        }))
        .unwrap();
    }
    let (x, y) = centre(101);
    let line = log
        .lines()
        .find(|l| l.contains("@result"))
        .expect("@result line");
    let bits: Vec<u64> = line
        .split_whitespace()
        .filter_map(|t| t.strip_prefix("0x"))
        .map(|h| u64::from_str_radix(h, 16).unwrap())
        .collect();
    assert_eq!(
        bits,
        [w.mean_at(x, y).to_bits(), w.variance_at(x, y).to_bits()],
        "{line}"
    );
    let moves = log
        .lines()
        .find(|l| l.contains("@window"))
        .expect("@window line");
    assert!(moves.contains(&format!("moves {} ", w.moves())), "{moves}");
    let ram = log
        .lines()
        .find(|l| l.contains("@memory"))
        .and_then(|l| {
            let n = |key: &str| num(l, key);
            Some(n("static-ram")? + n("stack-peak")?)
        })
        .expect("@memory line");
    assert!(ram <= 160 * 1024, "RAM {ram} B");
}

/// A drone flies a 640 m x 480 m lake on the STM32F405 (`firmware-example/src/bin/lake.rs`:
/// `Drone<PaperLake>`, the paper's planner in a planning window that follows it): its
/// path, every plan's Q value and its estimate equal host-sim's `Drone<PaperLake>` on the
/// same mission bit for bit, and it fits the regions of the paper's drone on that board
/// (SRAM 128 KiB with the stack, the tree in the 64 KiB CCM).
#[test]
fn a_lake_sixty_four_times_the_paper_flies_on_an_stm32f405_as_on_the_host() {
    use qipp_core::capacity::PaperLake;
    use qipp_core::drone::{Drone, DroneSettings, PlanTree};
    use qipp_core::geometry::{Cell, Lake};
    use qipp_core::pomcpow::SearchTree;
    use qipp_core::rng::{standard_normal, stream};
    if !can_run() {
        return;
    }
    let out = run_program(&STM32F405, "lake", KeyPage::None);
    let log = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "lake exited {:?}\n{log}", out.status);
    for line in log
        .lines()
        .filter(|l| l.contains("@timing") || l.contains("@memory"))
    {
        say(line.trim());
    }
    // The same mission on the host (the program's module docs give it).
    let lake = Lake::new(640.0, 480.0, 200, 200, 5, 5).unwrap();
    // The program's island and start on 200 x 200 cells (its docs).
    let island = |c: Cell| (66..72).contains(&c.col) && (96..108).contains(&c.row);
    assert!(
        log.contains("@lake 640.0 x 480.0 m, 200 x 200 cells, start (60, 100)"),
        "{log}"
    );
    let settings = DroneSettings {
        budget: 40,
        policy: qipp_core::wire::Policy::AcceptUnsigned,
        ..DroneSettings::default()
    };
    let mut d: Box<Drone<PaperLake>> = Box::new(Drone::EMPTY);
    d.reset_lake(&settings, &lake, |c| !island(c), Cell::new(60, 100), 7)
        .unwrap();
    let mut tree: Box<PlanTree<PaperLake>> = Box::new(SearchTree::EMPTY);
    let mut want = Vec::new();
    loop {
        let mut rng = stream(99, u64::from(d.step()));
        let pixels: Vec<f64> = lake
            .image_points(d.cell(), std::iter::repeat_n(0.0, 25))
            .map(|(x, y, _)| {
                0.5 + 0.3 * libm::sin(x / 25.0) * libm::cos(y / 30.0)
                    + 0.05 * standard_normal(&mut rng)
            })
            .collect();
        d.observe(&pixels).unwrap();
        if d.budget_left() == 0 {
            break;
        }
        let plan = d.plan(&mut tree).unwrap();
        d.move_to(plan.next).unwrap();
        assert!(!island(plan.next));
        let (corner, _) = d.window();
        want.push(format!(
            "-> ({}, {}) q bits {:#018x} window ({}, {})",
            plan.next.col,
            plan.next.row,
            plan.q.to_bits(),
            corner.col,
            corner.row
        ));
    }
    let got: Vec<&str> = log
        .lines()
        .filter_map(|l| l.split_once("@step ").map(|(_, r)| r))
        .filter_map(|r| r.split_once(' ').map(|(_, r)| r.trim()))
        .collect();
    assert_eq!(got, want);
    let mut est = [0.0; 3];
    let q = d.estimate(&mut est).unwrap();
    let got: Vec<u64> = log
        .lines()
        .filter(|l| l.contains("@estimate"))
        .filter_map(|l| l.split_whitespace().find_map(|t| t.strip_prefix("0x")))
        .map(|h| u64::from_str_radix(h, 16).unwrap())
        .collect();
    assert_eq!(
        got,
        est[..q].iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert!(d.windowed().moves() >= 2, "the window never moved");
    let line = log
        .lines()
        .find(|l| l.contains("@memory"))
        .expect("@memory line");
    let n = |key: &str| num(line, key).unwrap_or_else(|| panic!("{key} in {line}"));
    let (ccm, sram) = (n("(ccm"), n("static-ram") - n("(ccm"));
    assert!(sram + n("stack-peak") <= 128 * 1024, "{line}");
    assert!(ccm <= 64 * 1024, "{line}");
}

#[test]
fn firmware_mission_under_qemu_equals_host_sim() {
    fly_and_check(&CORTEX_M7);
}

/// The same firmware built for a Cortex-M4F: every `f64` operation in software, the
/// `f32` hot loops on its FPU; the same path and estimate bit for bit.
#[test]
fn firmware_on_a_cortex_m4f_equals_host_sim() {
    fly_and_check(&CORTEX_M4F);
}

/// The same firmware on an STM32F405 with its memory map (the planner's tree in the
/// core-coupled RAM): the same path and estimate bit for bit.
#[test]
fn firmware_on_an_stm32f405_equals_host_sim() {
    fly_and_check(&STM32F405);
}

/// False (after one line saying so) when QEMU or defmt-print is missing and
/// QIPP_REQUIRE_FIRMWARE is not 1; a failure when it is.
fn can_run() -> bool {
    let required = std::env::var("QIPP_REQUIRE_FIRMWARE").is_ok_and(|v| v == "1");
    let missing = missing_prerequisites();
    if missing.is_empty() {
        return true;
    }
    let msg = format!("firmware_qemu: cannot run, missing: {}", missing.join("; "));
    if required {
        panic!("{msg}: QIPP_REQUIRE_FIRMWARE=1 makes that a failure");
    }
    say(&format!(
        "{msg}: SKIPPED (set QIPP_REQUIRE_FIRMWARE=1 to fail instead)"
    ));
    false
}

/// The M7 firmware with feature `reboot`: it journals every call to a log in memory a
/// reset keeps, resets the chip by software after step 7, rebuilds itself from the log
/// and flies on. Every step's Q (both lives), the second life's path and the estimate
/// equal host-sim's mission without a reboot, bit for bit.
#[test]
fn firmware_reset_mid_mission_flies_on_from_its_journal() {
    if !can_run() {
        return;
    }
    let board = Board {
        name: "mps2-an500 (Cortex-M7), reset after step 7",
        target_subdir: "reboot",
        features: "reboot",
        ..CORTEX_M7
    };
    let fixture_dir = repo().join("firmware-example/fixtures");
    let stored = fixture::read(&fixture_dir).expect("reading firmware-example/fixtures");
    let host = fixture::replay_stored(&stored).expect("host replay of the fixture");
    let log = run_firmware(&board);
    let fw = parse_log(&log).unwrap_or_else(|e| panic!("{e}\n--- log\n{log}"));
    assert!(fw.done, "the firmware did not finish\n--- log\n{log}");
    // Before the reset after step 7: 6 own images, the frames that came before the 7th
    // (a frame's tag is the own images before it), 7 plans and 7 moves, after the
    // mission record.
    let frames = stored.frames.iter().filter(|(tag, _)| *tag < 7).count();
    let resumed = format!(
        "@resumed records {} images 6 frames {frames} plans 7 moves 7 dropped false boot 1",
        1 + 6 + frames + 7 + 7
    );
    for line in ["@journal started", "@reboot after step 7", resumed.as_str()] {
        assert!(log.contains(line), "no `{line}` in the log\n--- log\n{log}");
    }
    assert_eq!(
        fw.q_bits,
        fixture::bits(&host.plan_q),
        "per-step Q values over both lives: firmware vs host-sim"
    );
    let host_path: Vec<(u8, u8)> = host.path.iter().map(|c| (c.col, c.row)).collect();
    assert_eq!(
        fw.path,
        host_path[7..],
        "the second life's path: firmware vs host-sim"
    );
    assert_eq!(
        fw.estimate_bits,
        fixture::bits(&host.estimate),
        "quantile estimate after the reset (f64 bits): firmware vs host-sim"
    );
    say(&format!(
        "firmware_qemu {}: reset after step 7, rebuilt from its journal; every step's Q and the estimate equal host-sim bit for bit",
        board.name
    ));
}

fn fly_and_check(board: &Board) {
    if !can_run() {
        return;
    }

    // What host-sim computes for the fixture the firmware embeds.
    let fixture_dir = repo().join("firmware-example/fixtures");
    let stored = fixture::read(&fixture_dir).expect("reading firmware-example/fixtures");
    let host = fixture::replay_stored(&stored).expect("host replay of the fixture");
    let expected: serde_json::Value = serde_json::from_slice(
        &std::fs::read(fixture_dir.join("expected.json")).expect("expected.json"),
    )
    .expect("expected.json is JSON");
    let log = run_firmware(board);
    let fw = parse_log(&log).unwrap_or_else(|e| panic!("{e}\n--- log\n{log}"));
    assert!(
        fw.done,
        "the firmware did not finish its mission\n--- log\n{log}"
    );

    let host_path: Vec<(u8, u8)> = host.path.iter().map(|c| (c.col, c.row)).collect();
    assert_eq!(fw.path, host_path, "path: firmware vs host-sim");
    assert_eq!(
        fw.q_bits,
        fixture::bits(&host.plan_q),
        "per-step Q values (f64 bits): firmware vs host-sim {:?}",
        host.plan_q
    );
    assert_eq!(
        fw.tree_full, host.tree_full,
        "tree_full per step: firmware vs host-sim"
    );
    assert_eq!(
        fw.estimate_bits,
        fixture::bits(&host.estimate),
        "quantile estimate (f64 bits): firmware vs host-sim {:?}",
        host.estimate
    );

    assert_eq!(
        fw.posterior_bits,
        fixture::posterior_bits(&host.posterior),
        "posterior estimate and interval (f64 bits): firmware vs host-sim {:?}",
        host.posterior
    );

    // The committed record: what host-sim computed when the fixture was made.
    let hex = |v: Vec<u64>| -> Vec<String> { v.iter().map(|b| format!("{b:#018x}")).collect() };
    let host_bits = hex(fixture::bits(&host.estimate));
    let host_posterior = hex(fixture::posterior_bits(&host.posterior));
    let host_path: Vec<[u8; 2]> = host.path.iter().map(|c| [c.col, c.row]).collect();
    assert_eq!(
        (
            serde_json::json!(host_path),
            serde_json::json!(host_bits),
            serde_json::json!(host_posterior)
        ),
        (
            expected["path"].clone(),
            expected["own_estimate_bits"].clone(),
            expected["posterior_bits"].clone()
        ),
        "firmware-example/fixtures/expected.json is stale for this host-sim: regenerate with \
         `cargo run --release -p qipp-sim --bin make-firmware-fixture`"
    );

    // The profile, against the targets.
    const KIB: u64 = 1024;
    let ram = fw.static_ram + fw.stack_peak;
    // RAM, flash and instructions are within their limits and must stay so (an all-zero
    // `Drone::EMPTY` keeps the drone's static out of flash; the `Paper` profile sizes
    // its RAM). The goals below them are reported, and enforced with
    // QIPP_ENFORCE_FIRMWARE_TARGETS=1.
    let enforce_goals = std::env::var("QIPP_ENFORCE_FIRMWARE_TARGETS").is_ok_and(|v| v == "1");
    let checks = [
        ("RAM (static + peak stack)", ram, 160 * KIB, "bytes", true),
        (
            "flash (text + rodata + data image)",
            fw.flash,
            256 * KIB,
            "bytes",
            true,
        ),
        (
            "instructions per planning step (max)",
            fw.max,
            board.max_instructions,
            "instructions",
            true,
        ),
        (
            "goal: RAM (static + peak stack)",
            ram,
            128 * KIB,
            "bytes",
            enforce_goals,
        ),
        (
            if board.median_enforced {
                "instructions per planning step (median)"
            } else {
                "goal: instructions per planning step (median)"
            },
            fw.median,
            40_000_000,
            "instructions",
            board.median_enforced || enforce_goals,
        ),
    ];
    say(&format!(
        "firmware_qemu {}: path, estimate and posterior estimate equal host-sim bit for bit ({} steps); plan instructions median {} max {}; posterior estimate {} instructions",
        board.name,
        fw.plan_counts.len(),
        fw.median,
        fw.max,
        fw.posterior_cost
    ));
    let mut checks = checks.to_vec();
    if let Some((sram, ccm)) = board.sram_ccm {
        let in_sram = fw.static_ram - fw.ccm + fw.stack_peak;
        checks.push((
            "SRAM (statics there + peak stack)",
            in_sram,
            sram,
            "bytes",
            true,
        ));
        checks.push(("core-coupled RAM (the tree)", fw.ccm, ccm, "bytes", true));
    }
    let mut missed = vec![];
    for (what, value, target, unit, enforced) in checks {
        let verdict = if value <= target { "within" } else { "OVER" };
        say(&format!(
            "firmware_qemu {}: {what}: {value} {unit}, target {target}: {verdict} ({:.0}%)",
            board.name,
            100.0 * value as f64 / target as f64
        ));
        if value > target && enforced {
            missed.push(what);
        }
    }
    assert!(missed.is_empty(), "targets missed: {missed:?}");
}

#[test]
fn log_parser_reads_the_firmware_lines() {
    let log = "INFO  @step 0: cell (12, 11) -> (12, 10), plan 79056600 instructions, q 0.0116 bits 0x3f87ca1d6d63684f, tree_full false, queries 100\n\
               INFO  @path 0 (12, 11)\n\
               INFO  @estimate 0 p 0.25 value 0.2476952916104071 bits 0x3fcfb47ab46b813e\n\
               INFO  @timing plans 15 median 78843080 max 83388160 total 1 instructions\n\
               INFO  @memory flash 506744 (vectors 1024 text 95520 rodata 410200 data-image 0), static-ram 373404 (data 0 bss 373404 uninit 0), stack-peak 33652 of 150884 reserved, drone 373368\n\
               INFO  @done\n";
    let f = parse_log(log).unwrap();
    assert_eq!(f.path, vec![(12, 11)]);
    assert_eq!(f.q_bits, vec![0x3f87ca1d6d63684f]);
    assert_eq!(f.tree_full, vec![false]);
    assert_eq!(f.plan_counts, vec![79056600]);
    assert_eq!(f.estimate_bits, vec![0x3fcfb47ab46b813e]);
    assert_eq!((f.median, f.max), (78843080, 83388160));
    assert_eq!(
        (f.flash, f.static_ram, f.stack_peak),
        (506744, 373404, 33652)
    );
    assert!(f.done);
}
