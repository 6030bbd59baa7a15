//! A drone's journal: every call that changes a [`Drone`] is written to an
//! [`ObservationLog`] as it happens, so that a drone that lost its RAM (a brown-out, a
//! reboot) is rebuilt from the log, bit for bit, by replaying those calls.
//!
//! The journal wraps the drone's calls: [`Journal::observe`], [`Journal::receive_bytes`],
//! [`Journal::receive`], [`Journal::plan`], [`Journal::move_to`] and
//! [`Journal::estimate`] call the drone and then append a record. [`Journal::resume`]
//! replays the records into a drone the caller has [`Drone::reset`] for the same
//! mission: own images and accepted frames are absorbed again (the replay windows
//! rebuilt with them), and each plan is searched again from the same belief with the
//! same RNG, so the planner's RNG, the belief, budget and position come back exactly.
//! Each replayed plan must choose the cell the log holds, and each replayed own image
//! must give the frame the log holds ([`JournalError::Diverged`] otherwise: another
//! profile, settings or build). Rebuilding costs one planning step per logged plan.
//!
//! What is not journaled: frames the drone rejected (they change only its counters, so
//! [`Drone::rx_counters`] restart at zero) and the search tree (scratch of each plan).
//!
//! # Boot epochs
//! Each [`Journal::resume`] is a new boot of the drone: it appends a boot record with
//! the next epoch (1 at the first reboot) and sets it on the drone
//! ([`Drone::set_boot`]), so the frames the drone sends from then on carry it and its
//! teammates take them as newer than every frame of its earlier lives, whatever their
//! `seq` (`docs/wire-format.md`). Replay sets each logged epoch again, so an own image
//! replayed gives the frame first sent, epoch included.
//!
//! # At capacity
//! When the log is full, or an append fails, the journal stops writing (a record after
//! a gap would replay out of order) and the drone goes on from RAM: a reboot then
//! rebuilds it as it was at the last record ([`Journal::stopped`] tells). The log's
//! last bytes are kept for [`BOOT_RESERVE_RECORDS`] boot records, so the epoch still moves on
//! at each of at least [`BOOT_RESERVE_RECORDS`] reboots after the log filled. Past them
//! (or past epoch `u16::MAX`) the drone still resumes and flies, in an epoch it cannot
//! store: a later reboot comes back in that same epoch, at the `seq` of its last
//! journaled image, and its teammates drop its frames as replays until its `seq`
//! passes the ones they saw. Never a brick; re-key the team to clear it.

use crate::capacity::Capacity;
use crate::drone::{Drone, DroneError, PlanOutcome, PlanTree};
use crate::geometry::Cell;
use crate::observation_log::{LogError, ObservationLog, Recovery};
use crate::wire::{ObservationFrame, MAX_FRAME_LEN};
use embedded_storage::nor_flash::NorFlash;

/// The record kinds (the log's kind byte).
mod kind {
    /// The mission: seed, drone id, start cell, budget.
    pub const MISSION: u8 = 1;
    /// The drone's own image, as its unsigned frame.
    pub const OWN_IMAGE: u8 = 2;
    /// A teammate's frame as received (raw bytes), accepted.
    pub const FRAME_BYTES: u8 = 3;
    /// A teammate's frame handed over already authenticated, as an unsigned frame.
    pub const FRAME: u8 = 4;
    /// A plan, and the cell it chose.
    pub const PLANNED: u8 = 5;
    /// A move to a cell.
    pub const MOVED: u8 = 6;
    /// An estimate (it absorbs the queued frames, so it is replayed too).
    pub const ESTIMATED: u8 = 7;
    /// A boot of the drone after the first: its new epoch, `u16` LE.
    pub const BOOT: u8 = 8;
}

