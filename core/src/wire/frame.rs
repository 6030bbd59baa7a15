//! The observation frame: a checked raw view over received bytes ([`Frame`]) and the
//! parsed form ([`ObservationFrame`]) that encodes into, and decodes from, bytes.
//!
//! Layout (`docs/wire-format.md` has the byte tables): a postcard-encoded body whose
//! integers are fixed-width little-endian (so a frame's size depends only on its pixel
//! count and whether it is signed), then the 6-byte MAC if signed, then the CRC-32C.
//!
//! | bytes | field |
//! | --- | --- |
//! | 0 | version ([`VERSION`]) |
//! | 1 | flags (bit 0: [`FLAG_SIGNED`]; others must be 0) |
//! | 2 | sender drone id (`< MAX_DRONES`) |
//! | 3..5 | sender's boot epoch, `u16` LE |
//! | 5..9 | sequence number, `u32` LE |
//! | 9..11 | mission step, `u16` LE |
//! | 11, 12 | cell column, row (`< MAX_LAKE_SIDE`) |
//! | 13, 14 | camera `cam_x`, `cam_y` (1..=`MAX_CAMERA_SIDE`) |
//! | 15.. | pixel byte count `2 n` (postcard varint: 1 byte up to 63 pixels, 2 for 64), then `n` codes, `u16` LE, row-major |
//! | then | MAC, 6 bytes, signed frames only |
//! | last 4 | CRC-32C of all bytes before it, `u32` LE |

use heapless::Vec;
use serde::{Deserialize, Serialize};

use crate::config::{MAX_CAMERA_SIDE, MAX_DRONES, MAX_IMAGE_PIXELS, MAX_LAKE_SIDE};
use crate::geometry::Cell;

use super::crc::{crc32c, CRC_LEN};
use super::mac::{MissionKey, MAC_LEN};
use super::quant::{dequantize, quantize};
use super::WireError;

/// Layout version, byte 0 of every frame. Any change to the layout, the CRC, the MAC
/// or the meaning of a field bumps it; decoders reject every other version.
pub const VERSION: u8 = 2;

/// Flags bit: the frame carries a MAC before its CRC.
pub const FLAG_SIGNED: u8 = 0x01;

/// Every flag this version knows; a frame with any other bit set is rejected.
const KNOWN_FLAGS: u8 = FLAG_SIGNED;

/// Byte offsets of the fixed-position fields (smoltcp style). The pixel codes follow
/// the byte-count varint at [`field::PIXEL_LEN`].
pub mod field {
    use core::ops::Range;

    /// A multi-byte field.
    pub type Field = Range<usize>;

    /// Layout version.
    pub const VERSION: usize = 0;
    /// Flags.
    pub const FLAGS: usize = 1;
    /// Sender drone id.
    pub const SENDER: usize = 2;
    /// Sender's boot epoch, `u16` LE.
    pub const BOOT: Field = 3..5;
    /// Per-sender sequence number (within a boot epoch), `u32` LE.
    pub const SEQ: Field = 5..9;
    /// Mission step, `u16` LE.
    pub const STEP: Field = 9..11;
    /// Cell column.
    pub const CELL_COL: usize = 11;
    /// Cell row.
    pub const CELL_ROW: usize = 12;
    /// Camera pixels along x.
    pub const CAM_X: usize = 13;
    /// Camera pixels along y.
    pub const CAM_Y: usize = 14;
    /// First byte of the pixel byte-count varint.
    pub const PIXEL_LEN: usize = 15;
}

/// Bytes before the pixel byte count: version to `cam_y`.
pub const HEADER_LEN: usize = field::PIXEL_LEN;

/// Bytes of a frame with `pixels` pixels, signed or not (saturates for absurd counts).
pub const fn frame_len(pixels: usize, signed: bool) -> usize {
    let pixel_bytes = pixels.saturating_mul(2);
    let mut len = HEADER_LEN
        .saturating_add(varint_len(pixel_bytes))
        .saturating_add(pixel_bytes)
        .saturating_add(CRC_LEN);
    if signed {
        len = len.saturating_add(MAC_LEN);
    }
    len
}

/// Bytes of postcard's varint for `n` (7 bits a byte).
const fn varint_len(mut n: usize) -> usize {
    let mut len = 1;
    while n >= 0x80 {
        n >>= 7;
        len += 1;
    }
    len
}

