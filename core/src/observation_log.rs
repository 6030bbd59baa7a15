//! A persistent, append-only log of records on NOR flash, behind the `embedded-storage`
//! traits: power-fail safe and of fixed capacity.
//!
//! A drone appends what it must not lose (its own images, the teammates' frames it
//! accepted) and replays the log after a reboot. The log knows nothing of drones: a
//! record is a kind byte and up to [`MAX_PAYLOAD`] bytes of payload.
//!
//! # Layout
//! The flash is a run of erase sectors (`F::ERASE_SIZE` bytes each), written from
//! offset 0. A record never crosses a sector boundary; when the next one does not fit
//! in what is left of a sector, it goes to the start of the next.
//!
//! | bytes | field |
//! | --- | --- |
//! | 1 | magic `0x51` (erased flash reads `0xFF`: no record) |
//! | 1 | kind (the caller's) |
//! | 2 | payload length, little-endian, `<= MAX_PAYLOAD` |
//! | 4 | sequence number, little-endian: 0 for the first record, then +1 |
//! | len | payload |
//! | 4 | CRC-32C of every byte above, little-endian |
//!
//! then `0xFF` up to a multiple of the alignment (the largest of `F::READ_SIZE`,
//! `F::WRITE_SIZE` and 4). Each record is one `write`, of whole words, never
//! rewritten.
//!
//! # Power loss
//! A write cut short leaves its words undefined (the `NorFlash` contract): the record's
//! CRC (or its magic, length or sequence number) then fails, and [`ObservationLog::open`]
//! drops it, and everything after it in its sector; the records before it are kept.
//! Appends go on at the start of the next sector, which the scan then reads on from (its
//! first record must carry the next sequence number). `open` erases every sector past
//! the one the log ends in that does not read erased (an erase cut short, stale records
//! of an older log), so that nothing there can later pass for the log's continuation.
//! So a power loss loses at most the record being written.
//!
//! # At capacity
//! When a record does not fit in the flash that is left, [`ObservationLog::append`]
//! returns [`LogError::Full`] and writes nothing: the drone keeps flying and planning
//! from its RAM; after a reboot it recovers the records the log holds. Nothing bricks.

use crate::wire::crc::crc32c;
use embedded_storage::nor_flash::NorFlash;

/// Most payload bytes in one record: a signed observation frame (at most 127 bytes for
/// an 802.15.4 payload) or a drone's own image with room to spare.
pub const MAX_PAYLOAD: usize = 248;

/// Bytes before the payload: magic, kind, length, sequence number.
pub const HEADER_LEN: usize = 8;

/// Bytes of the CRC-32C trailer.
pub const TRAILER_LEN: usize = 4;

/// Largest read or write size a flash may have (the alignment of records): 32 bytes,
/// the STM32H7's flash word.
pub const MAX_ALIGN: usize = 32;

/// The magic byte that starts every record.
const MAGIC: u8 = 0x51;

/// Erased NOR flash.
const ERASED: u8 = 0xFF;

/// Bytes of the largest record, padded to [`MAX_ALIGN`]: the stack buffer of an
/// append or a scan.
pub const MAX_RECORD: usize =
    (HEADER_LEN + MAX_PAYLOAD + TRAILER_LEN).div_ceil(MAX_ALIGN) * MAX_ALIGN;

/// What went wrong with the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LogError<E> {
    /// The flash driver failed.
    Flash(E),
    /// The flash's geometry does not suit the log: read or write size not a power of
    /// two up to [`MAX_ALIGN`], a sector not a multiple of the alignment or smaller than
    /// [`MAX_RECORD`], or a capacity that is zero, not whole sectors, or past 4 GiB.
    Geometry,
    /// A payload longer than [`MAX_PAYLOAD`].
    PayloadTooLarge {
        /// Its length.
        len: usize,
    },
    /// The record does not fit in the flash that is left; nothing was written.
    Full,
    /// The record read back differs from what was written (worn or failing flash). It
    /// counts as torn: the next append starts a new sector.
    Verify,
}

/// One record, as the scan hands it to the caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record<'a> {
    /// Sequence number: 0 for the first record of the log.
    pub seq: u32,
    /// The caller's kind byte.
    pub kind: u8,
    /// The payload.
    pub payload: &'a [u8],
}

