//! The flight journal: every frame the drone holds, its own and its teammates', appended
//! and synced to disk as it is taken or accepted, so a flight cut short (power lost,
//! `SIGKILL`) loses nothing it measured before RUN.json could be written. One line a
//! frame: `own HEX` or `team HEX`, the frame's bytes as on the radio (signed when the
//! team has a key; `qipp_core::wire::ObservationFrame::decode` reads them).

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// An open journal.
pub struct Journal {
    path: PathBuf,
    file: File,
}

/// Which drone a journalled frame is from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Whose {
    /// This drone's image.
    Own,
    /// A teammate's, accepted by the receive path.
    Team,
}

impl Journal {
    /// Creates a new journal at `path`. One already there is never emptied: it is kept
    /// as `PATH.1` (or the first of `.2`, `.3`, ... not taken), returned so the
    /// operator is told (a flight restarted with the same `--out` after a crash keeps
    /// the crashed flight's frames).
    pub fn create(path: &Path) -> std::io::Result<(Self, Option<PathBuf>)> {
        let kept = match std::fs::symlink_metadata(path) {
            Ok(_) => {
                let to = (1..)
                    .map(|k| PathBuf::from(format!("{}.{k}", path.display())))
                    .find(|p| std::fs::symlink_metadata(p).is_err())
                    .ok_or_else(|| std::io::Error::other("no free name to keep it"))?;
                std::fs::rename(path, &to)?;
                Some(to)
            }
            Err(_) => None,
        };
        let file = OpenOptions::new().write(true).create_new(true).open(path)?;
        Ok((
            Self {
                path: path.to_path_buf(),
                file,
            },
            kept,
        ))
    }

    /// Where a new journal at `path` would keep the one already there (`None`: there
    /// is none), for `qipp fly --check`.
    pub fn would_keep(path: &Path) -> Option<PathBuf> {
        std::fs::symlink_metadata(path).ok()?;
        (1..)
            .map(|k| PathBuf::from(format!("{}.{k}", path.display())))
            .find(|p| std::fs::symlink_metadata(p).is_err())
    }

    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one frame and syncs it to disk.
    pub fn append(&mut self, whose: Whose, frame: &[u8]) -> std::io::Result<()> {
        let tag = match whose {
            Whose::Own => "own",
            Whose::Team => "team",
        };
        let hex: String = frame.iter().map(|b| format!("{b:02x}")).collect();
        writeln!(self.file, "{tag} {hex}")?;
        self.file.sync_data()
    }
}

/// Reads a journal back: `(whose, frame bytes)` per line; the error names the line.
pub fn read(path: &Path) -> Result<Vec<(Whose, Vec<u8>)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .enumerate()
        .map(|(k, line)| {
            let bad = || {
                format!(
                    "{}: line {}: want 'own HEX' or 'team HEX'",
                    path.display(),
                    k + 1
                )
            };
            let (tag, hex) = line.split_once(' ').ok_or_else(bad)?;
            let whose = match tag {
                "own" => Whose::Own,
                "team" => Whose::Team,
                _ => return Err(bad()),
            };
            if hex.len() % 2 != 0 {
                return Err(bad());
            }
            let bytes = (0..hex.len() / 2)
                .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| bad()))
                .collect::<Result<Vec<u8>, String>>()?;
            Ok((whose, bytes))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_go_in_and_come_back() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("j");
        let (mut j, kept) = Journal::create(&p).unwrap();
        assert_eq!(kept, None);
        j.append(Whose::Own, &[1, 2, 255]).unwrap();
        j.append(Whose::Team, &[0]).unwrap();
        assert_eq!(
            read(&p).unwrap(),
            vec![(Whose::Own, vec![1, 2, 255]), (Whose::Team, vec![0])]
        );
        std::fs::write(&p, "own 0g\n").unwrap();
        assert!(read(&p).unwrap_err().contains("line 1"));
    }

    #[test]
    fn an_existing_journal_is_kept_never_emptied() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("RUN.json.frames");
        std::fs::write(&p, "own 01\n").unwrap();
        std::fs::write(dir.path().join("RUN.json.frames.1"), "own 02\n").unwrap();
        let want = dir.path().join("RUN.json.frames.2");
        assert_eq!(Journal::would_keep(&p), Some(want.clone()));
        let (mut j, kept) = Journal::create(&p).unwrap();
        assert_eq!(kept, Some(want.clone()));
        j.append(Whose::Team, &[3]).unwrap();
        assert_eq!(read(&want).unwrap(), vec![(Whose::Own, vec![1])]);
        assert_eq!(
            read(&dir.path().join("RUN.json.frames.1")).unwrap(),
            vec![(Whose::Own, vec![2])]
        );
        assert_eq!(read(&p).unwrap(), vec![(Whose::Team, vec![3])]);
    }
}
