//! The paper's study (Table I): experiments over start spread, budget, budget type and
//! communication, every dataset and quantile set, K seeds each; then the one-sided
//! Wilcoxon comparisons, box plots, example paths and a report.
//!
//! # Durability and determinism
//! Every finished mission is appended at once, as one line, to `DIR/journal.csv`
//! (flushed and synced), so a study killed at any moment loses no finished mission; a
//! torn last line is dropped on the next start. Rerunning the same command reads the
//! journal, keeps the finished missions and runs only the rest. `DIR/runs.csv` is then
//! written (atomically) in the canonical order of the study's enumeration, so it is
//! byte-identical whatever `--jobs` or interruptions, wall-time columns aside.
//! `--shard I/N` runs only the missions whose index in the enumeration is `I - 1`
//! modulo `N`; `qipp merge` joins shards' journals.

use crate::cli::{CliError, CliResult, PlannerArgs};
use crate::dataset::{self, Field, LoadOptions};
use crate::mission::{run_mission, CommKind, MissionConfig, Planner};
use crate::output::{create_dir_writable, write_atomic};
use crate::quantile_set::{parse_quantiles, quantiles_name};
use crate::team::BudgetType;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// `qipp study` flags.
#[derive(clap::Args, Debug, Clone)]
pub struct StudyArgs {
    /// spread | budget | budget-type | comm | all.
    #[arg(long, default_value = "all")]
    pub experiment: String,
    /// Comma-separated datasets (built-in names or files); default: every built-in.
    #[arg(long)]
    pub datasets: Option<String>,
    /// Comma-separated quantile sets: quartiles, extrema.
    #[arg(long, default_value = "quartiles,extrema")]
    pub quantiles: String,
    /// Seeds per setting.
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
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
    #[command(flatten)]
    pub planner: PlannerArgs,
    #[command(flatten)]
    pub data: crate::cli::DatasetArgs,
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
    #[command(flatten)]
    pub planner: PlannerArgs,
    #[command(flatten)]
    pub data: crate::cli::DatasetArgs,
}

/// The experiments of Table I.
pub const EXPERIMENTS: [&str; 4] = ["spread", "budget", "budget-type", "comm"];

/// A start spread alpha in [0, 1] as a study writes it: compared and hashed by its
/// bits, written as Rust prints the f64 (`0`, `0.33`, `0.66`, `1`), which reads back to
/// the same bits.
#[derive(Debug, Clone, Copy)]
pub struct Spread(pub f64);

impl PartialEq for Spread {
    fn eq(&self, other: &Self) -> bool {
        self.0.to_bits() == other.0.to_bits()
    }
}

impl Eq for Spread {}

impl std::hash::Hash for Spread {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.0.to_bits().hash(state);
    }
}

