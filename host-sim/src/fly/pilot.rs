//! The flight's state machine, free of MAVLink, sockets and clocks: what the companion
//! does next, from what the autopilot last said (heartbeat, arming, mode, position) and
//! the time. The link adapter feeds it; the flight loop acts on what it asks for.
//!
//! ```text
//! Waiting --ready--> Going --within tolerance--> Imaging --image--> Planning --next--> Going
//!                      |  \--timeout: skip-------------------------^     \--budget spent--> Done
//!  any flying phase --heartbeat older than hold_after, or disarmed / out of offboard-->
//!  Holding --link back and ready--> the phase it left (its timer restarted)
//!  Holding --heartbeat older than give_up_after (or not ready that long)--> GaveUp
//! ```
//!
//! Times are seconds on one monotonic clock; positions metres in the autopilot's local
//! NED frame.

/// A point in the autopilot's local NED frame, metres (down is negative altitude).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Ned {
    /// North, m.
    pub n: f64,
    /// East, m.
    pub e: f64,
    /// Down, m.
    pub d: f64,
}

impl Ned {
    /// Horizontal distance to `o`, m.
    pub fn horizontal_to(&self, o: &Ned) -> f64 {
        ((self.n - o.n).powi(2) + (self.e - o.e).powi(2)).sqrt()
    }
}

/// The flight's timing and tolerances (the mission file's `[timing]`; a field left out
/// takes its default).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// A cell is reached when the vehicle is this close horizontally, m. Must be under
    /// half a cell, so a neighbour's position never counts.
    pub tolerance_m: f64,
    /// ... and this close vertically, m.
    pub altitude_tolerance_m: f64,
    /// A cell not reached this long after its setpoint was sent is skipped, s.
    pub cell_timeout_s: f64,
    /// No image this long after the camera was triggered: the cell is skipped, s.
    pub camera_timeout_s: f64,
    /// No autopilot HEARTBEAT for this long: hold position, s.
    pub hold_after_s: f64,
    /// No HEARTBEAT (or not armed and in offboard/guided) for this long: give up, s.
    pub give_up_after_s: f64,
    /// Waiting this long at the start for a vehicle that is armed and in
    /// offboard/guided mode: give up, s.
    pub ready_timeout_s: f64,
    /// The longest wait for teammates' frames (lockstep, and at the end), s. The flight
    /// loop's, not the pilot's.
    pub team_timeout_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            tolerance_m: 1.0,
            altitude_tolerance_m: 1.0,
            cell_timeout_s: 60.0,
            camera_timeout_s: 10.0,
            hold_after_s: 3.0,
            give_up_after_s: 30.0,
            ready_timeout_s: 600.0,
            team_timeout_s: 30.0,
        }
    }
}

/// What the autopilot's last HEARTBEAT said.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VehicleMode {
    /// `MAV_MODE_FLAG_SAFETY_ARMED`.
    pub armed: bool,
    /// In a mode that follows a companion's setpoints (PX4 offboard, ArduPilot GUIDED).
    pub guided: bool,
}

/// Why the companion holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HoldCause {
    /// No HEARTBEAT for longer than `hold_after_s`.
    LinkLost,
    /// The vehicle was disarmed or left offboard/guided (a pilot took over).
    NotReady,
}

/// Why the flight was abandoned.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GiveUp {
    /// No vehicle armed and in offboard/guided within `ready_timeout_s` of the start.
    NeverReady {
        /// Seconds waited.
        waited_s: f64,
        /// What was missing at the end.
        missing: String,
    },
    /// No HEARTBEAT for longer than `give_up_after_s`.
    LinkLost {
        /// Seconds since the last heartbeat.
        silent_s: f64,
    },
    /// Not armed and in offboard/guided for longer than `give_up_after_s`.
    NotReady {
        /// Seconds held.
        held_s: f64,
    },
}

impl std::fmt::Display for GiveUp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NeverReady { waited_s, missing } => write!(
                f,
                "the vehicle was not ready within {waited_s:.1} s (still {missing})"
            ),
            Self::LinkLost { silent_s } => {
                write!(f, "no HEARTBEAT from the autopilot for {silent_s:.1} s")
            }
            Self::NotReady { held_s } => write!(
                f,
                "the vehicle was not armed in offboard/guided mode for {held_s:.1} s"
            ),
        }
    }
}

/// Why a cell was skipped.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SkipReason {
    /// The vehicle was not within tolerance in `cell_timeout_s`; where it was, and how
    /// far from the target horizontally (m).
    NotReached {
        /// Last reported position, if any.
        at: Option<Ned>,
        /// Horizontal miss, m (`None`: no position).
        miss_m: Option<f64>,
    },
    /// The camera gave no image in `camera_timeout_s`.
    CameraTimeout,
    /// The camera failed (the message names the file and the problem).
    Camera(String),
}