/// Boot records the log's last bytes are kept for: the log's end that only boot
/// records may use is this many records of a 2-byte payload
/// ([`ObservationLog::record_bytes`]`(2)`: 16 bytes on a 4-byte-word flash, 32 on the
/// STM32H7's 32-byte flash word).
pub const BOOT_RESERVE_RECORDS: u32 = 16;

/// What identifies a mission's journal: a log of another mission is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Mission {
    /// The seed the drone was reset with.
    pub seed: u64,
    /// The drone's id.
    pub id: u8,
    /// Its start cell.
    pub start: Cell,
    /// Its budget, steps.
    pub budget: u16,
}

impl Mission {
    const LEN: usize = 13;

    fn to_bytes(self) -> [u8; Self::LEN] {
        let mut b = [0u8; Self::LEN];
        b[..8].copy_from_slice(&self.seed.to_le_bytes());
        b[8] = self.id;
        b[9] = self.start.col;
        b[10] = self.start.row;
        b[11..13].copy_from_slice(&self.budget.to_le_bytes());
        b
    }
}

/// Why a journal call failed.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum JournalError<E> {
    /// The log (formatting or opening it; appends never fail a call, see the module).
    Log(LogError<E>),
    /// The drone refused the call (nothing was journaled).
    Drone(DroneError),
    /// The log holds no mission record, or another mission's.
    OtherMission,
    /// A record that cannot be a journal's (unknown kind, bad payload), at this
    /// sequence number: the log is from other software.
    Corrupt {
        /// The record's sequence number.
        seq: u32,
    },
    /// The replayed drone did not do what the log says it did at this record (a plan
    /// chose another cell, an own image gave another frame, a call the log holds
    /// failed): the drone was reset with other settings or another build.
    Diverged {
        /// The record's sequence number.
        seq: u32,
    },
}

impl<E> From<DroneError> for JournalError<E> {
    fn from(e: DroneError) -> Self {
        Self::Drone(e)
    }
}

/// What [`Journal::resume`] replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Resumed {
    /// What the log's scan found (a torn last record dropped, among others).
    pub log: Recovery,
    /// Own images replayed.
    pub images: u32,
    /// Teammates' frames replayed.
    pub frames: u32,
    /// Plans searched again.
    pub plans: u32,
    /// Moves replayed.
    pub moves: u32,
    /// The boot epoch the drone flies in now (its frames carry it).
    pub boot: u16,
}

/// A drone's journal on a flash `F`.
pub struct Journal<F> {
    log: ObservationLog<F>,
    stopped: bool,
}

impl<F: NorFlash> Journal<F> {
    /// Starts the journal of a new mission: erases the flash and writes the mission.
    pub fn start(flash: F, mission: Mission) -> Result<Self, JournalError<F::Error>> {
        let mut log = ObservationLog::format(flash).map_err(JournalError::Log)?;
        log.append(kind::MISSION, &mission.to_bytes())
            .map_err(JournalError::Log)?;
        Ok(Self {
            log,
            stopped: false,
        })
    }

    /// Whether `flash` holds the journal of `mission` (its first record is this
    /// mission's): after a reboot, [`resume`](Self::resume) it; at a first boot,
    /// [`start`](Self::start) one. Opening the log erases what lies past its end.
    pub fn holds(flash: &mut F, mission: Mission) -> Result<bool, JournalError<F::Error>> {
        let want = mission.to_bytes();
        let mut ours = false;
        ObservationLog::open(&mut *flash, |r| {
            if r.seq == 0 {
                ours = r.kind == kind::MISSION && r.payload == want;
            }
        })
        .map_err(JournalError::Log)?;
        Ok(ours)
    }

