//! The report of any spec but the paper's (whose findings report is in
//! [`crate::analysis`]): per comparison, box plots of RMSE by the compared axis, pooled
//! and with each `by` axis as hues, with significance brackets, and the comparison
//! table; per axis of an experiment that compares nothing, a box plot; the median RMSE
//! of every setting.

use crate::analysis::{rows_of, Comparison, FiguresError};
use crate::figures::{box_plot, BoxPlotSpec};
use crate::stats::box_stats;
use crate::study::{CompareSpec, Row, StudyPlan};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Most brackets drawn on a by-axis figure (the significant ones first found).
const MAX_BRACKETS: usize = 12;

/// A file stem for a comparison's name (`spread/none` -> `spread-none`).
fn stem_of(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// The values of `c`'s axis that its rows have, in the spec's order.
fn categories(c: &CompareSpec, rows: &[&Row]) -> Vec<String> {
    c.values
        .iter()
        .map(|v| v.0.clone())
        .filter(|v| rows.iter().any(|r| r.key.get(&c.axis) == Some(v.as_str())))
        .collect()
}

/// Draws a comparison's figures; returns (stem, caption) of each.
fn comparison_figures(
    dir: &Path,
    c: &CompareSpec,
    rows: &[&Row],
    cs: &[Comparison],
) -> Result<Vec<(String, String)>, FiguresError> {
    let mut figs = Vec::new();
    let stem = stem_of(&c.name);
    let cats = categories(c, rows);
    let mine = |scope_axis: Option<&str>| -> Vec<&Comparison> {
        cs.iter()
            .filter(|x| {
                x.experiment == c.name
                    && x.cell.is_none()
                    && x.scope.as_ref().map(|(n, _)| n.as_str()) == scope_axis
            })
            .collect()
    };
    let mut spec = BoxPlotSpec::new(format!("RMSE vs {} ({}, pooled)", c.axis, c.name), &c.axis);
    spec.categories = cats.clone();
    spec.data = rows
        .iter()
        .map(|r| {
            (
                r.key.get(&c.axis).unwrap_or_default().to_string(),
                None,
                r.outcome.rmse,
            )
        })
        .collect();
    spec.brackets = mine(None)
        .into_iter()
        .map(|x| (x.a.clone(), x.b.clone(), None, x.stars.to_string()))
        .collect();
    box_plot(&dir.join(format!("{stem}-all")), &spec).map_err(FiguresError::Figure)?;
    figs.push((format!("figures/{stem}-all"), format!("{}: pooled", c.name)));
    for (b, values) in &c.by {
        let hue = |v: &str| format!("{b}={v}");
        let mut spec = BoxPlotSpec::new(format!("RMSE vs {} by {b} ({})", c.axis, c.name), &c.axis);
        spec.categories = cats.clone();
        spec.hues = values.iter().map(|v| hue(&v.0)).collect();
        spec.hue_label = b.clone();
        spec.data = rows
            .iter()
            .filter_map(|r| {
                let v = r.key.get(b)?;
                values.iter().any(|x| x.0 == v).then(|| {
                    (
                        r.key.get(&c.axis).unwrap_or_default().to_string(),
                        Some(hue(v)),
                        r.outcome.rmse,
                    )
                })
            })
            .collect();
        spec.brackets = mine(Some(b))
            .into_iter()
            .filter(|x| x.p_value <= 0.05)
            .map(|x| {
                (
                    x.a.clone(),
                    x.b.clone(),
                    Some(hue(x.scope_label())),
                    x.stars.to_string(),
                )
            })
            .take(MAX_BRACKETS)
            .collect();
        let by_stem = format!("{stem}-by-{}", stem_of(b));
        box_plot(&dir.join(&by_stem), &spec).map_err(FiguresError::Figure)?;
        figs.push((
            format!("figures/{by_stem}"),
            format!("{}: by {b} (significant brackets only)", c.name),
        ));
    }
    Ok(figs)
}

fn fmt_stat(x: f64, digits: usize) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.digits$}")
    }
}

