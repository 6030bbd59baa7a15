//! From the study's rows to its comparisons (one-sided Wilcoxon signed-rank tests on
//! paired runs), figures (box plots, example paths) and report (the paper's findings,
//! one by one, with our statistics).

use crate::dataset::Field;
use crate::figures::{box_plot, path_plot, BoxPlotSpec, FigureError, PathPlotSpec, RegionGrid};
use crate::mission::{ImagineMode, MissionError, ObjectiveMode};
use crate::stats::{
    box_stats, lower_error_test, stars, wilcoxon_signed_rank, Alternative, BoxStats,
};
use crate::study::{csv_line, CompareSpec, FlightSettings, Key, Row, SettingValue, StudyPlan};
use qipp_core::geometry::Workspace;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why the figures could not be made.
#[derive(Debug)]
pub enum FiguresError {
    /// The figures folder could not be created.
    Folder(PathBuf, std::io::Error),
    /// A figure could not be drawn or written.
    Figure(FigureError),
    /// An example mission failed.
    Mission(MissionError),
    /// An example mission's settings make no mission.
    Setting(String),
}

impl std::fmt::Display for FiguresError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Folder(dir, e) => write!(f, "{}: {e}", dir.display()),
            Self::Figure(e) => write!(f, "figure: {e:?}"),
            Self::Mission(e) => write!(f, "{e}"),
            Self::Setting(e) => write!(f, "example mission: {e}"),
        }
    }
}

impl std::error::Error for FiguresError {}

/// One comparison of the study.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The comparison's name, e.g. `spread/none`, `budget`, `budget-type`, `comm`.
    pub experiment: String,
    /// Pooled (`None`) or only the rows where a `by` axis has a value.
    pub scope: Option<(String, String)>,
    /// All datasets and quantile sets (`None`), or one cell: `(dataset, quantile set)`.
    pub cell: Option<(String, String)>,
    /// Setting whose error is expected higher.
    pub a: String,
    /// Setting whose error is tested lower.
    pub b: String,
    /// Pairs used (non-zero differences).
    pub n: usize,
    /// Pairs found.
    pub pairs: usize,
    /// scipy's statistic (R+ of a - b).
    pub statistic: f64,
    /// One-sided p-value ("error under b is lower than under a"); NaN when no test.
    pub p_value: f64,
    /// Stars.
    pub stars: &'static str,
    /// Box summary of `a`.
    pub box_a: Option<BoxStats>,
    /// Box summary of `b`.
    pub box_b: Option<BoxStats>,
}

impl Comparison {
    /// `all` when pooled, else the value of the `by` axis it is for.
    pub fn scope_label(&self) -> &str {
        self.scope.as_ref().map_or("all", |(_, v)| v.as_str())
    }
}

/// The team size of a key (0 if the study has no `robots` column).
fn robots(k: &Key) -> usize {
    k.get("robots").and_then(|v| v.parse().ok()).unwrap_or(0)
}

/// The columns a pair must share: everything but the compared setting and what its
/// values carry (blanked).
fn pair_key(k: &Key, ignore: &[String]) -> Key {
    let mut k = k.clone();
    for (n, v) in &mut k.settings {
        if ignore.contains(n) {
            *v = SettingValue(String::new());
        }
    }
    k
}

/// Whether `k` has one of the values `filter` keeps, for every setting it names.
fn kept(k: &Key, filter: &[(String, Vec<SettingValue>)]) -> bool {
    filter
        .iter()
        .all(|(n, vals)| vals.iter().any(|v| k.get(n) == Some(v.0.as_str())))
}

/// The errors of the rows whose `axis` is `a`, and of their partners whose `axis` is
/// `b` (sharing every other setting but `ignore`, dataset, quantile set and seed), in
/// the pairs' order.
fn paired_errors(
    rows: &[&Row],
    axis: &str,
    a: &str,
    b: &str,
    ignore: &[String],
) -> (Vec<f64>, Vec<f64>) {
    let mut by_pair: BTreeMap<Key, (Option<f64>, Option<f64>)> = BTreeMap::new();
    for r in rows {
        let s = r.key.get(axis);
        let e = by_pair.entry(pair_key(&r.key, ignore)).or_default();
        if s == Some(a) {
            e.0 = Some(r.outcome.rmse);
        } else if s == Some(b) {
            e.1 = Some(r.outcome.rmse);
        }
    }
    by_pair
        .values()
        .filter_map(|&(x, y)| Some((x?, y?)))
        .unzip()
}

/// The rows a comparison reads.
pub fn rows_of<'a>(rows: &'a [Row], c: &CompareSpec) -> Vec<&'a Row> {
    rows.iter()
        .filter(|r| r.experiment == c.experiment && kept(&r.key, &c.filter))
        .collect()
}

/// The stats.csv scope columns of a study: every `by` axis, in order of first use, then
/// `dataset` and `quantiles` when a comparison is made per cell.
pub fn scope_columns(specs: &[CompareSpec]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (b, _) in specs.iter().flat_map(|c| &c.by) {
        if !out.contains(b) {
            out.push(b.clone());
        }
    }
    if specs.iter().any(|c| c.cells) {
        out.extend(["dataset".to_string(), "quantiles".to_string()]);
    }
    out
}

