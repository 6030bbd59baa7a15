//! `qipp fly`: one drone of a team mission flown over MAVLink 2 (see `crate::fly`);
//! writes the same RUN.json as `qipp run`, plus a `flight` section.

use super::{CliError, CliResult, GpArgs, PlannerArgs};
use crate::dataset::{self, Field, LoadOptions};
use crate::fly::camera::{Camera, FileCamera, SimCamera};
use crate::fly::flight::{check_setup, fly, FlightReport, FlySetup, Outcome};
use crate::fly::journal::Journal;
use crate::fly::link::MavLink;
use crate::fly::mission_file::{CameraSection, MissionFile, PlannerSection};
use crate::fly::radio::UdpRadio;
use crate::fly::transport::Endpoint;
use crate::mission::{
    mission_key, planner_seed, pooled_estimate, team_layout, true_quantiles, CommKind,
    MissionConfig, MissionResult, Planner,
};
use crate::output::{check_writable, write_atomic};
use crate::quantile_set::parse_quantiles;
use clap::Args;
use qipp_core::geometry::Workspace;
use std::path::PathBuf;

/// `qipp fly`.
#[derive(Args, Debug)]
pub struct FlyArgs {
    /// The autopilot link: udpin:HOST:PORT (listen; PX4 SITL's companion port is
    /// udpin:0.0.0.0:14540), udpout:HOST:PORT (send there), tcpout:HOST:PORT (connect
    /// to the autopilot's TCP server, ArduPilot SITL's tcpout:127.0.0.1:5760),
    /// tcpin:HOST:PORT (listen for it) or serial:PATH:BAUD (a UART, e.g.
    /// serial:/dev/ttyAMA0:921600). MAVLink 1 or 2, as the autopilot speaks.
    #[arg(long, default_value = "udpin:0.0.0.0:14540")]
    mavlink: String,
    /// The mission file (TOML; see docs/mission-example.toml).
    #[arg(long)]
    mission: PathBuf,
    /// Where to write RUN.json (also when the flight is given up). Every frame is also
    /// journalled to OUT.frames as it comes (`fly::journal`).
    #[arg(long, default_value = "RUN.json")]
    out: PathBuf,
    /// Check the mission file, its key, its camera source and the link's address
    /// without flying (no socket, serial port or journal is opened) and say what the
    /// flight would do.
    #[arg(long)]
    check: bool,
}

/// The mission's field: the simulated camera's dataset, or the file camera's mask
/// dataset; `None` when there is none (all water, no truth).
fn mission_field(m: &MissionFile, ws: &Workspace) -> CliResult<Option<Field>> {
    let spec = match &m.camera {
        CameraSection::Simulated { dataset, .. } => Some(dataset),
        CameraSection::Files { mask_dataset, .. } => mask_dataset.as_ref(),
    };
    Ok(match spec {
        Some(s) => Some(dataset::load(
            s,
            &LoadOptions::default(),
            ws.raster.nx,
            ws.raster.ny,
        )?),
        None => None,
    })
}

/// A mission file's `[planner]` as `qipp run`'s planner flags, with the camera's
/// `sensor_noise`.
pub(super) fn planner_args(p: &PlannerSection, sensor_noise: f64) -> PlannerArgs {
    PlannerArgs {
        queries: p.queries,
        depth: p.depth,
        discount: p.discount,
        variance_weight: p.variance_weight,
        share_weight: p.share_weight,
        stride: p.stride,
        imagine: p.imagine,
        objective: p.objective,
        ucb_c: p.ucb_c,
        k_action: p.k_action,
        alpha_action: p.alpha_action,
        k_observation: p.k_observation,
        alpha_observation: p.alpha_observation,
        sensor_noise,
        eager_rewards: p.eager_rewards,
        gp: GpArgs {
            lengthscale: p.lengthscale,
            signal_var: p.signal_var,
            noise: p.noise,
            prior_mean: p.prior_mean,
        },
    }
}

/// A mission checked in full and ready to fly: nothing opened yet.
struct Prepared {
    endpoint: Endpoint,
    m: MissionFile,
    q: qipp_core::quantile::QuantileSet,
    planner_args: PlannerArgs,
    field: Option<Field>,
    cfg: MissionConfig,
    layout: crate::mission::TeamLayout,
    setup: FlySetup,
    camera: Box<dyn Camera>,
    camera_words: String,
    key_words: String,
    talk: bool,
}