/// The phase the flight is in.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Before the first cell: waiting for a HEARTBEAT, arming and offboard/guided.
    Waiting,
    /// Flying to the target; skipped at `deadline`.
    Going {
        /// When the cell is given up, s.
        deadline: f64,
    },
    /// At the target, the camera triggered; skipped at `deadline`.
    Imaging {
        /// When the image is given up, s.
        deadline: f64,
    },
    /// At (or given up on) the target, waiting for the next plan.
    Planning,
    /// Holding position after a fault; `resume` is what it goes back to.
    Holding {
        /// Why.
        cause: HoldCause,
        /// Since when, s.
        since: f64,
        /// The phase to go back to (its timer restarts).
        resume: Resume,
    },
    /// Every step flown.
    Done,
    /// Abandoned.
    GaveUp(GiveUp),
}

/// What a hold goes back to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resume {
    /// Flying to the target.
    Going,
    /// Waiting for the image.
    Imaging,
    /// Waiting for the next plan.
    Planning,
}

/// What the flight loop must do now.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// The vehicle is at the target: trigger the camera.
    Capture,
    /// Plan the next cell and call [`Pilot::go_to`] (or [`Pilot::finish`]). Asked for on
    /// every tick while planning is possible.
    Plan,
    /// The target cell is skipped (no image); plan the next one.
    Skipped(SkipReason),
    /// A hold began.
    Hold(HoldCause),
    /// The hold ended; the flight resumes.
    Resumed,
    /// The flight is abandoned: write what was measured and stop.
    GiveUp(GiveUp),
}

/// One hold, for the log.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HoldRecord {
    /// Why.
    pub cause: HoldCause,
    /// Start, s since the flight began.
    pub from_s: f64,
    /// End, s (`None`: never resumed).
    pub to_s: Option<f64>,
}

/// The state machine. Feed it [`Pilot::heartbeat`] and [`Pilot::position`]; call
/// [`Pilot::tick`] often and act on its [`Action`]s; stream [`Pilot::setpoint`].
#[derive(Debug, Clone)]
pub struct Pilot {
    timing: Timing,
    phase: Phase,
    target: Ned,
    started: f64,
    last_heartbeat: Option<f64>,
    mode: Option<VehicleMode>,
    position: Option<(f64, Ned)>,
    hold_at: Option<Ned>,
    holds: Vec<HoldRecord>,
    /// The next arrival is not imaged (the start cell under the paper's rule).
    skip_next_image: bool,
}

impl Pilot {
    /// A flight that will first fly to `start` (the start cell's centre at survey
    /// altitude), beginning at time `now`.
    pub fn new(timing: Timing, start: Ned, now: f64) -> Self {
        Self {
            timing,
            phase: Phase::Waiting,
            target: start,
            started: now,
            last_heartbeat: None,
            mode: None,
            position: None,
            hold_at: None,
            holds: Vec::new(),
            skip_next_image: false,
        }
    }

    /// The same flight, but arriving at `start` it plans at once instead of imaging
    /// (the paper images after each move only).
    pub fn without_start_image(mut self) -> Self {
        self.skip_next_image = true;
        self
    }

    /// The phase.
    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// The holds so far.
    pub fn holds(&self) -> &[HoldRecord] {
        &self.holds
    }

    /// The current target.
    pub fn target(&self) -> Ned {
        self.target
    }

    /// The last reported position.
    pub fn last_position(&self) -> Option<Ned> {
        self.position.map(|(_, p)| p)
    }

    /// The autopilot's HEARTBEAT at `now`.
    pub fn heartbeat(&mut self, now: f64, mode: VehicleMode) {
        self.last_heartbeat = Some(now);
        self.mode = Some(mode);
    }

    /// The autopilot's LOCAL_POSITION_NED at `now`.
    pub fn position(&mut self, now: f64, p: Ned) {
        self.position = Some((now, p));
    }

    /// The setpoint to stream now: the target, or where the vehicle was when a hold
    /// began. `None` once done or given up (the companion stops commanding).
    pub fn setpoint(&self) -> Option<Ned> {
        match &self.phase {
            Phase::Done | Phase::GaveUp(_) => None,
            Phase::Holding { .. } => Some(self.hold_at.unwrap_or(self.target)),
            _ => Some(self.target),
        }
    }