/// What [`ObservationLog::open`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Recovery {
    /// Records recovered (handed to the visitor).
    pub records: u32,
    /// A torn or unreadable record was dropped (with the rest of its sector).
    pub dropped: bool,
    /// Where the next record goes, bytes from the start.
    pub next_offset: u32,
}

/// The log on a flash `F` (caller-owned; a firmware's flash region or a host's file or
/// memory).
pub struct ObservationLog<F> {
    flash: F,
    /// Where the next record goes (aligned).
    next: u32,
    /// Sequence number of the next record.
    seq: u32,
    /// The sector of `next` is known to be erased from `next` on.
    sector_ready: bool,
}

impl<F: NorFlash> ObservationLog<F> {
    /// Record alignment: the largest of the flash's read and write sizes and 4.
    const ALIGN: usize = max(max(F::READ_SIZE, F::WRITE_SIZE), 4);

    /// Erases the whole flash and starts an empty log (a new mission).
    pub fn format(mut flash: F) -> Result<Self, LogError<F::Error>> {
        let cap = Self::check_geometry(&flash)?;
        flash.erase(0, cap).map_err(LogError::Flash)?;
        Ok(Self {
            flash,
            next: 0,
            seq: 0,
            sector_ready: true,
        })
    }

    /// Opens the log the flash holds, handing each record to `visit` in order, and
    /// returns the log ready to append after the last good record. A flash that holds
    /// no log (erased, or other data) opens as an empty log whose first append erases
    /// what it needs.
    pub fn open<V>(mut flash: F, mut visit: V) -> Result<(Self, Recovery), LogError<F::Error>>
    where
        V: FnMut(Record<'_>),
    {
        let cap = Self::check_geometry(&flash)?;
        let sector = F::ERASE_SIZE as u32;
        let mut buf = [0u8; MAX_RECORD];
        let (mut off, mut seq) = (0u32, 0u32);
        // Where the log ends if the next sector does not go on with it.
        let mut end = 0u32;
        let mut end_ready = true;
        let mut dropped = false;
        while off < cap {
            let sector_end = (off / sector + 1) * sector;
            match Self::read_record(&mut flash, off, sector_end, seq, &mut buf)? {
                Scan::Record { kind, len, size } => {
                    let payload = buf.get(HEADER_LEN..HEADER_LEN + len).unwrap_or(&[]);
                    visit(Record { seq, kind, payload });
                    seq = seq.wrapping_add(1);
                    off += size;
                    (end, end_ready) = (off, true);
                }
                Scan::Erased if off % sector == 0 => break,
                Scan::Erased if Self::erased(&mut flash, off, sector_end, &mut buf)? => {
                    // The rest of this sector is unused; the log may go on in the next.
                    (end, end_ready) = (off, true);
                    off = sector_end;
                }
                Scan::Invalid if off % sector == 0 => {
                    // A sector's first record, torn, or data that is no record of this
                    // log (stale, or an erase cut short): the log ends before it, and
                    // the next append into this sector erases it.
                    dropped = true;
                    break;
                }
                Scan::Erased | Scan::Invalid => {
                    // A torn record (its header may read erased while later words were
                    // written): drop it and the rest of its sector.
                    dropped = true;
                    (end, end_ready) = (sector_end, false);
                    off = sector_end;
                }
            }
        }
        // Past the log's end the flash must hold nothing a later scan could take for
        // its continuation (stale records of an older log, an erase cut short, data a
        // torn record left): erase every sector after the one the log ends in that does
        // not read erased. Until then the next append does not go into them.
        let clean_from = end.div_ceil(sector) * sector;
        let mut at = clean_from;
        while at < cap {
            if !Self::erased(&mut flash, at, at + sector, &mut buf)? {
                flash.erase(at, at + sector).map_err(LogError::Flash)?;
            }
            at += sector;
        }
        let recovery = Recovery {
            records: seq,
            dropped,
            next_offset: end,
        };
        Ok((
            Self {
                flash,
                next: end,
                seq,
                // Mid-sector, the rest of the sector was read erased; at a boundary the
                // sector was just cleaned.
                sector_ready: end_ready || end % sector == 0,
            },
            recovery,
        ))
    }

    /// Appends one record; returns its sequence number. [`LogError::Full`] when it does
    /// not fit (nothing written); [`LogError::PayloadTooLarge`] past [`MAX_PAYLOAD`].
    pub fn append(&mut self, kind: u8, payload: &[u8]) -> Result<u32, LogError<F::Error>> {
        self.append_leaving(kind, payload, 0)
    }

    /// Appends one record as [`append`](Self::append) does, but only if at least
    /// `reserve` bytes of the flash stay free after it ([`LogError::Full`] otherwise):
    /// so a caller keeps the flash's last bytes for records that must get in when the
    /// rest is full (a journal's boot records).
    pub fn append_leaving(
        &mut self,
        kind: u8,
        payload: &[u8],
        reserve: u32,
    ) -> Result<u32, LogError<F::Error>> {
        let len = payload.len();
        if len > MAX_PAYLOAD {
            return Err(LogError::PayloadTooLarge { len });
        }
        let size = record_size(len, Self::ALIGN) as u32;
        let sector = F::ERASE_SIZE as u32;
        let cap = (self.flash.capacity() as u32).saturating_sub(reserve);
        let mut at = self.next;
        if at % sector + size > sector {
            at = (at / sector + 1) * sector;
            self.sector_ready = false;
        }
        if at.checked_add(size).is_none_or(|e| e > cap) {
            return Err(LogError::Full);
        }
        if at % sector == 0 && !self.sector_ready {
            self.prepare_sector(at)?;
        }
        let mut buf = [ERASED; MAX_RECORD];
        let seq = self.seq;
        buf[0] = MAGIC;
        buf[1] = kind;
        buf[2..4].copy_from_slice(&(len as u16).to_le_bytes());
        buf[4..8].copy_from_slice(&seq.to_le_bytes());
        buf[HEADER_LEN..HEADER_LEN + len].copy_from_slice(payload);
        let crc = crc32c(&buf[..HEADER_LEN + len]);
        buf[HEADER_LEN + len..HEADER_LEN + len + TRAILER_LEN].copy_from_slice(&crc.to_le_bytes());
        let record = &buf[..size as usize];
        // Until the record reads back whole, its words count as torn: a failed write or
        // read leaves the next record to the next sector, as a reboot's scan would.
        self.next = (at / sector + 1) * sector;
        self.sector_ready = false;
        self.flash.write(at, record).map_err(LogError::Flash)?;
        let mut back = [0u8; MAX_RECORD];
        let back = &mut back[..size as usize];
        self.flash.read(at, back).map_err(LogError::Flash)?;
        if back != record {
            return Err(LogError::Verify);
        }
        self.next = at + size;
        self.sector_ready = true;
        self.seq = seq.wrapping_add(1);
        Ok(seq)
    }

    /// Bytes a record with `payload_len` bytes of payload takes on this flash, padding
    /// included (saturates past [`MAX_PAYLOAD`]).
    pub const fn record_bytes(payload_len: usize) -> u32 {
        record_size(payload_len, Self::ALIGN) as u32
    }

    /// Records in the log.
    pub fn records(&self) -> u32 {
        self.seq
    }

    /// Bytes used, padding and dropped sectors included.
    pub fn used_bytes(&self) -> u32 {
        self.next
    }

    /// The flash.
    pub fn flash(&self) -> &F {
        &self.flash
    }

    /// Gives the flash back.
    pub fn into_flash(self) -> F {
        self.flash
    }

    /// The flash's capacity in bytes if its geometry suits the log.
    fn check_geometry(flash: &F) -> Result<u32, LogError<F::Error>> {
        let pow2 = |n: usize| n.is_power_of_two() && n <= MAX_ALIGN;
        let cap = flash.capacity();
        let ok = pow2(F::READ_SIZE)
            && pow2(F::WRITE_SIZE)
            && F::ERASE_SIZE % Self::ALIGN == 0
            && F::ERASE_SIZE >= MAX_RECORD
            && cap > 0
            && cap % F::ERASE_SIZE == 0
            && cap <= u32::MAX as usize;
        if ok {
            Ok(cap as u32)
        } else {
            Err(LogError::Geometry)
        }
    }

    /// Whether `from..to` reads all erased.
    fn erased(
        flash: &mut F,
        from: u32,
        to: u32,
        buf: &mut [u8; MAX_RECORD],
    ) -> Result<bool, LogError<F::Error>> {
        let mut off = from;
        while off < to {
            let n = (MAX_RECORD as u32).min(to - off);
            let part = &mut buf[..n as usize];
            flash.read(off, part).map_err(LogError::Flash)?;
            if part.iter().any(|&b| b != ERASED) {
                return Ok(false);
            }
            off += n;
        }
        Ok(true)
    }

    /// Erases the sector at `at` unless it already reads erased.
    fn prepare_sector(&mut self, at: u32) -> Result<(), LogError<F::Error>> {
        let sector = F::ERASE_SIZE as u32;
        let mut buf = [0u8; MAX_RECORD];
        if !Self::erased(&mut self.flash, at, at + sector, &mut buf)? {
            self.flash.erase(at, at + sector).map_err(LogError::Flash)?;
        }
        self.sector_ready = true;
        Ok(())
    }

    /// Reads the record at `off` (in the sector ending at `sector_end`) into `buf` and
    /// checks it against the sequence number it must carry.
    fn read_record(
        flash: &mut F,
        off: u32,
        sector_end: u32,
        seq: u32,
        buf: &mut [u8; MAX_RECORD],
    ) -> Result<Scan, LogError<F::Error>> {
        let head = HEADER_LEN.div_ceil(Self::ALIGN) * Self::ALIGN;
        if off + head as u32 > sector_end {
            return Ok(Scan::Erased);
        }
        flash.read(off, &mut buf[..head]).map_err(LogError::Flash)?;
        if buf[..HEADER_LEN].iter().all(|&b| b == ERASED) {
            return Ok(Scan::Erased);
        }
        let len = u16::from_le_bytes([buf[2], buf[3]]) as usize;
        let rec_seq = u32::from_le_bytes([buf[4], buf[5], buf[6], buf[7]]);
        if buf[0] != MAGIC || len > MAX_PAYLOAD || rec_seq != seq {
            return Ok(Scan::Invalid);
        }
        let size = record_size(len, Self::ALIGN);
        if off + size as u32 > sector_end {
            return Ok(Scan::Invalid);
        }
        flash
            .read(off + head as u32, &mut buf[head..size])
            .map_err(LogError::Flash)?;
        let crc = u32::from_le_bytes([
            buf[HEADER_LEN + len],
            buf[HEADER_LEN + len + 1],
            buf[HEADER_LEN + len + 2],
            buf[HEADER_LEN + len + 3],
        ]);
        if crc != crc32c(&buf[..HEADER_LEN + len]) {
            return Ok(Scan::Invalid);
        }
        Ok(Scan::Record {
            kind: buf[1],
            len,
            size: size as u32,
        })
    }
}

/// What the scan found at one offset.
enum Scan {
    Record { kind: u8, len: usize, size: u32 },
    Erased,
    Invalid,
}

/// Bytes a record of `len` payload bytes takes, padded to `align`.
const fn record_size(len: usize, align: usize) -> usize {
    (HEADER_LEN + len + TRAILER_LEN).div_ceil(align) * align
}

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

/// A NOR flash in RAM: the bytes of `B` (an array `[u8; N]` on a chip, a `Vec<u8>` on
/// the host) as `E`-byte sectors written in `W`-byte words, keeping the `NorFlash` rules
/// (a word written once between erases, erased reads `0xFF`): the host's and the tests'
/// log storage.
#[derive(Clone)]
pub struct RamFlash<B, const W: usize, const E: usize> {
    bytes: B,
}

/// Why a [`RamFlash`] refused an operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RamFlashError {
    /// Not aligned to the word or sector size.
    NotAligned,
    /// Past the end.
    OutOfBounds,
    /// A word written twice without an erase.
    WrittenTwice,
}

