//! `qipp key-page`: the key page a drone's flash is provisioned with (its format in
//! `qipp_core::wire::key_page`; the firmware README says where it goes on each board).

use super::{err, CliResult};
use crate::mission_key::{parse_key_hex, random_key, write_key_page};
use crate::read_capped::read_capped_text;
use clap::Args;
use std::path::PathBuf;

/// Most bytes a key file may hold (64 hex digits and a line end, with room for
/// spaces).
const MAX_KEY_FILE_BYTES: u64 = 4096;

#[derive(Args, Debug)]
pub(super) struct KeyPageArgs {
    /// The mission key: a file holding it as 64 hex digits (`qipp fly`'s key_file).
    #[arg(long, conflicts_with = "random")]
    key_file: Option<PathBuf>,
    /// Make a new random key; it is also written, as 64 hex digits, to --new-key-file.
    #[arg(long, requires = "new_key_file")]
    random: bool,
    /// Where --random writes the new key (hex), for the rest of the team.
    #[arg(long)]
    new_key_file: Option<PathBuf>,
    /// The key page to write (44 bytes).
    #[arg(long)]
    out: PathBuf,
}

pub(super) fn key_page_cmd(a: &KeyPageArgs) -> CliResult {
    let key = match (&a.key_file, a.random) {
        (Some(path), false) => {
            let text = read_capped_text(path, MAX_KEY_FILE_BYTES, "a key file")
                .map_err(|e| e.to_string())?;
            parse_key_hex(&text).map_err(|e| format!("{}: {e}", path.display()))?
        }
        (None, true) => {
            let key = random_key()?;
            let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
            let path = a
                .new_key_file
                .as_ref()
                .ok_or_else(|| "--random needs --new-key-file".to_string())?;
            if path.exists() {
                return err(format!(
                    "--new-key-file {}: exists; a new key does not overwrite a key",
                    path.display()
                ));
            }
            std::fs::write(path, hex + "\n")
                .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
            key
        }
        _ => return err("give --key-file FILE or --random --new-key-file FILE"),
    };
    write_key_page(&a.out, &key)?;
    eprintln!("qipp: wrote the key page {}", a.out.display());
    Ok(())
}
