//! The flight loop: one core drone flown over the MAVLink link. It feeds the link's
//! events to the [`Pilot`], streams the pilot's setpoint and the companion's heartbeat,
//! hands teammates' datagrams to the drone's authenticated receive path, and does what
//! the pilot asks: trigger the camera and absorb the image (then broadcast its frame),
//! plan the next cell and fly there, log a skipped cell, hold, give up.
//!
//! The drone takes its steps as `qipp run` does: an image at the start cell only with
//! `start_image` (the paper images after each move), then per step a plan, a move (one step of budget, also when the cell is then skipped: the
//! vehicle flew), an image. With the simulated camera, the same seed and settings, and
//! (in a team) every frame delivered in the simulator's order (`lockstep`), the path and
//! estimate are `qipp run`'s bit for bit.

use super::camera::{Camera, Shot};
use super::journal::{Journal, Whose};
use super::link::{LinkCounters, LinkEvent, MavLink};
use super::pilot::{Action, GiveUp, HoldRecord, Phase, Pilot, Resume, SkipReason, Timing};
use super::placement::{ned_of_latlon, Placement};
use super::radio::{RadioCounters, UdpRadio};
use crate::mission::RobotLog;
use qipp_core::capacity::Host;
use qipp_core::drone::{Drone, DroneError, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::ipp::CellSet;
use qipp_core::pomcpow::{SearchError, SearchTree};
use qipp_core::wire::{ObservationFrame, MAX_FRAME_LEN};
use std::collections::BTreeSet;
use std::time::{Duration, Instant};

/// Everything one drone's flight needs (the CLI builds it from the mission file).
#[derive(Clone)]
pub struct FlySetup {
    /// The drone's settings: id, budget, key and team already set.
    pub drone: DroneSettings,
    /// The workspace.
    pub ws: Workspace,
    /// Its no-data (land) mask.
    pub mask: Mask,
    /// The cells this drone may enter.
    pub allowed: CellSet,
    /// Its start cell.
    pub start: Cell,
    /// Its planner's seed.
    pub planner_seed: u64,
    /// Where the workspace lies in local NED (its origin replaced, when `origin_latlon`
    /// is set, by that point's place from the autopilot's EKF origin).
    pub placement: Placement,
    /// The workspace's `(0, 0)` corner as (latitude, longitude), degrees, if so given.
    pub origin_latlon: Option<(f64, f64)>,
    /// Tolerances and timeouts.
    pub timing: Timing,
    /// Every team member's budget, by id (this drone's too).
    pub team_budgets: Vec<u16>,
    /// Whether teammates exchange frames (comm full, a team).
    pub talk: bool,
    /// Plan only once the frames the simulator would have delivered are held.
    pub lockstep: bool,
    /// Image the start cell too (`qipp run --start-image`); off: after each move only.
    pub start_image: bool,
    /// Setpoint rate, Hz.
    pub setpoint_hz: f64,
    /// Companion heartbeat rate, Hz.
    pub heartbeat_hz: f64,
}

/// How the flight ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "outcome", content = "reason")]
pub enum Outcome {
    /// Every step flown.
    Done,
    /// Abandoned by the pilot (link lost, vehicle never ready, ...).
    GaveUp(GiveUp),
    /// A drone call failed (a bug or a corrupt state): what it said.
    Failed(String),
}

/// A cell that was not imaged.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SkipRecord {
    /// The drone's step (moves made) when it was skipped.
    pub step: u16,
    /// The cell, `[col, row]`.
    pub cell: [u8; 2],
    /// Why.
    pub reason: SkipReason,
}

