//! Mission keys as users hold them: 64 hex digits in a file, and the key page a drone's
//! flash is provisioned with (`qipp_core::wire::key_page`; `qipp key-page` writes it).

use qipp_core::wire::{encode_key_page, KEY_LEN, KEY_PAGE_LEN};
use std::io::Read;
use std::path::Path;

/// The 32 key bytes from 64 hex digits (surrounding whitespace trimmed).
pub fn parse_key_hex(hex: &str) -> Result<[u8; KEY_LEN], String> {
    let hex = hex.trim();
    if hex.len() != 2 * KEY_LEN || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!(
            "want the {KEY_LEN}-byte mission key as {} hex digits on one line",
            2 * KEY_LEN
        ));
    }
    let mut key = [0u8; KEY_LEN];
    for (k, b) in key.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * k..2 * k + 2], 16).map_err(|e| e.to_string())?;
    }
    Ok(key)
}

/// A new random key from the operating system (`/dev/urandom`).
pub fn random_key() -> Result<[u8; KEY_LEN], String> {
    let mut key = [0u8; KEY_LEN];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut key))
        .map_err(|e| format!("/dev/urandom: cannot read a random key: {e}"))?;
    Ok(key)
}

/// Writes the key page for `key` to `path` ([`KEY_PAGE_LEN`] bytes).
pub fn write_key_page(path: &Path, key: &[u8; KEY_LEN]) -> Result<(), String> {
    let page: [u8; KEY_PAGE_LEN] = encode_key_page(key);
    std::fs::write(path, page).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_keys_parse_and_bad_ones_are_named() {
        assert_eq!(parse_key_hex(&"ab".repeat(32)), Ok([0xab; 32]));
        assert_eq!(
            parse_key_hex(&format!(" {}\n", "0f".repeat(32))),
            Ok([0x0f; 32])
        );
        for bad in [
            "ab".repeat(31),
            "zz".repeat(32),
            "ab".repeat(33),
            String::new(),
        ] {
            assert!(parse_key_hex(&bad).unwrap_err().contains("64 hex digits"));
        }
    }

    #[test]
    fn a_written_page_reads_back_in_core() {
        let dir = std::env::temp_dir().join(format!("qipp-keypage-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("keypage.bin");
        write_key_page(&path, &[7; 32]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let key = qipp_core::wire::read_key_page(&bytes).unwrap();
        assert_eq!(
            key.tag(b"q"),
            qipp_core::wire::MissionKey::new([7; 32]).tag(b"q")
        );
        assert_ne!(random_key().unwrap(), random_key().unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
