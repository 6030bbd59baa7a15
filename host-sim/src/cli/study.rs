//! `qipp study` and `qipp merge`: the flags of a study and its spec (the paper's
//! Table I unless `--spec`), parsed into a [`StudyConfig`] or [`MergeConfig`].

use super::settings::{settings_table, RunCatalog};
use super::{say, split_pair, CliError, CliResult, DatasetArgs, PlannerArgs};
use crate::quantile_set::{parse_quantiles, NamedQuantiles};
use crate::read_capped::read_capped_text;
use crate::spec::{
    Catalog, ExperimentSpec, Spec, SpecError, MAX_SPEC_BYTES, PAPER_TABLE_1, PAPER_TABLE_1_FILE,
};
use crate::study::{
    self, FlightSettings, Key, MergeConfig, Resolver, SettingValue, StudyConfig, StudyError,
    StudyPlan,
};
use qipp_core::quantile::QuantileSet;
use std::path::PathBuf;
use std::sync::Arc;

/// `qipp study` flags.
#[derive(clap::Args, Debug, Clone)]
pub struct StudyArgs {
    /// A study spec (TOML; README: Your own study); default: the paper's Table I
    /// (studies/paper-table-1.toml, built in).
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Print the table of every setting a spec can name, and exit.
    #[arg(long)]
    pub list_settings: bool,
    /// Comma-separated experiments of the spec to run, or all (Table I: spread,
    /// budget, budget-type, comm).
    #[arg(long, default_value = "all")]
    pub experiment: String,
    /// Comma-separated datasets (built-in names or files), instead of the spec's.
    #[arg(long)]
    pub datasets: Option<String>,
    /// Comma-separated quantile sets (quartiles, extrema), instead of the spec's.
    #[arg(long)]
    pub quantiles: Option<String>,
    /// Seeds per setting, instead of the spec's.
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder (created if missing).
    #[arg(long, default_value = "study-out")]
    pub out: PathBuf,
    /// Run only slice I of N (1-based), e.g. 3/8, for cluster job arrays.
    #[arg(long)]
    pub shard: Option<String>,
    /// Skip figures and report (runs and stats only).
    #[arg(long)]
    pub no_figures: bool,
    #[command(
        flatten,
        next_help_heading = "Mission settings (unless the spec sets them)"
    )]
    pub planner: PlannerArgs,
    #[command(flatten, next_help_heading = "How datasets load")]
    pub data: DatasetArgs,
}

/// `qipp merge` flags.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// Output folder for the merged runs, stats, figures and report.
    #[arg(long)]
    pub out: PathBuf,
    /// Shard folders written by `qipp study --shard`.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Skip figures and report.
    #[arg(long)]
    pub no_figures: bool,
    /// Merge what there is when shards or missions are missing (the report and
    /// missing.csv say which rows), instead of refusing.
    #[arg(long)]
    pub partial: bool,
    #[command(
        flatten,
        next_help_heading = "Mission settings of shards of an older qipp (others record theirs in study.json)"
    )]
    pub planner: PlannerArgs,
    #[command(flatten, next_help_heading = "How datasets load (for the figures)")]
    pub data: DatasetArgs,
}

/// A study's error as the user reads it.
impl From<StudyError> for CliError {
    fn from(e: StudyError) -> Self {
        CliError(e.to_string())
    }
}

/// The missions' shared settings from the planner flags (validated).
fn flight(planner: &PlannerArgs) -> CliResult<FlightSettings> {
    Ok(FlightSettings {
        drone: planner.drone(QuantileSet::quartiles())?,
        noise_sd: planner.sensor_noise,
    })
}

/// Parses `I/N` with `1 <= I <= N`.
fn parse_shard(s: &str) -> CliResult<(usize, usize)> {
    split_pair(s, '/')
        .filter(|&(i, n)| 1 <= i && i <= n)
        .ok_or_else(|| {
            CliError(format!(
                "--shard '{s}': want I/N with 1 <= I <= N, e.g. 2/8"
            ))
        })
}

/// The comma-separated list `s`, trimmed, empty parts dropped.
fn list_of(s: &str) -> Vec<String> {
    s.split(',')
        .map(|x| x.trim().to_string())
        .filter(|x| !x.is_empty())
        .collect()
}

/// The quantile sets' names: `;`-separated sets, or a comma-separated list of named
/// ones (`quartiles,extrema`).
fn qsets_of(s: &str) -> CliResult<Vec<NamedQuantiles>> {
    let mut out = Vec::new();
    for part in s.split(';').flat_map(|p| {
        if p.contains("quartiles") || p.contains("extrema") {
            p.split(',').map(str::to_string).collect::<Vec<_>>()
        } else {
            vec![p.to_string()]
        }
    }) {
        out.push(NamedQuantiles::new(parse_quantiles(part.trim())?));
    }
    Ok(out)
}

