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

use crate::analysis::FiguresError;
use crate::dataset::{self, DatasetError, Field, LoadOptions};
use crate::mission::{run_mission, CommKind, MissionConfig, MissionError, Planner};
use crate::output::{create_dir_writable, write_atomic, OutputError};
use crate::quantile_set::NamedQuantiles;
use crate::team::BudgetType;
use qipp_core::drone::DroneSettings;
use qipp_core::geometry::Workspace;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// What every mission of a study shares besides its [`Key`].
#[derive(Debug, Clone)]
pub struct FlightSettings {
    /// The drones' settings (the quantiles are set per key, id and budget per drone).
    pub drone: DroneSettings,
    /// Camera noise added to each pixel, sd in normalised units.
    pub noise_sd: f64,
}

/// A study to run (`qipp study`).
#[derive(Debug, Clone)]
pub struct StudyConfig {
    /// Experiments, in [`Experiment::ALL`]'s order or any other.
    pub experiments: Vec<Experiment>,
    /// Dataset specs (built-in names or files).
    pub datasets: Vec<String>,
    /// How to read them.
    pub load: LoadOptions,
    /// The quantile sets.
    pub quantile_sets: Vec<NamedQuantiles>,
    /// Seeds per setting.
    pub seeds: u64,
    /// Worker threads (`None`: all cores).
    pub jobs: Option<usize>,
    /// Output folder (created if missing).
    pub out: PathBuf,
    /// Run only slice `(i, n)`: missions whose index is `i - 1` modulo `n` (1-based `i`).
    pub shard: Option<(usize, usize)>,
    /// Write figures and report (never for a shard).
    pub figures: bool,
    /// The missions' shared settings.
    pub flight: FlightSettings,
}

/// Shard folders to join (`qipp merge`).
#[derive(Debug, Clone)]
pub struct MergeConfig {
    /// Output folder for the merged runs, stats, figures and report.
    pub out: PathBuf,
    /// Folders written by shards of a study.
    pub dirs: Vec<PathBuf>,
    /// Write figures and report.
    pub figures: bool,
    /// How to read the datasets (for the figures).
    pub load: LoadOptions,
    /// The missions' shared settings (the report and example paths).
    pub flight: FlightSettings,
}

/// Why a study or merge failed.
#[derive(Debug)]
pub enum StudyError {
    /// A dataset did not load.
    Dataset(DatasetError),
    /// An output could not be written.
    Output(OutputError),
    /// The journal could not be opened or appended to.
    Journal {
        /// The journal.
        path: PathBuf,
        /// `open` or `append`.
        action: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// The worker pool could not be built.
    ThreadPool(String),
    /// A key names a dataset that was not loaded.
    NoDataset(String),
    /// A mission failed.
    Mission(Box<Key>, MissionError),
    /// A folder to merge has no journal.
    NotAStudyFolder(PathBuf),
    /// A manifest (study.json) could not be read.
    ManifestRead(PathBuf, std::io::Error),
    /// A manifest is not one.
    Manifest(PathBuf, serde_json::Error),
    /// Figures could not be made.
    Figures(FiguresError),
}

impl std::fmt::Display for StudyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Dataset(e) => write!(f, "{e}"),
            Self::Output(e) => write!(f, "{e}"),
            Self::Journal {
                path,
                action,
                source,
            } => write!(f, "{}: cannot {action}: {source}", path.display()),
            Self::ThreadPool(e) => write!(f, "thread pool: {e}"),
            Self::NoDataset(d) => write!(f, "no dataset {d}"),
            Self::Mission(key, e) => write!(f, "{key:?}: {e}"),
            Self::NotAStudyFolder(d) => {
                write!(f, "{}: no journal.csv (not a study folder)", d.display())
            }
            Self::ManifestRead(p, e) => write!(f, "{}: {e}", p.display()),
            Self::Manifest(p, e) => write!(f, "{}: not a study manifest: {e}", p.display()),
            Self::Figures(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for StudyError {}

impl From<OutputError> for StudyError {
    fn from(e: OutputError) -> Self {
        Self::Output(e)
    }
}

impl From<FiguresError> for StudyError {
    fn from(e: FiguresError) -> Self {
        Self::Figures(e)
    }
}

/// The experiments of Table I: what varies across a group of missions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Experiment {
    /// Start spread alpha, with and without communication.
    Spread,
    /// Total budget.
    Budget,
    /// Complete against shared budgets.
    BudgetType,
    /// Communication.
    Comm,
}

impl Experiment {
    /// Every experiment, in the study's order.
    pub const ALL: [Experiment; 4] = [
        Experiment::Spread,
        Experiment::Budget,
        Experiment::BudgetType,
        Experiment::Comm,
    ];

