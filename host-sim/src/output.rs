//! Writing output files so that none is ever left half-written: write a temporary file
//! beside the target, flush it to disk, then rename it over the target.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an output could not be written.
#[derive(Debug)]
pub enum OutputError {
    /// The path names no file.
    NotAFilePath(PathBuf),
    /// Writing the file failed.
    Write(PathBuf, std::io::Error),
    /// Creating an output folder failed.
    CreateFolder(PathBuf, std::io::Error),
    /// The folder an output goes into is missing (`source` is `None`) or not writable.
    Folder {
        /// The file that would go there, if the check was for a file.
        file: Option<PathBuf>,
        /// The folder.
        dir: PathBuf,
        /// Why a file cannot be created in it; `None`: it does not exist.
        source: Option<std::io::Error>,
    },
}

impl std::fmt::Display for OutputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotAFilePath(p) => write!(f, "{}: not a file path", p.display()),
            Self::Write(p, e) => write!(f, "{}: cannot write: {e}", p.display()),
            Self::CreateFolder(p, e) => write!(f, "{}: cannot create: {e}", p.display()),
            Self::Folder { file, dir, source } => {
                if let Some(file) = file {
                    write!(f, "{}: ", file.display())?;
                }
                match source {
                    None => write!(f, "folder {} does not exist", dir.display()),
                    Some(e) => write!(f, "folder {} is not writable: {e}", dir.display()),
                }
            }
        }
    }
}

impl std::error::Error for OutputError {}

/// The folder `path` is written into (`.` for a bare file name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Writes `bytes` to `path` atomically (temporary file + fsync + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let dir = folder_of(path);
    let file_name = path
        .file_name()
        .ok_or_else(|| OutputError::NotAFilePath(path.to_path_buf()))?;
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
        OutputError::Write(path.to_path_buf(), e)
    })
}

/// Checks before any work that `path`'s folder exists and is writable, so a long run
/// does not fail at the end.
pub fn check_writable(path: &Path) -> Result<(), OutputError> {
    check_dir_writable(&folder_of(path)).map_err(|e| match e {
        OutputError::Folder { dir, source, .. } => OutputError::Folder {
            file: Some(path.to_path_buf()),
            dir,
            source,
        },
        other => other,
    })
}

/// Creates `dir` (and its parents) if missing and checks that a file can be created in
/// it.
pub fn create_dir_writable(dir: &Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| OutputError::CreateFolder(dir.to_path_buf(), e))?;
    check_dir_writable(dir)
}

/// Checks that `dir` exists and a file can be created in it.
pub fn check_dir_writable(dir: &Path) -> Result<(), OutputError> {
    let folder = |source| OutputError::Folder {
        file: None,
        dir: dir.to_path_buf(),
        source,
    };
    if !dir.is_dir() {
        return Err(folder(None));
    }
    let probe = dir.join(format!(".qipp-write-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(folder(Some(e))),
    }
}
