//! The frame trailer: CRC-32C over every byte before it.
//!
//! CRC-32C (Castagnoli, `crc::CRC_32_ISCSI`: reflected polynomial 0x1EDC6F41, init and
//! xor-out `0xFFFFFFFF`) rather than the Ethernet CRC-32: at our frame lengths (at most
//! 1,224 bits) it has Hamming distance 6 (Koopman), so every frame with up to 5 flipped
//! bits, and every burst of up to 32 bits, is caught. It tells link corruption apart from
//! forgery: the receiver counts a failed CRC as noise, a failed MAC as an attack.

use crc::{Crc, CRC_32_ISCSI};

/// Bytes of the CRC trailer (little-endian `u32`).
pub const CRC_LEN: usize = 4;

/// One-table (1 KiB of flash) CRC-32C engine, built at compile time.
const CRC32C: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);

/// CRC-32C of `bytes`.
pub fn crc32c(bytes: &[u8]) -> u32 {
    CRC32C.checksum(bytes)
}

#[cfg(test)]
mod tests {
    #[test]
    fn check_value() {
        // The catalogue's check value for "123456789".
        assert_eq!(super::crc32c(b"123456789"), 0xE306_9283);
    }
}