/// All comparisons the study makes: per spec, pooled then per value of each `by` axis,
/// each of its pairs.
pub fn compare(rows: &[Row], specs: &[CompareSpec]) -> Vec<Comparison> {
    let mut out = Vec::new();
    for c in specs {
        let rs = rows_of(rows, c);
        let mut by_scopes: Vec<Option<(String, String)>> = vec![None];
        for (b, vals) in &c.by {
            by_scopes.extend(vals.iter().map(|v| Some((b.clone(), v.0.clone()))));
        }
        let mut cells: Vec<Option<(String, String)>> = vec![None];
        if c.cells {
            for r in &rs {
                let cell = Some((r.key.dataset.clone(), r.key.quantiles.name().to_string()));
                if !cells.contains(&cell) {
                    cells.push(cell);
                }
            }
        }
        let scopes = cells
            .iter()
            .flat_map(|cell| by_scopes.iter().map(move |s| (cell.clone(), s.clone())));
        for (cell, scope) in scopes {
            for (a, b) in &c.pairs {
                let in_scope = |r: &&&Row| {
                    scope
                        .as_ref()
                        .is_none_or(|(n, v)| r.key.get(n) == Some(v.as_str()))
                        && cell
                            .as_ref()
                            .is_none_or(|(d, q)| r.key.dataset == *d && r.key.quantiles.name() == q)
                };
                let scoped: Vec<&Row> = rs.iter().filter(in_scope).copied().collect();
                let (xa, xb) = paired_errors(&scoped, &c.axis, &a.0, &b.0, &c.ignore);
                let (n, statistic, p) = match lower_error_test(&xa, &xb) {
                    Ok(w) => (w.n, w.statistic, w.p_value),
                    Err(_) => (0, f64::NAN, f64::NAN),
                };
                out.push(Comparison {
                    experiment: c.name.clone(),
                    scope: scope.clone(),
                    cell: cell.clone(),
                    a: a.0.clone(),
                    b: b.0.clone(),
                    n,
                    pairs: xa.len(),
                    statistic,
                    p_value: p,
                    stars: stars(p),
                    box_a: box_stats(&xa),
                    box_b: box_stats(&xb),
                });
            }
        }
    }
    out
}

/// stats.csv text, with one scope column per `by` axis (`all` when pooled or scoped by
/// another axis).
pub fn stats_csv(cs: &[Comparison], scope_columns: &[String]) -> String {
    let mut header = vec!["experiment".to_string()];
    header.extend(scope_columns.iter().cloned());
    header.extend(
        "a,b,n,statistic,p_value,stars,pairs,median_a,median_b,q3_a,q3_b,max_a,max_b"
            .split(',')
            .map(str::to_string),
    );
    let mut s = csv_line(header);
    s.push('\n');
    let f = |b: &Option<BoxStats>, which: fn(&BoxStats) -> f64| {
        b.as_ref()
            .map(which)
            .map_or(String::new(), |v| format!("{v:.6}"))
    };
    for c in cs {
        let mut fields = vec![c.experiment.clone()];
        fields.extend(scope_columns.iter().map(|col| match (&c.scope, &c.cell) {
            (Some((n, v)), _) if n == col => v.clone(),
            (_, Some((d, _))) if col == "dataset" => d.clone(),
            (_, Some((_, q))) if col == "quantiles" => q.clone(),
            _ => "all".to_string(),
        }));
        fields.extend([
            c.a.clone(),
            c.b.clone(),
            c.n.to_string(),
            if c.statistic.is_nan() {
                String::new()
            } else {
                c.statistic.to_string()
            },
            if c.p_value.is_nan() {
                String::new()
            } else {
                format!("{:.6e}", c.p_value)
            },
            c.stars.to_string(),
            c.pairs.to_string(),
            f(&c.box_a, |b| b.median),
            f(&c.box_b, |b| b.median),
            f(&c.box_a, |b| b.q3),
            f(&c.box_b, |b| b.q3),
            f(&c.box_a, |b| b.max),
            f(&c.box_b, |b| b.max),
        ]);
        s.push_str(&csv_line(fields));
        s.push('\n');
    }
    s
}

fn find<'a>(
    cs: &'a [Comparison],
    exp: &str,
    robots: &str,
    a: &str,
    b: &str,
) -> Option<&'a Comparison> {
    cs.iter().find(|c| {
        c.experiment == exp && c.cell.is_none() && c.scope_label() == robots && c.a == a && c.b == b
    })
}

/// A box-plot group of the paper's figures: one of Table I's comparisons, with what
/// its figures show (the rows of its experiment and communication, the team sizes).
struct Group<'a> {
    name: &'a str,
    experiment: &'a str,
    comm_filter: Option<&'a str>,
    column: &'a str,
    pairs: Vec<(&'a str, &'a str)>,
    sizes: Vec<usize>,
    aggregate: Vec<usize>,
}