/// Everything `qipp fly` checks before it opens a socket or a file: the link's
/// address, the mission file, its key, the camera source and everything the drone
/// will check of its settings.
fn prepare(a: &FlyArgs) -> CliResult<Prepared> {
    let endpoint: Endpoint = a.mavlink.parse().map_err(|e| format!("--mavlink {e}"))?;
    let m = MissionFile::load(&a.mission).map_err(|e| CliError(e.to_string()))?;
    let here = a.mission.display();
    let q = parse_quantiles(&m.quantiles).map_err(|e| format!("{here}: quantiles {e}"))?;
    let p = &m.planner;
    let sensor_noise = match &m.camera {
        CameraSection::Simulated { sensor_noise, .. } => *sensor_noise,
        CameraSection::Files { .. } => 0.0,
    };
    let planner_args = planner_args(p, sensor_noise);
    let settings = planner_args
        .drone(q.clone())
        .map_err(|e| format!("{here}: [planner]/[camera]: {e} (the flag's name is the field's)"))?;
    let w = &m.workspace;
    let ws = Workspace::new(
        w.width_m,
        w.height_m,
        w.grid[0],
        w.grid[1],
        w.camera[0],
        w.camera[1],
    )
    .map_err(|e| {
        use qipp_core::geometry::GeometryError as G;
        let key = match e {
            G::BadSize => format!("width_m = {}, height_m = {}", w.width_m, w.height_m),
            G::CameraTooLarge => format!("camera = {:?}", w.camera),
            G::GridTooLarge | G::LakeTooLarge => format!("grid = {:?}", w.grid),
            G::RasterTooLarge => format!("grid = {:?}, camera = {:?}", w.grid, w.camera),
        };
        format!(
            "{here}: workspace.{key}: {}",
            crate::core_words::geometry(e)
        )
    })?;
    let field = mission_field(&m, &ws)?;
    let t = &m.team;
    if t.estimator != crate::estimates::EstimatorChoice::Pooled {
        return Err(format!(
            "{here}: [team] estimator = \"{}\": qipp fly reports the pooled estimate only \
             (the flight does not keep which image each value came from); use \"pooled\"",
            t.estimator.name()
        )
        .into());
    }
    let cfg = MissionConfig {
        robots: t.robots,
        budget: t.budget,
        budget_type: t.budget_type,
        comm: t.comm.channel(),
        spread: t.spread,
        planner: Planner::Pomcpow,
        seed: t.seed,
        drone: settings,
        noise_sd: planner_args.sensor_noise,
        dropouts: vec![],
        blackout: None,
        reboots: vec![],
        start_image: t.start_image,
    };
    let water = Field {
        nx: ws.raster.nx,
        ny: ws.raster.ny,
        values: vec![0.0; ws.raster.nx * ws.raster.ny],
        name: "none".into(),
        source: "no dataset: all water, no truth".into(),
    };
    let layout_field = field.as_ref().unwrap_or(&water);
    let layout = team_layout(
        layout_field,
        &qipp_core::geometry::Lake::of_workspace(&ws),
        &cfg,
    )
    .map_err(|e| format!("{here}: [team]: {e}"))?;
    let k = m.drone as usize;
    let mut drone = cfg.drone.clone();
    drone.id = m.drone;
    drone.budget = layout.budget[k];
    drone.team = (1u32 << t.robots) - 1;
    drone.share = crate::mission::team_share(&drone.share, &layout.starts, k)
        .map_err(|e| format!("{here}: [planner] share_weight: {e}"))?;
    let key = m.key().map_err(|e| CliError(e.to_string()))?;
    let key_words = match (&key, &t.key_file) {
        (Some(_), Some(f)) => format!("frames signed with the 32-byte key of {}", f.display()),
        _ => {
            "no key file: a lone drone sends no frame (the run's own key keeps it qipp run's drone)"
                .into()
        }
    };
    // A lone drone sends no frame; `qipp run`'s key keeps it the same drone.
    drone.key = Some(key.unwrap_or_else(|| mission_key(t.seed)));
    let talk = t.robots > 1 && t.comm == CommKind::Full;
    let setup = FlySetup {
        drone,
        ws,
        mask: layout_field.mask(),
        allowed: layout.allowed[k].to_cell_set(),
        start: layout.starts[k],
        planner_seed: planner_seed(t.seed, k, 0),
        placement: m.placement(),
        origin_latlon: m.workspace.origin_latlon.map(|[a, b]| (a, b)),
        timing: m.timing,
        team_budgets: layout.budget.clone(),
        talk,
        lockstep: t.lockstep,
        start_image: t.start_image,
        setpoint_hz: m.mavlink.setpoint_hz,
        heartbeat_hz: m.mavlink.heartbeat_hz,
    };
    check_setup(&setup).map_err(|e| format!("{here}: drone {}: {e}", m.drone))?;
    let (camera, camera_words): (Box<dyn Camera>, String) = match (&m.camera, &field) {
        (
            CameraSection::Simulated {
                sensor_noise,
                dataset,
            },
            Some(f),
        ) => (
            Box::new(SimCamera::new(f.clone(), ws, *sensor_noise, t.seed)),
            format!("simulated: images of {dataset} with noise {sensor_noise}"),
        ),
        (CameraSection::Files { dir, .. }, _) => {
            if !dir.is_dir() {
                return Err(CliError(format!(
                    "{here}: camera.dir {}: not a folder",
                    dir.display()
                )));
            }
            (
                Box::new(FileCamera::new(dir, ws.image_pixels())),
                format!("files: trigger and image files in {}", dir.display()),
            )
        }
        (CameraSection::Simulated { .. }, None) => {
            return Err(CliError(format!(
                "{here}: the simulated camera has no dataset"
            )))
        }
    };
    check_writable(&a.out)?;
    Ok(Prepared {
        endpoint,
        m,
        q,
        planner_args,
        field,
        cfg,
        layout,
        setup,
        camera,
        camera_words,
        key_words,
        talk,
    })
}