/// A box summary's median, 4 decimals (`-` when none).
fn median_text(b: &Option<crate::stats::BoxStats>) -> String {
    b.as_ref()
        .map_or("-".into(), |b| format!("{:.4}", b.median))
}

/// A p-value, 2 significant digits (`-` when no test).
fn p_text(p: f64) -> String {
    if p.is_nan() {
        "-".to_string()
    } else {
        format!("{p:.2e}")
    }
}

/// The scope of a comparison row: `pooled` or `axis = value`.
fn scope_text(x: &Comparison) -> String {
    x.scope
        .as_ref()
        .map_or("pooled".to_string(), |(n, v)| format!("{n} = {v}"))
}

/// The comparison table of one comparison.
fn comparison_table(c: &CompareSpec, cs: &[Comparison]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| scope | a | b | pairs | n | T | p | | median a | median b |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for x in cs
        .iter()
        .filter(|x| x.experiment == c.name && x.cell.is_none())
    {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            scope_text(x),
            x.a,
            x.b,
            x.pairs,
            x.n,
            fmt_stat(x.statistic, 1),
            p_text(x.p_value),
            x.stars,
            median_text(&x.box_a),
            median_text(&x.box_b)
        );
    }
    s
}

/// The per-cell table of a comparison made per dataset x quantile set: one row per
/// cell, `by` value (and pooled) and pair, with both medians and the p-value.
fn cells_table(c: &CompareSpec, cs: &[Comparison]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| dataset | quantiles | scope | a | b | pairs | median a | median b | p | |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for x in cs.iter().filter(|x| x.experiment == c.name) {
        let Some((d, q)) = &x.cell else { continue };
        let _ = writeln!(
            s,
            "| {d} | {q} | {} | {} | {} | {} | {} | {} | {} | {} |",
            scope_text(x),
            x.a,
            x.b,
            x.pairs,
            median_text(&x.box_a),
            median_text(&x.box_b),
            p_text(x.p_value),
            x.stars
        );
    }
    s
}

/// The median, Q3 and max RMSE of every experiment's settings.
fn medians_table(plan: &StudyPlan, rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "## Median RMSE by setting\n");
    let _ = writeln!(
        s,
        "RMSE of the pooled measured values' quantiles (the paper's estimate, the score), and of the second estimate: each drone's quantiles of its GP mean over the objective raster, averaged over the team (`gp_rmse` in runs.csv).\n"
    );
    let _ = writeln!(
        s,
        "| experiment | {} | runs | median | Q3 | max | GP-mean estimate: median |\n| --- |{} --- | --- | --- | --- | --- |",
        plan.columns.join(" | "),
        " --- |".repeat(plan.columns.len())
    );
    type Scores = (Vec<f64>, Vec<f64>);
    let mut table: BTreeMap<(&str, Vec<&crate::study::SettingValue>), Scores> = BTreeMap::new();
    for r in rows {
        let values = r.key.settings.iter().map(|(_, v)| v).collect();
        let e = table.entry((r.experiment.as_str(), values)).or_default();
        e.0.push(r.outcome.rmse);
        e.1.push(r.outcome.gp_rmse);
    }
    for ((e, values), (v, gp)) in &table {
        if let Some(b) = box_stats(v) {
            let values: Vec<String> = values.iter().map(|v| v.0.clone()).collect();
            let gp = crate::stats::median(gp).map_or("-".into(), |m| format!("{m:.4}"));
            let _ = writeln!(
                s,
                "| {e} | {} | {} | {:.4} | {:.4} | {:.4} | {gp} |",
                values.join(" | "),
                b.n,
                b.median,
                b.q3,
                b.max
            );
        }
    }
    s
}