impl<'a> Group<'a> {
    /// The figure group of comparison `c` of the paper's spec: its `by` team sizes, and
    /// the pooled team sizes its `where` keeps (all of them if it keeps any).
    fn of(c: &'a CompareSpec) -> Self {
        let numbers = |v: &[SettingValue]| -> Vec<usize> {
            v.iter().filter_map(|x| x.0.parse().ok()).collect()
        };
        let sizes =
            c.by.iter()
                .find(|(b, _)| b == "robots")
                .map_or(vec![], |(_, v)| numbers(v));
        let aggregate = c
            .filter
            .iter()
            .find(|(n, _)| n == "robots")
            .map_or(sizes.clone(), |(_, v)| numbers(v));
        let comm_filter = c
            .filter
            .iter()
            .find(|(n, _)| n == "comm")
            .and_then(|(_, v)| v.first())
            .map(|v| v.0.as_str());
        Group {
            name: &c.name,
            experiment: &c.experiment,
            comm_filter,
            column: &c.axis,
            pairs: c
                .pairs
                .iter()
                .map(|(a, b)| (a.0.as_str(), b.0.as_str()))
                .collect(),
            sizes,
            aggregate,
        }
    }

    /// The value of the group's column in `k`.
    fn setting(&self, k: &Key) -> String {
        k.get(self.column).unwrap_or_default().to_string()
    }
}

fn paper_rows_of<'a>(rows: &'a [Row], g: &Group) -> Vec<&'a Row> {
    rows.iter()
        .filter(|r| {
            r.experiment == g.experiment
                && g.comm_filter.is_none_or(|c| r.key.get("comm") == Some(c))
        })
        .collect()
}

/// Figures written, as (file stem relative to the study folder, caption).
pub type Figures = Vec<(String, String)>;

/// Writes the box plots and example paths.
pub fn figures(
    out: &Path,
    rows: &[Row],
    cs: &[Comparison],
    fields: &BTreeMap<String, Field>,
    plan: &StudyPlan,
) -> Result<Figures, FiguresError> {
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).map_err(|e| FiguresError::Folder(dir.clone(), e))?;
    let mut figs = Vec::new();
    let fig_err = FiguresError::Figure;
    for g in plan.compares.iter().map(Group::of) {
        let rs = paper_rows_of(rows, &g);
        if rs.is_empty() {
            continue;
        }
        let mut cats: Vec<String> = Vec::new();
        for &(a, b) in &g.pairs {
            for s in [a, b] {
                if !cats.iter().any(|c| c == s) {
                    cats.push(s.to_string());
                }
            }
        }
        if matches!(g.experiment, "spread" | "budget") {
            cats.sort_by(|x, y| {
                x.parse::<f64>()
                    .unwrap_or(0.0)
                    .total_cmp(&y.parse::<f64>().unwrap_or(0.0))
            });
        }
        let label = match g.experiment {
            "spread" => "initial location spread (alpha)",
            "budget" => "total budget B_T (steps)",
            "budget-type" => "budget type",
            _ => "communication",
        };
        let stem = g.name.replace('/', "-");
        // Aggregated.
        let mut spec = BoxPlotSpec::new(
            format!("RMSE vs {label} ({}, N in {:?})", g.name, g.aggregate),
            label,
        );
        spec.categories = cats.clone();
        spec.data = rs
            .iter()
            .filter(|r| g.aggregate.contains(&robots(&r.key)))
            .map(|r| (g.setting(&r.key), None, r.outcome.rmse))
            .collect();
        spec.brackets = cs
            .iter()
            .filter(|c| {
                c.experiment == g.name
                    && c.scope.is_none()
                    && c.cell.is_none()
                    && bracket_pair(&g, &c.a, &c.b)
            })
            .map(|c| (c.a.clone(), c.b.clone(), None, c.stars.to_string()))
            .collect();
        box_plot(&dir.join(format!("{stem}-all")), &spec).map_err(fig_err)?;
        figs.push((
            format!("figures/{stem}-all"),
            format!("{}: all team sizes {:?} pooled", g.name, g.aggregate),
        ));
        // By team size.
        let mut spec =
            BoxPlotSpec::new(format!("RMSE vs {label} by team size ({})", g.name), label);
        spec.categories = cats.clone();
        let mut sizes: Vec<usize> = g.sizes.clone();
        if matches!(g.experiment, "comm" | "budget-type") {
            sizes.insert(0, 1);
        }
        spec.hues = sizes.iter().map(|n| format!("N={n}")).collect();
        spec.hue_label = "team".into();
        spec.data = rs
            .iter()
            .filter(|r| sizes.contains(&robots(&r.key)))
            .map(|r| {
                (
                    g.setting(&r.key),
                    Some(format!("N={}", robots(&r.key))),
                    r.outcome.rmse,
                )
            })
            .collect();
        spec.brackets = cs
            .iter()
            .filter(|c| {
                c.experiment == g.name
                    && c.scope.is_some()
                    && bracket_pair(&g, &c.a, &c.b)
                    && c.p_value <= 0.05
            })
            .map(|c| {
                (
                    c.a.clone(),
                    c.b.clone(),
                    Some(format!("N={}", c.scope_label())),
                    c.stars.to_string(),
                )
            })
            .take(12)
            .collect();
        box_plot(&dir.join(format!("{stem}-by-n")), &spec).map_err(fig_err)?;
        figs.push((
            format!("figures/{stem}-by-n"),
            format!("{}: by team size (significant brackets only)", g.name),
        ));
    }
    // Example paths: the first dataset, quantile set and seed of the study.
    if let Some(first) = rows.first() {
        let base = &first.key;
        let examples = [
            (
                "paths-budget-10",
                "4",
                "10",
                "stochastic",
                "0.66",
                "4 robots, B_T = 10, stochastic",
            ),
            (
                "paths-budget-30",
                "4",
                "30",
                "stochastic",
                "0.66",
                "4 robots, B_T = 30, stochastic",
            ),
            (
                "paths-partitioned",
                "8",
                "15",
                "partitioned",
                "1",
                "8 robots, partitioned",
            ),
            (
                "paths-none",
                "8",
                "15",
                "none",
                "0.66",
                "8 robots, no communication",
            ),
        ];
        for (stem, n, b, comm, spread, title) in examples {
            let mut key = base
                .clone()
                .with("robots", n)
                .with("budget", b)
                .with("comm", comm)
                .with("spread", spread)
                .with("budget_type", "complete");
            key.seed = 0;
            let Some(field) = fields.get(&key.dataset) else {
                continue;
            };
            let setup = (plan.resolve)(&key).map_err(FiguresError::Setting)?;
            // The example paths are drawn on the paper's lake, whose fields are loaded.
            if (field.nx, field.ny) != setup.lake.pixels() {
                continue;
            }
            let res = crate::mission::fly(field, &setup).map_err(FiguresError::Mission)?;
            let ws = Workspace::paper();
            let mut spec = PathPlotSpec::new(
                format!(
                    "{title} ({}, {}, seed 0, RMSE {:.4})",
                    key.dataset, key.quantiles, res.rmse
                ),
                field.nx,
                field.ny,
                field.values.clone(),
                (ws.raster.width_m, ws.raster.height_m),
            );
            spec.paths = res
                .robots
                .iter()
                .map(|r| {
                    r.path
                        .iter()
                        .map(|&[c, rr]| ws.cell_centre_m(qipp_core::geometry::Cell::new(c, rr)))
                        .collect()
                })
                .collect();
            spec.regions = res.regions.as_ref().map(|ids| RegionGrid {
                cols: ws.cols,
                rows: ws.rows,
                ids: ids.iter().map(|&x| x as u32).collect(),
            });
            path_plot(&dir.join(stem), &spec).map_err(fig_err)?;
            figs.push((format!("figures/{stem}"), title.to_string()));
        }
    }
    Ok(figs)
}

