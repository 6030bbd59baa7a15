//! Reading a study's journal (`journal.csv`, or a `runs.csv`) as bytes, so that one bad
//! byte loses one line and never the journal: every whole line that reads as a mission
//! of the study is kept; a line that does not (not UTF-8, torn by a power cut, another
//! study's columns) is set aside with its line number, and its mission runs again.

use crate::study::{journal_line, parse_mission, Key, Outcome};
use std::collections::HashMap;

/// What a journal holds.
#[derive(Debug, Default)]
pub struct Journal {
    /// Finished missions by key (the first line of a key wins).
    pub done: HashMap<Key, Outcome>,
    /// The kept lines as they were, each ending in `\n`, in file order: the journal
    /// without its unreadable lines.
    pub kept: Vec<u8>,
    /// The unreadable lines: (1-based line number, bytes without the line end). A last
    /// line without a line end (torn by a kill) is one of them.
    pub bad: Vec<(usize, Vec<u8>)>,
    /// Readable mission lines, repeats included (a runs.csv's rows).
    pub rows: usize,
}

impl Journal {
    /// The line numbers of [`Journal::bad`], for messages (at most `max` listed).
    pub fn bad_lines(&self, max: usize) -> String {
        let mut s: Vec<String> = self
            .bad
            .iter()
            .take(max)
            .map(|(n, _)| n.to_string())
            .collect();
        if self.bad.len() > max {
            s.push(format!("and {} more", self.bad.len() - max));
        }
        s.join(", ")
    }

    /// Adds a mission not yet held (as a journal line); `false` if it was held.
    pub fn add(&mut self, key: &Key, outcome: &Outcome) -> bool {
        if self.done.contains_key(key) {
            return false;
        }
        self.kept
            .extend_from_slice(journal_line(key, outcome).as_bytes());
        self.kept.push(b'\n');
        self.done.insert(key.clone(), *outcome);
        true
    }
}

/// Reads `bytes` (a journal or runs.csv) of a study with these columns. Never fails:
/// blank lines and runs.csv's header are skipped, anything else that is not a mission
/// goes to [`Journal::bad`].
pub fn parse(bytes: &[u8], columns: &[String]) -> Journal {
    let mut j = Journal::default();
    let mut rest = bytes;
    let mut number = 0;
    while !rest.is_empty() {
        number += 1;
        let (line, whole) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => {
                let line = &rest[..i];
                rest = &rest[i + 1..];
                (line, true)
            }
            None => {
                let line = rest;
                rest = &[];
                (line, false)
            }
        };
        let text = std::str::from_utf8(line).ok();
        let text = text.map(|t| t.strip_suffix('\r').unwrap_or(t));
        if whole && text.is_some_and(|t| t.trim().is_empty() || t.starts_with("experiment,")) {
            continue;
        }
        let mission = text
            .filter(|_| whole)
            .and_then(|t| parse_mission(t, columns));
        match mission {
            Some((key, outcome)) => {
                j.rows += 1;
                if let std::collections::hash_map::Entry::Vacant(e) = j.done.entry(key) {
                    e.insert(outcome);
                    j.kept.extend_from_slice(line);
                    j.kept.push(b'\n');
                }
            }
            None => j.bad.push((number, line.to_vec())),
        }
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;

    const COLUMNS: &[&str] = &["robots", "budget"];

    fn columns() -> Vec<String> {
        COLUMNS.iter().map(|c| c.to_string()).collect()
    }

    /// A whole row of seed `seed`: the mission's columns, then every estimator column.
    fn row(seed: u32) -> String {
        let estimates = ",1.0e-1".repeat(crate::estimates::Columns::LEN);
        format!("mission,synthetic-A,quartiles,4,15,{seed},1.0e-1,3000,5.0e-2,0.661{estimates}\n")
    }

    #[test]
    fn whole_rows_are_kept_and_bad_lines_set_aside() {
        let (good, good2) = (row(0), row(1));
        let mut bytes = good.as_bytes().to_vec();
        bytes.extend_from_slice(b"\xff\xfe not utf-8\n");
        bytes.extend_from_slice(good2.as_bytes());
        bytes.extend_from_slice(b"mission,synthetic-A,quar");
        let j = parse(&bytes, &columns());
        assert_eq!(j.done.len(), 2);
        assert_eq!(j.kept, format!("{good}{good2}").as_bytes());
        let lines: Vec<usize> = j.bad.iter().map(|(n, _)| *n).collect();
        assert_eq!(lines, [2, 4]);
        assert_eq!(j.bad[1].1, b"mission,synthetic-A,quar");
    }

    /// A whole row without its line end is torn (its last number may be cut short).
    #[test]
    fn a_last_line_without_its_end_is_torn() {
        let j = parse(row(0).trim_end().as_bytes(), &columns());
        assert!(j.done.is_empty());
        assert_eq!(j.bad.len(), 1);
    }

    #[test]
    fn runs_csv_header_and_blank_lines_are_skipped_and_repeats_kept_once() {
        let good = row(0);
        let text = format!("experiment,dataset\n\n{good}{good}");
        let j = parse(text.as_bytes(), &columns());
        assert_eq!((j.done.len(), j.bad.len(), j.rows), (1, 0, 2));
        assert_eq!(j.kept, good.as_bytes());
    }

    #[test]
    fn rows_of_other_columns_are_bad() {
        let j = parse(row(0).as_bytes(), &["robots".to_string()]);
        assert_eq!((j.done.len(), j.bad.len()), (0, 1));
    }
}
