//! The mission file of `qipp fly` (TOML; `docs/mission-example.toml` is a commented
//! example): one drone's part of a team mission. Every section but `[camera]` may be
//! left out, and every field has the default `qipp run` uses, so a file that sets the
//! same team, budget, seed and planner as a `qipp run` flies that run's mission.
//! Relative paths are relative to the mission file's folder. Unknown fields are errors
//! (a misspelt field would otherwise fly with its default).

use super::pilot::Timing;
use super::placement::Placement;
use super::radio::RadioSettings;
use crate::estimates::EstimatorChoice;
use crate::mission::{CommKind, ImagineMode, ObjectiveMode};
use crate::team::BudgetType;
use qipp_core::wire::MissionKey;
use serde::Deserialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// The whole file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionFile {
    /// This drone's id in the team, `0..robots`.
    pub drone: u8,
    /// `quartiles`, `extrema` or `0.1,0.5,...`.
    #[serde(default = "default_quantiles")]
    pub quantiles: String,
    /// The team.
    #[serde(default)]
    pub team: TeamSection,
    /// The workspace and where it lies.
    #[serde(default)]
    pub workspace: WorkspaceSection,
    /// The planner (the flags of `qipp run`, same defaults).
    #[serde(default)]
    pub planner: PlannerSection,
    /// Where images come from.
    pub camera: CameraSection,
    /// The team radio (needed when teammates exchange frames).
    #[serde(default)]
    pub radio: Option<RadioSection>,
    /// Tolerances and timeouts.
    #[serde(default)]
    pub timing: Timing,
    /// This companion's MAVLink identity and rates.
    #[serde(default)]
    pub mavlink: MavlinkSection,
}

fn default_quantiles() -> String {
    "quartiles".into()
}

/// `[team]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TeamSection {
    /// Team size.
    pub robots: usize,
    /// Total budget `B_T` (steps).
    pub budget: u16,
    /// `complete` | `shared`.
    pub budget_type: BudgetType,
    /// `none` | `full` | `partitioned` (the radio is real: `stochastic` is the
    /// simulator's channel and is refused).
    pub comm: CommKind,
    /// Start spread alpha in `[0, 1]` (start cells by Lloyd's algorithm, as `qipp run`).
    pub spread: f64,
    /// Mission seed: start cells, planner seeds and the simulated camera's noise.
    pub seed: u64,
    /// The 32-byte mission key as 64 hex digits in a file (one line).
    pub key_file: Option<PathBuf>,
    /// Keep the simulator's round order: plan only once every frame the simulator would
    /// have delivered by then is held (teammates with lower ids this round, higher ids
    /// the round before), waiting at most `timing.team_timeout_s`.
    pub lockstep: bool,
    /// Also image the start cell (`qipp run --start-image`); off (the default): after
    /// each move only, as the paper.
    pub start_image: bool,
    /// The estimate RUN.json reports as `rmse` / `estimated_values` (`qipp run
    /// --estimator`): `pooled` (the default, the paper's). The flight keeps bare values,
    /// not each value's image, so `qipp fly` computes the pooled estimate only.
    pub estimator: EstimatorChoice,
}

impl Default for TeamSection {
    fn default() -> Self {
        Self {
            robots: 1,
            budget: 15,
            budget_type: BudgetType::Complete,
            comm: CommKind::Full,
            spread: 0.66,
            seed: 0,
            key_file: None,
            lockstep: false,
            start_image: false,
            estimator: EstimatorChoice::Pooled,
        }
    }
}

/// `[workspace]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkspaceSection {
    /// Width along the workspace's x axis, m.
    pub width_m: f64,
    /// Height along y, m.
    pub height_m: f64,
    /// Grid columns and rows.
    pub grid: [usize; 2],
    /// Camera pixels along x and y per image.
    pub camera: [usize; 2],
    /// North and east of the workspace's `(0, 0)` corner in the autopilot's local NED
    /// frame, m.
    pub origin_ned: [f64; 2],
    /// Or its latitude and longitude, degrees: placed from the autopilot's EKF origin
    /// (GPS_GLOBAL_ORIGIN, asked for at the start).
    pub origin_latlon: Option<[f64; 2]>,
    /// Direction of the workspace's x axis, degrees clockwise from north.
    pub heading_deg: f64,
    /// Survey altitude above the local NED origin, m.
    pub altitude_m: f64,
}

impl Default for WorkspaceSection {
    fn default() -> Self {
        Self {
            width_m: 80.0,
            height_m: 60.0,
            grid: [25, 25],
            camera: [5, 5],
            origin_ned: [0.0, 0.0],
            origin_latlon: None,
            heading_deg: 90.0,
            altitude_m: 10.0,
        }
    }
}