/// Bytes of the largest frame: [`MAX_IMAGE_PIXELS`] (64) pixels, signed: 155.
/// A receive buffer of this size holds any valid frame.
pub const MAX_FRAME_LEN: usize = frame_len(MAX_IMAGE_PIXELS, true);

/// Bytes of the smallest frame: one pixel, unsigned: 22.
pub const MIN_FRAME_LEN: usize = frame_len(1, false);

/// Bytes of the paper's frame (5 x 5 pixels), unsigned: 70.
pub const PAPER_FRAME_LEN: usize = frame_len(25, false);

/// Bytes of the paper's frame (5 x 5 pixels), signed: 76 (fits an IEEE 802.15.4
/// payload of 127 bytes with 51 to spare for its MAC header).
pub const PAPER_SIGNED_FRAME_LEN: usize = frame_len(25, true);

/// What a receiver does with frames that carry no MAC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Policy {
    /// Reject unsigned frames ([`WireError::Unsigned`]). The default.
    #[default]
    RequireSigned,
    /// Accept unsigned frames (bench tests, a team without a key). Signed frames are
    /// still verified when a key is given, and rejected when none is.
    AcceptUnsigned,
}

/// A received frame whose length, CRC, version and flags have been checked, so every
/// accessor is total; the body is not parsed yet (see [`ObservationFrame::parse`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    bytes: &'a [u8],
}

impl<'a> Frame<'a> {
    /// Checks, in this order: length within [`MIN_FRAME_LEN`]..=[`MAX_FRAME_LEN`]
    /// ([`WireError::Truncated`], [`WireError::TooLong`]), the CRC
    /// ([`WireError::BadCrc`]), the version ([`WireError::UnknownVersion`]) and the
    /// flags ([`WireError::UnknownFlags`]).
    pub fn new_checked(bytes: &'a [u8]) -> Result<Self, WireError> {
        if bytes.len() < MIN_FRAME_LEN {
            return Err(WireError::Truncated);
        }
        if bytes.len() > MAX_FRAME_LEN {
            return Err(WireError::TooLong);
        }
        let split = bytes.len().saturating_sub(CRC_LEN);
        let (covered, trailer) = bytes.split_at_checked(split).ok_or(WireError::Truncated)?;
        let crc = <[u8; CRC_LEN]>::try_from(trailer).map_err(|_| WireError::Truncated)?;
        if crc32c(covered) != u32::from_le_bytes(crc) {
            return Err(WireError::BadCrc);
        }
        let frame = Self { bytes };
        if frame.version() != VERSION {
            return Err(WireError::UnknownVersion);
        }
        if frame.flags() & !KNOWN_FLAGS != 0 {
            return Err(WireError::UnknownFlags);
        }
        if frame.is_signed() && bytes.len() < frame_len(1, true) {
            return Err(WireError::Truncated);
        }
        Ok(frame)
    }

    /// All the frame's bytes.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The layout version (byte 0).
    pub fn version(&self) -> u8 {
        self.byte(field::VERSION)
    }

    /// The flags (byte 1).
    pub fn flags(&self) -> u8 {
        self.byte(field::FLAGS)
    }

    /// True when the frame carries a MAC.
    pub fn is_signed(&self) -> bool {
        self.flags() & FLAG_SIGNED != 0
    }

    /// The postcard body: version to the last pixel (what the MAC covers).
    pub fn body(&self) -> &'a [u8] {
        let trailer = CRC_LEN + if self.is_signed() { MAC_LEN } else { 0 };
        let end = self.bytes.len().saturating_sub(trailer);
        self.bytes.get(..end).unwrap_or(&[])
    }

    /// The MAC bytes, on a signed frame.
    pub fn mac(&self) -> Option<&'a [u8]> {
        if !self.is_signed() {
            return None;
        }
        let end = self.bytes.len().saturating_sub(CRC_LEN);
        self.bytes.get(end.saturating_sub(MAC_LEN)..end)
    }

    /// The CRC trailer's value.
    pub fn crc(&self) -> u32 {
        let start = self.bytes.len().saturating_sub(CRC_LEN);
        let mut crc = [0u8; CRC_LEN];
        for (c, b) in crc.iter_mut().zip(self.bytes.get(start..).unwrap_or(&[])) {
            *c = *b;
        }
        u32::from_le_bytes(crc)
    }

    fn byte(&self, at: usize) -> u8 {
        self.bytes.get(at).copied().unwrap_or(0)
    }
}

