//! The firmware example's mission fixture: what `firmware-example/` embeds in flash and
//! what its host-side test compares the firmware's log against.
//!
//! [`build`] runs a host mission of a small team (three drones, stochastic
//! communication) on a real built-in field, then *replays* drone 0 alone
//! ([`replay`]): the same start cell, planner seed, own images and the frames it
//! received, each ingested after the own image it followed. The replay must reproduce
//! drone 0's path and own estimate bit for bit (the core is deterministic), or
//! [`build`] fails: that is what makes the recorded frames a valid stand-in for the
//! teammates on the firmware.
//!
//! The field is stored as `u16` codes, value = `code / FIELD_SCALE` (no-data `0xFFFF`),
//! and the host mission itself runs on those decoded values, so the firmware, which
//! decodes the same codes with the same f64 division, sees exactly the host's field.
//! The quantisation step (1.5e-5 of the normalised range) is far below the camera noise
//! (sd 0.05) and the frame quantisation (6.1e-5).
//!
//! Files written by [`write()`] (about 32 KiB in all, commit-ready):
//! * `field.bin`: `nx * ny` little-endian `u16` codes, row-major (`j * nx + i`);
//! * `frames.bin`: drone 0's received frames, records `[tag u16][len u16][bytes]`
//!   (little-endian; `tag` = own images drone 0 had taken when it arrived);
//! * `mission.txt`: `key = value` lines (seed, start, budget, noise, planner seed, ...);
//! * `expected.json`: drone 0's path, per-step Q values, own estimate and posterior
//!   estimate (value and 90 % interval), with the exact f64 bits.

use crate::dataset::{load, Field, LoadOptions};
use crate::mission::{
    camera_image, mission_key, run_mission_with, stream, Comm, MissionConfig, MissionResult,
    Planner,
};
use crate::team::BudgetType;
use qipp_core::capacity::{Capacity, Paper};
use qipp_core::config::MAX_QUANTILES;
use qipp_core::drone::{Drone, DroneSettings, PlanTree};
use qipp_core::estimate::posterior::{DrawBuffer, PosteriorSettings, DRAWS};
use qipp_core::estimate::Estimate;
use qipp_core::geometry::{Cell, Workspace};
use qipp_core::ipp::CellSet;
use qipp_core::pomcpow::SearchTree;
use qipp_core::wire::{MissionKey, KEY_LEN};
use rand_core::RngCore;
use std::fmt::Write as _;
use std::path::Path;

/// No-data code of `field.bin`.
pub const NO_DATA: u16 = 0xFFFF;

/// Largest data code: a value `v` in `[0, 1]` is stored as `round(v * FIELD_SCALE)`.
pub const FIELD_SCALE: u16 = 0xFFFE;

/// The fixture's mission.
#[derive(Debug, Clone)]
pub struct FixtureConfig {
    /// Built-in dataset (a real field).
    pub dataset: String,
    /// Mission seed.
    pub seed: u64,
    /// Team size.
    pub robots: usize,
    /// Each drone's budget (complete budget).
    pub budget: u16,
    /// Start spread alpha: small enough that the stochastic channel delivers frames.
    pub spread: f64,
    /// The channel.
    pub comm: Comm,
    /// Camera noise sd.
    pub noise_sd: f64,
    /// The drone whose mission the firmware runs.
    pub drone: u8,
    /// Image the start cell before the first move (`qipp run --start-image`); off: the
    /// paper's rule.
    pub start_image: bool,
}

impl Default for FixtureConfig {
    fn default() -> Self {
        Self {
            dataset: "st-clair".into(),
            seed: 5,
            robots: 3,
            budget: 15,
            spread: 0.1,
            comm: Comm::PAPER_STOCHASTIC,
            noise_sd: 0.05,
            drone: 0,
            start_image: false,
        }
    }
}

/// The team's mission key bytes: host-sim's [`mission_key`] derivation (4 words of
/// the seed's stream 5, little-endian), which the firmware gets as provisioned bytes.
pub fn key_bytes(seed: u64) -> [u8; KEY_LEN] {
    let mut rng = stream(seed, 5);
    let mut key = [0u8; KEY_LEN];
    for chunk in key.chunks_mut(8) {
        chunk.copy_from_slice(&rng.next_u64().to_le_bytes()[..chunk.len()]);
    }
    key
}

/// Paper settings (the drone's defaults) for drone `id` of a `team`-drone team with
/// `budget` steps, signing and requiring signed frames with the mission key `key`
/// (what host-sim's mission gives each drone).
pub fn drone_settings(id: u8, budget: u16, team: usize, key: [u8; KEY_LEN]) -> DroneSettings {
    DroneSettings {
        id,
        budget,
        key: Some(MissionKey::new(key)),
        team: (1u32 << team) - 1,
        ..DroneSettings::default()
    }
}