/// What a flight did.
#[derive(Debug, Clone)]
pub struct FlightReport {
    /// How it ended.
    pub outcome: Outcome,
    /// This drone's log, as in `qipp run`'s RUN.json.
    pub log: RobotLog,
    /// Values this drone measured (no-data excluded), as its frames carry them.
    pub own_values: Vec<f64>,
    /// Values in the teammates' frames it accepted.
    pub team_values: Vec<f64>,
    /// Own images taken.
    pub images: usize,
    /// Own frames sent, counted once per teammate (as `qipp run` counts).
    pub frames_sent: usize,
    /// Teammates' frames accepted.
    pub frames_delivered: usize,
    /// Own frames sent again while waiting for teammates (each to every address).
    pub frames_resent: usize,
    /// Cells not imaged.
    pub skipped: Vec<SkipRecord>,
    /// Holds.
    pub holds: Vec<HoldRecord>,
    /// Steps planned without every lockstep frame (the wait timed out).
    pub lockstep_timeouts: Vec<u16>,
    /// The end's wait for teammates' last frames timed out.
    pub team_wait_timed_out: bool,
    /// The MAVLink link's counters.
    pub link: LinkCounters,
    /// The radio's.
    pub radio: Option<RadioCounters>,
    /// The drone's receive path's (accepted and dropped frames by cause).
    pub rx: qipp_core::wire::RxCounters,
    /// Wall time of the flight, s.
    pub duration_s: f64,
    /// The journal failed (and was given up): its path and the error.
    pub journal_error: Option<String>,
    /// Where the workspace was placed (the origin found, for a latitude/longitude one).
    pub placement: Placement,
}

/// Why a flight could not start.
#[derive(Debug)]
pub struct SetupError(pub DroneError);

impl std::fmt::Display for SetupError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use qipp_core::gp::GpError;
        use qipp_core::ipp::IppError;
        use qipp_core::objective::ObjectiveError;
        let gp = |e: &GpError| {
            match e {
            GpError::SpacingTooCoarse => {
                "planner.lengthscale is too short for the workspace: the belief's features lie further apart than it (lengthen it, or shrink the workspace)"
            }
            GpError::BadSettings => {
                "planner.lengthscale, signal_var and noise must be finite and > 0, prior_mean finite (or the workspace is too large to place)"
            }
            GpError::NotFinite | GpError::OutOfRange => {
                "the workspace is too large (its coordinates are out of range)"
            }
            _ => "the belief cannot be built with these [planner] and [workspace] settings",
        }
        };
        let objective = |e: &ObjectiveError| {
            match e {
            ObjectiveError::TooManyPoints => {
                "planner.stride leaves no objective raster (or too many points): want 1 to the raster's side".to_string()
            }
            ObjectiveError::NoData => "the objective raster holds no water pixel".into(),
            ObjectiveError::Gp(g) => gp(g).into(),
            e => format!("the objective cannot be built with these settings ({e:?})"),
        }
        };
        match &self.0 {
            DroneError::Capacity(c) => write!(
                f,
                "the settings do not fit the drone's capacity profile: {c} is too small"
            ),
            DroneError::Gp(g) => write!(f, "{}", gp(g)),
            DroneError::Objective(o) | DroneError::Ipp(IppError::Objective(o)) => {
                write!(f, "{}", objective(o))
            }
            DroneError::Ipp(IppError::TooDeep) => {
                write!(f, "planner.depth is 0 or deeper than the drone holds")
            }
            DroneError::BadStart => write!(f, "the start cell is outside the grid or on land"),
            e => write!(
                f,
                "the drone refused its settings: {}",
                crate::core_words::drone(*e)
            ),
        }
    }
}

impl std::error::Error for SetupError {}

/// The frames (sender, step) a drone must hold before it plans step `round`, in the
/// simulator's order: lower ids' images of this round, higher ids' of the round before
/// (only those a teammate's budget lets it take; step 0, the start cell, only with
/// `start_image`).
fn lockstep_needs(me: u8, round: u16, budgets: &[u16], start_image: bool) -> Vec<(u8, u16)> {
    budgets
        .iter()
        .enumerate()
        .filter(|&(j, _)| j != me as usize)
        .filter_map(|(j, &b)| {
            let step = if j < me as usize { round } else { round - 1 };
            (b >= step && (step > 0 || start_image)).then_some((j as u8, step))
        })
        .collect()
}

/// Every frame the teammates will send: steps `1..=budget` of each (and 0 with
/// `start_image`).
fn all_team_frames(me: u8, budgets: &[u16], start_image: bool) -> Vec<(u8, u16)> {
    let first = u16::from(!start_image);
    budgets
        .iter()
        .enumerate()
        .filter(|&(j, _)| j != me as usize)
        .flat_map(move |(j, &b)| (first..=b).map(move |s| (j as u8, s)))
        .collect()
}

