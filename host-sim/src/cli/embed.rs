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
use crate::study::{parse_runs, runs_header, CompareSpec, Control, SettingValue};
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
    let checked = || {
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
        Ok(obs.to_vec())
    };
    map_values(&a, checked, &|k| format!("{what}[{k}]"), || Ok(()))
}

/// `qipp quantiles`' rows `(q, value, standard error)` of `values` (NaN = no-data,
/// skipped) at the probabilities of `--q` text `q`; `what` names the values in errors.
pub fn quantiles(values: &[f64], q: &str, what: &str) -> CliResult<Vec<(f64, f64, f64)>> {
    let checked = || {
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
        Ok(data)
    };
    quantile_table(checked, q, what)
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

/// A comparison of rows already run, as a spec's `[[compare]]` gives it.
#[derive(Debug, Clone, Default)]
pub struct CompareRequest {
    /// The experiment whose rows it reads.
    pub experiment: String,
    /// Its name in the result (default: the experiment's).
    pub name: Option<String>,
    /// The compared setting.
    pub axis: String,
    /// `(a, b)` pairs of its values: H1, the error under `b` is lower than under `a`.
    pub pairs: Vec<(String, String)>,
    /// Settings also tested per value.
    pub by: Vec<String>,
    /// Only rows whose settings have one of these values.
    pub filter: Vec<(String, Vec<String>)>,
    /// Also tested in each dataset x quantile-set cell.
    pub cells: bool,
}

/// The stats.csv text of comparison `c` over the rows of `runs` (a runs.csv text): the
/// study's own one-sided Wilcoxon signed-rank tests of `rmse`, pooled, then per value of
/// each `by` setting (and per cell).
pub fn stats(runs: &str, c: &CompareRequest) -> CliResult<String> {
    const WANT: &str = "want runs.csv's: experiment, dataset, quantiles, the settings, seed, \
                        rmse, measurements, gp_rmse, plan_ms_median, then every estimator's \
                        columns";
    let header = runs.lines().next().unwrap_or_default();
    let names: Vec<String> = header.split(',').map(str::to_string).collect();
    // The settings stand between the quantile set and the seed.
    let seed = names.iter().position(|c| c == "seed").unwrap_or(0);
    let columns: Vec<String> = names.get(3..seed).unwrap_or_default().to_vec();
    if seed < 3 || runs_header(&columns) != header {
        return Err(CliError(format!("runs: columns {header}: {WANT}")));
    }
    let rows = parse_runs(runs, &columns)
        .map_err(|k| CliError(format!("runs: line {k} is not a row of runs.csv")))?;
    for s in std::iter::once(&c.axis)
        .chain(&c.by)
        .chain(c.filter.iter().map(|(s, _)| s))
    {
        if !columns.contains(s) {
            return Err(CliError(format!(
                "no setting {s} in the runs (settings: {})",
                columns.join(", ")
            )));
        }
    }
    if c.pairs.is_empty() {
        return Err(CliError("pairs: no pair to compare".into()));
    }
    let ours: Vec<&crate::study::Row> = rows
        .iter()
        .filter(|r| r.experiment == c.experiment)
        .collect();
    if ours.is_empty() {
        return Err(CliError(format!("no rows of experiment {}", c.experiment)));
    }
    let values_of = |s: &str| {
        let mut v: Vec<SettingValue> = ours
            .iter()
            .filter_map(|r| r.key.get(s).map(|x| SettingValue(x.to_string())))
            .collect();
        v.sort();
        v.dedup();
        v
    };
    let spec = CompareSpec {
        name: c.name.clone().unwrap_or_else(|| c.experiment.clone()),
        experiment: c.experiment.clone(),
        axis: c.axis.clone(),
        values: values_of(&c.axis),
        pairs: c
            .pairs
            .iter()
            .map(|(a, b)| (SettingValue(a.clone()), SettingValue(b.clone())))
            .collect(),
        by: c.by.iter().map(|b| (b.clone(), values_of(b))).collect(),
        cells: c.cells,
        filter: c
            .filter
            .iter()
            .map(|(s, v)| (s.clone(), v.iter().cloned().map(SettingValue).collect()))
            .collect(),
        ignore: vec![c.axis.clone()],
    };
    let specs = [spec];
    let comparisons = crate::analysis::compare(&rows, &specs);
    Ok(crate::analysis::stats_csv(
        &comparisons,
        &crate::analysis::scope_columns(&specs),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::Ordering;
    use std::sync::Arc;

    fn flags(f: &[&str]) -> Vec<String> {
        f.iter().map(|s| s.to_string()).collect()
    }

    /// A grid in memory loads as the same grid in a .npy file does (NaN no-data kept).
    #[test]
    fn a_grid_loads_as_its_npy_file() {
        let dir = tempfile::tempdir().unwrap();
        let (rows, cols) = (3usize, 4usize);
        let values: Vec<f64> = (0..12)
            .map(|k| if k == 5 { f64::NAN } else { k as f64 })
            .collect();
        let mut npy = b"\x93NUMPY\x01\x00".to_vec();
        let mut header =
            format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        npy.extend((header.len() as u16).to_le_bytes());
        npy.extend(header.as_bytes());
        npy.extend(values.iter().flat_map(|v| v.to_le_bytes()));
        let path = dir.path().join("g.npy");
        std::fs::write(&path, npy).unwrap();
        let f = ["--raster=50x25", "--grid=25x25"];
        let from_file = load(
            &flags(&[&f[..], &[&format!("--dataset={}", path.display())]].concat()),
            None,
        )
        .unwrap();
        let grid = Grid {
            values,
            rows,
            cols,
            stored_f32: false,
            name: "g.npy".into(),
        };
        let from_grid = load(&flags(&f), Some(grid)).unwrap();
        assert_eq!((from_grid.nx, from_grid.ny), (50, 25));
        let mut same = from_file.values.iter().zip(&from_grid.values);
        assert!(same.clone().any(|(a, _)| a.is_nan()));
        assert!(same.all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    /// A stopped study keeps its journal, writes no runs.csv and names what it kept; run
    /// again unstopped, it finishes.
    #[test]
    fn a_stopped_study_resumes() {
        let dir = tempfile::tempdir().unwrap();
        let spec = "name = \"s\"\nseeds = 1\ndatasets = [\"synthetic-A\"]\n[fixed]\nbudget = 2\n\
                    queries = 5\n[axes]\nrobots = [1, 2]\n";
        let out = dir.path().join("out");
        let f = flags(&["--jobs=1", &format!("--out={}", out.display())]);
        let stopped = Control::default();
        stopped.stop.store(true, Ordering::SeqCst);
        let given = Some(("spec".to_string(), spec.to_string()));
        let e = study(&f, given.clone(), &stopped).unwrap_err().0;
        assert!(e.starts_with("stopped: 0 missions kept in"), "{e}");
        assert!(out.join("journal.csv").exists() && !out.join("runs.csv").exists());
        let counts = Arc::new((Default::default(), Default::default()));
        let watched = Control {
            progress: Some(counts.clone()),
            ..Control::default()
        };
        assert_eq!(study(&f, given, &watched).unwrap(), out);
        assert_eq!(counts.1.load(Ordering::SeqCst), 2);
        assert!(out.join("runs.csv").exists());
    }
}