/// What one drone tells its team after taking an image: who, when, where, and the
/// image's pixel codes (see [`quantize`]). The parsed form of a frame.
///
/// The header fields are public; the camera shape and pixels are set together by the
/// constructors so that `pixels().len() == cam_x * cam_y` always holds.
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ObservationFrame {
    /// Sending drone's id, `< MAX_DRONES`.
    pub sender: u8,
    /// Sender's boot epoch: counts its reboots within the mission, kept on its
    /// persistent storage (`journal`), so that its frames after a reboot are newer than
    /// all before it whatever their `seq`. The constructors set 0 (first boot).
    pub boot: u16,
    /// Sender's frame counter: increases by at least one per frame and never repeats
    /// within one boot epoch under one mission key (the replay window keys on
    /// `(boot, seq)`).
    pub seq: u32,
    /// Mission step (planning step) at which the image was taken.
    pub step: u16,
    /// Planning-grid cell the image covers.
    pub cell: Cell,
    cam_x: u8,
    cam_y: u8,
    pixels: Vec<u16, MAX_IMAGE_PIXELS>,
}

/// The postcard body. Multi-byte integers go as byte arrays (postcard tuples, no
/// prefix) so their width is fixed; pixels go as one byte string.
#[derive(Serialize, Deserialize)]
struct Body<'a> {
    version: u8,
    flags: u8,
    sender: u8,
    #[serde(with = "le_u16")]
    boot: u16,
    #[serde(with = "le_u32")]
    seq: u32,
    #[serde(with = "le_u16")]
    step: u16,
    cell: Cell,
    cam_x: u8,
    cam_y: u8,
    #[serde(serialize_with = "as_bytes")]
    pixels: &'a [u8],
}

fn as_bytes<S: serde::Serializer>(bytes: &&[u8], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_bytes(bytes)
}

mod le_u32 {
    pub fn serialize<S: serde::Serializer>(v: &u32, s: S) -> Result<S::Ok, S::Error> {
        serde::Serialize::serialize(&v.to_le_bytes(), s)
    }
    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
        <[u8; 4] as serde::Deserialize>::deserialize(d).map(u32::from_le_bytes)
    }
}

mod le_u16 {
    pub fn serialize<S: serde::Serializer>(v: &u16, s: S) -> Result<S::Ok, S::Error> {
        serde::Serialize::serialize(&v.to_le_bytes(), s)
    }
    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u16, D::Error> {
        <[u8; 2] as serde::Deserialize>::deserialize(d).map(u16::from_le_bytes)
    }
}

/// The range checks shared by construction, encoding and decoding.
fn check_fields(
    sender: u8,
    cell: Cell,
    cam_x: u8,
    cam_y: u8,
    pixels: usize,
) -> Result<(), WireError> {
    if sender as usize >= MAX_DRONES {
        return Err(WireError::BadSender);
    }
    if cell.col as usize >= MAX_LAKE_SIDE || cell.row as usize >= MAX_LAKE_SIDE {
        return Err(WireError::BadCell);
    }
    let side_ok = |s: u8| s >= 1 && s as usize <= MAX_CAMERA_SIDE;
    if !side_ok(cam_x) || !side_ok(cam_y) || pixels != cam_x as usize * cam_y as usize {
        return Err(WireError::BadShape);
    }
    Ok(())
}

impl crate::capacity::Zeroed for ObservationFrame {
    /// A placeholder for queue storage: no pixels (never sent or absorbed).
    const ZERO: Self = Self {
        sender: 0,
        boot: 0,
        seq: 0,
        step: 0,
        cell: Cell::new(0, 0),
        cam_x: 0,
        cam_y: 0,
        pixels: Vec::new(),
    };
}