/// What one drone did, as the firmware logs it.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneRun {
    /// Cells visited, start first.
    pub path: Vec<Cell>,
    /// Q value of each planning step.
    pub plan_q: Vec<f64>,
    /// Whether each planning step filled its tree.
    pub tree_full: Vec<bool>,
    /// Quantile estimate of its GP mean at the end.
    pub estimate: Vec<f64>,
    /// Its posterior estimate at the end ([`Drone::posterior_estimate`], the defaults
    /// and the mission's seed), with 90 % intervals.
    pub posterior: Vec<Estimate>,
}

/// The fixture: the field codes, the decoded field the mission ran on, the drone's
/// recorded frames, and what the mission and the replay produced.
#[derive(Debug, Clone)]
pub struct Fixture {
    /// The mission.
    pub config: FixtureConfig,
    /// `field.bin`'s codes.
    pub codes: Vec<u16>,
    /// The field decoded from `codes` (what the mission ran on).
    pub field: Field,
    /// The drone's start cell.
    pub start: Cell,
    /// Its planner seed.
    pub planner_seed: u64,
    /// The team's mission key.
    pub key: [u8; KEY_LEN],
    /// Frames it received, `(own images before it, bytes)`.
    pub frames: Vec<(u16, Vec<u8>)>,
    /// The whole team mission.
    pub mission: MissionResult,
    /// Drone `config.drone` replayed alone (equal to its part of `mission`).
    pub replay: DroneRun,
}

/// `u16` codes of a field whose data values lie in `[0, 1]`.
pub fn quantise(field: &Field) -> Result<Vec<u16>, String> {
    field
        .values
        .iter()
        .map(|&v| {
            if v.is_nan() {
                Ok(NO_DATA)
            } else if (0.0..=1.0).contains(&v) {
                Ok((v * f64::from(FIELD_SCALE)).round() as u16)
            } else {
                Err(format!(
                    "field value {v} outside [0, 1]: the fixture needs a min-max normalised field"
                ))
            }
        })
        .collect()
}

/// The field `codes` stand for: `code / FIELD_SCALE` in f64, NaN for no-data (what the
/// firmware computes).
pub fn dequantise(codes: &[u16], nx: usize, ny: usize, name: &str) -> Field {
    Field {
        nx,
        ny,
        values: codes
            .iter()
            .map(|&c| {
                if c == NO_DATA {
                    f64::NAN
                } else {
                    f64::from(c) / f64::from(FIELD_SCALE)
                }
            })
            .collect(),
        name: name.into(),
        source: format!(
            "{name}, quantised to u16 (value = code / {FIELD_SCALE}) for the firmware fixture"
        ),
    }
}

/// Runs the team mission and the replay, and checks that they agree.
pub fn build(cfg: &FixtureConfig) -> Result<Fixture, String> {
    let ws = Workspace::paper();
    let raw = load(
        &cfg.dataset,
        &LoadOptions::default(),
        ws.raster.nx,
        ws.raster.ny,
    )
    .map_err(|e| e.to_string())?;
    let codes = quantise(&raw)?;
    let field = dequantise(&codes, raw.nx, raw.ny, &raw.name);
    let mission_cfg = MissionConfig {
        robots: cfg.robots,
        budget: cfg.budget,
        budget_type: BudgetType::Complete,
        comm: cfg.comm,
        spread: cfg.spread,
        planner: Planner::Pomcpow,
        seed: cfg.seed,
        drone: DroneSettings::default(),
        noise_sd: cfg.noise_sd,
        dropouts: vec![],
        blackout: None,
        reboots: vec![],
        start_image: cfg.start_image,
    };
    // The whole team flies the firmware's profile (`Paper`, f32 hot loops), so that the
    // frames and the expected path are what the firmware must reproduce bit for bit.
    let mission =
        run_mission_with::<Paper>(&field, &ws, &mission_cfg).map_err(|e| e.to_string())?;
    let k = usize::from(cfg.drone);
    let log = mission
        .robots
        .get(k)
        .ok_or_else(|| format!("no drone {k} in a team of {}", cfg.robots))?;
    let start = Cell::new(log.path[0][0], log.path[0][1]);
    let planner_seed = stream(cfg.seed, 100 + u64::from(cfg.drone)).next_u64();
    let key = key_bytes(cfg.seed);
    let probe = b"qipp fixture key check";
    if MissionKey::new(key).tag(probe) != mission_key(cfg.seed).tag(probe) {
        return Err("fixture::key_bytes no longer matches mission::mission_key".into());
    }
    let replay = replay(&field, &ws, cfg, start, planner_seed, key, &log.received)?;
    let host_path: Vec<Cell> = log.path.iter().map(|p| Cell::new(p[0], p[1])).collect();
    if replay.path != host_path {
        return Err(format!(
            "replay path {:?} differs from the mission's {:?}",
            replay.path, host_path
        ));
    }
    if bits(&replay.estimate) != bits(&log.own_estimate) {
        return Err(format!(
            "replay estimate {:?} differs from the mission's {:?}",
            replay.estimate, log.own_estimate
        ));
    }
    Ok(Fixture {
        config: cfg.clone(),
        codes,
        field,
        start,
        planner_seed,
        key,
        frames: log.received.clone(),
        mission,
        replay,
    })
}