/// The loop's own state besides the pilot and the drone.
struct Crew<'a> {
    setup: &'a FlySetup,
    drone: Box<Drone<Host>>,
    tree: Box<PlanTree<Host>>,
    held: BTreeSet<(u8, u16)>,
    report: FlightReport,
    wait_since: Option<f64>,
    /// Camera triggers so far (a skipped image's number is not used again).
    shots: u32,
    /// Own frames as sent, for sending again while waiting for teammates.
    sent: Vec<Vec<u8>>,
    /// When own frames may next be sent again, s.
    next_resend: f64,
}

/// How often a drone waiting for teammates sends its own frames again, s.
pub const RESEND_S: f64 = 0.25;

impl Crew<'_> {
    fn receive(&mut self, bytes: &[u8], journal: &mut Option<&mut Journal>) {
        if self.drone.receive_bytes(bytes).is_err() {
            return; // counted by the receive path
        }
        self.journal(journal, Whose::Team, bytes);
        // Authenticated above; read its header and values.
        if let Ok(f) = ObservationFrame::decode(bytes) {
            self.held.insert((f.sender, f.step));
            self.report.team_values.extend(f.values().flatten());
            self.report.frames_delivered += 1;
        }
    }

    fn shot(&mut self) -> Shot {
        let cell = self.drone.cell();
        self.shots += 1;
        Shot {
            index: self.shots - 1,
            drone: self.drone.id(),
            step: self.drone.step(),
            cell,
            centre_m: self.setup.ws.cell_centre_m(cell),
            ned: self.report.placement.cell_target(&self.setup.ws, cell),
        }
    }

    /// Journals a frame; a failing journal is reported once and the flight goes on
    /// (RUN.json still gets everything).
    fn journal(&mut self, journal: &mut Option<&mut Journal>, whose: Whose, bytes: &[u8]) {
        if let Some(j) = journal.as_deref_mut() {
            if let Err(e) = j.append(whose, bytes) {
                self.report.journal_error = Some(format!("{}: {e}", j.path().display()));
                *journal = None;
            }
        }
    }

    /// Absorbs an own image, journals and broadcasts its frame.
    fn image(
        &mut self,
        pixels: &[f64],
        radio: Option<&mut UdpRadio>,
        journal: &mut Option<&mut Journal>,
    ) -> Result<(), String> {
        let frame = self.drone.observe(pixels).map_err(|e| {
            format!(
                "the drone refused the image: {}",
                crate::core_words::drone(e)
            )
        })?;
        self.report.own_values.extend(frame.values().flatten());
        self.report.images += 1;
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = self
            .drone
            .encode(&frame, &mut buf)
            .map_err(|e| format!("cannot encode the frame: {}", crate::core_words::drone(e)))?;
        self.journal(journal, Whose::Own, &buf[..n]);
        if let (true, Some(radio)) = (self.setup.talk, radio) {
            radio.send(&buf[..n]);
            self.sent.push(buf[..n].to_vec());
            self.report.frames_sent += self.setup.team_budgets.len() - 1;
        }
        Ok(())
    }

    fn skip(&mut self, reason: SkipReason) {
        let c = self.drone.cell();
        self.report.skipped.push(SkipRecord {
            step: self.drone.step(),
            cell: [c.col, c.row],
            reason,
        });
    }

    /// Whether the frames needed now are held, or the wait timed out. While it waits it
    /// sends its own frames again every [`RESEND_S`]: a teammate may be waiting for one
    /// that was lost (sent before it listened, a dropped datagram); the copies are
    /// dropped by the receivers' replay windows (counted `replayed`).
    fn team_ready(&mut self, needs: &[(u8, u16)], now: f64, radio: Option<&mut UdpRadio>) -> bool {
        if needs.iter().all(|n| self.held.contains(n)) {
            self.wait_since = None;
            return true;
        }
        let since = *self.wait_since.get_or_insert(now);
        if now - since > self.setup.timing.team_timeout_s {
            self.wait_since = None;
            return true;
        }
        if let (Some(radio), true) = (radio, now >= self.next_resend) {
            for f in &self.sent {
                radio.send(f);
            }
            self.report.frames_resent += self.sent.len();
            self.next_resend = now + RESEND_S;
        }
        false
    }
}