impl embedded_storage::nor_flash::NorFlashError for RamFlashError {
    fn kind(&self) -> embedded_storage::nor_flash::NorFlashErrorKind {
        use embedded_storage::nor_flash::NorFlashErrorKind as K;
        match self {
            RamFlashError::NotAligned => K::NotAligned,
            RamFlashError::OutOfBounds => K::OutOfBounds,
            RamFlashError::WrittenTwice => K::Other,
        }
    }
}

impl<const N: usize, const W: usize, const E: usize> RamFlash<[u8; N], W, E> {
    /// All erased.
    pub const ERASED: Self = Self { bytes: [ERASED; N] };
}

impl<B: AsRef<[u8]> + AsMut<[u8]>, const W: usize, const E: usize> RamFlash<B, W, E> {
    /// `bytes` as a flash, as they are (`0xFF` reads erased).
    pub fn new(bytes: B) -> Self {
        Self { bytes }
    }

    /// The raw bytes (to inspect, or to corrupt in a test).
    pub fn bytes(&self) -> &[u8] {
        self.bytes.as_ref()
    }

    /// The raw bytes, writable: what a power cut or a worn cell leaves.
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        self.bytes.as_mut()
    }

    fn range(&self, offset: u32, len: usize) -> Result<core::ops::Range<usize>, RamFlashError> {
        let start = offset as usize;
        match start.checked_add(len) {
            Some(end) if end <= self.bytes.as_ref().len() => Ok(start..end),
            _ => Err(RamFlashError::OutOfBounds),
        }
    }
}