/// Drone `cfg.drone` alone: reset at `start`; image (with `start_image`); ingest the
/// frames tagged with the number of images taken so far; then plan, move, image, ingest
/// until the budget is spent; estimate. This is exactly what the firmware does.
pub fn replay(
    field: &Field,
    ws: &Workspace,
    cfg: &FixtureConfig,
    start: Cell,
    planner_seed: u64,
    key: [u8; KEY_LEN],
    frames: &[(u16, Vec<u8>)],
) -> Result<DroneRun, String> {
    let mut d = Box::new(Drone::<Paper>::EMPTY);
    let mut tree: Box<PlanTree<Paper>> = Box::new(SearchTree::EMPTY);
    let err = |what: &str, e: qipp_core::drone::DroneError| {
        format!("replay: {what}: {}", crate::core_words::drone(e))
    };
    d.reset(
        &drone_settings(cfg.drone, cfg.budget, cfg.robots, key),
        ws,
        &field.mask(),
        &CellSet::ALL,
        start,
        planner_seed,
    )
    .map_err(|e| err("reset", e))?;
    let mut run = DroneRun {
        path: vec![start],
        plan_q: vec![],
        tree_full: vec![],
        estimate: vec![],
        posterior: vec![],
    };
    let mut next_frame = 0;
    let mut images: u16 = 0;
    loop {
        if cfg.start_image || d.step() > 0 {
            let pixels = camera_image(
                field,
                ws,
                d.cell(),
                cfg.noise_sd,
                cfg.seed,
                cfg.drone,
                d.step(),
            );
            d.observe(&pixels).map_err(|e| err("observe", e))?;
            images += 1;
        }
        while let Some((tag, bytes)) = frames.get(next_frame) {
            if *tag > images {
                break;
            }
            if *tag < images {
                return Err(format!(
                    "replay: frame {next_frame} tagged {tag} arrived out of order"
                ));
            }
            d.receive_bytes(bytes).map_err(|e| err("receive", e))?;
            next_frame += 1;
        }
        if d.budget_left() == 0 {
            break;
        }
        let plan = d.plan(&mut tree).map_err(|e| err("plan", e))?;
        run.plan_q.push(plan.q);
        run.tree_full.push(plan.tree_full);
        d.move_to(plan.next).map_err(|e| err("move", e))?;
        run.path.push(plan.next);
    }
    if next_frame != frames.len() {
        return Err(format!(
            "replay: {} frames left over (tags beyond the last image)",
            frames.len() - next_frame
        ));
    }
    let mut est = [0.0; MAX_QUANTILES];
    let n = d.estimate(&mut est).map_err(|e| err("estimate", e))?;
    run.estimate = est[..n].to_vec();
    let mut buf: Box<DrawBuffer<f32, DRAWS, { Paper::QUANTILES }>> = Box::new(DrawBuffer::EMPTY);
    let mut post = [Estimate::NAN; Paper::QUANTILES];
    d.posterior_estimate(&PosteriorSettings::with_seed(cfg.seed), &mut buf, &mut post)
        .map_err(|e| err("posterior estimate", e))?;
    run.posterior = post[..n].to_vec();
    Ok(run)
}

/// The exact bits of each posterior estimate's value, lower and upper end, in turn.
pub fn posterior_bits(v: &[Estimate]) -> Vec<u64> {
    v.iter()
        .flat_map(|e| [e.value, e.lower, e.upper])
        .map(f64::to_bits)
        .collect()
}

/// The exact bits of each value.
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// `frames.bin` bytes.
pub fn encode_frames(frames: &[(u16, Vec<u8>)]) -> Vec<u8> {
    let mut out = Vec::new();
    for (tag, bytes) in frames {
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&(bytes.len() as u16).to_le_bytes());
        out.extend_from_slice(bytes);
    }
    out
}