    /// Rebuilds `drone` from the journal on `flash`: `drone` must have been reset for
    /// `mission` (its settings, workspace, mask, cells, start and seed), and `tree` is
    /// the planner's tree. Replays every record (see the module) and returns the journal,
    /// ready to go on.
    pub fn resume<C: Capacity>(
        flash: F,
        mission: Mission,
        drone: &mut Drone<C>,
        tree: &mut PlanTree<C>,
    ) -> Result<(Self, Resumed), JournalError<F::Error>> {
        let mut first: Option<Result<(), JournalError<F::Error>>> = None;
        let mut done = Resumed {
            log: Recovery {
                records: 0,
                dropped: false,
                next_offset: 0,
            },
            images: 0,
            frames: 0,
            plans: 0,
            moves: 0,
            boot: 0,
        };
        let want = mission.to_bytes();
        let (log, recovery) = ObservationLog::open(flash, |r| {
            // After a failure, the rest is not replayed.
            if matches!(first, Some(Err(_))) {
                return;
            }
            if r.seq == 0 {
                first = Some(if r.kind == kind::MISSION && r.payload == want {
                    Ok(())
                } else {
                    Err(JournalError::OtherMission)
                });
                return;
            }
            if let Err(e) = replay(drone, tree, r.seq, r.kind, r.payload, &mut done) {
                first = Some(Err(e));
            }
        })
        .map_err(JournalError::Log)?;
        match first {
            Some(Ok(())) => {}
            Some(Err(e)) => return Err(e),
            None => return Err(JournalError::OtherMission),
        }
        done.log = recovery;
        let mut journal = Self {
            log,
            stopped: false,
        };
        // This boot's epoch. At u16::MAX it cannot move on: the drone flies in it
        // unstored, as when the reserve is used up (see the module).
        match drone.boot().checked_add(1) {
            Some(boot) => {
                drone.set_boot(boot);
                journal.append_reserved(kind::BOOT, &boot.to_le_bytes());
            }
            None => journal.stopped = true,
        }
        done.boot = drone.boot();
        Ok((journal, done))
    }

    /// [`Drone::observe`], journaled.
    pub fn observe<C: Capacity>(
        &mut self,
        drone: &mut Drone<C>,
        pixels: &[f64],
    ) -> Result<ObservationFrame, JournalError<F::Error>> {
        let frame = drone.observe(pixels)?;
        self.append_frame(kind::OWN_IMAGE, &frame);
        Ok(frame)
    }

    /// [`Drone::receive_bytes`], journaled when the frame is accepted.
    pub fn receive_bytes<C: Capacity>(
        &mut self,
        drone: &mut Drone<C>,
        bytes: &[u8],
    ) -> Result<(), JournalError<F::Error>> {
        drone.receive_bytes(bytes)?;
        self.append(kind::FRAME_BYTES, bytes);
        Ok(())
    }

    /// [`Drone::receive`], journaled.
    pub fn receive<C: Capacity>(
        &mut self,
        drone: &mut Drone<C>,
        frame: &ObservationFrame,
    ) -> Result<(), JournalError<F::Error>> {
        drone.receive(frame)?;
        self.append_frame(kind::FRAME, frame);
        Ok(())
    }

    /// [`Drone::plan`], journaled with the cell it chose.
    pub fn plan<C: Capacity>(
        &mut self,
        drone: &mut Drone<C>,
        tree: &mut PlanTree<C>,
    ) -> Result<PlanOutcome, JournalError<F::Error>> {
        let outcome = drone.plan(tree)?;
        self.append(kind::PLANNED, &[outcome.next.col, outcome.next.row]);
        Ok(outcome)
    }

    /// [`Drone::move_to`], journaled.
    pub fn move_to<C: Capacity>(
        &mut self,
        drone: &mut Drone<C>,
        next: Cell,
    ) -> Result<(), JournalError<F::Error>> {
        drone.move_to(next)?;
        self.append(kind::MOVED, &[next.col, next.row]);
        Ok(())
    }

    /// [`Drone::estimate`], journaled (it absorbs the queued frames).
    pub fn estimate<C: Capacity>(
        &mut self,
        drone: &mut Drone<C>,
        out: &mut [f64],
    ) -> Result<usize, JournalError<F::Error>> {
        let n = drone.estimate(out)?;
        self.append(kind::ESTIMATED, &[]);
        Ok(n)
    }