/// What the command line (or a shard's study.json) puts in place of the spec's own.
#[derive(Debug, Default)]
struct Overrides {
    experiments: Option<Vec<String>>,
    datasets: Option<Vec<String>>,
    quantiles: Option<Vec<NamedQuantiles>>,
    seeds: Option<u64>,
}

/// A spec error as the user reads it.
impl From<SpecError> for CliError {
    fn from(e: SpecError) -> Self {
        CliError(e.to_string())
    }
}

/// The experiments of `spec` with their lines blanked: what makes an experiment the
/// same whatever the comments and layout of its file.
fn experiments_without_lines(spec: &Spec) -> Vec<ExperimentSpec> {
    let mut out = spec.experiments.clone();
    for e in &mut out {
        e.line = 0;
        e.fixed_at.clear();
        for a in &mut e.axes {
            a.line = 0;
            for v in &mut a.values {
                v.line = 0;
            }
        }
    }
    out
}

/// Whether every experiment of `spec` is the paper's of that name (so the paper's
/// findings report applies).
fn is_paper(spec: &Spec, catalog: &RunCatalog) -> bool {
    let Ok(paper) = Spec::parse(PAPER_TABLE_1_FILE, PAPER_TABLE_1, catalog) else {
        return false;
    };
    let paper = experiments_without_lines(&paper);
    experiments_without_lines(spec)
        .iter()
        .all(|e| paper.iter().any(|p| p == e))
}

/// How the study's datasets load, as study.json records it (a resume with other load
/// flags is another study).
fn load_record(d: &DatasetArgs) -> serde_json::Value {
    serde_json::json!({
        "band": d.band, "channel": d.channel, "nodata": d.nodata,
        "fit": d.fit, "normalise": d.normalise,
    })
}

/// Parses a spec, applies the overrides and makes the study's plan over `base`.
fn plan_of(
    file: &str,
    text: &str,
    base: Vec<(String, String)>,
    load: serde_json::Value,
    ov: Overrides,
) -> CliResult<(Spec, StudyPlan)> {
    let catalog = Arc::new(RunCatalog::new(base.clone()));
    let mut spec = Spec::parse(file, text, catalog.as_ref())?;
    let columns = spec.columns(catalog.as_ref());
    // Every comparison of the spec, also those of experiments left out (they find no
    // rows), so that stats.csv lists the same rows whatever --experiment.
    let compares = spec.comparisons();
    spec.select(ov.experiments.as_deref())
        .map_err(|e| CliError(format!("--experiment: {e}")))?;
    if let Some(d) = ov.datasets {
        if d.is_empty() {
            return Err(CliError("--datasets is empty".into()));
        }
        spec.datasets = d.into_iter().map(|d| (d, 0)).collect();
    }
    if let Some(q) = ov.quantiles {
        spec.quantiles = q;
    }
    if let Some(n) = ov.seeds {
        spec.seeds = n;
    }
    spec.check_size()
        .map_err(|e| CliError(format!("{file} with --seeds/--datasets/--quantiles: {e}")))?;
    let rows = spec.enumerate(&columns, catalog.as_ref());
    let findings = is_paper(&spec, &catalog);
    let flight = {
        let s = catalog.resolve(&[]).map_err(CliError)?;
        FlightSettings {
            drone: s.config.drone,
            noise_sd: s.config.noise_sd,
        }
    };
    let manifest = serde_json::json!({
        "name": spec.name,
        "spec_file": file,
        "spec": text,
        "experiments": spec.experiments.iter().map(|e| e.name.as_str()).collect::<Vec<_>>(),
        "datasets": spec.datasets.iter().map(|(d, _)| d.as_str()).collect::<Vec<_>>(),
        "quantiles": spec.quantiles.iter().map(|q| q.name()).collect::<Vec<_>>(),
        "seeds": spec.seeds,
        "settings": base
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::Value::from(v.as_str())))
            .collect::<serde_json::Map<String, serde_json::Value>>(),
        "load": load,
    });
    let resolver = catalog.clone();
    let resolve: Resolver = Arc::new(move |k: &Key| {
        let mut s = resolver.resolve(&k.setting_texts())?;
        s.config.seed = k.seed;
        s.config.drone.quantiles = k.quantiles.set().clone();
        Ok(s)
    });
    let plan = StudyPlan {
        columns,
        rows,
        compares,
        axes: spec
            .experiments
            .iter()
            .map(|e| {
                let axes = e
                    .axes
                    .iter()
                    .map(|a| {
                        let values = a.values.iter().map(|v| SettingValue(v.value.clone()));
                        (a.setting.clone(), values.collect())
                    })
                    .collect();
                (e.name.clone(), axes)
            })
            .collect(),
        findings,
        manifest,
        datasets: spec.datasets.iter().map(|(d, _)| d.clone()).collect(),
        resolve,
        flight,
    };
    Ok((spec, plan))
}