impl<B, const W: usize, const E: usize> embedded_storage::nor_flash::ErrorType
    for RamFlash<B, W, E>
{
    type Error = RamFlashError;
}

impl<B: AsRef<[u8]> + AsMut<[u8]>, const W: usize, const E: usize>
    embedded_storage::nor_flash::ReadNorFlash for RamFlash<B, W, E>
{
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        let r = self.range(offset, bytes.len())?;
        bytes.copy_from_slice(&self.bytes.as_ref()[r]);
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.bytes.as_ref().len()
    }
}

impl<B: AsRef<[u8]> + AsMut<[u8]>, const W: usize, const E: usize> NorFlash for RamFlash<B, W, E> {
    const WRITE_SIZE: usize = W;
    const ERASE_SIZE: usize = E;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        if from > to || from as usize % E != 0 || to as usize % E != 0 {
            return Err(RamFlashError::NotAligned);
        }
        let r = self.range(from, (to - from) as usize)?;
        self.bytes.as_mut()[r].fill(ERASED);
        Ok(())
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        if offset as usize % W != 0 || bytes.len() % W != 0 {
            return Err(RamFlashError::NotAligned);
        }
        let r = self.range(offset, bytes.len())?;
        let target = &mut self.bytes.as_mut()[r];
        if target
            .chunks(W)
            .any(|word| word.iter().any(|&b| b != ERASED))
        {
            return Err(RamFlashError::WrittenTwice);
        }
        target.copy_from_slice(bytes);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_storage::nor_flash::{ErrorType, ReadNorFlash};
    use proptest::prelude::*;
    extern crate std;
    use std::vec::Vec;

