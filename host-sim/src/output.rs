//! Writing output files so that none is ever left half-written: write a temporary file
//! beside the target, flush it to disk, then rename it over the target.

use crate::cli::{CliError, CliResult};
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically (temporary file + fsync + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> CliResult {
    let name = path.display();
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let file_name = path
        .file_name()
        .ok_or_else(|| CliError(format!("{name}: not a file path")))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        file_name.to_string_lossy(),
        std::process::id()
    ));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        Ok(())
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        CliError(format!("{name}: cannot write: {e}"))
    })
}

/// Checks before any work that `path`'s folder exists and is writable, so a long run
/// does not fail at the end.
pub fn check_writable(path: &Path) -> CliResult {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    check_dir_writable(&dir).map_err(|e| CliError(format!("{}: {e}", path.display())))
}

/// Checks that `dir` exists and a file can be created in it.
pub fn check_dir_writable(dir: &Path) -> Result<(), String> {
    if !dir.is_dir() {
        return Err(format!("folder {} does not exist", dir.display()));
    }
    let probe = dir.join(format!(".qipp-write-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(format!("folder {} is not writable: {e}", dir.display())),
    }
}