impl PartialOrd for Spread {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Spread {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

impl std::fmt::Display for Spread {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// One mission's settings: everything but the experiment it serves.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Key {
    /// Dataset spec.
    pub dataset: String,
    /// Quantile set name ([`crate::quantile_set::quantiles_name`]).
    pub quantiles: String,
    /// Team size.
    pub robots: usize,
    /// Total budget.
    pub budget: u16,
    /// How the budget is split.
    pub budget_type: BudgetType,
    /// Communication.
    pub comm: CommKind,
    /// Start spread.
    pub spread: Spread,
    /// Seed.
    pub seed: u64,
}

impl Key {
    /// Planning steps the mission takes, summed over the team (its cost, roughly).
    pub fn planning_steps(&self) -> usize {
        match self.budget_type {
            BudgetType::Shared => self.budget as usize,
            BudgetType::Complete => self.robots * self.budget as usize,
        }
    }
}

/// Keys sort as their runs.csv columns read (the settings by name), so that a merged
/// journal lists its missions in that order.
impl Ord for Key {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.columns().cmp(&other.columns())
    }
}

impl Key {
    /// The key as runs.csv's columns write it (dataset and quantiles unquoted).
    fn columns(&self) -> (&str, &str, usize, u16, &str, &str, Spread, u64) {
        (
            &self.dataset,
            &self.quantiles,
            self.robots,
            self.budget,
            self.budget_type.name(),
            self.comm.name(),
            self.spread,
            self.seed,
        )
    }
}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// One row of runs.csv.
#[derive(Debug, Clone)]
pub struct Row {
    /// Experiment.
    pub experiment: String,
    /// Settings.
    pub key: Key,
    /// Score.
    pub rmse: f64,
    /// Pixels measured.
    pub measurements: usize,
    /// Median planning wall time, ms (not deterministic).
    pub plan_ms_median: f64,
}

/// The runs.csv header.
pub const RUNS_HEADER: &str =
    "experiment,dataset,quantiles,robots,budget,budget_type,comm,spread,seed,rmse,measurements,plan_ms_median";

/// The spread experiment's settings of alpha.
const SPREADS: [f64; 4] = [0.0, 0.33, 0.66, 1.0];

/// The study's rows in canonical order (results not yet filled).
pub fn enumerate(
    experiments: &[&str],
    datasets: &[String],
    qsets: &[String],
    seeds: u64,
) -> Vec<(String, Key)> {
    use BudgetType::{Complete, Shared};
    use CommKind::{Full, None, Partitioned, Stochastic};
    let mut out = Vec::new();
    for exp in experiments {
        for ds in datasets {
            for q in qsets {
                for seed in 0..seeds {
                    let mut push = |robots: usize,
                                    budget: u16,
                                    bt: BudgetType,
                                    comm: CommKind,
                                    spread: f64| {
                        out.push((
                            exp.to_string(),
                            Key {
                                dataset: ds.clone(),
                                quantiles: q.clone(),
                                robots,
                                budget,
                                budget_type: bt,
                                comm,
                                spread: Spread(spread),
                                seed,
                            },
                        ))
                    };
                    match *exp {
                        "spread" => {
                            for comm in [None, Stochastic] {
                                for n in [2, 4, 8] {
                                    for a in SPREADS {
                                        push(n, 15, Complete, comm, a);
                                    }
                                }
                            }
                        }
                        "budget" => {
                            for n in [1, 2, 4, 8] {
                                for b in [10, 15, 30] {
                                    push(n, b, Complete, Stochastic, 0.66);
                                }
                            }
                        }
                        "budget-type" => {
                            for n in [1, 2, 4, 8] {
                                for bt in [Complete, Shared] {
                                    push(n, 15, bt, Stochastic, 0.66);
                                }
                            }
                        }
                        "comm" => {
                            for n in [1, 2, 4, 8] {
                                for comm in [None, Stochastic, Full, Partitioned] {
                                    let a = if comm == Partitioned { 1.0 } else { 0.66 };
                                    push(n, 15, Complete, comm, a);
                                }
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    out
}

fn csv_field(s: &str) -> String {
    if s.contains(',') || s.contains('"') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

impl Row {
    fn to_csv(&self) -> String {
        let (dataset, quantiles, robots, budget, budget_type, comm, spread, seed) =
            self.key.columns();
        format!(
            "{},{},{},{},{},{},{},{},{},{:.17e},{},{:.3}",
            self.experiment,
            csv_field(dataset),
            csv_field(quantiles),
            robots,
            budget,
            budget_type,
            comm,
            spread,
            seed,
            self.rmse,
            self.measurements,
            self.plan_ms_median
        )
    }

    fn parse(line: &str) -> Option<Row> {
        let f = split_csv(line);
        if f.len() != 12 {
            return None;
        }
        Some(Row {
            experiment: f[0].clone(),
            key: Key {
                dataset: f[1].clone(),
                quantiles: f[2].clone(),
                robots: f[3].parse().ok()?,
                budget: f[4].parse().ok()?,
                budget_type: BudgetType::from_name(&f[5])?,
                comm: CommKind::from_name(&f[6])?,
                spread: Spread(f[7].parse().ok()?),
                seed: f[8].parse().ok()?,
            },
            rmse: f[9].parse().ok()?,
            measurements: f[10].parse().ok()?,
            plan_ms_median: f[11].parse().ok()?,
        })
    }
}

/// Reads the journal (or runs.csv) of a study folder: finished missions by key. Lines
/// that do not parse (a torn last line after a kill) are dropped.
pub fn read_journal(path: &Path) -> HashMap<Key, Row> {
    let mut out = HashMap::new();
    let Ok(text) = std::fs::read_to_string(path) else {
        return out;
    };
    for line in text.lines() {
        if line.starts_with("experiment,") || !line.ends_with(|c: char| c.is_ascii_digit()) {
            continue;
        }
        if let Some(r) = Row::parse(line) {
            out.insert(r.key.clone(), r);
        }
    }
    out
}

fn parse_shard(s: &str) -> CliResult<(usize, usize)> {
    let bad = || {
        CliError(format!(
            "--shard '{s}': want I/N with 1 <= I <= N, e.g. 2/8"
        ))
    };
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

fn experiments_of(s: &str) -> CliResult<Vec<&'static str>> {
    if s == "all" {
        return Ok(EXPERIMENTS.to_vec());
    }
    let mut out = Vec::new();
    for part in s.split(',') {
        match EXPERIMENTS.iter().find(|e| **e == part.trim()) {
            Some(e) => out.push(*e),
            None => {
                return Err(CliError(format!(
                    "--experiment '{part}': want spread, budget, budget-type, comm or all"
                )))
            }
        }
    }
    Ok(out)
}

fn datasets_of(s: &Option<String>) -> Vec<String> {
    match s {
        Some(s) => s
            .split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect(),
        None => dataset::builtin_names()
            .iter()
            .map(|(n, _)| n.to_string())
            .collect(),
    }
}

fn qsets_of(s: &str) -> CliResult<Vec<String>> {
    let mut out = Vec::new();
    for part in s.split(';').flat_map(|p| {
        if p.contains("quartiles") || p.contains("extrema") {
            p.split(',').map(str::to_string).collect::<Vec<_>>()
        } else {
            vec![p.to_string()]
        }
    }) {
        let q = parse_quantiles(part.trim())?;
        out.push(quantiles_name(&q));
    }
    Ok(out)
}

/// Loads each dataset once.
fn load_fields(datasets: &[String], opts: &LoadOptions) -> CliResult<BTreeMap<String, Field>> {
    let ws = crate::cli::paper_workspace();
    let mut out = BTreeMap::new();
    for d in datasets {
        let f = dataset::load(d, opts, ws.raster.nx, ws.raster.ny)
            .map_err(|e| CliError(e.to_string()))?;
        out.insert(d.clone(), f);
    }
    Ok(out)
}

/// The mission of a key.
pub fn mission_config(key: &Key, planner: &PlannerArgs) -> CliResult<MissionConfig> {
    let q = parse_quantiles(&key.quantiles)?;
    Ok(MissionConfig {
        robots: key.robots,
        budget: key.budget,
        budget_type: key.budget_type,
        comm: key.comm.channel(),
        spread: key.spread.0,
        planner: Planner::Pomcpow,
        seed: key.seed,
        drone: planner.drone(q)?,
        noise_sd: planner.sensor_noise,
        dropouts: vec![],
        blackout: None,
    })
}

/// `qipp study`.
pub fn study_cmd(a: &StudyArgs) -> CliResult {
    let experiments = experiments_of(&a.experiment)?;
    let datasets = datasets_of(&a.datasets);
    if datasets.is_empty() {
        return Err(CliError("--datasets is empty".into()));
    }
    let qsets = qsets_of(&a.quantiles)?;
    if a.seeds == 0 {
        return Err(CliError("--seeds 0: at least one seed".into()));
    }
    if let Some(j) = a.jobs {
        if j == 0 {
            return Err(CliError("--jobs 0: at least one worker".into()));
        }
    }
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    a.planner.drone(parse_quantiles("quartiles")?)?;
    let opts = a.data.options()?;
    let fields = load_fields(&datasets, &opts)?;
    create_dir_writable(&a.out)?;

    let manifest = serde_json::json!({
        "experiments": experiments, "datasets": datasets, "quantiles": qsets, "seeds": a.seeds,
    });
    write_atomic(&a.out.join("study.json"), manifest.to_string().as_bytes())?;
    let rows = enumerate(&experiments, &datasets, &qsets, a.seeds);
    let mut unique: Vec<Key> = Vec::new();
    let mut seen = HashSet::new();
    for (_, k) in &rows {
        if seen.insert(k.clone()) {
            unique.push(k.clone());
        }
    }
    let mine: Vec<Key> = match shard {
        Some((i, n)) => unique
            .iter()
            .enumerate()
            .filter(|(k, _)| k % n == i - 1)
            .map(|(_, k)| k.clone())
            .collect(),
        None => unique.clone(),
    };
    let journal_path = a.out.join("journal.csv");
    let done = read_journal(&journal_path);
    let mut todo: Vec<Key> = mine
        .iter()
        .filter(|k| !done.contains_key(k))
        .cloned()
        .collect();
    // Longest first, so that no worker is left with a long mission at the end (the
    // results do not depend on the order).
    todo.sort_by_key(|k| std::cmp::Reverse(k.planning_steps()));
    eprintln!(
        "qipp study: {} rows, {} missions ({} in this shard), {} already done, {} to run",
        rows.len(),
        unique.len(),
        mine.len(),
        mine.len() - todo.len(),
        todo.len()
    );
    run_missions(&todo, &fields, &a.planner, &journal_path, a.jobs)?;
    let done = read_journal(&journal_path);
    let mine: HashSet<&Key> = mine.iter().collect();
    let my_rows: Vec<(String, Key)> = rows.into_iter().filter(|(_, k)| mine.contains(k)).collect();
    finish(
        &a.out,
        &my_rows,
        &done,
        &fields,
        &a.planner,
        !a.no_figures && shard.is_none(),
    )
}

fn run_missions(
    todo: &[Key],
    fields: &BTreeMap<String, Field>,
    planner: &PlannerArgs,
    journal: &Path,
    jobs: Option<usize>,
) -> CliResult {
    if todo.is_empty() {
        return Ok(());
    }
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(journal)
        .map_err(|e| CliError(format!("{}: cannot open: {e}", journal.display())))?;
    // Start on a fresh line after a torn one.
    let needs_newline = std::fs::read(journal)
        .map(|b| !b.is_empty() && !b.ends_with(b"\n"))
        .unwrap_or(false);
    let file = Mutex::new(file);
    if needs_newline {
        let _ = file.lock().map(|mut f| f.write_all(b"\n"));
    }
    let ws = crate::cli::paper_workspace();
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let b = indicatif::ProgressBar::new(todo.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} missions, {elapsed} elapsed, eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .stack_size(16 << 20)
        .build()
        .map_err(|e| CliError(format!("thread pool: {e}")))?;
    let failure: Mutex<Option<String>> = Mutex::new(None);
    // Workers take the next mission in `todo` order (a shared counter rather than rayon's
    // splitting, so that the longest-first order holds).
    let next = std::sync::atomic::AtomicUsize::new(0);
    let workers = pool.current_num_threads();
    pool.scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|_| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(key) = todo.get(i) else { break };
                if failure.lock().map(|f| f.is_some()).unwrap_or(true) {
                    break;
                }
                let res = (|| -> CliResult<Row> {
                    let field = fields
                        .get(&key.dataset)
                        .ok_or_else(|| CliError(format!("no dataset {}", key.dataset)))?;
                    let cfg = mission_config(key, planner)?;
                    let r = run_mission(field, &ws, &cfg)
                        .map_err(|e| CliError(format!("{key:?}: {e}")))?;
                    let ms: Vec<f64> = r
                        .robots
                        .iter()
                        .flat_map(|l| l.plan_ms.iter().copied())
                        .collect();
                    let med = crate::stats::median(&ms).unwrap_or(0.0);
                    Ok(Row {
                        experiment: String::new(),
                        key: key.clone(),
                        rmse: r.rmse,
                        measurements: r.measurements,
                        plan_ms_median: med,
                    })
                })();
                match res {
                    Ok(row) => {
                        let line = format!(
                            "{}\n",
                            Row {
                                experiment: "mission".into(),
                                ..row
                            }
                            .to_csv()
                        );
                        if let Ok(mut f) = file.lock() {
                            let ok = f.write_all(line.as_bytes()).and_then(|_| f.sync_data());
                            if let Err(e) = ok {
                                if let Ok(mut fl) = failure.lock() {
                                    *fl =
                                        Some(format!("{}: cannot append: {e}", journal.display()));
                                }
                            }
                        }
                        if let Some(b) = &bar {
                            b.inc(1);
                        }
                    }
                    Err(e) => {
                        if let Ok(mut fl) = failure.lock() {
                            fl.get_or_insert(e.0);
                        }
                    }
                }
            });
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    match failure.into_inner().ok().flatten() {
        Some(e) => Err(CliError(e)),
        None => Ok(()),
    }
}

/// Writes runs.csv (canonical order), stats.csv, figures and the report.
fn finish(
    out: &Path,
    rows: &[(String, Key)],
    done: &HashMap<Key, Row>,
    fields: &BTreeMap<String, Field>,
    planner: &PlannerArgs,
    figures: bool,
) -> CliResult {
    let mut text = String::from(RUNS_HEADER);
    text.push('\n');
    let mut full: Vec<Row> = Vec::new();
    let mut missing = 0;
    for (exp, key) in rows {
        match done.get(key) {
            Some(r) => {
                let row = Row {
                    experiment: exp.clone(),
                    ..r.clone()
                };
                text.push_str(&row.to_csv());
                text.push('\n');
                full.push(row);
            }
            None => missing += 1,
        }
    }
    write_atomic(&out.join("runs.csv"), text.as_bytes())?;
    if missing > 0 {
        eprintln!("qipp study: {missing} rows not in this folder (other shards): stats are for what is here");
    }
    let comparisons = crate::analysis::compare(&full);
    write_atomic(
        &out.join("stats.csv"),
        crate::analysis::stats_csv(&comparisons).as_bytes(),
    )?;
    if figures {
        let figs = crate::analysis::figures(out, &full, &comparisons, fields, planner)?;
        let report = crate::analysis::report(&full, &comparisons, &figs, planner);
        write_atomic(&out.join("report.md"), report.as_bytes())?;
    }
    eprintln!("qipp study: wrote {}", out.display());
    Ok(())
}

/// `qipp merge`.
pub fn merge_cmd(a: &MergeArgs) -> CliResult {
    let mut done: HashMap<Key, Row> = HashMap::new();
    for d in &a.dirs {
        let j = d.join("journal.csv");
        if !j.exists() {
            return Err(CliError(format!(
                "{}: no journal.csv (not a study folder)",
                d.display()
            )));
        }
        done.extend(read_journal(&j));
    }
    create_dir_writable(&a.out)?;
    // The enumeration is the union of the shards' manifests (study.json).
    let mut experiments: Vec<String> = Vec::new();
    let mut datasets: Vec<String> = Vec::new();
    let mut qsets: Vec<String> = Vec::new();
    let mut seeds = 0;
    for d in &a.dirs {
        let path = d.join("study.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| CliError(format!("{}: {e}", path.display())))?;
        let m: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| CliError(format!("{}: not a study manifest: {e}", path.display())))?;
        let list = |k: &str| -> Vec<String> {
            m[k].as_array()
                .map(|v| {
                    v.iter()
                        .filter_map(|x| x.as_str().map(str::to_string))
                        .collect()
                })
                .unwrap_or_default()
        };
        for (dst, k) in [
            (&mut experiments, "experiments"),
            (&mut datasets, "datasets"),
            (&mut qsets, "quantiles"),
        ] {
            for x in list(k) {
                if !dst.contains(&x) {
                    dst.push(x);
                }
            }
        }
        seeds = seeds.max(m["seeds"].as_u64().unwrap_or(0));
    }
    let exps: Vec<&str> = EXPERIMENTS
        .iter()
        .copied()
        .filter(|e| experiments.iter().any(|x| x == e))
        .collect();
    let rows: Vec<(String, Key)> = enumerate(&exps, &datasets, &qsets, seeds)
        .into_iter()
        .filter(|(_, k)| done.contains_key(k))
        .collect();
    let manifest = serde_json::json!({
        "experiments": exps, "datasets": datasets, "quantiles": qsets, "seeds": seeds,
    });
    write_atomic(&a.out.join("study.json"), manifest.to_string().as_bytes())?;
    // A merged journal, so the merged folder can itself be resumed or merged again.
    let mut j = String::new();
    let mut keys: Vec<&Key> = done.keys().collect();
    keys.sort();
    for k in keys {
        j.push_str(&done[k].to_csv());
        j.push('\n');
    }
    write_atomic(&a.out.join("journal.csv"), j.as_bytes())?;
    let opts = a.data.options()?;
    let fields = if a.no_figures {
        BTreeMap::new()
    } else {
        load_fields(&datasets, &opts)?
    };
    finish(&a.out, &rows, &done, &fields, &a.planner, !a.no_figures)
}
