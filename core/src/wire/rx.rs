//! The receive path: decode, authenticate, admit by team and camera, drop replays, and
//! count every drop by its cause.

use crate::config::MAX_DRONES;

use super::frame::{ObservationFrame, Policy};
use super::mac::MissionKey;
use super::replay::ReplayGuard;
use super::WireError;

// The team mask is a `u32`, one bit a drone id.
const _: () = assert!(MAX_DRONES <= 32);

/// Team mask with every id below [`MAX_DRONES`] set.
pub const ALL_DRONES: u32 = if MAX_DRONES == 32 {
    u32::MAX
} else {
    (1u32 << MAX_DRONES) - 1
};

/// Frames received, by outcome. Each counter saturates at `u32::MAX` instead of
/// wrapping. 48 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RxCounters {
    /// Frames handed to the caller.
    pub accepted: u32,
    /// CRC mismatch: radio corruption.
    pub bad_crc: u32,
    /// A layout version this build does not speak.
    pub bad_version: u32,
    /// Wrong length, unknown flags, unparsable or non-canonical body, trailing bytes,
    /// a field out of range: a broken or hostile sender.
    pub malformed: u32,
    /// Unsigned frame under [`Policy::RequireSigned`].
    pub unsigned: u32,
    /// Signed frame but this receiver has no key.
    pub unverifiable: u32,
    /// MAC mismatch (with a good CRC): a forgery or a different mission key.
    pub bad_mac: u32,
    /// Sender id not in the team mask.
    pub unknown_sender: u32,
    /// Sequence number already seen.
    pub replayed: u32,
    /// Sequence number below the replay window.
    pub too_old: u32,
    /// From a boot epoch before its sender's newest (sent before a reboot).
    pub old_boot: u32,
    /// Camera shape differs from the one this receiver expects.
    pub wrong_camera: u32,
}

impl RxCounters {
    /// All zero.
    pub const fn new() -> Self {
        Self {
            accepted: 0,
            bad_crc: 0,
            bad_version: 0,
            malformed: 0,
            unsigned: 0,
            unverifiable: 0,
            bad_mac: 0,
            unknown_sender: 0,
            replayed: 0,
            too_old: 0,
            old_boot: 0,
            wrong_camera: 0,
        }
    }

    /// Counts one frame's outcome.
    pub fn record<T>(&mut self, outcome: &Result<T, WireError>) {
        let counter = match outcome {
            Ok(_) => &mut self.accepted,
            Err(e) => match e {
                WireError::BadCrc => &mut self.bad_crc,
                WireError::UnknownVersion => &mut self.bad_version,
                WireError::Unsigned => &mut self.unsigned,
                WireError::NoKey => &mut self.unverifiable,
                WireError::BadMac => &mut self.bad_mac,
                WireError::UnknownSender => &mut self.unknown_sender,
                WireError::Replayed => &mut self.replayed,
                WireError::TooOld => &mut self.too_old,
                WireError::OldBoot => &mut self.old_boot,
                WireError::CameraMismatch => &mut self.wrong_camera,
                WireError::BufferTooSmall
                | WireError::Truncated
                | WireError::TooLong
                | WireError::UnknownFlags
                | WireError::Malformed
                | WireError::TrailingBytes
                | WireError::BadSender
                | WireError::BadCell
                | WireError::BadShape => &mut self.malformed,
            },
        };
        *counter = counter.saturating_add(1);
    }

    /// Frames dropped, all causes (saturating).
    pub fn dropped(&self) -> u32 {
        [
            self.bad_crc,
            self.bad_version,
            self.malformed,
            self.unsigned,
            self.unverifiable,
            self.bad_mac,
            self.unknown_sender,
            self.replayed,
            self.too_old,
            self.old_boot,
            self.wrong_camera,
        ]
        .iter()
        .fold(0u32, |a, &c| a.saturating_add(c))
    }
}

/// One drone's receive path: key, policy, team, replay windows and counters, in a
/// fixed 320 bytes (can live in a `static`).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Receiver {
    key: Option<MissionKey>,
    policy: Policy,
    team: u32,
    camera: Option<(u8, u8)>,
    guard: ReplayGuard,
    counters: RxCounters,
}

impl Receiver {
    /// A receiver that verifies with `key` under `policy` and admits senders whose bit
    /// is set in `team` (bit `i` = drone `i`; bits from [`MAX_DRONES`] up are ignored).
    /// Leave the drone's own id out of `team` to drop echoes of its own frames.
    pub const fn new(key: Option<MissionKey>, policy: Policy, team: u32) -> Self {
        Self {
            key,
            policy,
            team: team & ALL_DRONES,
            camera: None,
            guard: ReplayGuard::new(),
            counters: RxCounters::new(),
        }
    }

    /// Also reject frames whose camera is not `cam_x x cam_y`
    /// ([`WireError::CameraMismatch`]): their pixels would not tile this drone's raster.
    pub const fn expect_camera(mut self, cam_x: u8, cam_y: u8) -> Self {
        self.camera = Some((cam_x, cam_y));
        self
    }

    /// Decodes and authenticates `bytes` ([`ObservationFrame::decode_verified`]), then
    /// admits the sender ([`WireError::UnknownSender`]) and camera, and finally records
    /// the sequence number in the replay window ([`WireError::Replayed`],
    /// [`WireError::TooOld`]); only a frame that passed everything moves the window.
    /// Every outcome is counted in [`Receiver::counters`].
    pub fn receive(&mut self, bytes: &[u8]) -> Result<ObservationFrame, WireError> {
        let outcome = self.admit(bytes);
        self.counters.record(&outcome);
        outcome
    }

    fn admit(&mut self, bytes: &[u8]) -> Result<ObservationFrame, WireError> {
        let frame = ObservationFrame::decode_verified(bytes, self.key.as_ref(), self.policy)?;
        let bit = 1u32.checked_shl(frame.sender as u32).unwrap_or(0);
        if self.team & bit == 0 {
            return Err(WireError::UnknownSender);
        }
        if let Some(shape) = self.camera {
            if shape != (frame.cam_x(), frame.cam_y()) {
                return Err(WireError::CameraMismatch);
            }
        }
        self.guard
            .check_and_record(frame.sender, frame.boot, frame.seq)?;
        Ok(frame)
    }

    /// Outcome counts since construction or the last [`Receiver::reset_counters`].
    pub fn counters(&self) -> &RxCounters {
        &self.counters
    }

    /// Zeroes the counters (e.g. after reporting them).
    pub fn reset_counters(&mut self) {
        self.counters = RxCounters::new();
    }

    /// The replay windows.
    pub fn guard(&self) -> &ReplayGuard {
        &self.guard
    }

    /// The replay windows, e.g. to [`ReplayGuard::forget`] a rebooted sender.
    pub fn guard_mut(&mut self) -> &mut ReplayGuard {
        &mut self.guard
    }

    /// The team mask in force.
    pub fn team(&self) -> u32 {
        self.team
    }
}