pub(super) fn study_cmd(a: &StudyArgs) -> CliResult {
    if a.list_settings {
        return say(&settings_table());
    }
    study_with(a, None, &study::Control::default())
}

/// Runs the study of `a`, its spec read from `--spec` or, when given, `spec` (its name in
/// errors and its TOML text), watched and stoppable by `control`.
pub(crate) fn study_with(
    a: &StudyArgs,
    spec: Option<(String, String)>,
    control: &study::Control,
) -> CliResult {
    if a.seeds == Some(0) {
        return Err(CliError("--seeds 0: at least one seed".into()));
    }
    if a.jobs == Some(0) {
        return Err(CliError("--jobs 0: at least one worker".into()));
    }
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    flight(&a.planner)?;
    let (file, text) = match (spec, &a.spec) {
        (Some(given), _) => given,
        (None, Some(p)) => (
            p.display().to_string(),
            read_capped_text(p, MAX_SPEC_BYTES, "a study spec")
                .map_err(|e| CliError(e.to_string()))?,
        ),
        (None, None) => (
            format!("{PAPER_TABLE_1_FILE} (built in)"),
            PAPER_TABLE_1.to_string(),
        ),
    };
    let ov = Overrides {
        experiments: (a.experiment != "all").then(|| list_of(&a.experiment)),
        datasets: a.datasets.as_deref().map(list_of),
        quantiles: a.quantiles.as_deref().map(qsets_of).transpose()?,
        seeds: a.seeds,
    };
    let load = a.data.options()?;
    let (spec, plan) = plan_of(
        &file,
        &text,
        a.planner.to_settings(),
        load_record(&a.data),
        ov,
    )?;
    let fields = spec.load_fields(&load)?;
    let cfg = StudyConfig {
        plan,
        fields,
        load,
        jobs: a.jobs,
        out: a.out.clone(),
        shard,
        figures: !a.no_figures,
    };
    Ok(study::run_with(&cfg, control)?)
}

