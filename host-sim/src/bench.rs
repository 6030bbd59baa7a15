//! Bench (in progress).
use crate::cli::CliResult;

/// `qipp bench` flags.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {}

/// Runs the bench.
pub fn bench_cmd(_a: &BenchArgs) -> CliResult {
    Err(crate::cli::CliError("bench: not built yet".into()))
}