impl ObservationFrame {
    /// A frame from pixel codes (row-major, `cam_x * cam_y` of them, [`NO_DATA`] for
    /// no-data). Errors: [`WireError::BadSender`] (`sender >= MAX_DRONES`),
    /// [`WireError::BadCell`] (a coordinate `>= MAX_LAKE_SIDE`), [`WireError::BadShape`]
    /// (a side outside `1..=MAX_CAMERA_SIDE`, or the wrong number of codes).
    ///
    /// [`NO_DATA`]: super::NO_DATA
    pub fn new(
        sender: u8,
        seq: u32,
        step: u16,
        cell: Cell,
        cam_x: u8,
        cam_y: u8,
        pixels: &[u16],
    ) -> Result<Self, WireError> {
        check_fields(sender, cell, cam_x, cam_y, pixels.len())?;
        let pixels = Vec::from_slice(pixels).map_err(|_| WireError::BadShape)?;
        Ok(Self {
            sender,
            boot: 0,
            seq,
            step,
            cell,
            cam_x,
            cam_y,
            pixels,
        })
    }

    /// A frame from pixel values, each [`quantize`]d (NaN becomes no-data). Ingest
    /// [`ObservationFrame::values`] of the result, not `values`, to hold what the
    /// receivers hold. Errors as [`ObservationFrame::new`].
    pub fn from_values(
        sender: u8,
        seq: u32,
        step: u16,
        cell: Cell,
        cam_x: u8,
        cam_y: u8,
        values: &[f64],
    ) -> Result<Self, WireError> {
        check_fields(sender, cell, cam_x, cam_y, values.len())?;
        let mut pixels = Vec::new();
        for &v in values {
            pixels.push(quantize(v)).map_err(|_| WireError::BadShape)?;
        }
        Ok(Self {
            sender,
            boot: 0,
            seq,
            step,
            cell,
            cam_x,
            cam_y,
            pixels,
        })
    }

    /// The same frame from boot epoch `boot` of its sender.
    pub fn with_boot(mut self, boot: u16) -> Self {
        self.boot = boot;
        self
    }

    /// Camera pixels along x (receivers compare it with their own camera).
    pub fn cam_x(&self) -> u8 {
        self.cam_x
    }

    /// Camera pixels along y.
    pub fn cam_y(&self) -> u8 {
        self.cam_y
    }

    /// The pixel codes, row-major (`k`-th at `(k % cam_x, k / cam_x)` in the footprint).
    pub fn pixels(&self) -> &[u16] {
        &self.pixels
    }