    /// Name as in `--experiment`, runs.csv and study.json.
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Spread => "spread",
            Experiment::Budget => "budget",
            Experiment::BudgetType => "budget-type",
            Experiment::Comm => "comm",
        }
    }

    /// The experiment of `name` (as [`Experiment::name`] writes it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.name() == name)
    }
}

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
    /// Dataset spec as the user gave it (a built-in name or a file path): it names one
    /// of the study's loaded fields.
    pub dataset: String,
    /// The quantile set (with its name).
    pub quantiles: NamedQuantiles,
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
            self.quantiles.name(),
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

/// What a finished mission gave: what the journal keeps of it, by its key.
#[derive(Debug, Clone, Copy)]
pub struct Outcome {
    /// Score.
    pub rmse: f64,
    /// Pixels measured.
    pub measurements: usize,
    /// Median planning wall time, ms (not deterministic).
    pub plan_ms_median: f64,
}

/// One row of runs.csv: a mission as an experiment counts it (a mission may serve
/// several experiments).
#[derive(Debug, Clone)]
pub struct Row {
    /// Experiment.
    pub experiment: Experiment,
    /// Settings.
    pub key: Key,
    /// Results.
    pub outcome: Outcome,
}

/// The runs.csv header.
pub const RUNS_HEADER: &str =
    "experiment,dataset,quantiles,robots,budget,budget_type,comm,spread,seed,rmse,measurements,plan_ms_median";

/// The spread experiment's settings of alpha.
const SPREADS: [f64; 4] = [0.0, 0.33, 0.66, 1.0];