    type Small = RamFlash<[u8; 4096], 4, 512>;

    /// A payload of `len` bytes that tells its record apart.
    fn payload(i: usize, len: usize) -> Vec<u8> {
        (0..len).map(|k| (i * 31 + k * 7) as u8).collect()
    }

    fn lens(n: usize) -> Vec<usize> {
        (0..n)
            .map(|i| [0, 1, 25, 100, 127, 248, 3, 60][i % 8])
            .collect()
    }

    /// A record as `(seq, kind, payload)`.
    type Owned = (u32, u8, Vec<u8>);

    /// Every record the log holds, in order.
    fn read_all<F: NorFlash>(flash: F) -> (Vec<Owned>, Recovery, ObservationLog<F>) {
        let mut got = Vec::new();
        let (log, rec) =
            ObservationLog::open(flash, |r| got.push((r.seq, r.kind, r.payload.to_vec()))).unwrap();
        (got, rec, log)
    }

    fn want(n: usize) -> Vec<Owned> {
        lens(n)
            .into_iter()
            .enumerate()
            .map(|(i, len)| (i as u32, i as u8, payload(i, len)))
            .collect()
    }

    fn fill<F: NorFlash>(log: &mut ObservationLog<F>, from: usize, to: usize)
    where
        F::Error: core::fmt::Debug,
    {
        let all = lens(to);
        for (i, &len) in all.iter().enumerate().skip(from) {
            assert_eq!(log.append(i as u8, &payload(i, len)).unwrap(), i as u32);
        }
    }

