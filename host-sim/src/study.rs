//! The study (in progress).
use crate::cli::CliResult;

/// `qipp study` flags.
#[derive(clap::Args, Debug)]
pub struct StudyArgs {}

/// `qipp merge` flags.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {}

/// Runs the study.
pub fn study_cmd(_a: &StudyArgs) -> CliResult {
    Err(crate::cli::CliError("study: not built yet".into()))
}

/// Merges shards.
pub fn merge_cmd(_a: &MergeArgs) -> CliResult {
    Err(crate::cli::CliError("merge: not built yet".into()))
}