    /// What is missing before the flight can go on, in words (`None`: nothing): what the
    /// companion waits for, for the operator. The same words while the same thing is
    /// missing, so a log can print it once.
    pub fn waiting_for(&self, now: f64) -> Option<String> {
        let silent = self.last_heartbeat.map(|t| now - t);
        match (silent, self.mode) {
            (None, _) | (_, None) => Some("waiting for the autopilot's HEARTBEAT".into()),
            (Some(s), _) if s > self.timing.hold_after_s => Some(format!(
                "waiting for the autopilot's HEARTBEAT (none for over {} s)",
                self.timing.hold_after_s
            )),
            (_, Some(m)) if !m.armed => Some("waiting for the vehicle to be armed".into()),
            (_, Some(m)) if !m.guided => Some(
                "waiting for the vehicle to be switched to offboard (PX4) or GUIDED (ArduPilot) mode"
                    .into(),
            ),
            _ => None,
        }
    }

    fn link_silent_s(&self, now: f64) -> f64 {
        self.last_heartbeat.map_or(f64::INFINITY, |t| now - t)
    }

    fn ready(&self, now: f64) -> bool {
        self.link_silent_s(now) <= self.timing.hold_after_s
            && self.mode.is_some_and(|m| m.armed && m.guided)
    }

    fn arrived(&self) -> bool {
        self.position.is_some_and(|(_, p)| {
            p.horizontal_to(&self.target) <= self.timing.tolerance_m
                && (p.d - self.target.d).abs() <= self.timing.altitude_tolerance_m
        })
    }

    /// Advances to `now`; returns what the flight loop must do (at most one action).
    pub fn tick(&mut self, now: f64) -> Option<Action> {
        let t = self.timing;
        match self.phase.clone() {
            Phase::Done | Phase::GaveUp(_) => None,
            Phase::Waiting => {
                if self.ready(now) {
                    self.phase = Phase::Going {
                        deadline: now + t.cell_timeout_s,
                    };
                    return self.tick(now);
                }
                if now - self.started > t.ready_timeout_s {
                    let missing = self.waiting_for(now).unwrap_or_default();
                    let missing = missing.trim_start_matches("waiting for ").to_string();
                    return Some(self.give_up(GiveUp::NeverReady {
                        waited_s: now - self.started,
                        missing,
                    }));
                }
                None
            }
            Phase::Holding {
                cause,
                since,
                resume,
            } => {
                let silent = self.link_silent_s(now);
                if silent > t.give_up_after_s {
                    return Some(self.give_up(GiveUp::LinkLost { silent_s: silent }));
                }
                if now - since > t.give_up_after_s {
                    return Some(self.give_up(match cause {
                        HoldCause::LinkLost => GiveUp::LinkLost { silent_s: silent },
                        HoldCause::NotReady => GiveUp::NotReady {
                            held_s: now - since,
                        },
                    }));
                }
                if self.ready(now) {
                    if let Some(h) = self.holds.last_mut() {
                        h.to_s = Some(now - self.started);
                    }
                    self.hold_at = None;
                    self.phase = match resume {
                        Resume::Going => Phase::Going {
                            deadline: now + t.cell_timeout_s,
                        },
                        Resume::Imaging => Phase::Imaging {
                            deadline: now + t.camera_timeout_s,
                        },
                        Resume::Planning => Phase::Planning,
                    };
                    return Some(Action::Resumed);
                }
                None
            }
            phase @ (Phase::Going { .. } | Phase::Imaging { .. } | Phase::Planning) => {
                if !self.ready(now) {
                    let cause = if self.link_silent_s(now) > t.hold_after_s {
                        HoldCause::LinkLost
                    } else {
                        HoldCause::NotReady
                    };
                    let resume = match phase {
                        Phase::Going { .. } => Resume::Going,
                        Phase::Imaging { .. } => Resume::Imaging,
                        _ => Resume::Planning,
                    };
                    self.hold_at = self.last_position();
                    self.holds.push(HoldRecord {
                        cause,
                        from_s: now - self.started,
                        to_s: None,
                    });
                    self.phase = Phase::Holding {
                        cause,
                        since: now,
                        resume,
                    };
                    return Some(Action::Hold(cause));
                }
                match phase {
                    Phase::Going { .. } if self.arrived() && self.skip_next_image => {
                        self.skip_next_image = false;
                        self.phase = Phase::Planning;
                        Some(Action::Plan)
                    }
                    Phase::Going { deadline } => {
                        if self.arrived() {
                            self.phase = Phase::Imaging {
                                deadline: now + t.camera_timeout_s,
                            };
                            Some(Action::Capture)
                        } else if now > deadline {
                            let at = self.last_position();
                            self.phase = Phase::Planning;
                            Some(Action::Skipped(SkipReason::NotReached {
                                at,
                                miss_m: at.map(|p| p.horizontal_to(&self.target)),
                            }))
                        } else {
                            None
                        }
                    }
                    Phase::Imaging { deadline } if now > deadline => {
                        self.phase = Phase::Planning;
                        Some(Action::Skipped(SkipReason::CameraTimeout))
                    }
                    Phase::Imaging { .. } => None,
                    _ => Some(Action::Plan),
                }
            }
        }
    }