    /// Logs written by `fuzz/make_log_seeds.py` from the documented format (its own
    /// CRC-32C), not by this code, read back as written.
    #[test]
    fn logs_written_from_the_documented_format_read_back() {
        let open = |bytes: &[u8]| {
            let mut flash = RamFlash::<[u8; 2048], 4, 512>::ERASED;
            flash.bytes_mut().copy_from_slice(bytes);
            read_all(flash)
        };
        let frames: Vec<Owned> = (0..6u8)
            .map(|k| (k as u32, 1, (k..k + 100).collect()))
            .collect();
        let (got, rec, _) = open(include_bytes!(
            "../../fuzz/corpus/log_recover/seed-two-sectors"
        ));
        assert_eq!((got, rec.dropped), (frames.clone(), false));
        // Records 0-3 fill the first sector (4 x 112 bytes), 4 and 5 start the second.
        assert_eq!(rec.next_offset, 512 + 2 * 112);
        let (got, rec, _) = open(include_bytes!("../../fuzz/corpus/log_recover/seed-torn"));
        assert_eq!((got, rec.dropped), (frames[..4].to_vec(), true));
        let (got, _, _) = open(include_bytes!("../../fuzz/corpus/log_recover/seed-three"));
        let three = [
            (0, 1, std::vec![1u8; 25]),
            (1, 2, Vec::new()),
            (2, 1, (0..127).collect()),
        ];
        assert_eq!(got, three.to_vec());
    }

    /// The fuzzer's first find (`fuzz/corpus/log_recover/seed-crash-stale-continuation`):
    /// a torn first record, then in the next sector a stale record carrying the sequence
    /// number the new log's fourth record would have. Before `open` cleaned the sectors
    /// past the end, three appends and a reopen took the stale record for the fourth.
    #[test]
    fn a_stale_record_past_the_end_is_no_continuation() {
        let bytes = include_bytes!("../../fuzz/corpus/log_recover/seed-crash-stale-continuation");
        let mut flash = RamFlash::<[u8; 2048], 4, 512>::ERASED;
        flash.bytes_mut()[..bytes.len()].copy_from_slice(bytes);
        let (got, rec, mut log) = read_all(flash);
        assert_eq!((got.len(), rec.dropped), (0, true));
        for k in 0..3u8 {
            assert_eq!(log.append(k, &[k; 40]), Ok(k as u32));
        }
        let (again, _, _) = read_all(log.into_flash());
        let want: Vec<Owned> = (0..3u8).map(|k| (k as u32, k, std::vec![k; 40])).collect();
        assert_eq!(again, want);
    }

    #[test]
    fn ram_flash_keeps_the_nor_rules() {
        let mut f = RamFlash::<[u8; 1024], 4, 512>::ERASED;
        assert_eq!(f.capacity(), 1024);
        f.write(4, &[1, 2, 3, 4]).unwrap();
        assert_eq!(f.write(4, &[0; 4]), Err(RamFlashError::WrittenTwice));
        assert_eq!(f.write(2, &[0; 4]), Err(RamFlashError::NotAligned));
        assert_eq!(f.write(1024, &[0; 4]), Err(RamFlashError::OutOfBounds));
        let mut b = [0u8; 8];
        f.read(0, &mut b).unwrap();
        assert_eq!(b, [0xFF, 0xFF, 0xFF, 0xFF, 1, 2, 3, 4]);
        assert_eq!(f.erase(0, 100), Err(RamFlashError::NotAligned));
        f.erase(0, 512).unwrap();
        f.read(0, &mut b).unwrap();
        assert_eq!(b, [0xFF; 8]);
        // The same on a heap buffer.
        let mut v = RamFlash::<_, 4, 512>::new(std::vec![0xFFu8; 1024]);
        v.write(8, &[5; 4]).unwrap();
        assert_eq!(v.write(8, &[5; 4]), Err(RamFlashError::WrittenTwice));
    }

    #[test]
    fn records_come_back_in_order_across_reopens() {
        let mut log = ObservationLog::format(Small::ERASED).unwrap();
        fill(&mut log, 0, 9);
        let (got, rec, mut log) = read_all(log.into_flash());
        assert_eq!(got, want(9));
        assert_eq!((rec.records, rec.dropped), (9, false));
        fill(&mut log, 9, 12);
        let (got, _, _) = read_all(log.into_flash());
        assert_eq!(got, want(12));
    }

    #[test]
    fn an_erased_or_foreign_flash_opens_empty_and_works() {
        let (got, rec, _) = read_all(Small::ERASED);
        assert_eq!((got.len(), rec.records, rec.dropped), (0, 0, false));
        let mut foreign = Small::ERASED;
        foreign
            .bytes_mut()
            .iter_mut()
            .enumerate()
            .for_each(|(i, b)| *b = (i * 13) as u8);
        let (got, rec, mut log) = read_all(foreign);
        assert_eq!((got.len(), rec.dropped), (0, true));
        fill(&mut log, 0, 5);
        assert_eq!(read_all(log.into_flash()).0, want(5));
    }