/// Parses `frames.bin`.
pub fn decode_frames(mut bytes: &[u8]) -> Result<Vec<(u16, Vec<u8>)>, String> {
    let mut out = Vec::new();
    while !bytes.is_empty() {
        if bytes.len() < 4 {
            return Err("frames.bin: truncated record header".into());
        }
        let tag = u16::from_le_bytes([bytes[0], bytes[1]]);
        let len = usize::from(u16::from_le_bytes([bytes[2], bytes[3]]));
        let body = bytes
            .get(4..4 + len)
            .ok_or("frames.bin: truncated record")?;
        out.push((tag, body.to_vec()));
        bytes = &bytes[4 + len..];
    }
    Ok(out)
}

/// `field.bin` bytes.
pub fn encode_field(codes: &[u16]) -> Vec<u8> {
    codes.iter().flat_map(|c| c.to_le_bytes()).collect()
}

/// Parses `field.bin`.
pub fn decode_field(bytes: &[u8]) -> Result<Vec<u16>, String> {
    if !bytes.len().is_multiple_of(2) {
        return Err("field.bin: odd length".into());
    }
    Ok(bytes
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect())
}

/// `mission.txt`.
pub fn mission_text(fx: &Fixture) -> String {
    let c = &fx.config;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Made by host-sim's make-firmware-fixture; read by firmware-example/build.rs."
    );
    let _ = writeln!(
        s,
        "# Regenerate: cargo run --release -p qipp-sim --bin make-firmware-fixture"
    );
    let _ = writeln!(s, "dataset = {}", c.dataset);
    let _ = writeln!(s, "seed = {}", c.seed);
    let _ = writeln!(s, "team = {}", c.robots);
    let _ = writeln!(s, "drone = {}", c.drone);
    let _ = writeln!(s, "budget = {}", c.budget);
    let _ = writeln!(
        s,
        "start_image = {}  # 1: image the start cell too; 0: after each move only (the paper)",
        u8::from(c.start_image)
    );
    let _ = writeln!(s, "start_col = {}", fx.start.col);
    let _ = writeln!(s, "start_row = {}", fx.start.row);
    let _ = writeln!(s, "planner_seed = {:#018x}", fx.planner_seed);
    let key: String = fx.key.iter().map(|b| format!("{b:02x}")).collect();
    let _ = writeln!(
        s,
        "key = {key}  # the team's mission key (HMAC-SHA256 frames)"
    );
    let _ = writeln!(
        s,
        "noise_sd_bits = {:#018x}  # {}",
        c.noise_sd.to_bits(),
        c.noise_sd
    );
    let _ = writeln!(s, "nx = {}", fx.field.nx);
    let _ = writeln!(s, "ny = {}", fx.field.ny);
    let _ = writeln!(s, "field_scale = {FIELD_SCALE}");
    let _ = writeln!(s, "frames = {}", fx.frames.len());
    s
}

/// Parses `mission.txt` into `(key, value)` pairs.
pub fn parse_mission_text(text: &str) -> Vec<(String, String)> {
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .filter_map(|l| {
            l.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        })
        .collect()
}

/// `expected.json`.
pub fn expected_json(fx: &Fixture) -> serde_json::Value {
    let c = &fx.config;
    let hex = |b: u64| format!("{b:#018x}");
    let (eta, r) = match c.comm {
        Comm::Stochastic { eta, r } => (eta, r),
        _ => (f64::NAN, f64::NAN),
    };
    let own = &fx.mission.robots[usize::from(c.drone)];
    serde_json::json!({
        "about": "drone's mission as host-sim computes it; the firmware must log the same (firmware-example/README.md)",
        "dataset": c.dataset,
        "seed": c.seed,
        "team": c.robots,
        "budget": c.budget,
        "start_image": c.start_image,
        "spread": c.spread,
        "comm": { "kind": c.comm.name(), "eta": eta, "r": r },
        "noise_sd": c.noise_sd,
        "field_scale": FIELD_SCALE,
        "settings": "DroneSettings::default() (paper), Workspace::paper()",
        "drone": c.drone,
        "start": [fx.start.col, fx.start.row],
        "planner_seed": hex(fx.planner_seed),
        "frames_received": fx.frames.len(),
        "frame_tags": fx.frames.iter().map(|f| f.0).collect::<Vec<_>>(),
        "frames_sent_in_team": fx.mission.frames_sent,
        "frames_delivered_in_team": fx.mission.frames_delivered,
        "path": fx.replay.path.iter().map(|c| [c.col, c.row]).collect::<Vec<_>>(),
        "plan_q": fx.replay.plan_q,
        "plan_q_bits": fx.replay.plan_q.iter().map(|q| hex(q.to_bits())).collect::<Vec<_>>(),
        "tree_full": fx.replay.tree_full,
        "quantiles": DroneSettings::default().quantiles.as_slice(),
        "own_estimate": fx.replay.estimate,
        "own_estimate_bits": bits(&fx.replay.estimate).into_iter().map(hex).collect::<Vec<_>>(),
        "posterior": fx.replay.posterior.iter().map(|e| [e.value, e.lower, e.upper]).collect::<Vec<_>>(),
        "posterior_bits": posterior_bits(&fx.replay.posterior).into_iter().map(hex).collect::<Vec<_>>(),
        "host_plan_ms": own.plan_ms,
    })
}