/// Which pairs get a bracket in the figures: adjacent settings (as the paper's bars).
fn bracket_pair(g: &Group, a: &str, b: &str) -> bool {
    match g.experiment {
        "spread" => !(a == "0" && b == "1"),
        "budget" => !(a == "10" && b == "30"),
        "comm" => matches!(
            (a, b),
            ("none", "stochastic") | ("stochastic", "full") | ("none", "partitioned")
        ),
        _ => true,
    }
}

fn fmt_p(c: Option<&Comparison>) -> String {
    match c {
        Some(c) if !c.p_value.is_nan() => format!(
            "T = {}, p = {:.2e} ({}), n = {}",
            c.statistic, c.p_value, c.stars, c.n
        ),
        Some(c) => format!("no test (n = {})", c.pairs),
        None => "not run".into(),
    }
}

fn stat_of(rows: &[Row], f: impl Fn(&Row) -> bool) -> Option<BoxStats> {
    let v: Vec<f64> = rows
        .iter()
        .filter(|r| f(r))
        .map(|r| r.outcome.rmse)
        .collect();
    box_stats(&v)
}

fn sig(c: Option<&Comparison>) -> bool {
    c.is_some_and(|c| c.p_value <= 0.05)
}

/// report.md text: the settings, the paper's findings one by one (under the pooled
/// estimate, the paper's, and under the default estimator), the estimates' intervals,
/// the figures and the medians by setting.
pub fn report(
    rows: &[Row],
    cs: &[Comparison],
    specs: &[CompareSpec],
    figs: &Figures,
    flight: &FlightSettings,
) -> String {
    let mut s = settings_section(rows, flight);
    let _ = writeln!(s, "## Findings of the paper, one by one\n");
    s.push_str(&findings_table(rows, cs));
    let default = crate::estimates::DEFAULT_ESTIMATOR;
    let _ = writeln!(
        s,
        "\n### Under the default estimator ({})\n",
        default.name()
    );
    if default == crate::estimates::EstimatorChoice::Pooled {
        let _ = writeln!(
            s,
            "The default estimator of `qipp run` is the pooled estimate, the paper's: the \
             findings above are its findings.\n"
        );
    } else {
        let column = format!("rmse_{}", default.name());
        let under: Vec<Row> = rows
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r.outcome.rmse = r.outcome.estimates.get(&column).unwrap_or(f64::NAN);
                r
            })
            .collect();
        s.push_str(&findings_table(&under, &compare(&under, specs)));
    }
    s.push_str(&interval_section(rows));
    let _ = writeln!(s, "## Figures\n");
    let _ = writeln!(s, "## Figures\n");
    for (stem, caption) in figs {
        let _ = writeln!(
            s,
            "### {caption}\n\n![{caption}]({stem}.png)\n\n([SVG]({stem}.svg))\n"
        );
    }
    s.push_str(&medians_section(rows));
    s
}