    #[test]
    fn at_capacity_append_refuses_and_writes_nothing() {
        let mut log = ObservationLog::format(Small::ERASED).unwrap();
        let mut n = 0;
        let before = loop {
            let before = log.flash().bytes().to_vec();
            match log.append(n as u8, &payload(n, 100)) {
                Ok(seq) => assert_eq!(seq, n as u32),
                Err(LogError::Full) => break before,
                Err(e) => panic!("{e:?}"),
            }
            n += 1;
        };
        // 112-byte records, 4 to a 512-byte sector (none crosses one), 8 sectors.
        assert_eq!(n, 32);
        assert_eq!(log.flash().bytes().to_vec(), before);
        assert_eq!(log.append(0, &payload(0, 100)), Err(LogError::Full));
        // A record that fits in the last sector's 64 bytes left still goes in.
        assert_eq!(log.append(1, &payload(1, 52)), Ok(32));
        assert_eq!(log.append(1, &[]), Err(LogError::Full));
        let (got, rec, _) = read_all(log.into_flash());
        assert_eq!((got.len(), rec.records, rec.dropped), (33, 33, false));
    }

    #[test]
    fn bad_geometry_and_payloads_are_refused() {
        // A 128-byte sector cannot hold the largest record.
        assert!(matches!(
            ObservationLog::format(RamFlash::<[u8; 1024], 4, 128>::ERASED),
            Err(LogError::Geometry)
        ));
        assert!(matches!(
            ObservationLog::format(RamFlash::<[u8; 1024], 3, 512>::ERASED),
            Err(LogError::Geometry)
        ));
        assert!(matches!(
            ObservationLog::format(RamFlash::<[u8; 1000], 4, 512>::ERASED),
            Err(LogError::Geometry)
        ));
        let mut log = ObservationLog::format(Small::ERASED).unwrap();
        assert_eq!(
            log.append(0, &[0; MAX_PAYLOAD + 1]),
            Err(LogError::PayloadTooLarge {
                len: MAX_PAYLOAD + 1
            })
        );
        assert_eq!(log.records(), 0);
    }

    #[test]
    fn other_word_sizes_round_trip() {
        let mut log = ObservationLog::format(RamFlash::<[u8; 8192], 32, 1024>::ERASED).unwrap();
        fill(&mut log, 0, 20);
        assert_eq!(read_all(log.into_flash()).0, want(20));
        let mut log = ObservationLog::format(RamFlash::<[u8; 4096], 1, 512>::ERASED).unwrap();
        fill(&mut log, 0, 20);
        assert_eq!(read_all(log.into_flash()).0, want(20));
    }

    /// What goes wrong with the `at`-th write of a [`FaultyFlash`].
    enum Fault {
        /// The power fails during it: its first `keep` bytes land, the next
        /// `garbage.len()` land as garbage (undefined words), the rest stay erased, and
        /// the write fails.
        Cut { keep: usize, garbage: Vec<u8> },
        /// A worn cell: the write lands with one bit flipped and reports success.
        Flip,
    }

    /// A [`Small`] flash whose `at`-th write goes wrong as `fault` says.
    struct FaultyFlash {
        inner: Small,
        at: usize,
        fault: Fault,
        writes: usize,
    }

    impl FaultyFlash {
        fn new(at: usize, fault: Fault) -> Self {
            Self {
                inner: Small::ERASED,
                at,
                fault,
                writes: 0,
            }
        }
    }

    impl ErrorType for FaultyFlash {
        type Error = RamFlashError;
    }

