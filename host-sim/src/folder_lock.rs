//! One writer per study folder: an OS file lock on `DIR/study.lock`, holding the
//! writer's process id. The OS drops the lock when its holder exits, however it ends
//! (a killed study never blocks the next run); the file itself stays.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The lock file's name in a study folder.
pub const LOCK_FILE: &str = "study.lock";

/// Most bytes of a lock file read for its pid.
const PID_BYTES: u64 = 32;

/// Why a folder could not be locked.
#[derive(Debug)]
pub enum LockError {
    /// Another process holds it (its pid, if it wrote one yet).
    Busy {
        /// The folder.
        dir: PathBuf,
        /// The holder.
        pid: Option<u32>,
    },
    /// The lock file could not be opened, locked or written.
    Io(PathBuf, std::io::Error),
}

impl std::fmt::Display for LockError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Busy { dir, pid } => {
                let who = pid.map_or("another qipp".to_string(), |p| format!("qipp pid {p}"));
                write!(
                    f,
                    "{}: in use by {who}: wait for it to end, or use another folder",
                    dir.display()
                )
            }
            Self::Io(p, e) => write!(f, "{}: cannot lock: {e}", p.display()),
        }
    }
}

impl std::error::Error for LockError {}

/// A held lock: the folder is this process's until it is dropped.
#[derive(Debug)]
pub struct FolderLock {
    _file: File,
}

/// The pid written in a lock file, if it reads as one.
fn holder(file: &mut File) -> Option<u32> {
    let mut text = String::new();
    file.rewind().ok()?;
    file.take(PID_BYTES).read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
}

/// Locks `dir` (which exists) for this process, or says who holds it.
pub fn lock(dir: &Path) -> Result<FolderLock, LockError> {
    let path = dir.join(LOCK_FILE);
    let io = |e| LockError::Io(path.clone(), e);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(io)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            return Err(LockError::Busy {
                dir: dir.to_path_buf(),
                pid: holder(&mut file),
            })
        }
        Err(TryLockError::Error(e)) => return Err(io(e)),
    }
    file.set_len(0).map_err(io)?;
    file.rewind().map_err(io)?;
    writeln!(file, "{}", std::process::id()).map_err(io)?;
    Ok(FolderLock { _file: file })
}

/// Refuses `dir` if a process holds its lock (a study still writing it); never creates
/// a lock file (the folder may be read-only).
pub fn check_free(dir: &Path) -> Result<(), LockError> {
    let path = dir.join(LOCK_FILE);
    let Ok(mut file) = File::open(&path) else {
        return Ok(());
    };
    match file.try_lock_shared() {
        Ok(()) => Ok(()),
        Err(TryLockError::WouldBlock) => Err(LockError::Busy {
            dir: dir.to_path_buf(),
            pid: holder(&mut file),
        }),
        Err(TryLockError::Error(e)) => Err(LockError::Io(path, e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_naming_the_holder_and_freed_on_drop() {
        let dir = tempfile::tempdir().unwrap();
        let held = lock(dir.path()).unwrap();
        let e = lock(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains(&format!("in use by qipp pid {}", std::process::id())),
            "{e}"
        );
        assert!(check_free(dir.path()).is_err());
        drop(held);
        assert!(check_free(dir.path()).is_ok());
        lock(dir.path()).unwrap();
    }
}
