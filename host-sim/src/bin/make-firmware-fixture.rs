//! Writes `firmware-example/fixtures/`: the field, drone 0's received frames, the
//! mission's numbers and the expected path and estimate (see `qipp_sim::fixture`).
//!
//! ```text
//! cargo run --release -p qipp-sim --bin make-firmware-fixture            # (re)write
//! cargo run --release -p qipp-sim --bin make-firmware-fixture -- --check # compare only
//! ```
use clap::Parser;
use qipp_sim::fixture::{self, FixtureConfig};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(about = "Make the firmware example's mission fixture (firmware-example/fixtures/)")]
struct Args {
    /// Output directory.
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../firmware-example/fixtures"))]
    out: PathBuf,
    /// Built-in dataset (a real field).
    #[arg(long, default_value = "st-clair")]
    dataset: String,
    /// Mission seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Start spread alpha.
    #[arg(long)]
    spread: Option<f64>,
    /// Do not write: check that the files in --out equal what this host-sim makes.
    #[arg(long)]
    check: bool,
    /// Only replay the stored fixture in --out (what the firmware runs) and print it.
    #[arg(long)]
    replay: bool,
}

fn main() -> ExitCode {
    let a = Args::parse();
    if a.replay {
        let run = fixture::read(&a.out).and_then(|fx| fixture::replay_stored(&fx));
        return match run {
            Ok(run) => {
                let path: Vec<(u8, u8)> = run.path.iter().map(|c| (c.col, c.row)).collect();
                println!("path {path:?}");
                println!(
                    "estimate {:?} bits {:x?}",
                    run.estimate,
                    fixture::bits(&run.estimate)
                );
                println!("posterior {:?}", run.posterior);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("make-firmware-fixture: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let mut cfg = FixtureConfig {
        dataset: a.dataset,
        ..FixtureConfig::default()
    };
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if let Some(s) = a.spread {
        cfg.spread = s;
    }
    let fx = match fixture::build(&cfg) {
        Ok(fx) => fx,
        Err(e) => {
            eprintln!("make-firmware-fixture: {e}");
            return ExitCode::FAILURE;
        }
    };
    let tags: Vec<u16> = fx.frames.iter().map(|f| f.0).collect();
    eprintln!(
        "{} seed {} spread {}: drone {} start ({}, {}), {} frames received (tags {:?}), team delivered {} of {} sent",
        cfg.dataset,
        cfg.seed,
        cfg.spread,
        cfg.drone,
        fx.start.col,
        fx.start.row,
        fx.frames.len(),
        tags,
        fx.mission.frames_delivered,
        fx.mission.frames_sent
    );
    eprintln!(
        "path {:?}",
        fx.replay
            .path
            .iter()
            .map(|c| (c.col, c.row))
            .collect::<Vec<_>>()
    );
    eprintln!(
        "estimate {:?} (replay of drone {} alone equals the team mission bit for bit)",
        fx.replay.estimate, cfg.drone
    );
    eprintln!("posterior estimate {:?}", fx.replay.posterior);
    if a.check {
        let dir = tempdir_for_check();
        if let Err(e) = fixture::write(&dir, &fx) {
            eprintln!("make-firmware-fixture: {e}");
            return ExitCode::FAILURE;
        }
        let mut same = true;
        for f in ["field.bin", "frames.bin", "mission.txt", "expected.json"] {
            let new = std::fs::read(dir.join(f)).unwrap_or_default();
            let old = std::fs::read(a.out.join(f)).unwrap_or_default();
            if new != old {
                eprintln!(
                    "{}: differs from what this host-sim makes",
                    a.out.join(f).display()
                );
                same = false;
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
        if !same {
            eprintln!("regenerate: cargo run --release -p qipp-sim --bin make-firmware-fixture");
            return ExitCode::FAILURE;
        }
        eprintln!("{}: up to date", a.out.display());
        return ExitCode::SUCCESS;
    }
    if let Err(e) = fixture::write(&a.out, &fx) {
        eprintln!("make-firmware-fixture: writing {}: {e}", a.out.display());
        return ExitCode::FAILURE;
    }
    eprintln!("wrote {}", a.out.display());
    ExitCode::SUCCESS
}

fn tempdir_for_check() -> PathBuf {
    std::env::temp_dir().join(format!("qipp-fixture-check-{}", std::process::id()))
}