    impl ReadNorFlash for FaultyFlash {
        const READ_SIZE: usize = 1;
        fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
            self.inner.read(offset, bytes)
        }
        fn capacity(&self) -> usize {
            self.inner.capacity()
        }
    }

    impl NorFlash for FaultyFlash {
        const WRITE_SIZE: usize = 4;
        const ERASE_SIZE: usize = 512;
        fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
            self.inner.erase(from, to)
        }
        fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
            self.writes += 1;
            if self.writes != self.at {
                return self.inner.write(offset, bytes);
            }
            let start = offset as usize;
            match &self.fault {
                Fault::Cut { keep, garbage } => {
                    let raw = self.inner.bytes_mut();
                    let keep = (*keep).min(bytes.len());
                    raw[start..start + keep].copy_from_slice(&bytes[..keep]);
                    for (k, g) in garbage.iter().enumerate().take(bytes.len() - keep) {
                        raw[start + keep + k] = *g;
                    }
                    Err(RamFlashError::OutOfBounds)
                }
                Fault::Flip => {
                    self.inner.write(offset, bytes)?;
                    self.inner.bytes_mut()[start + 9] ^= 0x10;
                    Ok(())
                }
            }
        }
    }

    #[test]
    fn a_record_that_reads_back_wrong_is_refused_and_the_log_goes_on() {
        let mut log = ObservationLog::format(FaultyFlash::new(3, Fault::Flip)).unwrap();
        fill(&mut log, 0, 2);
        assert_eq!(log.append(2, &payload(2, 25)), Err(LogError::Verify));
        assert_eq!(log.records(), 2);
        // The next record starts the next sector, with the sequence number the refused
        // one would have had.
        assert_eq!(log.append(2, &payload(2, 25)), Ok(2));
        assert_eq!(log.used_bytes(), 512 + 40);
        let (got, rec, _) = read_all(log.into_flash());
        assert_eq!(got, want(3));
        assert!(rec.dropped);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// A power cut anywhere in a record's write loses that record at most: the
        /// records before it come back, and the log goes on after a reboot.
        #[test]
        fn a_torn_write_loses_only_its_record(
            before in 0usize..14,
            keep in 0usize..300,
            garbage in proptest::collection::vec(any::<u8>(), 0..12),
        ) {
            let flash = FaultyFlash::new(before + 1, Fault::Cut { keep, garbage });
            let mut log = ObservationLog::format(flash).unwrap();
            fill(&mut log, 0, before);
            let torn = lens(before + 1)[before];
            let cut = log.append(before as u8, &payload(before, torn));
            prop_assert!(cut.is_err());
            let mut flash = log.into_flash();
            flash.at = usize::MAX;
            let (got, rec, mut log) = read_all(flash);
            // The torn record comes back only if every byte of it landed.
            let whole = got.len() == before + 1;
            prop_assert!(got.len() == before || whole);
            prop_assert_eq!(&got[..before], &want(before)[..]);
            let start = got.len();
            prop_assert_eq!(rec.records as usize, start);
            // After the reboot the log goes on, and a second reboot reads it all.
            let mut expect = got.clone();
            for i in start..start + 6 {
                let p = payload(i + 100, 40);
                match log.append(7, &p) {
                    Ok(seq) => {
                        prop_assert_eq!(seq as usize, i);
                        expect.push((seq, 7, p));
                    }
                    Err(LogError::Full) => break,
                    Err(e) => prop_assert!(false, "{:?}", e),
                }
            }
            let (again, _, _) = read_all(log.into_flash());
            prop_assert_eq!(again, expect);
        }

        /// Whatever the flash holds, opening it does not panic, and the log it opens
        /// then takes records and gives them back.
        #[test]
        fn any_bytes_open_and_the_log_goes_on(
            bytes in proptest::collection::vec(prop_oneof![2 => Just(0xFFu8), 1 => any::<u8>()], 4096),
            valid_prefix in 0usize..10,
        ) {
            let mut log = ObservationLog::format(Small::ERASED).unwrap();
            fill(&mut log, 0, valid_prefix);
            let mut flash = log.into_flash();
            let used = read_all(flash.clone()).2.used_bytes() as usize;
            // Keep the valid records; arbitrary bytes after them.
            flash.bytes_mut()[used..].copy_from_slice(&bytes[used..]);
            let (got, _, mut log) = read_all(flash);
            prop_assert_eq!(&got[..valid_prefix.min(got.len())], &want(valid_prefix)[..valid_prefix.min(got.len())]);
            prop_assert!(got.len() >= valid_prefix);
            let mut expect = got.clone();
            for i in got.len()..got.len() + 3 {
                match log.append(9, &payload(i, 30)) {
                    Ok(seq) => expect.push((seq, 9, payload(i, 30))),
                    Err(LogError::Full) => break,
                    Err(e) => prop_assert!(false, "{:?}", e),
                }
            }
            let (again, _, _) = read_all(log.into_flash());
            prop_assert_eq!(again, expect);
        }
    }
}