/// The strings of a manifest's array `key`.
fn strings_of(m: &serde_json::Value, key: &str) -> Vec<String> {
    m[key]
        .as_array()
        .map(|v| {
            v.iter()
                .filter_map(|x| x.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

/// The plan of shards written by a qipp before specs (their study.json lists Table I's
/// experiments, datasets, quantile sets and seeds): the union of what they list.
fn plan_of_old_shards(
    manifests: &[(PathBuf, serde_json::Value)],
    planner: &PlannerArgs,
    data: &DatasetArgs,
) -> CliResult<(Spec, StudyPlan)> {
    let (mut experiments, mut datasets, mut qsets) = (Vec::new(), Vec::new(), Vec::new());
    let mut seeds = 0;
    for (_, m) in manifests {
        for (dst, k) in [
            (&mut experiments, "experiments"),
            (&mut datasets, "datasets"),
            (&mut qsets, "quantiles"),
        ] {
            for x in strings_of(m, k) {
                if !dst.contains(&x) {
                    dst.push(x);
                }
            }
        }
        seeds = seeds.max(m["seeds"].as_u64().unwrap_or(0));
    }
    let paper_order = ["spread", "budget", "budget-type", "comm"];
    let ov = Overrides {
        experiments: Some(
            paper_order
                .iter()
                .filter(|e| experiments.iter().any(|x| x == *e))
                .map(|e| e.to_string())
                .collect(),
        ),
        datasets: Some(datasets),
        // Names a manifest holds that name no set (hand-edited) enumerate nothing.
        quantiles: Some(
            qsets
                .iter()
                .filter_map(|q| NamedQuantiles::parse(q).ok())
                .collect(),
        ),
        seeds: Some(seeds),
    };
    plan_of(
        &format!("{PAPER_TABLE_1_FILE} (built in)"),
        PAPER_TABLE_1,
        planner.to_settings(),
        load_record(data),
        ov,
    )
}

/// The plan of shards of one spec: their study.json must agree.
fn plan_of_shards(manifests: &[(PathBuf, serde_json::Value)]) -> CliResult<(Spec, StudyPlan)> {
    let (_, first) = &manifests[0];
    for (dir, m) in &manifests[1..] {
        if let Some(what) = study::manifest_difference(first, m) {
            return Err(CliError(format!(
                "{}: a shard of another study than {} ({what} differs in study.json): merge shards of one spec and flags",
                dir.display(),
                manifests[0].0.display()
            )));
        }
    }
    let base: Vec<(String, String)> = first["settings"]
        .as_object()
        .map(|o| {
            o.iter()
                .map(|(k, v)| (k.clone(), v.as_str().unwrap_or_default().to_string()))
                .collect()
        })
        .unwrap_or_default();
    let quantiles = strings_of(first, "quantiles")
        .iter()
        .map(|q| NamedQuantiles::parse(q))
        .collect::<Result<Vec<_>, _>>()?;
    let ov = Overrides {
        experiments: Some(strings_of(first, "experiments")),
        datasets: Some(strings_of(first, "datasets")),
        quantiles: Some(quantiles),
        seeds: first["seeds"].as_u64(),
    };
    let file = format!(
        "{} (spec in study.json)",
        manifests[0].0.join("study.json").display()
    );
    let load = first["load"].clone();
    plan_of(
        &file,
        first["spec"].as_str().unwrap_or_default(),
        base,
        load,
        ov,
    )
}

pub(super) fn merge_cmd(a: &MergeArgs) -> CliResult {
    let mut manifests = Vec::new();
    for d in &a.dirs {
        if !d.join("journal.csv").exists() {
            return Err(StudyError::NotAStudyFolder(d.clone()).into());
        }
        manifests.push((d.clone(), study::read_manifest(d)?));
    }
    let with_spec = manifests
        .iter()
        .filter(|(_, m)| m.get("spec").is_some())
        .count();
    let (spec, mut plan) = if with_spec == 0 {
        flight(&a.planner)?;
        plan_of_old_shards(&manifests, &a.planner, &a.data)?
    } else if with_spec == manifests.len() {
        plan_of_shards(&manifests)?
    } else {
        return Err(CliError(
            "shards of an older qipp (no spec in study.json) and of this one: merge each kind apart".into(),
        ));
    };
    let fields = if a.no_figures {
        Default::default()
    } else {
        spec.load_fields(&a.data.options()?)?
    };
    // The merged folder records the study as its shards ran it.
    if with_spec > 0 {
        plan.manifest = manifests[0].1.clone();
    }
    let cfg = MergeConfig {
        plan,
        fields,
        out: a.out.clone(),
        dirs: a.dirs.clone(),
        figures: !a.no_figures,
        partial: a.partial,
    };
    Ok(study::merge(&cfg)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(text: &str, ov: Overrides) -> CliResult<(Spec, StudyPlan)> {
        plan_of("t.toml", text, vec![], serde_json::Value::Null, ov)
    }

    /// Table I as a spec: its columns, 60 rows per dataset, quantile set and seed, the
    /// partitioned rows spread out, five comparisons, the findings report.
    #[test]
    fn table_one_spec_is_table_one() {
        let (_, plan) = paper(PAPER_TABLE_1, Overrides::default()).unwrap();
        assert_eq!(
            plan.columns,
            ["robots", "budget", "budget_type", "comm", "spread"]
        );
        assert_eq!(plan.rows.len(), 60 * 3 * 2 * 10);
        let count = |e: &str| plan.rows.iter().filter(|(x, _)| x == e).count() / 60;
        assert_eq!(
            [
                count("spread"),
                count("budget"),
                count("budget-type"),
                count("comm")
            ],
            [24, 12, 8, 16]
        );
        for (e, k) in &plan.rows {
            if k.get("comm") == Some("partitioned") {
                assert_eq!((e.as_str(), k.get("spread")), ("comm", Some("1")));
            }
        }
        let names: Vec<&str> = plan.compares.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "spread/none",
                "spread/stochastic",
                "budget",
                "budget-type",
                "comm"
            ]
        );
        let comm = &plan.compares[4];
        assert_eq!(comm.ignore, ["comm", "spread"]);
        assert!(plan.findings);
    }

    /// A changed Table I is not the paper's: it gets the generic report.
    #[test]
    fn a_changed_table_one_gets_the_generic_report() {
        let changed = PAPER_TABLE_1.replace("budget = [10, 15, 30]", "budget = [10, 20]");
        let changed = changed.replace("[[10, 15], [15, 30], [10, 30]]", "[[10, 20]]");
        let (_, plan) = paper(&changed, Overrides::default()).unwrap();
        assert!(!plan.findings);
        let ov = Overrides {
            experiments: Some(vec!["comm".into()]),
            ..Overrides::default()
        };
        let (_, plan) = paper(&changed, ov).unwrap();
        assert!(
            plan.findings,
            "the comm experiment alone is still the paper's"
        );
    }

    /// `--experiment` names experiments of the spec; another name is an error.
    #[test]
    fn unknown_experiment_is_refused() {
        let ov = Overrides {
            experiments: Some(vec!["spred".into()]),
            ..Overrides::default()
        };
        let e = paper(PAPER_TABLE_1, ov).unwrap_err().0;
        assert!(
            e.contains("no experiment spred") && e.contains("budget-type"),
            "{e}"
        );
    }
}
