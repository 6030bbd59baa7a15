//! The key page: how a drone's mission key reaches it at flash time, not at build time.
//!
//! A programmer (or QEMU's `-device loader`) writes these 44 bytes at the start of a
//! flash sector kept for them (`KEYPAGE` in the firmware's memory map); the firmware
//! reads them at boot with [`read_key_page`] and refuses to fly when the page holds no
//! valid key. host-sim's `qipp key-page` makes the file.
//!
//! | bytes | field |
//! | --- | --- |
//! | 0..4 | magic `QKEY` |
//! | 4 | format version, [`KEY_PAGE_VERSION`] |
//! | 5..8 | reserved, zero |
//! | 8..40 | the 32-byte mission key |
//! | 40..44 | CRC-32C of bytes 0..40, `u32` LE |
//!
//! The CRC tells a page cut short while being written from a key; it is no secret and
//! no signature: whoever can write the flash can change the key.

use super::crc::crc32c;
use super::mac::{MissionKey, KEY_LEN};

/// Bytes of a key page.
pub const KEY_PAGE_LEN: usize = 44;

/// The key page's format version (byte 4).
pub const KEY_PAGE_VERSION: u8 = 1;

const MAGIC: [u8; 4] = *b"QKEY";

/// Why a key page gives no key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum KeyPageError {
    /// Fewer than [`KEY_PAGE_LEN`] bytes.
    Truncated,
    /// Erased flash (every byte `0xFF`) or zeros: nothing was provisioned.
    NotProvisioned,
    /// Not a key page: the magic is wrong.
    BadMagic,
    /// A key page of another format version, or with reserved bytes set.
    UnknownVersion,
    /// The CRC does not match: the page was cut short or corrupted.
    BadCrc,
}

impl core::fmt::Display for KeyPageError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            KeyPageError::Truncated => "key page shorter than 44 bytes",
            KeyPageError::NotProvisioned => "no key provisioned (the key page is erased)",
            KeyPageError::BadMagic => "not a key page (bad magic)",
            KeyPageError::UnknownVersion => "key page of an unknown format version",
            KeyPageError::BadCrc => "key page CRC mismatch (cut short or corrupted)",
        })
    }
}

impl core::error::Error for KeyPageError {}

/// The key page holding `key`.
pub fn encode_key_page(key: &[u8; KEY_LEN]) -> [u8; KEY_PAGE_LEN] {
    let mut head = [0u8; KEY_PAGE_LEN - 4];
    for (k, b) in head.iter_mut().enumerate() {
        *b = match k {
            0..4 => MAGIC.get(k).copied().unwrap_or(0),
            4 => KEY_PAGE_VERSION,
            5..8 => 0,
            _ => key.get(k - 8).copied().unwrap_or(0),
        };
    }
    let crc = crc32c(&head).to_le_bytes();
    let mut page = [0u8; KEY_PAGE_LEN];
    for (out, b) in page.iter_mut().zip(head.iter().chain(crc.iter())) {
        *out = *b;
    }
    page
}

/// The mission key a key page holds: `page` is at least [`KEY_PAGE_LEN`] bytes (what
/// follows them is ignored).
pub fn read_key_page(page: &[u8]) -> Result<MissionKey, KeyPageError> {
    let page = page.get(..KEY_PAGE_LEN).ok_or(KeyPageError::Truncated)?;
    if page.iter().all(|&b| b == 0xFF) || page.iter().all(|&b| b == 0) {
        return Err(KeyPageError::NotProvisioned);
    }
    let (head, crc) = page.split_at(KEY_PAGE_LEN - 4);
    let (fixed, key_bytes) = head.split_at(8);
    if fixed.get(..4) != Some(&MAGIC[..]) {
        return Err(KeyPageError::BadMagic);
    }
    if fixed.get(4..) != Some(&[KEY_PAGE_VERSION, 0, 0, 0][..]) {
        return Err(KeyPageError::UnknownVersion);
    }
    if crc != crc32c(head).to_le_bytes() {
        return Err(KeyPageError::BadCrc);
    }
    let key = <[u8; KEY_LEN]>::try_from(key_bytes).map_err(|_| KeyPageError::Truncated)?;
    Ok(MissionKey::new(key))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_page_gives_its_key_back_and_every_fault_is_named() {
        let key = [0x5a; 32];
        let page = encode_key_page(&key);
        assert_eq!(&page[..8], b"QKEY\x01\x00\x00\x00");
        assert_eq!(
            read_key_page(&page).map(|k| k.tag(b"x")),
            Ok(MissionKey::new(key).tag(b"x"))
        );
        // Trailing flash after the page is ignored.
        let mut sector = [0xFFu8; 64];
        sector[..KEY_PAGE_LEN].copy_from_slice(&page);
        assert!(read_key_page(&sector).is_ok());
        assert_eq!(
            read_key_page(&[0xFF; 64]).err(),
            Some(KeyPageError::NotProvisioned)
        );
        assert_eq!(
            read_key_page(&[0; 44]).err(),
            Some(KeyPageError::NotProvisioned)
        );
        assert_eq!(
            read_key_page(&page[..43]).err(),
            Some(KeyPageError::Truncated)
        );
        let mut bad = page;
        bad[0] = b'X';
        assert_eq!(read_key_page(&bad).err(), Some(KeyPageError::BadMagic));
        let mut bad = page;
        bad[4] = 2;
        assert_eq!(
            read_key_page(&bad).err(),
            Some(KeyPageError::UnknownVersion)
        );
        let mut bad = page;
        bad[6] = 1;
        assert_eq!(
            read_key_page(&bad).err(),
            Some(KeyPageError::UnknownVersion)
        );
        // Every single-bit flip of the key or CRC is caught; a half-written page too.
        for bit in 64..KEY_PAGE_LEN * 8 {
            let mut bad = page;
            bad[bit / 8] ^= 1 << (bit % 8);
            assert_eq!(
                read_key_page(&bad).err(),
                Some(KeyPageError::BadCrc),
                "bit {bit}"
            );
        }
        let mut torn = [0xFFu8; KEY_PAGE_LEN];
        torn[..24].copy_from_slice(&page[..24]);
        assert_eq!(read_key_page(&torn).err(), Some(KeyPageError::BadCrc));
    }
}