/// Box plots of RMSE by each axis of the experiments that compare nothing, and their
/// report section.
fn uncompared_figures(dir: &Path, plan: &StudyPlan, rows: &[Row]) -> Result<String, FiguresError> {
    let mut s = String::new();
    for (e, axes) in &plan.axes {
        let rs: Vec<&Row> = rows.iter().filter(|r| r.experiment == *e).collect();
        if rs.is_empty() || plan.compares.iter().any(|c| c.experiment == *e) {
            continue;
        }
        let _ = writeln!(s, "## Experiment {e} (no comparisons)\n");
        for (axis, values) in axes {
            let stem = format!("{}-{}", stem_of(e), stem_of(axis));
            let mut spec = BoxPlotSpec::new(format!("RMSE vs {axis} ({e})"), axis);
            spec.categories = values.iter().map(|v| v.0.clone()).collect();
            spec.data = rs
                .iter()
                .map(|r| {
                    (
                        r.key.get(axis).unwrap_or_default().to_string(),
                        None,
                        r.outcome.rmse,
                    )
                })
                .collect();
            box_plot(&dir.join(&stem), &spec).map_err(FiguresError::Figure)?;
            let caption = format!("{e}: by {axis}");
            let _ = writeln!(
                s,
                "### {caption}\n\n![{caption}](figures/{stem}.png)\n\n([SVG](figures/{stem}.svg))\n"
            );
        }
    }
    Ok(s)
}

/// Writes the figures and returns report.md's text.
pub fn write(
    out: &Path,
    rows: &[Row],
    cs: &[Comparison],
    plan: &StudyPlan,
) -> Result<String, FiguresError> {
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).map_err(|e| FiguresError::Folder(dir.clone(), e))?;
    let name = plan.manifest["name"].as_str().unwrap_or("study");
    let mut s = String::new();
    let _ = writeln!(s, "# qipp study report: {name}\n");
    let _ = writeln!(s, "| setting | value |\n| --- | --- |");
    let _ = writeln!(
        s,
        "| spec | {} |",
        plan.manifest["spec_file"].as_str().unwrap_or("-")
    );
    let _ = writeln!(s, "| datasets | {} |", plan.datasets.join(", "));
    let qsets: Vec<&str> = plan.manifest["quantiles"]
        .as_array()
        .map(|a| a.iter().filter_map(|q| q.as_str()).collect())
        .unwrap_or_default();
    let _ = writeln!(s, "| quantile sets | {} |", qsets.join("; "));
    let _ = writeln!(s, "| seeds per setting | {} |", plan.manifest["seeds"]);
    let _ = writeln!(s, "| runs (rows) | {} |", rows.len());
    let _ = writeln!(s, "| settings that vary | {} |", plan.columns.join(", "));
    let _ = writeln!(s, "| tests | one-sided Wilcoxon signed-rank, H1: error under b < error under a, pairs share every other setting |\n");
    for c in &plan.compares {
        if !rows.iter().any(|r| r.experiment == c.experiment) {
            continue;
        }
        let rs = rows_of(rows, c);
        let _ = writeln!(
            s,
            "## {}: {} (experiment {})\n",
            c.name, c.axis, c.experiment
        );
        if rs.is_empty() {
            let _ = writeln!(s, "No rows.\n");
            continue;
        }
        for (stem, caption) in comparison_figures(&dir, c, &rs, cs)? {
            let _ = writeln!(
                s,
                "### {caption}\n\n![{caption}]({stem}.png)\n\n([SVG]({stem}.svg))\n"
            );
        }
        s.push_str(&comparison_table(c, cs));
        s.push('\n');
        if c.cells {
            let _ = writeln!(s, "### {}: per dataset and quantile set\n", c.name);
            s.push_str(&cells_table(c, cs));
            s.push('\n');
        }
    }
    s.push_str(&uncompared_figures(&dir, plan, rows)?);
    let _ = writeln!(
        s,
        "Stars: *** p <= 1e-3, ** p <= 1e-2, * p <= 5e-2, ns otherwise.\n"
    );
    s.push_str(&medians_table(plan, rows));
    let _ = writeln!(
        s,
        "\nAll comparisons are in `stats.csv`; every run is in `runs.csv`."
    );
    Ok(s)
}