/// `[planner]`: the planner flags of `qipp run`, with their defaults.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct PlannerSection {
    pub queries: u32,
    pub depth: usize,
    pub discount: f64,
    pub variance_weight: f64,
    pub share_weight: f64,
    pub stride: usize,
    pub imagine: ImagineMode,
    pub objective: ObjectiveMode,
    pub ucb_c: f64,
    pub k_action: f64,
    pub alpha_action: f64,
    pub k_observation: f64,
    pub alpha_observation: f64,
    pub eager_rewards: bool,
    pub lengthscale: f64,
    pub signal_var: f64,
    pub noise: f64,
    pub prior_mean: f64,
}

impl Default for PlannerSection {
    fn default() -> Self {
        Self {
            queries: 100,
            depth: 4,
            discount: 0.8,
            variance_weight: qipp_core::objective::DEFAULT_VARIANCE_WEIGHT,
            share_weight: 1.0,
            stride: 5,
            imagine: ImagineMode::Sample,
            objective: ObjectiveMode::Paper,
            ucb_c: std::f64::consts::SQRT_2,
            k_action: 10.0,
            alpha_action: 0.1,
            k_observation: 5.0,
            alpha_observation: 1.0 / 15.0,
            eager_rewards: false,
            lengthscale: 12.0,
            signal_var: 1.0,
            noise: 0.05,
            prior_mean: 0.0,
        }
    }
}

/// `[camera]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum CameraSection {
    /// Images from a dataset, as `qipp run` measures them.
    Simulated {
        /// A built-in dataset name or a file (`qipp run --dataset`).
        dataset: String,
        /// Measurement noise added to each pixel.
        #[serde(default = "default_sensor_noise")]
        sensor_noise: f64,
    },
    /// Images from files an external process drops (see `fly::camera`).
    Files {
        /// The folder of trigger and image files.
        dir: PathBuf,
        /// A dataset whose no-data pixels are land (the lake's mask) and whose values,
        /// if known, are the truth RUN.json scores against; none: all water, no score.
        #[serde(default)]
        mask_dataset: Option<String>,
    },
}

fn default_sensor_noise() -> f64 {
    0.05
}

/// `[radio]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadioSection {
    /// Where teammates' frames arrive, `HOST:PORT` (e.g. `0.0.0.0:14600`).
    pub bind: SocketAddr,
    /// Where own frames go: the radio subnet's broadcast address or each
    /// teammate's address.
    pub send_to: Vec<SocketAddr>,
}

/// `[mavlink]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MavlinkSection {
    /// This companion's system id (the autopilot's, usually 1).
    pub system_id: u8,
    /// Its component id (MAV_COMP_ID_ONBOARD_COMPUTER = 191).
    pub component_id: u8,
    /// How often the current setpoint is sent, Hz (PX4 leaves offboard below 2 Hz).
    pub setpoint_hz: f64,
    /// How often the companion's HEARTBEAT is sent, Hz.
    pub heartbeat_hz: f64,
}

impl Default for MavlinkSection {
    fn default() -> Self {
        Self {
            system_id: 1,
            component_id: super::link::COMP_ID_ONBOARD_COMPUTER,
            setpoint_hz: 10.0,
            heartbeat_hz: 1.0,
        }
    }
}

/// Why a mission file was refused: the file and the problem.
#[derive(Debug)]
pub struct MissionFileError {
    /// The file (the mission file, or the key file it names).
    pub path: PathBuf,
    /// What is wrong, naming the field.
    pub problem: String,
}

impl std::fmt::Display for MissionFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.problem)
    }
}

impl std::error::Error for MissionFileError {}