/// The study's rows in canonical order (results not yet filled).
pub fn enumerate(
    experiments: &[Experiment],
    datasets: &[String],
    qsets: &[NamedQuantiles],
    seeds: u64,
) -> Vec<(Experiment, Key)> {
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
                            *exp,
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
                    match exp {
                        Experiment::Spread => {
                            for comm in [None, Stochastic] {
                                for n in [2, 4, 8] {
                                    for a in SPREADS {
                                        push(n, 15, Complete, comm, a);
                                    }
                                }
                            }
                        }
                        Experiment::Budget => {
                            for n in [1, 2, 4, 8] {
                                for b in [10, 15, 30] {
                                    push(n, b, Complete, Stochastic, 0.66);
                                }
                            }
                        }
                        Experiment::BudgetType => {
                            for n in [1, 2, 4, 8] {
                                for bt in [Complete, Shared] {
                                    push(n, 15, bt, Stochastic, 0.66);
                                }
                            }
                        }
                        Experiment::Comm => {
                            for n in [1, 2, 4, 8] {
                                for comm in [None, Stochastic, Full, Partitioned] {
                                    let a = if comm == Partitioned { 1.0 } else { 0.66 };
                                    push(n, 15, Complete, comm, a);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// One CSV line (no line end) of `fields`, quoted by the csv crate where needed.
pub(crate) fn csv_line<I: AsRef<[u8]>>(fields: impl IntoIterator<Item = I>) -> String {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    w.write_record(fields).expect("CSV into memory");
    let mut line = String::from_utf8(w.into_inner().expect("CSV into memory"))
        .expect("CSV of strings is UTF-8");
    line.pop();
    line
}

/// The fields of one CSV line; `None` if the csv crate reads no record in it.
fn split_csv(line: &str) -> Option<csv::StringRecord> {
    csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(line.as_bytes())
        .records()
        .next()?
        .ok()
}

/// The columns of a finished mission after the experiment's (runs.csv and journal.csv).
fn mission_csv(key: &Key, o: &Outcome) -> [String; 11] {
    let (dataset, quantiles, robots, budget, budget_type, comm, spread, seed) = key.columns();
    [
        dataset.to_string(),
        quantiles.to_string(),
        robots.to_string(),
        budget.to_string(),
        budget_type.to_string(),
        comm.to_string(),
        spread.to_string(),
        seed.to_string(),
        format!("{:.17e}", o.rmse),
        o.measurements.to_string(),
        format!("{:.3}", o.plan_ms_median),
    ]
}

/// A journal line: the mission, with `mission` in the experiment's column.
fn journal_line(key: &Key, o: &Outcome) -> String {
    csv_line(std::iter::once("mission".to_string()).chain(mission_csv(key, o)))
}

impl Row {
    fn to_csv(&self) -> String {
        let experiment = self.experiment.name().to_string();
        csv_line(std::iter::once(experiment).chain(mission_csv(&self.key, &self.outcome)))
    }
}

/// Parses a runs.csv or journal line's mission (its experiment column not read).
fn parse_mission(line: &str) -> Option<(Key, Outcome)> {
    let f = split_csv(line)?;
    if f.len() != 12 {
        return None;
    }
    let key = Key {
        dataset: f[1].to_string(),
        quantiles: NamedQuantiles::parse(&f[2]).ok()?,
        robots: f[3].parse().ok()?,
        budget: f[4].parse().ok()?,
        budget_type: BudgetType::from_name(&f[5])?,
        comm: CommKind::from_name(&f[6])?,
        spread: Spread(f[7].parse().ok()?),
        seed: f[8].parse().ok()?,
    };
    let outcome = Outcome {
        rmse: f[9].parse().ok()?,
        measurements: f[10].parse().ok()?,
        plan_ms_median: f[11].parse().ok()?,
    };
    Some((key, outcome))
}

/// Reads the journal (or runs.csv) of a study folder: finished missions by key. Lines
/// that do not parse (a torn last line after a kill) are dropped.
pub fn read_journal(path: &Path) -> HashMap<Key, Outcome> {
    let mut out = HashMap::new();
    let Ok(text) = std::fs::read_to_string(path) else {
        return out;
    };
    for line in text.lines() {
        if line.starts_with("experiment,") || !line.ends_with(|c: char| c.is_ascii_digit()) {
            continue;
        }
        if let Some((key, outcome)) = parse_mission(line) {
            out.insert(key, outcome);
        }
    }
    out
}

/// Loads each dataset once.
fn load_fields(
    datasets: &[String],
    opts: &LoadOptions,
) -> Result<BTreeMap<String, Field>, StudyError> {
    let ws = Workspace::paper();
    let mut out = BTreeMap::new();
    for d in datasets {
        let f = dataset::load(d, opts, ws.raster.nx, ws.raster.ny).map_err(StudyError::Dataset)?;
        out.insert(d.clone(), f);
    }
    Ok(out)
}

/// The mission of a key.
pub fn mission_config(key: &Key, flight: &FlightSettings) -> MissionConfig {
    let mut drone = flight.drone.clone();
    drone.quantiles = key.quantiles.set().clone();
    MissionConfig {
        robots: key.robots,
        budget: key.budget,
        budget_type: key.budget_type,
        comm: key.comm.channel(),
        spread: key.spread.0,
        planner: Planner::Pomcpow,
        seed: key.seed,
        drone,
        noise_sd: flight.noise_sd,
        dropouts: vec![],
        blackout: None,
    }
}

/// Runs a study: the missions not yet in its journal, then runs.csv, stats.csv and
/// (unless a shard or asked not to) the figures and report.
pub fn run(a: &StudyConfig) -> Result<(), StudyError> {
    let fields = load_fields(&a.datasets, &a.load)?;
    create_dir_writable(&a.out)?;
    let (experiments, datasets, qsets) = (&a.experiments, &a.datasets, &a.quantile_sets);
    let manifest = serde_json::json!({
        "experiments": experiments.iter().map(|e| e.name()).collect::<Vec<_>>(),
        "datasets": datasets, "quantiles": qsets.iter().map(|q| q.name()).collect::<Vec<_>>(),
        "seeds": a.seeds,
    });
    write_atomic(&a.out.join("study.json"), manifest.to_string().as_bytes())?;
    let rows = enumerate(experiments, datasets, qsets, a.seeds);
    let mut unique: Vec<Key> = Vec::new();
    let mut seen = HashSet::new();
    for (_, k) in &rows {
        if seen.insert(k.clone()) {
            unique.push(k.clone());
        }
    }
    let mine: Vec<Key> = match a.shard {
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
    run_missions(&todo, &fields, &a.flight, &journal_path, a.jobs)?;
    let done = read_journal(&journal_path);
    let mine: HashSet<&Key> = mine.iter().collect();
    let my_rows: Vec<(Experiment, Key)> =
        rows.into_iter().filter(|(_, k)| mine.contains(k)).collect();
    finish(
        &a.out,
        &my_rows,
        &done,
        &fields,
        &a.flight,
        a.figures && a.shard.is_none(),
    )
}

fn run_missions(
    todo: &[Key],
    fields: &BTreeMap<String, Field>,
    flight: &FlightSettings,
    journal: &Path,
    jobs: Option<usize>,
) -> Result<(), StudyError> {
    if todo.is_empty() {
        return Ok(());
    }
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(journal)
        .map_err(|source| StudyError::Journal {
            path: journal.to_path_buf(),
            action: "open",
            source,
        })?;
    // Start on a fresh line after a torn one.
    let needs_newline = std::fs::read(journal)
        .map(|b| !b.is_empty() && !b.ends_with(b"\n"))
        .unwrap_or(false);
    let file = Mutex::new(file);
    if needs_newline {
        let _ = file.lock().map(|mut f| f.write_all(b"\n"));
    }
    let ws = Workspace::paper();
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
        .map_err(|e| StudyError::ThreadPool(e.to_string()))?;
    let failure: Mutex<Option<StudyError>> = Mutex::new(None);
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
                let res = (|| -> Result<Outcome, StudyError> {
                    let field = fields
                        .get(&key.dataset)
                        .ok_or_else(|| StudyError::NoDataset(key.dataset.clone()))?;
                    let cfg = mission_config(key, flight);
                    let r = run_mission(field, &ws, &cfg)
                        .map_err(|e| StudyError::Mission(Box::new(key.clone()), e))?;
                    let ms: Vec<f64> = r
                        .robots
                        .iter()
                        .flat_map(|l| l.plan_ms.iter().copied())
                        .collect();
                    let med = crate::stats::median(&ms).unwrap_or(0.0);
                    Ok(Outcome {
                        rmse: r.rmse,
                        measurements: r.measurements,
                        plan_ms_median: med,
                    })
                })();
                match res {
                    Ok(outcome) => {
                        let line = format!("{}\n", journal_line(key, &outcome));
                        if let Ok(mut f) = file.lock() {
                            let ok = f.write_all(line.as_bytes()).and_then(|_| f.sync_data());
                            if let Err(e) = ok {
                                if let Ok(mut fl) = failure.lock() {
                                    *fl = Some(StudyError::Journal {
                                        path: journal.to_path_buf(),
                                        action: "append",
                                        source: e,
                                    });
                                }
                            }
                        }
                        if let Some(b) = &bar {
                            b.inc(1);
                        }
                    }
                    Err(e) => {
                        if let Ok(mut fl) = failure.lock() {
                            fl.get_or_insert(e);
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
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Writes runs.csv (canonical order), stats.csv, figures and the report.
fn finish(
    out: &Path,
    rows: &[(Experiment, Key)],
    done: &HashMap<Key, Outcome>,
    fields: &BTreeMap<String, Field>,
    flight: &FlightSettings,
    figures: bool,
) -> Result<(), StudyError> {
    let mut text = String::from(RUNS_HEADER);
    text.push('\n');
    let mut full: Vec<Row> = Vec::new();
    let mut missing = 0;
    for (exp, key) in rows {
        match done.get(key) {
            Some(outcome) => {
                let row = Row {
                    experiment: *exp,
                    key: key.clone(),
                    outcome: *outcome,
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
        let figs = crate::analysis::figures(out, &full, &comparisons, fields, flight)?;
        let report = crate::analysis::report(&full, &comparisons, &figs, flight);
        write_atomic(&out.join("report.md"), report.as_bytes())?;
    }
    eprintln!("qipp study: wrote {}", out.display());
    Ok(())
}

/// Joins the journals of shard folders and writes the merged runs, stats and (if asked)
/// figures and report.
pub fn merge(a: &MergeConfig) -> Result<(), StudyError> {
    let mut done: HashMap<Key, Outcome> = HashMap::new();
    for d in &a.dirs {
        let j = d.join("journal.csv");
        if !j.exists() {
            return Err(StudyError::NotAStudyFolder(d.clone()));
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
            .map_err(|e| StudyError::ManifestRead(path.clone(), e))?;
        let m: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| StudyError::Manifest(path.clone(), e))?;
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
    let exps: Vec<Experiment> = Experiment::ALL
        .into_iter()
        .filter(|e| experiments.iter().any(|x| x == e.name()))
        .collect();
    // Names a manifest holds that name no set (hand-edited) enumerate nothing.
    let qsets: Vec<NamedQuantiles> = qsets
        .iter()
        .filter_map(|q| NamedQuantiles::parse(q).ok())
        .collect();
    let rows: Vec<(Experiment, Key)> = enumerate(&exps, &datasets, &qsets, seeds)
        .into_iter()
        .filter(|(_, k)| done.contains_key(k))
        .collect();
    let manifest = serde_json::json!({
        "experiments": exps.iter().map(|e| e.name()).collect::<Vec<_>>(),
        "datasets": datasets, "quantiles": qsets.iter().map(|q| q.name()).collect::<Vec<_>>(),
        "seeds": seeds,
    });
    write_atomic(&a.out.join("study.json"), manifest.to_string().as_bytes())?;
    // A merged journal, so the merged folder can itself be resumed or merged again.
    let mut j = String::new();
    let mut keys: Vec<&Key> = done.keys().collect();
    keys.sort();
    for k in keys {
        j.push_str(&journal_line(k, &done[k]));
        j.push('\n');
    }
    write_atomic(&a.out.join("journal.csv"), j.as_bytes())?;
    let fields = if a.figures {
        load_fields(&datasets, &a.load)?
    } else {
        BTreeMap::new()
    };
    finish(&a.out, &rows, &done, &fields, &a.flight, a.figures)
}