/// The table of the paper's findings over `rows` (their `rmse`) and its legend.
fn findings_table(rows: &[Row], cs: &[Comparison]) -> String {
    let mut s = String::from(
        "| # | paper's finding | our statistics | reproduced? |\n| --- | --- | --- | --- |\n",
    );
    // Each finding with the experiment it reads: one whose experiment has no rows here
    // (left out with --experiment, or a merge without its shards) is "not run", not
    // "no" with NaN statistics.
    let findings: [(&str, &dyn Fn() -> String); 5] = [
        ("spread", &|| finding_1(rows, cs)),
        ("spread", &|| finding_2(rows)),
        ("budget", &|| finding_3(rows, cs)),
        ("budget-type", &|| finding_4(rows, cs)),
        ("comm", &|| finding_5(rows, cs)),
    ];
    let mut not_run = "";
    for (i, (experiment, finding)) in findings.iter().enumerate() {
        if rows.iter().any(|r| r.experiment == *experiment) {
            s.push_str(&finding());
        } else {
            not_run = ", 'not run' = its experiment is not in this study";
            let _ = writeln!(
                s,
                "| {} | (experiment {experiment}) | no rows of experiment {experiment} in this study | not run |",
                i + 1
            );
        }
    }
    let _ = writeln!(s, "\n'yes' = every part of the finding holds here, 'partly' = some, 'no' = none{not_run}. Stars: *** p <= 1e-3, ** p <= 1e-2, * p <= 5e-2, ns otherwise.\n");
    s
}

/// Per experiment: every estimator's mean RMSE, the oracle's, and the default interval's
/// coverage and median width.
fn interval_section(rows: &[Row]) -> String {
    let mut s = format!(
        "## The estimates and their 90 % intervals\n\nEvery mission is scored by every \
         estimator (runs.csv `rmse_*`); `oracle` is the pooled estimate of the noise-free \
         field at the pixels imaged (sampling error alone). Coverage: the share of (mission, \
         quantile) pairs whose interval ({}, `cover_*`) holds the true quantile; width: the \
         median over missions of the mean width over the quantiles.\n\n\
         | experiment | missions | mean RMSE pooled | declustered | oracle | coverage pooled | \
         coverage declustered | median width pooled | declustered |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
        crate::estimates::DEFAULT_INTERVAL.0.name()
    );
    let mut experiments: Vec<&str> = rows.iter().map(|r| r.experiment.as_str()).collect();
    experiments.dedup();
    for e in experiments {
        let of: Vec<&Row> = rows.iter().filter(|r| r.experiment == e).collect();
        let col = |name: &str| -> Vec<f64> {
            of.iter()
                .filter_map(|r| r.outcome.estimates.get(name))
                .filter(|v| v.is_finite())
                .collect()
        };
        let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let med = |v: Vec<f64>| crate::stats::median(&v).unwrap_or(f64::NAN);
        let _ = writeln!(
            s,
            "| {e} | {} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} | {:.4} | {:.4} |",
            of.len(),
            mean(col("rmse_pooled")),
            mean(col("rmse_declustered")),
            mean(col("oracle_rmse")),
            mean(col("cover_pooled")),
            mean(col("cover_declustered")),
            med(col("width_pooled")),
            med(col("width_declustered")),
        );
    }
    s.push('\n');
    s
}