/// Writes the four fixture files into `dir`.
pub fn write(dir: &Path, fx: &Fixture) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("field.bin"), encode_field(&fx.codes))?;
    std::fs::write(dir.join("frames.bin"), encode_frames(&fx.frames))?;
    std::fs::write(dir.join("mission.txt"), mission_text(fx))?;
    let mut json = expected_json(fx);
    // Wall-clock times differ run to run: keep them out of the committed file.
    if let Some(o) = json.as_object_mut() {
        o.remove("host_plan_ms");
    }
    std::fs::write(
        dir.join("expected.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    Ok(())
}

/// A fixture read back from its files, enough to replay it.
#[derive(Debug, Clone)]
pub struct StoredFixture {
    /// The mission (dataset name, seed, drone, budget, noise; the channel is not
    /// needed for a replay).
    pub config: FixtureConfig,
    /// The decoded field.
    pub field: Field,
    /// Start cell.
    pub start: Cell,
    /// Planner seed.
    pub planner_seed: u64,
    /// The mission key.
    pub key: [u8; KEY_LEN],
    /// The frames.
    pub frames: Vec<(u16, Vec<u8>)>,
}

/// Reads `field.bin`, `frames.bin` and `mission.txt` from `dir`.
pub fn read(dir: &Path) -> Result<StoredFixture, String> {
    let rd =
        |f: &str| std::fs::read(dir.join(f)).map_err(|e| format!("{}: {e}", dir.join(f).display()));
    let text = String::from_utf8(rd("mission.txt")?).map_err(|e| e.to_string())?;
    let kv = parse_mission_text(&text);
    let get = |k: &str| {
        kv.iter()
            .find(|(a, _)| a == k)
            .map(|(_, v)| v.clone())
            .ok_or(format!("mission.txt: no {k}"))
    };
    let int = |k: &str| -> Result<u64, String> {
        let v = get(k)?;
        match v.strip_prefix("0x") {
            Some(h) => u64::from_str_radix(h, 16),
            None => v.parse(),
        }
        .map_err(|e| format!("mission.txt: {k} = {v}: {e}"))
    };
    let (nx, ny) = (int("nx")? as usize, int("ny")? as usize);
    if int("field_scale")? != u64::from(FIELD_SCALE) {
        return Err("mission.txt: field_scale differs from this host-sim's".into());
    }
    let codes = decode_field(&rd("field.bin")?)?;
    if codes.len() != nx * ny {
        return Err(format!(
            "field.bin holds {} codes, want {nx} x {ny}",
            codes.len()
        ));
    }
    let dataset = get("dataset")?;
    let config = FixtureConfig {
        dataset: dataset.clone(),
        seed: int("seed")?,
        robots: int("team")? as usize,
        budget: int("budget")? as u16,
        noise_sd: f64::from_bits(int("noise_sd_bits")?),
        drone: int("drone")? as u8,
        start_image: int("start_image")? != 0,
        ..FixtureConfig::default()
    };
    Ok(StoredFixture {
        config,
        field: dequantise(&codes, nx, ny, &dataset),
        start: Cell::new(int("start_col")? as u8, int("start_row")? as u8),
        planner_seed: int("planner_seed")?,
        key: parse_key(&get("key")?)?,
        frames: decode_frames(&rd("frames.bin")?)?,
    })
}

/// The 32 key bytes from 64 hex digits.
pub fn parse_key(hex: &str) -> Result<[u8; KEY_LEN], String> {
    crate::mission_key::parse_key_hex(hex).map_err(|e| format!("mission.txt: key: {e}"))
}

/// Replays a stored fixture (what the firmware must reproduce).
pub fn replay_stored(fx: &StoredFixture) -> Result<DroneRun, String> {
    replay(
        &fx.field,
        &Workspace::paper(),
        &fx.config,
        fx.start,
        fx.planner_seed,
        fx.key,
        &fx.frames,
    )
}