/// What `qipp fly --check` says the flight would do.
fn describe(a: &FlyArgs, p: &Prepared, journal: &std::path::Path) -> String {
    let (m, s) = (&p.m, &p.setup);
    let mut lines = vec![
        format!("{}: the mission is good; the flight would:", a.mission.display()),
        format!(
            "  link: {} ({}), as system {} component {}; MAVLink 2 until the autopilot (system {}) is heard, then its framing",
            p.endpoint,
            p.endpoint.describe(),
            m.mavlink.system_id,
            m.mavlink.component_id,
            m.mavlink.system_id
        ),
        format!(
            "  drone {} of {}: start cell ({}, {}), budget {} steps, planner seed {}",
            m.drone, m.team.robots, s.start.col, s.start.row, s.drone.budget, s.planner_seed
        ),
        format!("  camera: {}", p.camera_words),
        format!("  key: {}", p.key_words),
    ];
    let corners: Vec<String> = s
        .placement
        .corners(&s.ws)
        .iter()
        .map(|c| format!("({:.1}, {:.1})", c.n, c.e))
        .collect();
    lines.push(match s.origin_latlon {
        Some((lat, lon)) => format!(
            "  workspace: corner at ({lat}, {lon}), placed from the autopilot's EKF origin; altitude {} m",
            s.placement.altitude_m
        ),
        None => format!(
            "  workspace corners in local NED, m: {} at {} m altitude",
            corners.join(" "),
            s.placement.altitude_m
        ),
    });
    lines.push(match (m.radio(), p.talk) {
        (Some(r), true) => format!(
            "  radio: listen on {}, send frames to {}",
            r.bind,
            r.send_to
                .iter()
                .map(|a| a.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        _ => "  radio: none (no teammate to talk to)".into(),
    });
    let keep = match Journal::would_keep(journal) {
        Some(k) => format!(" (the one there now kept as {})", k.display()),
        None => String::new(),
    };
    lines.push(format!(
        "  write {} at the end, every frame to {} as it comes{keep}",
        a.out.display(),
        journal.display()
    ));
    lines.join("\n")
}

pub(super) fn fly_cmd(a: &FlyArgs) -> CliResult {
    let journal_path = PathBuf::from(format!("{}.frames", a.out.display()));
    let prepared = prepare(a)?;
    if a.check {
        println!("{}", describe(a, &prepared, &journal_path));
        return Ok(());
    }
    let Prepared {
        endpoint,
        m,
        q,
        planner_args,
        field,
        cfg,
        layout,
        setup,
        mut camera,
        talk,
        ..
    } = prepared;
    let here = a.mission.display();
    let p = &m.planner;
    let t = &m.team;
    let ws = setup.ws;
    let mut link = MavLink::open(&endpoint, m.mavlink.system_id, m.mavlink.component_id)
        .map_err(|e| format!("--mavlink {}: cannot open: {e}", a.mavlink))?;
    let radio_settings = m.radio();
    let mut radio = match (&radio_settings, talk) {
        (Some(r), true) => Some(
            UdpRadio::open(r, m.drone)
                .map_err(|e| format!("{here}: radio.bind {}: cannot bind: {e}", r.bind))?,
        ),
        _ => None,
    };
    let t0 = std::time::Instant::now();
    let mut say = |line: String| eprintln!("[{:8.2} s] {line}", t0.elapsed().as_secs_f64());
    let (mut journal, kept) = Journal::create(&journal_path)
        .map_err(|e| format!("{}: cannot create: {e}", journal_path.display()))?;
    if let Some(k) = kept {
        say(format!(
            "{} was there (an earlier flight's frames): kept as {}",
            journal_path.display(),
            k.display()
        ));
    }
    let report = fly(
        &setup,
        &mut link,
        radio.as_mut(),
        camera.as_mut(),
        Some(&mut journal),
        &mut say,
    )
    .map_err(|e| format!("drone {}: {e}", m.drone))?;
    let res = mission_result(&report, field.as_ref(), &cfg, &layout.regions);
    let settings = serde_json::json!({
        "command": "fly", "mission_file": a.mission, "mavlink": a.mavlink,
        "dataset": match &m.camera { CameraSection::Simulated { dataset, .. } => Some(dataset), CameraSection::Files { mask_dataset, .. } => mask_dataset.as_ref() },
        "field": field.as_ref().map(|f| &f.name), "source": field.as_ref().map(|f| &f.source),
        "drone": m.drone, "robots": t.robots, "budget": t.budget, "budget_type": t.budget_type,
        "comm": t.comm, "spread": t.spread, "quantiles": q.as_slice(),
        "planner": Planner::Pomcpow, "model": "sparse", "profile": "host", "seed": t.seed,
        "queries": p.queries, "depth": p.depth,
        "discount": p.discount, "variance_weight": p.variance_weight,
        "share_weight": p.share_weight,
        "stride": p.stride, "imagine": p.imagine, "objective": p.objective,
            "ucb_c": p.ucb_c, "k_action": p.k_action, "alpha_action": p.alpha_action,
            "k_observation": p.k_observation, "alpha_observation": p.alpha_observation,
            "eager_rewards": p.eager_rewards,
        "lengthscale": p.lengthscale, "signal_var": p.signal_var,
        "noise": p.noise, "prior_mean": p.prior_mean,
        "sensor_noise": planner_args.sensor_noise, "lockstep": t.lockstep,
        "start_image": t.start_image,
        "workspace_m": [ws.raster.width_m, ws.raster.height_m], "grid": [ws.cols, ws.rows],
        "camera": [ws.cam_x, ws.cam_y], "raster": [ws.raster.nx, ws.raster.ny],
        "placement": report.placement, "origin_latlon": m.workspace.origin_latlon,
        "timing": setup.timing,
        "radio": radio_settings,
    });
    let mut json = res.run_json(settings);
    json["flight"] = flight_json(&report);
    let text = serde_json::to_string_pretty(&json).map_err(|e| CliError(e.to_string()))?;
    write_atomic(&a.out, text.as_bytes())?;
    println!("rmse,{}", res.rmse);
    match &report.outcome {
        Outcome::Done => Ok(()),
        Outcome::GaveUp(why) => Err(CliError(format!(
            "gave up: {why}; {} written with the {} images measured",
            a.out.display(),
            report.images
        ))),
        Outcome::Failed(why) => Err(CliError(format!(
            "failed: {why}; {} written with the {} images measured",
            a.out.display(),
            report.images
        ))),
    }
}

/// The flight as `qipp run`'s result: the estimate is the quantiles of every value the
/// drone holds (its own and its teammates' frames), scored against the field's when
/// there is one (NaN, written null, when not).
fn mission_result(
    r: &FlightReport,
    field: Option<&Field>,
    cfg: &MissionConfig,
    regions: &Option<Vec<u8>>,
) -> MissionResult {
    let q = &cfg.drone.quantiles;
    let mut pooled: Vec<f64> = r.own_values.iter().chain(&r.team_values).copied().collect();
    let true_values = match field {
        Some(f) => true_quantiles(f, q),
        None => vec![f64::NAN; q.len()],
    };
    let (estimated_values, rmse) = pooled_estimate(&mut pooled, q, &true_values);
    let estimates = crate::estimates::pooled_only(&estimated_values, rmse);
    MissionResult {
        true_values,
        estimated_values,
        rmse,
        estimates,
        measurements: pooled.len(),
        images: r.images,
        frames_sent: r.frames_sent,
        frames_delivered: r.frames_delivered,
        robots: vec![r.log.clone()],
        regions: regions.clone(),
    }
}

/// RUN.json's `flight` section: how it ended and every fault, counted.
fn flight_json(r: &FlightReport) -> serde_json::Value {
    let rx = &r.rx;
    serde_json::json!({
        "outcome": r.outcome,
        "skipped": r.skipped,
        "holds": r.holds,
        "lockstep_timeouts": r.lockstep_timeouts,
        "team_wait_timed_out": r.team_wait_timed_out,
        "frames_resent": r.frames_resent,
        "own_measurements": r.own_values.len(),
        "mavlink": r.link,
        "radio": r.radio,
        "rx": {
            "accepted": rx.accepted, "bad_crc": rx.bad_crc, "bad_version": rx.bad_version,
            "malformed": rx.malformed, "unsigned": rx.unsigned, "unverifiable": rx.unverifiable,
            "bad_mac": rx.bad_mac, "unknown_sender": rx.unknown_sender, "replayed": rx.replayed,
            "too_old": rx.too_old, "old_boot": rx.old_boot, "wrong_camera": rx.wrong_camera,
        },
        "duration_s": r.duration_s,
        "journal_error": r.journal_error,
    })
}
