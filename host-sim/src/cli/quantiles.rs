//! `qipp quantiles`: quantiles and Maritz-Jarrett standard errors of a file's numbers.

use super::{err, say, CliError, CliResult};
use crate::quantile_set::parse_quantiles;
use crate::read_capped::read_capped_text;
use clap::Args;
use qipp_core::quantile::{mj_se_sorted, quantile_sorted};
use std::path::{Path, PathBuf};

/// Most bytes a `--values` file may hold (some 6 million numbers).
const MAX_VALUES_BYTES: u64 = 64 << 20;

#[derive(Args, Debug)]
pub(super) struct QuantilesArgs {
    /// One number a line; nan = no-data (skipped).
    #[arg(long)]
    values: PathBuf,
    /// Probabilities, comma-separated, each in (0, 1).
    #[arg(long, default_value = "0.25,0.5,0.75")]
    q: String,
}

/// Reads one number a line (`nan` = no-data); errors name the file and line.
fn read_values(path: &Path) -> CliResult<Vec<f64>> {
    let name = path.display();
    let text = read_capped_text(path, MAX_VALUES_BYTES, "a values file")
        .map_err(|e| CliError(e.to_string()))?;
    let mut out = Vec::new();
    let mut lines = 0;
    for (k, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        lines += 1;
        let v: f64 = t
            .parse()
            .map_err(|_| CliError(format!("{name}:{}: '{t}' is not a number", k + 1)))?;
        if v.is_infinite() {
            return err(format!("{name}:{}: value is infinite", k + 1));
        }
        if !v.is_nan() {
            out.push(v);
        }
    }
    if lines == 0 {
        return err(format!("{name}: empty file (want one number a line)"));
    }
    if out.is_empty() {
        return err(format!("{name}: every value is nan (no data)"));
    }
    Ok(out)
}

pub(super) fn quantiles_cmd(a: &QuantilesArgs) -> CliResult {
    let name = a.values.display().to_string();
    let rows = quantile_table(|| read_values(&a.values), &a.q, &name)?;
    let mut text = String::from("q,value,se\n");
    for (p, val, se) in rows {
        text.push_str(&format!("{p},{val},{se}\n"));
    }
    say(&text)
}

/// `(q, value, standard error)` for each probability of `--q` text `q` over the values
/// `values` gives once `q` is checked (no NaN): the linear quantile and its
/// Maritz-Jarrett standard error. `name` names the values in errors.
pub(crate) fn quantile_table(
    values: impl FnOnce() -> CliResult<Vec<f64>>,
    q: &str,
    name: &str,
) -> CliResult<Vec<(f64, f64, f64)>> {
    let q = parse_quantiles(q)?;
    let mut values = values()?;
    values.sort_by(f64::total_cmp);
    q.as_slice()
        .iter()
        .map(|&p| {
            let fail = |e| CliError(format!("{name}: {}", crate::core_words::quantile(e)));
            let val = quantile_sorted(&values, p).map_err(fail)?;
            let se = mj_se_sorted(&values, p).map_err(fail)?;
            Ok((p, val, se))
        })
        .collect()
}