    fn give_up(&mut self, why: GiveUp) -> Action {
        self.phase = Phase::GaveUp(why.clone());
        Action::GiveUp(why)
    }

    /// The image was taken (or failed: `Some(reason)`): plan next. Ignored outside
    /// [`Phase::Imaging`] (or a hold that resumes it).
    pub fn imaged(&mut self, failure: Option<String>) -> Option<Action> {
        match &mut self.phase {
            Phase::Imaging { .. } => self.phase = Phase::Planning,
            Phase::Holding { resume, .. } if *resume == Resume::Imaging => {
                *resume = Resume::Planning
            }
            _ => return None,
        }
        failure.map(|f| Action::Skipped(SkipReason::Camera(f)))
    }

    /// Fly to `target` next (after [`Action::Plan`]).
    pub fn go_to(&mut self, target: Ned, now: f64) {
        self.target = target;
        if self.phase == Phase::Planning {
            self.phase = Phase::Going {
                deadline: now + self.timing.cell_timeout_s,
            };
        }
    }

    /// Every step is flown.
    pub fn finish(&mut self) {
        self.phase = Phase::Done;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const READY: VehicleMode = VehicleMode {
        armed: true,
        guided: true,
    };

    fn at(n: f64, e: f64) -> Ned {
        Ned { n, e, d: -10.0 }
    }

    fn timing() -> Timing {
        Timing {
            tolerance_m: 1.0,
            altitude_tolerance_m: 1.0,
            cell_timeout_s: 5.0,
            camera_timeout_s: 2.0,
            hold_after_s: 1.0,
            give_up_after_s: 4.0,
            ready_timeout_s: 10.0,
            team_timeout_s: 1.0,
        }
    }

    #[test]
    fn waits_for_heartbeat_arming_and_mode_and_says_so() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        assert!(p.waiting_for(0.0).unwrap().contains("HEARTBEAT"));
        assert_eq!(p.tick(0.1), None);
        p.heartbeat(
            0.2,
            VehicleMode {
                armed: false,
                guided: true,
            },
        );
        assert!(p.waiting_for(0.2).unwrap().contains("armed"));
        assert_eq!(p.tick(0.2), None);
        p.heartbeat(
            0.3,
            VehicleMode {
                armed: true,
                guided: false,
            },
        );
        assert!(p.waiting_for(0.3).unwrap().contains("offboard"));
        assert_eq!(p.tick(0.3), None);
        assert_eq!(p.phase(), &Phase::Waiting);
        // The start is streamed while waiting (PX4 needs setpoints before offboard).
        assert_eq!(p.setpoint(), Some(at(0.0, 0.0)));
        p.heartbeat(0.4, READY);
        assert_eq!(p.waiting_for(0.4), None);
        p.tick(0.4);
        assert!(matches!(p.phase(), Phase::Going { .. }));
    }

    #[test]
    fn never_ready_gives_up_saying_what_was_missing() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        p.heartbeat(
            9.5,
            VehicleMode {
                armed: false,
                guided: false,
            },
        );
        assert_eq!(p.tick(9.9), None);
        match p.tick(10.5) {
            Some(Action::GiveUp(GiveUp::NeverReady { missing, .. })) => {
                assert!(missing.contains("armed"), "{missing}")
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(p.setpoint(), None);
    }

    #[test]
    fn arrives_images_plans_and_flies_on() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        p.heartbeat(0.0, READY);
        p.position(0.0, at(3.0, 0.0));
        assert_eq!(p.tick(0.0), None);
        p.position(0.5, at(0.9, 0.0));
        assert_eq!(p.tick(0.5), Some(Action::Capture));
        assert_eq!(p.imaged(None), None);
        assert_eq!(p.tick(0.6), Some(Action::Plan));
        // Still asked until it is answered.
        assert_eq!(p.tick(0.7), Some(Action::Plan));
        p.go_to(at(3.2, 0.0), 0.7);
        assert_eq!(p.setpoint(), Some(at(3.2, 0.0)));
        assert_eq!(p.tick(0.8), None);
        p.finish();
        assert_eq!(p.tick(0.9), None);
        assert_eq!(p.setpoint(), None);
    }