/// The settings table (and the report's title).
fn settings_section(rows: &[Row], flight: &FlightSettings) -> String {
    let d = &flight.drone;
    let mut s = String::new();
    let datasets: Vec<String> = rows
        .iter()
        .map(|r| r.key.dataset.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let qsets: Vec<String> = rows
        .iter()
        .map(|r| r.key.quantiles.name().to_string())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let seeds = rows.iter().map(|r| r.key.seed + 1).max().unwrap_or(0);
    let _ = writeln!(s, "# qipp study report\n");
    let _ = writeln!(s, "## Settings\n");
    let _ = writeln!(s, "| setting | value |\n| --- | --- |");
    let _ = writeln!(s, "| datasets | {} |", datasets.join(", "));
    let _ = writeln!(s, "| quantile sets | {} |", qsets.join("; "));
    let _ = writeln!(s, "| seeds per setting | {seeds} |");
    let _ = writeln!(s, "| runs (rows) | {} |", rows.len());
    let _ = writeln!(
        s,
        "| workspace | 80 m x 60 m, 25 x 25 cells, 5 x 5 px images, 125 x 125 raster |"
    );
    let _ = writeln!(
        s,
        "| planner | POMCPOW, {} queries, depth {}, discount {}, objective {} (stride {}), c = {}, imagine {} |",
        d.planner.tree_queries,
        d.planner.max_depth,
        d.discount,
        ObjectiveMode::of(d.objective.form).name(),
        d.objective.stride,
        d.objective.variance_weight,
        ImagineMode::of(d.imagine).name()
    );
    let _ = writeln!(
        s,
        "| GP | lengthscale {} m, signal variance {}, noise {}, prior mean {} |",
        d.gp.lengthscale_m, d.gp.signal_var, d.gp.noise_sd, d.gp.prior_mean
    );
    let _ = writeln!(s, "| sensor noise | {} |", flight.noise_sd);
    let _ = writeln!(s, "| tests | one-sided Wilcoxon signed-rank, H1: error under b < error under a, pairs share every other column |\n");

    s
}

/// Median RMSE of the spread experiment's rows with communication `comm`, spread
/// `spread` and (if given) `n` robots.
fn spread_median(rows: &[Row], comm: &str, spread: f64, n: Option<usize>) -> Option<f64> {
    stat_of(rows, |r| {
        r.experiment == "spread"
            && r.key.get("comm") == Some(comm)
            && r.key.number("spread").to_bits() == spread.to_bits()
            && n.is_none_or(|n| robots(&r.key) == n)
    })
    .map(|b| b.median)
}

/// Finding 1: error falls as alpha grows, with diminishing returns.
fn finding_1(rows: &[Row], cs: &[Comparison]) -> String {
    let mut s = String::new();
    let meds: Vec<Option<f64>> = [0.0, 0.33, 0.66, 1.0]
        .into_iter()
        .map(|a| spread_median(rows, "none", a, None))
        .collect();
    let f1_all = find(cs, "spread/none", "all", "0.33", "0.66");
    let f1_2 = find(cs, "spread/none", "2", "0.33", "0.66");
    let f1_4 = find(cs, "spread/none", "4", "0.33", "0.66");
    // With stochastic communication the paper finds the drop significant at N = 8 only
    // (T = 33, p <= 0.05), not pooled.
    let f1_st8 = find(cs, "spread/stochastic", "8", "0.33", "0.66");
    let monotone = meds
        .windows(2)
        .all(|w| matches!((w[0], w[1]), (Some(a), Some(b)) if b <= a));
    let diminishing = match (meds[1], meds[2], meds[3]) {
        (Some(a), Some(b), Some(c)) => (b - c) < (a - b),
        _ => false,
    };
    let hits = [
        monotone,
        diminishing,
        sig(f1_all),
        sig(f1_2),
        sig(f1_4),
        sig(f1_st8),
    ]
    .iter()
    .filter(|x| **x)
    .count();
    let _ = writeln!(
        s,
        "| 1 | Error falls as alpha grows, with diminishing returns; without communication the drop from alpha 0.33 to 0.66 is significant (T = 266, p <= 0.001), also within N = 2 and 4; with stochastic communication at N = 8 (T = 33, p <= 0.05) | medians (none) by alpha 0/0.33/0.66/1: {}; monotone: {monotone}; diminishing: {diminishing}; 0.33 vs 0.66 all N: {}; N = 2: {}; N = 4: {}; stochastic, N = 8: {} | {} |",
        fmt_meds(&meds),
        fmt_p(f1_all),
        fmt_p(f1_2),
        fmt_p(f1_4),
        fmt_p(f1_st8),
        verdict(hits, 6)
    );
    s
}

/// Finding 2: the larger the team, the more alpha matters without communication, as
/// the paper reads it off the maximum error (the medians are reported beside it).
fn finding_2(rows: &[Row]) -> String {
    let mut s = String::new();
    let spread_max = |a: f64, n: usize| {
        stat_of(rows, |r| {
            r.experiment == "spread"
                && r.key.get("comm") == Some("none")
                && r.key.number("spread").to_bits() == a.to_bits()
                && robots(&r.key) == n
        })
        .map(|b| b.max)
    };
    let by_n = |f: &dyn Fn(usize) -> Option<f64>| -> Vec<Option<f64>> {
        [2usize, 4, 8].iter().map(|&n| f(n)).collect()
    };
    let max_effect = by_n(&|n| Some(spread_max(0.0, n)? - spread_max(1.0, n)?));
    let median_effect = by_n(&|n| {
        Some(
            spread_median(rows, "none", 0.0, Some(n))? - spread_median(rows, "none", 1.0, Some(n))?,
        )
    });
    let growing = |e: &[Option<f64>]| {
        e.windows(2)
            .all(|w| matches!((w[0], w[1]), (Some(a), Some(b)) if b >= a))
    };
    let (max_grows, median_grows) = (growing(&max_effect), growing(&median_effect));
    let end_to_end = max_effect.last().copied().flatten() > max_effect.first().copied().flatten();
    let _ = writeln!(
        s,
        "| 2 | The larger the team, the more alpha matters without communication (the paper: the maximum error falls more) | max(alpha 0) - max(alpha 1), none, N = 2/4/8: {}; grows with N: {max_grows}; the same for medians: {}; grows: {median_grows} | {} |",
        fmt_meds(&max_effect),
        fmt_meds(&median_effect),
        if max_grows { "yes" } else if end_to_end { "partly (N = 8 > N = 2)" } else { "no" }
    );
    s
}

/// Finding 3: more robots lower error; a larger budget mostly lowers the maximum.
fn finding_3(rows: &[Row], cs: &[Comparison]) -> String {
    let mut s = String::new();
    let bmed = |n: usize, b: u16| {
        stat_of(rows, |r| {
            r.experiment == "budget"
                && robots(&r.key) == n
                && r.key.number("budget") == f64::from(b)
        })
    };
    let by_n: Vec<Option<f64>> = [1usize, 2, 4, 8]
        .iter()
        .map(|&n| bmed(n, 15).map(|b| b.median))
        .collect();
    let more_robots = by_n
        .windows(2)
        .all(|w| matches!((w[0], w[1]), (Some(a), Some(b)) if b <= a));
    let bmax = |b: u16| {
        stat_of(rows, |r| {
            r.experiment == "budget" && r.key.number("budget") == f64::from(b)
        })
    };
    let (b10, b30) = (bmax(10), bmax(30));
    let max_drop = match (&b10, &b30) {
        (Some(a), Some(b)) => (a.max - b.max, a.median - b.median),
        _ => (f64::NAN, f64::NAN),
    };
    let f3_hits = usize::from(more_robots)
        + usize::from(max_drop.0 > 0.0)
        + usize::from(max_drop.0 > max_drop.1);
    let _ = writeln!(
        s,
        "| 3 | More robots lowers error; a larger B_T mostly helps through lower maximum error | median at B_T = 15 for N = 1/2/4/8: {}; falls with N: {more_robots}; B_T 10 -> 30: max falls by {:.4}, median by {:.4}; 10 vs 30: {} | {} |",
        fmt_meds(&by_n),
        max_drop.0,
        max_drop.1,
        fmt_p(find(cs, "budget", "all", "10", "30")),
        verdict(f3_hits, 3)
    );
    s
}

/// Finding 4: shared and complete budgets give similar medians, tested: a two-sided
/// Wilcoxon signed-rank test on the paired runs (N = 2, 4, 8) finds no difference at
/// the 5 % level.
fn finding_4(rows: &[Row], cs: &[Comparison]) -> String {
    let mut s = String::new();
    let f4 = find(cs, "budget-type", "all", "shared", "complete");
    let teams: Vec<&Row> = rows
        .iter()
        .filter(|r| r.experiment == "budget-type" && [2, 4, 8].contains(&robots(&r.key)))
        .collect();
    let (xs, xc) = paired_errors(
        &teams,
        "budget_type",
        "shared",
        "complete",
        &["budget_type".to_string()],
    );
    let two_sided = wilcoxon_signed_rank(&xs, &xc, Alternative::TwoSided).ok();
    let similar = two_sided.as_ref().is_some_and(|w| w.p_value > 0.05);
    let two_sided_text = two_sided.as_ref().map_or("no test".to_string(), |w| {
        format!("T = {}, p = {:.2e}, n = {}", w.statistic, w.p_value, w.n)
    });
    let shared8 = stat_of(rows, |r| {
        r.experiment == "budget-type"
            && r.key.get("budget_type") == Some("shared")
            && robots(&r.key) == 8
    });
    let single = stat_of(rows, |r| {
        r.experiment == "budget-type" && robots(&r.key) == 1
    });
    let max_lower = matches!((&shared8, &single), (Some(a), Some(b)) if a.max < b.max);
    let _ = writeln!(
        s,
        "| 4 | Shared and complete budgets give similar medians; more robots lowers maximum error even at a fixed total path length (N = 8 with 2 steps each) | shared vs complete, two-sided (similar if p > 0.05): {two_sided_text}, similar: {similar}; one-sided (complete lower): {}, medians {} vs {}; max error shared N = 8: {} vs N = 1: {} | {} |",
        fmt_p(f4),
        f4.and_then(|c| c.box_a.as_ref()).map_or("-".into(), |b| format!("{:.4}", b.median)),
        f4.and_then(|c| c.box_b.as_ref()).map_or("-".into(), |b| format!("{:.4}", b.median)),
        shared8.as_ref().map_or("-".into(), |b| format!("{:.4}", b.max)),
        single.as_ref().map_or("-".into(), |b| format!("{:.4}", b.max)),
        verdict(usize::from(similar) + usize::from(max_lower), 2)
    );
    s
}

/// Finding 5: communication lowers the upper quartile and maximum error.
fn finding_5(rows: &[Row], cs: &[Comparison]) -> String {
    let mut s = String::new();
    let cq = |comm: &str, n: usize| {
        stat_of(rows, |r| {
            r.experiment == "comm" && r.key.get("comm") == Some(comm) && robots(&r.key) == n
        })
    };
    let mut gaps = Vec::new();
    let mut lower_q3 = 0;
    for n in [2usize, 4, 8] {
        if let (Some(none), Some(st), Some(full)) =
            (cq("none", n), cq("stochastic", n), cq("full", n))
        {
            gaps.push((
                n,
                none.q3 - st.q3.min(full.q3),
                none.max - st.max.min(full.max),
            ));
            if st.q3 <= none.q3 || full.q3 <= none.q3 {
                lower_q3 += 1;
            }
        }
    }
    let most_for_8 = gaps
        .last()
        .is_some_and(|g| g.0 == 8 && gaps.iter().all(|h| h.1 <= g.1));
    let part_ok = [("partitioned", "stochastic"), ("partitioned", "full")]
        .iter()
        .all(|(a, b)| find(cs, "comm", "all", a, b).is_some_and(|c| c.p_value > 0.05));
    let _ = writeln!(
        s,
        "| 5 | Communication lowers the upper quartile and maximum error, most for N = 8; partitioning does about as well as stochastic or full communication | Q3 and max of none minus the better of stochastic/full, by N: {}; none vs stochastic (all N): {}; stochastic or full not worse than partitioned: partitioned vs stochastic {}, vs full {} | {} |",
        gaps.iter().map(|(n, q, m)| format!("N={n}: Q3 {q:+.4}, max {m:+.4}")).collect::<Vec<_>>().join("; "),
        fmt_p(find(cs, "comm", "all", "none", "stochastic")),
        fmt_p(find(cs, "comm", "all", "partitioned", "stochastic")),
        fmt_p(find(cs, "comm", "all", "partitioned", "full")),
        verdict(usize::from(lower_q3 == gaps.len() && !gaps.is_empty()) + usize::from(most_for_8) + usize::from(part_ok), 3)
    );
    s
}

/// The median, Q3 and max RMSE by experiment, setting and team size.
fn medians_section(rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "## Median RMSE by setting\n");
    let _ = writeln!(s, "| experiment | setting | N | runs | median | Q3 | max |\n| --- | --- | --- | --- | --- | --- | --- |");
    // By the experiment's name, so the table lists them alphabetically.
    let mut table: BTreeMap<(&str, String, usize), Vec<f64>> = BTreeMap::new();
    for r in rows {
        let get = |n: &str| r.key.get(n).unwrap_or_default();
        let setting = match r.experiment.as_str() {
            "spread" => format!("{} alpha={}", get("comm"), get("spread")),
            "budget" => format!("B_T={}", get("budget")),
            "budget-type" => get("budget_type").to_string(),
            _ => get("comm").to_string(),
        };
        table
            .entry((r.experiment.as_str(), setting, robots(&r.key)))
            .or_default()
            .push(r.outcome.rmse);
    }
    for ((e, setting, n), v) in &table {
        if let Some(b) = box_stats(v) {
            let _ = writeln!(
                s,
                "| {e} | {setting} | {n} | {} | {:.4} | {:.4} | {:.4} |",
                b.n, b.median, b.q3, b.max
            );
        }
    }
    let _ = writeln!(
        s,
        "\nAll comparisons are in `stats.csv`; every run is in `runs.csv`."
    );
    s
}

