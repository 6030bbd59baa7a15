//! Frame authentication: a 48-bit truncated HMAC-SHA256 under the team's mission key,
//! in the manner of MAVLink 2 message signing.
//!
//! The tag is the first [`MAC_LEN`] bytes of `HMAC-SHA256(key, covered bytes)`, where
//! the covered bytes are every frame byte before the tag (version to last pixel). 48
//! bits is MAVLink's choice: a forger needs about 2^47 tries on the air, each costing a
//! radio frame, before one passes. Verification compares in constant time
//! (`digest::Mac::verify_truncated_left`).
//!
//! Freshness comes from the frame's `(sender, seq)` pair and the receiver's
//! [`ReplayGuard`](super::ReplayGuard), not from a clock: a mission key must not outlive
//! a sender's sequence numbers (fresh key per mission, or sequence numbers that never
//! restart under one key).

use hmac::digest::Key;
use hmac::{Hmac, KeyInit, Mac};
use sha2::Sha256;

use super::WireError;

/// Bytes of the truncated MAC on a signed frame.
pub const MAC_LEN: usize = 6;

/// Bytes of a mission key.
pub const KEY_LEN: usize = 32;

/// HMAC's block size for SHA-256: keys are zero-padded to it (RFC 2104).
const BLOCK_LEN: usize = 64;

type HmacSha256 = Hmac<Sha256>;

/// The 256-bit key a team shares for one mission; it signs and verifies frames.
///
/// Its `Debug` (and `defmt::Format`) print no key bytes. It is not zeroized on drop.
#[derive(Clone)]
pub struct MissionKey {
    bytes: [u8; KEY_LEN],
}

impl MissionKey {
    /// A key from its 32 bytes (distribute them out of band, e.g. at mission upload).
    pub const fn new(bytes: [u8; KEY_LEN]) -> Self {
        Self { bytes }
    }

    /// The keyed HMAC state, infallibly: a 32-byte key zero-padded to the 64-byte block
    /// is exactly what HMAC does with a short key.
    fn hmac(&self) -> HmacSha256 {
        let mut block = [0u8; BLOCK_LEN];
        for (b, k) in block.iter_mut().zip(self.bytes.iter()) {
            *b = *k;
        }
        let key: Key<HmacSha256> = block.into();
        HmacSha256::new(&key)
    }

    /// The truncated tag of `data`: the first [`MAC_LEN`] bytes of HMAC-SHA256.
    pub fn tag(&self, data: &[u8]) -> [u8; MAC_LEN] {
        let mut mac = self.hmac();
        mac.update(data);
        let full = mac.finalize().into_bytes();
        let mut tag = [0u8; MAC_LEN];
        for (t, f) in tag.iter_mut().zip(full.iter()) {
            *t = *f;
        }
        tag
    }

    /// Checks `tag` against the tag of `data` in constant time; [`WireError::BadMac`]
    /// unless it is exactly [`MAC_LEN`] matching bytes.
    pub fn verify(&self, data: &[u8], tag: &[u8]) -> Result<(), WireError> {
        if tag.len() != MAC_LEN {
            return Err(WireError::BadMac);
        }
        let mut mac = self.hmac();
        mac.update(data);
        mac.verify_truncated_left(tag)
            .map_err(|_| WireError::BadMac)
    }
}

impl core::fmt::Debug for MissionKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("MissionKey(..)")
    }
}

#[cfg(feature = "defmt")]
impl defmt::Format for MissionKey {
    fn format(&self, f: defmt::Formatter<'_>) {
        defmt::write!(f, "MissionKey(..)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padded_key_is_plain_hmac() {
        let key = MissionKey::new([0x0b; KEY_LEN]);
        let mut reference = HmacSha256::new_from_slice(&[0x0b; KEY_LEN]).unwrap();
        reference.update(b"Hi There");
        let full = reference.finalize().into_bytes();
        assert_eq!(key.tag(b"Hi There")[..], full[..MAC_LEN]);
    }

    #[test]
    fn known_answer() {
        // Python: hmac.new(bytes(range(32)), b"qipp", hashlib.sha256).hexdigest()[:12]
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            *b = i as u8;
        }
        assert_eq!(
            MissionKey::new(k).tag(b"qipp"),
            [0xa2, 0xa8, 0x5a, 0xd5, 0xba, 0x99]
        );
    }

    #[test]
    fn verify_rejects_other_lengths_and_tags() {
        let key = MissionKey::new([1; KEY_LEN]);
        let tag = key.tag(b"abc");
        assert_eq!(key.verify(b"abc", &tag), Ok(()));
        assert_eq!(key.verify(b"abd", &tag), Err(WireError::BadMac));
        assert_eq!(key.verify(b"abc", &tag[..5]), Err(WireError::BadMac));
        assert_eq!(key.verify(b"abc", &[]), Err(WireError::BadMac));
    }
}