    #[test]
    fn a_setpoint_not_reached_in_time_is_skipped_with_the_miss() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        p.heartbeat(0.0, READY);
        p.position(0.0, at(4.0, 0.0));
        assert_eq!(p.tick(0.0), None);
        for k in 1..=5 {
            p.heartbeat(k as f64, READY);
            assert_eq!(p.tick(k as f64), None);
        }
        p.heartbeat(5.1, READY);
        match p.tick(5.1) {
            Some(Action::Skipped(SkipReason::NotReached { miss_m, .. })) => {
                assert_eq!(miss_m, Some(4.0))
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(p.tick(5.2), Some(Action::Plan));
    }

    #[test]
    fn no_image_in_time_skips_the_cell() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        p.heartbeat(0.0, READY);
        p.position(0.0, at(0.0, 0.0));
        assert_eq!(p.tick(0.0), Some(Action::Capture));
        p.heartbeat(1.9, READY);
        assert_eq!(p.tick(1.9), None);
        assert_eq!(
            p.tick(2.1),
            Some(Action::Skipped(SkipReason::CameraTimeout))
        );
        let mut q = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        q.heartbeat(0.0, READY);
        q.position(0.0, at(0.0, 0.0));
        q.tick(0.0);
        assert_eq!(
            q.imaged(Some("bad file".into())),
            Some(Action::Skipped(SkipReason::Camera("bad file".into())))
        );
    }

    #[test]
    fn a_lost_link_holds_then_resumes_with_a_fresh_timer() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        p.heartbeat(0.0, READY);
        p.position(0.0, at(2.0, 0.0));
        p.tick(0.0);
        assert_eq!(p.tick(0.9), None);
        assert_eq!(p.tick(1.1), Some(Action::Hold(HoldCause::LinkLost)));
        // Holds where the vehicle was, not the target.
        assert_eq!(p.setpoint(), Some(at(2.0, 0.0)));
        assert_eq!(p.tick(3.0), None);
        p.heartbeat(3.5, READY);
        assert_eq!(p.tick(3.5), Some(Action::Resumed));
        assert_eq!(p.setpoint(), Some(at(0.0, 0.0)));
        // The cell's timer restarted at 3.5: not skipped at 5.1.
        p.heartbeat(5.1, READY);
        assert_eq!(p.tick(5.1), None);
        assert_eq!(p.holds().len(), 1);
        assert_eq!(p.holds()[0].to_s, Some(3.5));
    }

    #[test]
    fn a_link_lost_too_long_gives_up() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        p.heartbeat(0.0, READY);
        p.tick(0.0);
        assert_eq!(p.tick(1.5), Some(Action::Hold(HoldCause::LinkLost)));
        assert_eq!(p.tick(3.9), None);
        match p.tick(4.1) {
            Some(Action::GiveUp(GiveUp::LinkLost { silent_s })) => assert!(silent_s > 4.0),
            other => panic!("{other:?}"),
        }
        assert_eq!(p.setpoint(), None);
        assert_eq!(p.tick(10.0), None);
    }

    #[test]
    fn a_pilot_taking_over_holds_and_gives_up_after_the_same_time() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        p.heartbeat(0.0, READY);
        p.tick(0.0);
        p.heartbeat(
            0.5,
            VehicleMode {
                armed: true,
                guided: false,
            },
        );
        assert_eq!(p.tick(0.5), Some(Action::Hold(HoldCause::NotReady)));
        for k in 1..=4 {
            p.heartbeat(
                0.5 + k as f64,
                VehicleMode {
                    armed: true,
                    guided: false,
                },
            );
            assert_eq!(p.tick(0.5 + k as f64), None, "{k}");
        }
        p.heartbeat(
            4.6,
            VehicleMode {
                armed: true,
                guided: false,
            },
        );
        assert!(matches!(
            p.tick(4.6),
            Some(Action::GiveUp(GiveUp::NotReady { .. }))
        ));
    }

    #[test]
    fn an_image_that_lands_during_a_hold_is_kept() {
        let mut p = Pilot::new(timing(), at(0.0, 0.0), 0.0);
        p.heartbeat(0.0, READY);
        p.position(0.0, at(0.0, 0.0));
        assert_eq!(p.tick(0.0), Some(Action::Capture));
        assert_eq!(p.tick(1.5), Some(Action::Hold(HoldCause::LinkLost)));
        assert_eq!(p.imaged(None), None);
        p.heartbeat(2.0, READY);
        assert_eq!(p.tick(2.0), Some(Action::Resumed));
        assert_eq!(p.tick(2.1), Some(Action::Plan));
    }
}