    /// The journal stopped writing (the log is full or an append failed): a rebuild
    /// now gives the drone as it was at the last record.
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// The log.
    pub fn log(&self) -> &ObservationLog<F> {
        &self.log
    }

    /// Gives the flash back.
    pub fn into_flash(self) -> F {
        self.log.into_flash()
    }

    fn append_frame(&mut self, kind: u8, frame: &ObservationFrame) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        match frame.encode(&mut buf) {
            Ok(n) => self.append(kind, buf.get(..n).unwrap_or(&[])),
            Err(_) => self.stopped = true,
        }
    }

    fn append(&mut self, kind: u8, payload: &[u8]) {
        if !self.stopped
            && self
                .log
                .append_leaving(kind, payload, Self::boot_reserve())
                .is_err()
        {
            self.stopped = true;
        }
    }

    /// Bytes at the log's end kept for boot records.
    const fn boot_reserve() -> u32 {
        BOOT_RESERVE_RECORDS.saturating_mul(ObservationLog::<F>::record_bytes(2))
    }

    /// A boot record (at resume, so the journal has not stopped): it may go into the
    /// reserve.
    fn append_reserved(&mut self, kind: u8, payload: &[u8]) {
        if self.log.append(kind, payload).is_err() {
            self.stopped = true;
        }
    }
}

/// Replays one record into the drone.
fn replay<C: Capacity, E>(
    drone: &mut Drone<C>,
    tree: &mut PlanTree<C>,
    seq: u32,
    kind: u8,
    payload: &[u8],
    done: &mut Resumed,
) -> Result<(), JournalError<E>> {
    let corrupt = || JournalError::Corrupt { seq };
    let diverged = |_| JournalError::Diverged { seq };
    let cell = |p: &[u8]| match p {
        [col, row] => Ok(Cell::new(*col, *row)),
        _ => Err(corrupt()),
    };
    match kind {
        kind::OWN_IMAGE => {
            let logged = ObservationFrame::decode(payload).map_err(|_| corrupt())?;
            let mut pixels = [f64::NAN; crate::config::MAX_IMAGE_PIXELS];
            let n = logged.pixels().len();
            for (p, v) in pixels.iter_mut().zip(logged.values()) {
                *p = v.unwrap_or(f64::NAN);
            }
            let again = drone
                .observe(pixels.get(..n).unwrap_or(&[]))
                .map_err(diverged)?;
            if again != logged {
                return Err(JournalError::Diverged { seq });
            }
            done.images += 1;
        }
        kind::FRAME_BYTES => {
            drone.receive_bytes(payload).map_err(diverged)?;
            done.frames += 1;
        }
        kind::FRAME => {
            let frame = ObservationFrame::decode(payload).map_err(|_| corrupt())?;
            drone.receive(&frame).map_err(diverged)?;
            done.frames += 1;
        }
        kind::PLANNED => {
            let want = cell(payload)?;
            let outcome = drone.plan(tree).map_err(diverged)?;
            if outcome.next != want {
                return Err(JournalError::Diverged { seq });
            }
            done.plans += 1;
        }
        kind::MOVED => {
            drone.move_to(cell(payload)?).map_err(diverged)?;
            done.moves += 1;
        }
        kind::BOOT => {
            let boot = match payload {
                [lo, hi] => u16::from_le_bytes([*lo, *hi]),
                _ => return Err(corrupt()),
            };
            if Some(boot) != drone.boot().checked_add(1) {
                return Err(corrupt());
            }
            drone.set_boot(boot);
        }
        kind::ESTIMATED => {
            let mut out = [0.0; crate::config::MAX_QUANTILES];
            drone.estimate(&mut out).map_err(diverged)?;
        }
        _ => return Err(corrupt()),
    }
    Ok(())
}
