//! The commands as functions of values, for programs that embed qipp (the Python
//! package): settings are the commands' own flags (`["--robots", "4"]`), parsed by their
//! own clap definitions, and data and results are values rather than files. Each calls
//! the command's own code, so `run` gives the RUN.json of `qipp run`, `map` the values
//! of `qipp map`, `quantiles` the rows of `qipp quantiles`, and `study` writes the
//! folder of `qipp study`; their errors are the commands' one-line messages.

use super::map::{map_values, GpMap, MapSettings};
use super::quantiles::quantile_table;
use super::run::{run_value, RunArgs};
use super::study::{study_with, StudyArgs};
use super::{one_line, CliError, CliResult};
use crate::dataset::{self, Field};
use crate::study::Control;
use clap::{Args, FromArgMatches};
use std::path::PathBuf;

pub use super::run::Grid;

/// `command`'s flags parsed as that command parses them (`command` names it in errors).
fn parse<T: Args + FromArgMatches>(command: &'static str, flags: &[String]) -> CliResult<T> {
    let m = T::augment_args(clap::Command::new(command))
        .no_binary_name(true)
        .try_get_matches_from(flags)
        .map_err(|e| CliError(one_line(&e)))?;
    T::from_arg_matches(&m).map_err(|e| CliError(one_line(&e)))
}

/// RUN.json of `qipp run FLAGS` (`--out` too, if given, is written), over `grid` instead
/// of `--dataset` when given.
pub fn run(flags: &[String], grid: Option<Grid>) -> CliResult<serde_json::Value> {
    let a: RunArgs = parse("qipp run", flags)?;
    Ok(run_value(&a, grid)?.1)
}

/// The field a mission of `qipp run FLAGS` flies over (only the dataset and lake flags
/// count): `--dataset`, or `grid` when given, fitted onto the lake's raster and
/// normalised.
pub fn load(flags: &[String], grid: Option<Grid>) -> CliResult<Field> {
    let a: RunArgs = parse("qipp run", flags)?;
    a.field(grid, a.pixels()?)
}

/// The GP map of `qipp map FLAGS` (without `--obs` and `--out`) of observations `obs`
/// (`x, y, value`, metres; value NaN = no-data); `what` names them in errors
/// (`obs[3]: ...`).
pub fn map(flags: &[String], obs: &[(f64, f64, f64)], what: &str) -> CliResult<GpMap> {
    let a: MapSettings = parse("qipp map", flags)?;
    for (k, &(x, y, v)) in obs.iter().enumerate() {
        if !x.is_finite() || !y.is_finite() {
            return Err(CliError(format!("{what}[{k}]: x and y must be finite")));
        }
        if v.is_infinite() {
            return Err(CliError(format!(
                "{what}[{k}]: value is infinite (use nan for no-data)"
            )));
        }
    }
    map_values(&a, obs, &|k| format!("{what}[{k}]"), || Ok(()))
}

/// `qipp quantiles`' rows `(q, value, standard error)` of `values` (NaN = no-data,
/// skipped) at the probabilities of `--q` text `q`; `what` names the values in errors.
pub fn quantiles(values: &[f64], q: &str, what: &str) -> CliResult<Vec<(f64, f64, f64)>> {
    if let Some(k) = values.iter().position(|v| v.is_infinite()) {
        return Err(CliError(format!("{what}[{k}]: value is infinite")));
    }
    if values.is_empty() {
        return Err(CliError(format!("{what}: no values")));
    }
    let data: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    if data.is_empty() {
        return Err(CliError(format!("{what}: every value is nan (no data)")));
    }
    quantile_table(data, q, what)
}

/// Runs `qipp study FLAGS`, its spec from `--spec` or, when given, `spec` (its name in
/// errors and its TOML text), watched and stoppable by `control`; returns its folder.
pub fn study(
    flags: &[String],
    spec: Option<(String, String)>,
    control: &Control,
) -> CliResult<PathBuf> {
    let a: StudyArgs = parse("qipp study", flags)?;
    if a.list_settings {
        return Err(CliError(
            "--list-settings prints a table: run `qipp study --list-settings`".into(),
        ));
    }
    study_with(&a, spec, control)?;
    Ok(a.out)
}

/// The built-in datasets: name and description (as `qipp datasets` lists them).
pub fn datasets() -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = dataset::builtin_names()
        .iter()
        .map(|(n, d)| (n.to_string(), d.to_string()))
        .collect();
    out.push((
        "synthetic:SEED".into(),
        "a seeded synthetic lake for any u64 SEED".into(),
    ));
    out
}