/// Waits for the autopilot's GPS_GLOBAL_ORIGIN, asking for it every second and sending
/// the companion's heartbeat meanwhile; gives up after `ready_timeout_s`.
fn wait_for_origin(
    link: &mut MavLink,
    s: &FlySetup,
    clock: &dyn Fn() -> f64,
) -> Result<(f64, f64), GiveUp> {
    let (mut next_ask, mut next_heartbeat) = (0.0, 0.0);
    loop {
        let now = clock();
        for e in link.poll() {
            if let LinkEvent::GlobalOrigin(lat, lon) = e {
                return Ok((lat, lon));
            }
        }
        if now >= next_heartbeat && link.send_heartbeat() {
            next_heartbeat = now + 1.0 / s.heartbeat_hz;
        }
        if now >= next_ask && link.request_global_origin() {
            next_ask = now + 1.0;
        }
        if now > s.timing.ready_timeout_s {
            return Err(GiveUp::NeverReady {
                waited_s: now,
                missing: "the autopilot's GPS_GLOBAL_ORIGIN (its EKF origin)".into(),
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The drone of `setup`, reset to its start: what it refuses is refused here.
fn ready_drone(s: &FlySetup) -> Result<Box<Drone<Host>>, SetupError> {
    let mut drone: Box<Drone<Host>> = Box::new(Drone::EMPTY);
    drone
        .reset(
            &s.drone,
            &s.ws,
            &s.mask,
            &s.allowed,
            s.start,
            s.planner_seed,
        )
        .map_err(SetupError)?;
    Ok(drone)
}

/// Checks everything the drone will check of `setup` (its settings, capacity,
/// workspace, start), without flying: `qipp fly` calls it before it opens a socket or a
/// file.
pub fn check_setup(setup: &FlySetup) -> Result<(), SetupError> {
    ready_drone(setup).map(|_| ())
}

/// Flies the mission; every frame held goes to `journal` as it comes; `say` gets one
/// line per event for the operator. Returns the report whatever the outcome (nothing
/// measured is lost); errs only when the drone refuses its settings.
pub fn fly(
    setup: &FlySetup,
    link: &mut MavLink,
    mut radio: Option<&mut UdpRadio>,
    camera: &mut dyn Camera,
    mut journal: Option<&mut Journal>,
    say: &mut dyn FnMut(String),
) -> Result<FlightReport, SetupError> {
    let s = setup;
    let drone = ready_drone(s)?;
    let me = drone.id();
    let mut crew = Crew {
        setup: s,
        drone,
        tree: Box::new(SearchTree::EMPTY),
        held: BTreeSet::new(),
        report: FlightReport {
            outcome: Outcome::Done,
            log: RobotLog {
                id: me,
                budget: s.drone.budget,
                path: vec![[s.start.col, s.start.row]],
                plan_ms: vec![],
                tree_full_steps: 0,
                received: vec![],
                own_estimate: vec![],
            },
            own_values: vec![],
            team_values: vec![],
            images: 0,
            frames_sent: 0,
            frames_delivered: 0,
            frames_resent: 0,
            skipped: vec![],
            holds: vec![],
            lockstep_timeouts: vec![],
            team_wait_timed_out: false,
            link: LinkCounters::default(),
            radio: None,
            rx: Default::default(),
            duration_s: 0.0,
            journal_error: None,
            placement: s.placement,
        },
        wait_since: None,
        shots: 0,
        sent: vec![],
        next_resend: 0.0,
    };
    let t0 = Instant::now();
    let clock = || t0.elapsed().as_secs_f64();
    let mut flying = true;
    if let Some(corner) = s.origin_latlon {
        say(format!(
            "drone {me}: waiting for the autopilot's GPS_GLOBAL_ORIGIN (its EKF origin) to place the workspace"
        ));
        match wait_for_origin(link, s, &clock) {
            Ok(ekf) => {
                let (n, e) = ned_of_latlon(ekf, corner);
                crew.report.placement.origin_n = n;
                crew.report.placement.origin_e = e;
                say(format!(
                    "drone {me}: EKF origin ({:.7}, {:.7}): the workspace corner is at ({n:.2}, {e:.2}) m NED",
                    ekf.0, ekf.1
                ));
            }
            Err(why) => {
                say(format!("drone {me}: giving up: {why}"));
                crew.report.outcome = Outcome::GaveUp(why);
                flying = false;
            }
        }
    }
    let placement = crew.report.placement;
    let corners: Vec<String> = placement
        .corners(&s.ws)
        .iter()
        .map(|p| format!("({:.1}, {:.1})", p.n, p.e))
        .collect();
    say(format!(
        "drone {me}: workspace corners in local NED, m (set the geofence to these, with a margin): {}",
        corners.join(" ")
    ));
    let mut pilot = Pilot::new(s.timing, placement.cell_target(&s.ws, s.start), clock());
    if !s.start_image {
        pilot = pilot.without_start_image();
    }
    let (mut next_heartbeat, mut next_setpoint) = (0.0, 0.0);
    let mut last_setpoint = None;
    let mut said: Option<String> = None;
    say(format!(
        "drone {me}: start cell ({}, {}), budget {}, listening for the autopilot",
        s.start.col, s.start.row, s.drone.budget
    ));
    // Not flying: gave up before the first setpoint (no EKF origin).
    if flying {
        loop {
            let now = clock();
            for e in link.poll() {
                match e {
                    LinkEvent::Heartbeat(m) => pilot.heartbeat(now, m),
                    LinkEvent::Position(p) => pilot.position(now, p),
                    LinkEvent::GlobalOrigin(..) => {}
                }
            }
            if let Some(r) = radio.as_deref_mut() {
                for bytes in r.receive() {
                    crew.receive(&bytes, &mut journal);
                }
            }
            // At the rate once the vehicle is known (the first as soon as it is).
            if now >= next_heartbeat && link.send_heartbeat() {
                next_heartbeat = now + 1.0 / s.heartbeat_hz;
            }
            // At the rate, and at once when the setpoint changes.
            let setpoint = pilot.setpoint();
            if now >= next_setpoint || setpoint != last_setpoint {
                if let Some(sp) = setpoint {
                    link.send_setpoint(sp, (now * 1e3) as u32);
                }
                last_setpoint = setpoint;
                next_setpoint = now + 1.0 / s.setpoint_hz;
            }
            let imaging = matches!(
                pilot.phase(),
                Phase::Imaging { .. }
                    | Phase::Holding {
                        resume: Resume::Imaging,
                        ..
                    }
            );
            if imaging {
                let result = match camera.poll() {
                    Ok(None) => None,
                    Ok(Some(px)) => Some(crew.image(&px, radio.as_deref_mut(), &mut journal).err()),
                    Err(e) => Some(Some(format!("camera: {e}"))),
                };
                if let Some(failure) = result {
                    if let Some(Action::Skipped(r)) = pilot.imaged(failure) {
                        say(format!("drone {me}: cell skipped: {r:?}"));
                        crew.skip(r);
                    }
                }
            }
            let waiting = matches!(pilot.phase(), Phase::Waiting | Phase::Holding { .. });
            let w = if waiting {
                pilot.waiting_for(now)
            } else {
                None
            };
            if w.is_some() && w != said {
                say(format!("drone {me}: {}", w.clone().unwrap_or_default()));
            }
            said = w;
            match pilot.tick(now) {
                None => {}
                Some(Action::Capture) => {
                    let shot = crew.shot();
                    if let Err(e) = camera.trigger(&shot) {
                        if let Some(Action::Skipped(r)) = pilot.imaged(Some(format!("camera: {e}")))
                        {
                            say(format!("drone {me}: cell skipped: {r:?}"));
                            crew.skip(r);
                        }
                    }
                }
                Some(Action::Skipped(r)) => {
                    say(format!("drone {me}: cell skipped: {r:?}"));
                    crew.skip(r);
                }
                Some(Action::Hold(c)) => say(format!("drone {me}: holding position ({c:?})")),
                Some(Action::Resumed) => say(format!("drone {me}: link back, resuming")),
                Some(Action::GiveUp(why)) => {
                    say(format!("drone {me}: giving up: {why}"));
                    crew.report.outcome = Outcome::GaveUp(why);
                    break;
                }
                Some(Action::Plan) => {
                    if crew.drone.budget_left() == 0 {
                        let needs = if s.talk {
                            all_team_frames(me, &s.team_budgets, s.start_image)
                        } else {
                            vec![]
                        };
                        let held_all = needs.iter().all(|n| crew.held.contains(n));
                        if crew.team_ready(&needs, now, radio.as_deref_mut()) {
                            crew.report.team_wait_timed_out = !held_all;
                            pilot.finish();
                            say(format!("drone {me}: every step flown"));
                            break;
                        }
                    } else {
                        let round = crew.drone.step() + 1;
                        let needs = if s.lockstep {
                            lockstep_needs(me, round, &s.team_budgets, s.start_image)
                        } else {
                            vec![]
                        };
                        let held_all = needs.iter().all(|n| crew.held.contains(n));
                        if crew.team_ready(&needs, now, radio.as_deref_mut()) {
                            if !held_all {
                                say(format!(
                                "drone {me}: step {round} planned without every teammate frame (waited {} s)",
                                s.timing.team_timeout_s
                            ));
                                crew.report.lockstep_timeouts.push(round);
                            }
                            let t = Instant::now();
                            let plan = crew.drone.plan(&mut crew.tree);
                            crew.report
                                .log
                                .plan_ms
                                .push(t.elapsed().as_secs_f64() * 1e3);
                            let next = match plan {
                                Ok(p) => {
                                    if p.tree_full {
                                        crew.report.log.tree_full_steps += 1;
                                    }
                                    p.next
                                }
                                Err(DroneError::Search(SearchError::NoActions)) => {
                                    pilot.finish();
                                    say(format!("drone {me}: no move left"));
                                    break;
                                }
                                Err(e) => {
                                    crew.report.outcome = Outcome::Failed(format!(
                                        "plan: {}",
                                        crate::core_words::drone(e)
                                    ));
                                    break;
                                }
                            };
                            if let Err(e) = crew.drone.move_to(next) {
                                crew.report.outcome = Outcome::Failed(format!(
                                    "move: {}",
                                    crate::core_words::drone(e)
                                ));
                                break;
                            }
                            crew.report.log.path.push([next.col, next.row]);
                            pilot.go_to(placement.cell_target(&s.ws, next), now);
                        }
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let mut est = [0.0; qipp_core::config::MAX_QUANTILES];
    match crew.drone.estimate(&mut est) {
        Ok(q) => crew.report.log.own_estimate = est[..q].to_vec(),
        Err(e) => say(format!(
            "drone {me}: no estimate of its own: {}",
            crate::core_words::drone(e)
        )),
    }
    crew.report.holds = pilot.holds().to_vec();
    crew.report.link = link.counters();
    crew.report.radio = radio.map(|r| r.counters());
    crew.report.rx = *crew.drone.rx_counters();
    crew.report.duration_s = clock();
    Ok(crew.report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lockstep_needs_are_the_simulators_round_order() {
        // Drone 1 of 3 planning round 4: drone 0's image of round 4, drone 2's of 3.
        assert_eq!(
            lockstep_needs(1, 4, &[15, 15, 15], false),
            vec![(0, 4), (2, 3)]
        );
        // A teammate whose budget is spent sends nothing more.
        assert_eq!(lockstep_needs(1, 4, &[3, 15, 2], false), vec![]);
        // Start images (step 0) only with start_image.
        assert_eq!(lockstep_needs(0, 1, &[5, 5], true), vec![(1, 0)]);
        assert_eq!(lockstep_needs(0, 1, &[5, 5], false), vec![]);
        assert_eq!(all_team_frames(0, &[2, 1], true), vec![(1, 0), (1, 1)]);
        assert_eq!(all_team_frames(0, &[2, 1], false), vec![(1, 1)]);
    }
}