    /// The pixel values, `None` for no-data ([`dequantize`] of each code).
    pub fn values(&self) -> impl Iterator<Item = Option<f64>> + Clone + '_ {
        self.pixels.iter().map(|&q| dequantize(q))
    }

    /// Bytes this frame encodes to, signed or not.
    pub fn encoded_len(&self, signed: bool) -> usize {
        frame_len(self.pixels.len(), signed)
    }

    /// Encodes an unsigned frame into `buf`, returning its length. Errors:
    /// [`WireError::BufferTooSmall`], or a range error if a public field was set out of
    /// range ([`WireError::BadSender`], [`WireError::BadCell`]).
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, WireError> {
        self.emit(None, buf)
    }

    /// Encodes a frame signed with `key` into `buf`, returning its length. Errors as
    /// [`ObservationFrame::encode`].
    pub fn encode_signed(&self, key: &MissionKey, buf: &mut [u8]) -> Result<usize, WireError> {
        self.emit(Some(key), buf)
    }

    fn emit(&self, key: Option<&MissionKey>, buf: &mut [u8]) -> Result<usize, WireError> {
        check_fields(
            self.sender,
            self.cell,
            self.cam_x,
            self.cam_y,
            self.pixels.len(),
        )?;
        let signed = key.is_some();
        let len = self.encoded_len(signed);
        if buf.len() < len {
            return Err(WireError::BufferTooSmall);
        }
        let mut codes = [0u8; 2 * MAX_IMAGE_PIXELS];
        for (out, q) in codes.chunks_exact_mut(2).zip(self.pixels.iter()) {
            out.copy_from_slice(&q.to_le_bytes());
        }
        let pixel_bytes = codes
            .get(..2 * self.pixels.len())
            .ok_or(WireError::BadShape)?;
        let body = Body {
            version: VERSION,
            flags: if signed { FLAG_SIGNED } else { 0 },
            sender: self.sender,
            boot: self.boot,
            seq: self.seq,
            step: self.step,
            cell: self.cell,
            cam_x: self.cam_x,
            cam_y: self.cam_y,
            pixels: pixel_bytes,
        };
        let mut at = postcard::to_slice(&body, buf)
            .map_err(|_| WireError::BufferTooSmall)?
            .len();
        if let Some(key) = key {
            let tag = key.tag(buf.get(..at).ok_or(WireError::BufferTooSmall)?);
            put(buf, at, &tag)?;
            at += MAC_LEN;
        }
        let crc = crc32c(buf.get(..at).ok_or(WireError::BufferTooSmall)?);
        put(buf, at, &crc.to_le_bytes())?;
        Ok(at + CRC_LEN)
    }

    /// Decodes a frame, checking its length, CRC, version, flags, structure and field
    /// ranges (see [`Frame::new_checked`], [`ObservationFrame::parse`]).
    ///
    /// **Integrity only, not authenticity**: a signed frame's MAC is not checked, and an
    /// unsigned frame is accepted. Off the air use [`ObservationFrame::decode_verified`]
    /// or a [`Receiver`](super::Receiver).
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        Self::parse(&Frame::new_checked(bytes)?)
    }

    /// Decodes a frame as [`ObservationFrame::decode`] and authenticates it: a signed
    /// frame needs `key` ([`WireError::NoKey`]) and a matching MAC
    /// ([`WireError::BadMac`]); an unsigned one passes only under
    /// [`Policy::AcceptUnsigned`] ([`WireError::Unsigned`]). The MAC is checked before
    /// the body is parsed. Replay is the caller's (see [`ReplayGuard`](super::ReplayGuard)).
    pub fn decode_verified(
        bytes: &[u8],
        key: Option<&MissionKey>,
        policy: Policy,
    ) -> Result<Self, WireError> {
        let frame = Frame::new_checked(bytes)?;
        match (frame.mac(), key) {
            (Some(tag), Some(key)) => key.verify(frame.body(), tag)?,
            (Some(_), None) => return Err(WireError::NoKey),
            (None, _) => {
                if policy != Policy::AcceptUnsigned {
                    return Err(WireError::Unsigned);
                }
            }
        }
        Self::parse(&frame)
    }

    /// Parses a checked frame's body: postcard structure ([`WireError::Malformed`]),
    /// nothing after the pixels ([`WireError::TrailingBytes`]), field ranges (as
    /// [`ObservationFrame::new`]), and the canonical length (an over-long varint is
    /// [`WireError::Malformed`]), so every accepted frame re-encodes to the same bytes.
    pub fn parse(frame: &Frame<'_>) -> Result<Self, WireError> {
        let (body, rest) = postcard::take_from_bytes::<Body<'_>>(frame.body())
            .map_err(|_| WireError::Malformed)?;
        if !rest.is_empty() {
            return Err(WireError::TrailingBytes);
        }
        if body.pixels.len() % 2 != 0 || body.pixels.len() > 2 * MAX_IMAGE_PIXELS {
            return Err(WireError::BadShape);
        }
        let n = body.pixels.len() / 2;
        check_fields(body.sender, body.cell, body.cam_x, body.cam_y, n)?;
        if frame.as_bytes().len() != frame_len(n, frame.is_signed()) {
            return Err(WireError::Malformed);
        }
        let mut pixels = Vec::new();
        for pair in body.pixels.chunks_exact(2) {
            let code = <[u8; 2]>::try_from(pair).map_err(|_| WireError::BadShape)?;
            pixels
                .push(u16::from_le_bytes(code))
                .map_err(|_| WireError::BadShape)?;
        }
        Ok(Self {
            sender: body.sender,
            boot: body.boot,
            seq: body.seq,
            step: body.step,
            cell: body.cell,
            cam_x: body.cam_x,
            cam_y: body.cam_y,
            pixels,
        })
    }
}

/// Writes `bytes` at `buf[at..]`, or [`WireError::BufferTooSmall`].
fn put(buf: &mut [u8], at: usize, bytes: &[u8]) -> Result<(), WireError> {
    let end = at
        .checked_add(bytes.len())
        .ok_or(WireError::BufferTooSmall)?;
    buf.get_mut(at..end)
        .ok_or(WireError::BufferTooSmall)?
        .copy_from_slice(bytes);
    Ok(())
}