fn verdict(hits: usize, of: usize) -> &'static str {
    if hits == of {
        "yes"
    } else if hits == 0 {
        "no"
    } else {
        "partly"
    }
}

fn fmt_meds(v: &[Option<f64>]) -> String {
    v.iter()
        .map(|m| m.map_or("-".into(), |m| format!("{m:.4}")))
        .collect::<Vec<_>>()
        .join(" / ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quantile_set::NamedQuantiles;
    use crate::study::Outcome;

    fn row(budget_type: &str, robots: usize, seed: u64, rmse: f64) -> Row {
        Row {
            experiment: "budget-type".into(),
            key: Key {
                dataset: "synthetic-A".into(),
                quantiles: NamedQuantiles::parse("quartiles").unwrap(),
                settings: vec![
                    ("robots".into(), SettingValue(robots.to_string())),
                    ("budget_type".into(), SettingValue(budget_type.into())),
                ],
                seed,
            },
            outcome: Outcome {
                rmse,
                measurements: 1,
                gp_rmse: 0.0,
                plan_ms_median: 0.0,
                estimates: crate::estimates::Columns::NONE,
            },
        }
    }

    /// Finding 4 is judged by a two-sided Wilcoxon test on the pairs of teams of 2 to 8
    /// (team size 1 left out): a shift in every pair is "not similar", noise around
    /// equal errors is "similar".
    #[test]
    fn finding_4_tests_similar_medians_two_sided() {
        let rows_with = |shift: f64| -> Vec<Row> {
            let mut rows = Vec::new();
            for seed in 0..12u64 {
                for n in [1usize, 2, 4, 8] {
                    let base = 0.1 + 0.01 * seed as f64 + 0.001 * n as f64;
                    // Alternating noise: half the pairs one way, half the other.
                    let noise = if (seed + n as u64).is_multiple_of(2) {
                        1e-3
                    } else {
                        -1e-3
                    };
                    rows.push(row("complete", n, seed, base));
                    rows.push(row("shared", n, seed, base + shift + noise));
                }
            }
            rows
        };
        let similar = finding_4(&rows_with(0.0), &[]);
        assert!(similar.contains("similar: true"), "{similar}");
        assert!(similar.contains("n = 36"), "{similar}");
        let shifted = finding_4(&rows_with(0.02), &[]);
        assert!(shifted.contains("similar: false"), "{shifted}");
    }
}