impl MissionFile {
    /// Reads and checks `path` (the ranges that need no other module; the planner's
    /// are checked where its settings are built).
    pub fn load(path: &Path) -> Result<Self, MissionFileError> {
        let fail = |problem: String| MissionFileError {
            path: path.to_path_buf(),
            problem,
        };
        let text = read_capped(path, MAX_MISSION_BYTES).map_err(fail)?;
        let mut m: MissionFile = toml::from_str(&text).map_err(|e| {
            fail(
                e.to_string()
                    .lines()
                    .collect::<Vec<_>>()
                    .join(" ")
                    .replace("  ", " "),
            )
        })?;
        m.check().map_err(fail)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let rel = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        };
        if let Some(k) = &mut m.team.key_file {
            rel(k);
        }
        match &mut m.camera {
            CameraSection::Files {
                dir: d,
                mask_dataset,
            } => {
                rel(d);
                if let Some(s) = mask_dataset {
                    *s = resolve_dataset(dir, s);
                }
            }
            CameraSection::Simulated { dataset, .. } => *dataset = resolve_dataset(dir, dataset),
        }
        Ok(m)
    }

    fn check(&self) -> Result<(), String> {
        let t = &self.team;
        if t.comm == CommKind::Stochastic {
            return Err(
                "team.comm = \"stochastic\" is the simulator's channel; a real radio is \
                 full (frames reach the teammates it reaches), none or partitioned"
                    .into(),
            );
        }
        let most = qipp_core::config::MAX_DRONES;
        if !(1..=most).contains(&t.robots) {
            return Err(format!("team.robots = {}: must be 1 to {most}", t.robots));
        }
        if (self.drone as usize) >= t.robots {
            return Err(format!(
                "drone = {}: not in a team of {} (ids are 0 to {})",
                self.drone,
                t.robots,
                t.robots.saturating_sub(1)
            ));
        }
        let teammates_talk = t.robots > 1 && t.comm == CommKind::Full;
        if teammates_talk && self.radio.is_none() {
            return Err(
                "a team with comm = \"full\" needs a [radio] section (bind, send_to)".into(),
            );
        }
        if teammates_talk && t.key_file.is_none() {
            return Err("a team that exchanges frames needs team.key_file (64 hex digits)".into());
        }
        if t.lockstep && !teammates_talk {
            return Err("team.lockstep needs a team (robots > 1) with comm = \"full\"".into());
        }
        let w = &self.workspace;
        if !(w.altitude_m.is_finite() && w.altitude_m > 0.0) {
            return Err(format!(
                "workspace.altitude_m = {}: must be > 0 m",
                w.altitude_m
            ));
        }
        if !(w.heading_deg.is_finite() && w.origin_ned.iter().all(|v| v.is_finite())) {
            return Err("workspace.heading_deg and origin_ned must be finite".into());
        }
        if let Some([lat, lon]) = w.origin_latlon {
            if w.origin_ned != [0.0, 0.0] {
                return Err("workspace: give origin_ned or origin_latlon, not both".into());
            }
            if !((-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)) {
                return Err(format!(
                    "workspace.origin_latlon = [{lat}, {lon}]: want [latitude -90..90, longitude -180..180] degrees"
                ));
            }
        }
        let s = &self.timing;
        for (name, v) in [
            ("tolerance_m", s.tolerance_m),
            ("altitude_tolerance_m", s.altitude_tolerance_m),
            ("cell_timeout_s", s.cell_timeout_s),
            ("camera_timeout_s", s.camera_timeout_s),
            ("hold_after_s", s.hold_after_s),
            ("give_up_after_s", s.give_up_after_s),
            ("ready_timeout_s", s.ready_timeout_s),
            ("team_timeout_s", s.team_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("timing.{name} = {v}: must be > 0"));
            }
        }
        if s.give_up_after_s <= s.hold_after_s {
            return Err(format!(
                "timing.give_up_after_s = {} must be longer than hold_after_s = {}",
                s.give_up_after_s, s.hold_after_s
            ));
        }
        let cell = (w.width_m / w.grid[0].max(1) as f64).min(w.height_m / w.grid[1].max(1) as f64);
        if s.tolerance_m >= cell / 2.0 {
            return Err(format!(
                "timing.tolerance_m = {} must be under half a cell ({:.2} m), or a \
                 neighbour's centre would count as reached",
                s.tolerance_m,
                cell / 2.0
            ));
        }
        let m = &self.mavlink;
        if !(m.setpoint_hz >= 2.0 && m.setpoint_hz <= 100.0) {
            return Err(format!(
                "mavlink.setpoint_hz = {}: must be 2 to 100 (PX4 leaves offboard below 2 Hz)",
                m.setpoint_hz
            ));
        }
        if !(m.heartbeat_hz >= 0.2 && m.heartbeat_hz <= 50.0) {
            return Err(format!(
                "mavlink.heartbeat_hz = {}: must be 0.2 to 50",
                m.heartbeat_hz
            ));
        }
        Ok(())
    }

    /// The workspace's placement.
    pub fn placement(&self) -> Placement {
        let w = &self.workspace;
        Placement {
            origin_n: w.origin_ned[0],
            origin_e: w.origin_ned[1],
            heading_deg: w.heading_deg,
            altitude_m: w.altitude_m,
        }
    }

    /// The radio's settings, if any.
    pub fn radio(&self) -> Option<RadioSettings> {
        self.radio.as_ref().map(|r| RadioSettings {
            bind: r.bind,
            send_to: r.send_to.clone(),
        })
    }

    /// The mission key from `team.key_file` (`None` when there is none).
    pub fn key(&self) -> Result<Option<MissionKey>, MissionFileError> {
        let Some(path) = &self.team.key_file else {
            return Ok(None);
        };
        let fail = |problem: String| MissionFileError {
            path: path.clone(),
            problem,
        };
        let text = read_capped(path, MAX_KEY_BYTES).map_err(fail)?;
        parse_key(text.trim()).map(Some).map_err(fail)
    }
}

