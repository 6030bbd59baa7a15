//! Observation frames: what one drone tells its team after taking an image, over a
//! lossy, open radio link.
//!
//! A frame is a postcard body (version, flags, sender, boot epoch, sequence number,
//! mission step, cell, camera shape, pixel codes), an optional 48-bit HMAC-SHA256 tag
//! under the team's [`MissionKey`], and a CRC-32C. The paper's 5 x 5 image is a 70-byte
//! frame, 76 signed ([`PAPER_FRAME_LEN`], [`PAPER_SIGNED_FRAME_LEN`]); no frame exceeds
//! [`MAX_FRAME_LEN`] (155). `docs/wire-format.md` is the byte-level spec and its
//! stability rule.
//!
//! | module | concept |
//! | --- | --- |
//! | [`frame`] | [`Frame`] (checked raw bytes), [`ObservationFrame`] (parsed), sizes, [`Policy`] |
//! | [`quant`] | pixel values as 16-bit fixed point with a no-data code |
//! | [`crc`] | the CRC-32C trailer |
//! | [`mac`] | [`MissionKey`] and the truncated HMAC tag |
//! | [`key_page`] | the key page that provisions a drone's [`MissionKey`] at flash time |
//! | [`replay`] | [`ReplayGuard`], the per-sender boot epoch and 64-frame anti-replay window |
//! | [`rx`] | [`Receiver`] and its [`RxCounters`] |
//!
//! Send and receive (the buffers are the caller's; nothing here allocates or panics):
//!
//! ```
//! use qipp_core::geometry::Cell;
//! use qipp_core::wire::{
//!     MissionKey, ObservationFrame, Policy, Receiver, WireError, MAX_FRAME_LEN,
//! };
//!
//! let key = MissionKey::new([0x5a; 32]);
//! // Drone 2's 7th frame, at mission step 3, over cell (4, 1); one pixel is land.
//! let mut values = [0.42_f64; 25];
//! values[24] = f64::NAN;
//! let frame = ObservationFrame::from_values(2, 7, 3, Cell::new(4, 1), 5, 5, &values)?;
//!
//! let mut buf = [0u8; MAX_FRAME_LEN];
//! let n = frame.encode_signed(&key, &mut buf)?;
//! assert_eq!(n, 76);
//! let bytes = buf.get(..n).ok_or(WireError::BufferTooSmall)?;
//!
//! // The receiving drone (id 0) admits drones 1..=3 and checks the camera.
//! let mut rx = Receiver::new(Some(key), Policy::RequireSigned, 0b1110).expect_camera(5, 5);
//! let got = rx.receive(bytes)?;
//! assert_eq!(got, frame);
//! assert_eq!(got.values().last(), Some(None)); // no-data survives
//! assert_eq!(rx.receive(bytes), Err(WireError::Replayed));
//! assert_eq!((rx.counters().accepted, rx.counters().replayed), (1, 1));
//! # Ok::<(), WireError>(())
//! ```
#![cfg_attr(not(test), deny(clippy::indexing_slicing))]

pub mod crc;
pub mod frame;
pub mod key_page;
pub mod mac;
pub mod quant;
pub mod replay;
pub mod rx;

pub use crc::CRC_LEN;
pub use frame::{
    frame_len, Frame, ObservationFrame, Policy, FLAG_SIGNED, HEADER_LEN, MAX_FRAME_LEN,
    MIN_FRAME_LEN, PAPER_FRAME_LEN, PAPER_SIGNED_FRAME_LEN, VERSION,
};
pub use key_page::{encode_key_page, read_key_page, KeyPageError, KEY_PAGE_LEN};
pub use mac::{MissionKey, KEY_LEN, MAC_LEN};
pub use quant::{dequantize, quantize, MAX_CODE, NO_DATA, VALUE_MAX, VALUE_MIN, VALUE_STEP};
pub use replay::{ReplayGuard, REPLAY_WINDOW};
pub use rx::{Receiver, RxCounters, ALL_DRONES};

/// Why a frame could not be encoded, or was dropped on receive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum WireError {
    /// Encode: the output buffer is shorter than the frame.
    BufferTooSmall,
    /// Shorter than the smallest frame (or than a signed frame's trailer needs).
    Truncated,
    /// Longer than [`MAX_FRAME_LEN`].
    TooLong,
    /// The CRC-32C does not match: corrupted on the way.
    BadCrc,
    /// Version byte is not [`VERSION`].
    UnknownVersion,
    /// A reserved flag bit is set.
    UnknownFlags,
    /// The body does not parse, or is not in canonical form.
    Malformed,
    /// Bytes left between the pixels and the trailer.
    TrailingBytes,
    /// Sender id `>= MAX_DRONES`.
    BadSender,
    /// Cell column or row `>= MAX_LAKE_SIDE`.
    BadCell,
    /// A camera side outside `1..=MAX_CAMERA_SIDE`, or pixel count `!= cam_x * cam_y`.
    BadShape,
    /// Unsigned frame, and the policy requires signatures.
    Unsigned,
    /// Signed frame, and no key to check it.
    NoKey,
    /// The MAC does not match: forged, or signed with another mission key.
    BadMac,
    /// The sender is not in the team (or its id is out of range for the replay guard).
    UnknownSender,
    /// This sender's sequence number was already accepted.
    Replayed,
    /// This sender's sequence number is below its replay window.
    TooOld,
    /// From a boot epoch of its sender before the newest one accepted: sent before the
    /// sender rebooted.
    OldBoot,
    /// The frame's camera shape differs from the receiver's.
    CameraMismatch,
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let s = match self {
            WireError::BufferTooSmall => "output buffer too small for the frame",
            WireError::Truncated => "frame too short",
            WireError::TooLong => "frame longer than MAX_FRAME_LEN",
            WireError::BadCrc => "CRC mismatch",
            WireError::UnknownVersion => "unknown frame version",
            WireError::UnknownFlags => "reserved flag bits set",
            WireError::Malformed => "malformed frame body",
            WireError::TrailingBytes => "trailing bytes after the pixels",
            WireError::BadSender => "sender id out of range",
            WireError::BadCell => "cell out of range",
            WireError::BadShape => "camera shape and pixel count disagree or exceed limits",
            WireError::Unsigned => "unsigned frame rejected by policy",
            WireError::NoKey => "signed frame but no key to verify it",
            WireError::BadMac => "MAC mismatch",
            WireError::UnknownSender => "sender not in the team",
            WireError::Replayed => "sequence number already seen",
            WireError::TooOld => "sequence number below the replay window",
            WireError::OldBoot => "frame from before its sender's last reboot",
            WireError::CameraMismatch => "camera shape differs from the receiver's",
        };
        f.write_str(s)
    }
}

impl core::error::Error for WireError {}