/// The largest mission file read, bytes (a real one is a few kB).
pub const MAX_MISSION_BYTES: u64 = 1 << 20;
/// The largest key file read, bytes (64 hex digits and a line end, some slack).
pub const MAX_KEY_BYTES: u64 = 4096;

/// A text file of at most `max` bytes, read without reading more (`/dev/zero` or a
/// wrong path to a large file is refused at once, not read into memory).
pub fn read_capped(path: &Path, max: u64) -> Result<String, String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut bytes = Vec::new();
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read: {e}"))?;
    if bytes.len() as u64 > max {
        return Err(format!("larger than {max} bytes: not this kind of file"));
    }
    String::from_utf8(bytes).map_err(|_| "not text (UTF-8)".into())
}

/// A dataset spec relative to `dir` when it names a file there (built-in names stay).
fn resolve_dataset(dir: &Path, spec: &str) -> String {
    let p = dir.join(spec);
    if Path::new(spec).is_relative() && p.exists() {
        p.to_string_lossy().into_owned()
    } else {
        spec.to_string()
    }
}

/// A mission key from 64 hex digits.
pub fn parse_key(hex: &str) -> Result<MissionKey, String> {
    crate::mission_key::parse_key_hex(hex).map(MissionKey::new)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, text: &str) -> PathBuf {
        let p = dir.join("m.toml");
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn the_committed_example_loads() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/mission-example.toml");
        let m = MissionFile::load(&p).unwrap();
        assert_eq!(m.team.robots, 3);
        assert!(m.key().unwrap().is_some());
    }

    #[test]
    fn a_minimal_file_takes_the_run_defaults() {
        let d = tempfile::tempdir().unwrap();
        let m = MissionFile::load(&write(
            d.path(),
            "drone = 0\n[camera]\nkind = \"simulated\"\ndataset = \"synthetic-A\"\n",
        ))
        .unwrap();
        assert_eq!(m.team.budget, 15);
        assert_eq!(m.planner.queries, 100);
        assert_eq!(m.quantiles, "quartiles");
        assert!(m.key().unwrap().is_none());
    }

    #[test]
    fn errors_name_the_file_and_the_field() {
        let d = tempfile::tempdir().unwrap();
        let cam = "[camera]\nkind = \"simulated\"\ndataset = \"synthetic-A\"\n";
        let bad = |text: &str, want: &str| {
            let e = MissionFile::load(&write(d.path(), text))
                .unwrap_err()
                .to_string();
            assert!(e.contains("m.toml") && e.contains(want), "{e} / {want}");
        };
        bad(&format!("drone = 0\nbudgett = 3\n{cam}"), "budgett");
        bad(&format!("drone = 2\n{cam}"), "drone = 2");
        bad(
            &format!("drone = 0\n[team]\nrobots = 0\n{cam}"),
            "team.robots = 0: must be 1 to 16",
        );
        bad(
            &format!("drone = 0\n[team]\ncomm = \"stochastic\"\n{cam}"),
            "stochastic",
        );
        bad(&format!("drone = 0\n[team]\nrobots = 2\n{cam}"), "[radio]");
        bad(
            &format!("drone = 0\n[timing]\ntolerance_m = 2.0\n{cam}"),
            "half a cell",
        );
        bad(
            &format!("drone = 0\n[timing]\nhold_after_s = 40.0\n{cam}"),
            "give_up_after_s",
        );
        bad(
            &format!("drone = 0\n[mavlink]\nsetpoint_hz = 1.0\n{cam}"),
            "setpoint_hz",
        );
        bad(
            &format!("drone = 0\n[workspace]\norigin_latlon = [95.0, 8.0]\n{cam}"),
            "latitude",
        );
        bad(
            &format!(
                "drone = 0\n[workspace]\norigin_ned = [1.0, 0.0]\norigin_latlon = [47.0, 8.0]\n{cam}"
            ),
            "not both",
        );
        bad("drone = 0\n", "camera");
    }

    #[test]
    fn a_key_or_mission_file_that_never_ends_is_refused_at_once() {
        let d = tempfile::tempdir().unwrap();
        let m = write(
            d.path(),
            "drone = 0\n[team]\nkey_file = \"/dev/zero\"\n[camera]\nkind = \"simulated\"\ndataset = \"synthetic-A\"\n",
        );
        let e = MissionFile::load(&m)
            .unwrap()
            .key()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/dev/zero") && e.contains("larger than 4096 bytes"),
            "{e}"
        );
        let e = MissionFile::load(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("larger than"), "{e}");
    }

    #[test]
    fn keys_are_64_hex_digits() {
        assert!(parse_key(&"ab".repeat(32)).is_ok());
        assert!(parse_key(&"ab".repeat(31))
            .unwrap_err()
            .contains("64 hex digits"));
        assert!(parse_key(&"zz".repeat(32)).is_err());
    }
}
