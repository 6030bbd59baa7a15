//! A study: the missions of a plan (a spec's experiments over every dataset and
//! quantile set, K seeds each; the paper's Table I is one such spec), run in parallel,
//! then the one-sided Wilcoxon comparisons, box plots and a report.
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
use crate::dataset::{DatasetError, Field};
use crate::mission::{fly, MissionError, MissionSetup};
use crate::output::{create_dir_writable, write_atomic, OutputError};
use crate::quantile_set::NamedQuantiles;
use crate::team::BudgetType;
use qipp_core::drone::DroneSettings;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// What every mission of a study shares besides its [`Key`] (for the report).
#[derive(Debug, Clone)]
pub struct FlightSettings {
    /// The drones' settings (the quantiles are set per key, id and budget per drone).
    pub drone: DroneSettings,
    /// Camera noise added to each pixel, sd in normalised units.
    pub noise_sd: f64,
}

/// Turns a key into the mission it names (the spec's settings over the study's base).
pub type Resolver = Arc<dyn Fn(&Key) -> Result<MissionSetup, String> + Send + Sync>;

/// An axis of an experiment: its setting and values, in the spec's order.
pub type AxisValues = (String, Vec<SettingValue>);

/// What to run and how to read it: a spec made concrete.
#[derive(Clone)]
pub struct StudyPlan {
    /// The settings that vary (runs.csv's columns between quantiles and seed).
    pub columns: Vec<String>,
    /// Rows in canonical order: (experiment, mission).
    pub rows: Vec<(String, Key)>,
    /// The comparisons to test.
    pub compares: Vec<CompareSpec>,
    /// Each experiment's axes and their values (for the figures of experiments that
    /// compare nothing).
    pub axes: Vec<(String, Vec<AxisValues>)>,
    /// The paper's findings report (the paper's spec) rather than the generic one.
    pub findings: bool,
    /// study.json: what makes this study this study (a resume or merge of another is
    /// refused). `spec_file` is kept but not compared.
    pub manifest: serde_json::Value,
    /// The dataset specs, in the spec's order.
    pub datasets: Vec<String>,
    /// Key to mission.
    pub resolve: Resolver,
    /// The shared settings, for the report.
    pub flight: FlightSettings,
}

impl std::fmt::Debug for StudyPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StudyPlan")
            .field("columns", &self.columns)
            .field("rows", &self.rows.len())
            .field("manifest", &self.manifest)
            .finish()
    }
}

/// A study to run (`qipp study`).
#[derive(Debug, Clone)]
pub struct StudyConfig {
    /// What to run.
    pub plan: StudyPlan,
    /// The loaded datasets, by spec, on the paper's raster.
    pub fields: BTreeMap<String, Field>,
    /// How the datasets load, for the missions on other lakes (`workspace`): each is
    /// loaded once on that lake's raster before the missions start.
    pub load: crate::dataset::LoadOptions,
    /// Worker threads (`None`: all cores).
    pub jobs: Option<usize>,
    /// Output folder (created if missing).
    pub out: PathBuf,
    /// Run only slice `(i, n)`: missions whose index is `i - 1` modulo `n` (1-based `i`).
    pub shard: Option<(usize, usize)>,
    /// Write figures and report (never for a shard).
    pub figures: bool,
}

/// Shard folders to join (`qipp merge`).
#[derive(Debug, Clone)]
pub struct MergeConfig {
    /// The study the shards ran.
    pub plan: StudyPlan,
    /// The loaded datasets (for the figures; empty without).
    pub fields: BTreeMap<String, Field>,
    /// Output folder for the merged runs, stats, figures and report.
    pub out: PathBuf,
    /// Folders written by shards of a study.
    pub dirs: Vec<PathBuf>,
    /// Write figures and report.
    pub figures: bool,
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
    /// A key's settings make no mission.
    Setting(Box<Key>, String),
    /// A mission failed.
    Mission(Box<Key>, MissionError),
    /// A folder to merge has no journal.
    NotAStudyFolder(PathBuf),
    /// A manifest (study.json) could not be read.
    ManifestRead(PathBuf, std::io::Error),
    /// A manifest is not one.
    Manifest(PathBuf, serde_json::Error),
    /// The folder holds another study (its study.json differs in `what`).
    OtherStudy {
        /// The manifest.
        path: PathBuf,
        /// The first field that differs.
        what: String,
    },
    /// Figures could not be made.
    Figures(FiguresError),
    /// The caller stopped the study ([`Control::stop`]); `done` missions are journaled.
    Stopped {
        /// The journal.
        journal: PathBuf,
        /// Missions in the journal.
        done: usize,
    },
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
            Self::Setting(key, e) => write!(f, "{}: {e}", key.describe()),
            Self::Mission(key, e) => write!(f, "{}: {e}", key.describe()),
            Self::NotAStudyFolder(d) => {
                write!(f, "{}: no journal.csv (not a study folder)", d.display())
            }
            Self::ManifestRead(p, e) => write!(f, "{}: {e}", p.display()),
            Self::Manifest(p, e) => write!(f, "{}: not a study manifest: {e}", p.display()),
            Self::OtherStudy { path, what } => write!(
                f,
                "{}: another study ({what} differs): use another folder, or the same spec and flags",
                path.display()
            ),
            Self::Figures(e) => write!(f, "{e}"),
            Self::Stopped { journal, done } => write!(
                f,
                "stopped: {done} missions kept in {}; run the same study again to finish it",
                journal.display()
            ),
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

/// A setting's value as a study writes it (runs.csv, the journal): its text, which is
/// what a spec gave (numbers as Rust prints them, so it reads back to the same bits).
/// Ordered as numbers when both read as numbers (team sizes 2 < 10), else as text.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct SettingValue(pub String);

impl SettingValue {
    fn number(&self) -> Option<f64> {
        self.0.parse::<f64>().ok().filter(|x| !x.is_nan())
    }
}

impl Ord for SettingValue {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        match (self.number(), other.number()) {
            (Some(a), Some(b)) => a.total_cmp(&b).then_with(|| self.0.cmp(&other.0)),
            (Some(_), None) => std::cmp::Ordering::Less,
            (None, Some(_)) => std::cmp::Ordering::Greater,
            (None, None) => self.0.cmp(&other.0),
        }
    }
}

impl PartialOrd for SettingValue {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl std::fmt::Display for SettingValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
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
    /// The study's columns and this mission's values, in column order.
    pub settings: Vec<(String, SettingValue)>,
    /// Seed.
    pub seed: u64,
}

impl Key {
    /// The value of setting `name`, if it is a column of the study.
    pub fn get(&self, name: &str) -> Option<&str> {
        self.settings
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.0.as_str())
    }

    /// The value of `name` as a number (`NaN` if none).
    pub fn number(&self, name: &str) -> f64 {
        self.get(name)
            .and_then(|v| v.parse().ok())
            .unwrap_or(f64::NAN)
    }

    /// This key with setting `name` set to `value` (if it is a column).
    pub fn with(mut self, name: &str, value: &str) -> Self {
        if let Some((_, v)) = self.settings.iter_mut().find(|(n, _)| n == name) {
            v.0 = value.to_string();
        }
        self
    }

    /// The settings as (name, text) pairs.
    pub fn setting_texts(&self) -> Vec<(String, String)> {
        self.settings
            .iter()
            .map(|(n, v)| (n.clone(), v.0.clone()))
            .collect()
    }

    /// One line for errors: every setting by name.
    pub fn describe(&self) -> String {
        let mut s = format!("dataset {}, quantiles {}", self.dataset, self.quantiles);
        for (n, v) in &self.settings {
            s.push_str(&format!(", {n} {v}"));
        }
        s.push_str(&format!(", seed {}", self.seed));
        s
    }
}

/// Keys sort as their runs.csv columns read (the settings by name), so that a merged
/// journal lists its missions in that order.
impl Ord for Key {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (&self.dataset, self.quantiles.name())
            .cmp(&(&other.dataset, other.quantiles.name()))
            .then_with(|| {
                let a = self.settings.iter().map(|(_, v)| v);
                let b = other.settings.iter().map(|(_, v)| v);
                a.cmp(b)
            })
            .then_with(|| self.seed.cmp(&other.seed))
    }
}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// Planning steps a mission takes, summed over the team (its cost, roughly).
pub fn planning_steps(setup: &MissionSetup) -> usize {
    let c = &setup.config;
    match c.budget_type {
        BudgetType::Shared => c.budget as usize,
        BudgetType::Complete => c.robots * c.budget as usize,
    }
}

/// A comparison a study tests: one-sided Wilcoxon signed-rank on paired rows, H1 error
/// under `b` < error under `a`, pooled and per value of each `by` axis.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareSpec {
    /// Name in stats.csv's experiment column.
    pub name: String,
    /// The experiment whose rows it reads.
    pub experiment: String,
    /// The compared setting.
    pub axis: String,
    /// The axis' values in the spec's order.
    pub values: Vec<SettingValue>,
    /// `(a, b)` pairs.
    pub pairs: Vec<(SettingValue, SettingValue)>,
    /// Axes also tested per value, with the values they take (after `filter`).
    pub by: Vec<(String, Vec<SettingValue>)>,
    /// Also tested in each dataset x quantile-set cell (pooled over `by`, and per value
    /// of each `by` axis within the cell).
    pub cells: bool,
    /// Only rows whose settings have one of these values.
    pub filter: Vec<(String, Vec<SettingValue>)>,
    /// Settings left out of the pairing: the axis and what its values carry.
    pub ignore: Vec<String>,
}

/// What a finished mission gave: what the journal keeps of it, by its key.
#[derive(Debug, Clone, Copy)]
pub struct Outcome {
    /// Score.
    pub rmse: f64,
    /// Pixels measured.
    pub measurements: usize,
    /// The second estimate's score: the mean over the drones of the RMSE of each one's
    /// GP-mean quantiles ([`crate::mission::MissionResult::gp_rmse`]).
    pub gp_rmse: f64,
    /// Median planning wall time, ms (not deterministic).
    pub plan_ms_median: f64,
    /// Every estimator's score and interval coverage (runs.csv's last columns).
    pub estimates: crate::estimates::Columns,
}

/// One row of runs.csv: a mission as an experiment counts it (a mission may serve
/// several experiments).
#[derive(Debug, Clone)]
pub struct Row {
    /// Experiment.
    pub experiment: String,
    /// Settings.
    pub key: Key,
    /// Results.
    pub outcome: Outcome,
}

/// The runs.csv header of a study with these columns.
pub fn runs_header(columns: &[String]) -> String {
    let mut fields = vec!["experiment", "dataset", "quantiles"];
    fields.extend(columns.iter().map(String::as_str));
    fields.extend(["seed", "rmse", "measurements", "gp_rmse", "plan_ms_median"]);
    fields.extend(crate::estimates::Columns::HEADER);
    csv_line(fields)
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
fn mission_csv(key: &Key, o: &Outcome) -> Vec<String> {
    let mut out = vec![key.dataset.clone(), key.quantiles.name().to_string()];
    out.extend(key.settings.iter().map(|(_, v)| v.0.clone()));
    out.extend([
        key.seed.to_string(),
        format!("{:.17e}", o.rmse),
        o.measurements.to_string(),
        format!("{:.17e}", o.gp_rmse),
        format!("{:.3}", o.plan_ms_median),
    ]);
    out.extend(o.estimates.csv());
    out
}

/// A journal line: the mission, with `mission` in the experiment's column.
fn journal_line(key: &Key, o: &Outcome) -> String {
    csv_line(std::iter::once("mission".to_string()).chain(mission_csv(key, o)))
}

impl Row {
    fn to_csv(&self) -> String {
        csv_line(
            std::iter::once(self.experiment.clone()).chain(mission_csv(&self.key, &self.outcome)),
        )
    }
}

/// Parses a runs.csv or journal line's mission (its experiment column not read) of a
/// study with these columns.
fn parse_mission(line: &str, columns: &[String]) -> Option<(Key, Outcome)> {
    let f = split_csv(line)?;
    let n = columns.len();
    if f.len() != n + 8 + crate::estimates::Columns::LEN {
        return None;
    }
    let key = Key {
        dataset: f[1].to_string(),
        quantiles: NamedQuantiles::parse(&f[2]).ok()?,
        settings: columns
            .iter()
            .enumerate()
            .map(|(i, c)| (c.clone(), SettingValue(f[3 + i].to_string())))
            .collect(),
        seed: f[3 + n].parse().ok()?,
    };
    let outcome = Outcome {
        rmse: f[4 + n].parse().ok()?,
        measurements: f[5 + n].parse().ok()?,
        gp_rmse: f[6 + n].parse().ok()?,
        plan_ms_median: f[7 + n].parse().ok()?,
        estimates: crate::estimates::Columns::parse(f.iter().skip(8 + n))?,
    };
    Some((key, outcome))
}

/// The rows of a runs.csv text (header first) of a study with these columns; `Err(k)`
/// names the first line (1-based) that is not a row.
pub fn parse_runs(text: &str, columns: &[String]) -> Result<Vec<Row>, usize> {
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let row = split_csv(line).and_then(|f| {
            let (key, outcome) = parse_mission(line, columns)?;
            let experiment = f.get(0)?.to_string();
            Some(Row {
                experiment,
                key,
                outcome,
            })
        });
        out.push(row.ok_or(k + 1)?);
    }
    Ok(out)
}

/// Reads the journal (or runs.csv) of a study folder with these columns: finished
/// missions by key. Lines that do not parse (a torn last line after a kill) are dropped.
pub fn read_journal(path: &Path, columns: &[String]) -> HashMap<Key, Outcome> {
    let mut out = HashMap::new();
    let Ok(text) = std::fs::read_to_string(path) else {
        return out;
    };
    for line in text.lines() {
        if line.starts_with("experiment,") || !line.ends_with(|c: char| c.is_ascii_digit()) {
            continue;
        }
        if let Some((key, outcome)) = parse_mission(line, columns) {
            out.insert(key, outcome);
        }
    }
    out
}

/// Reads a folder's study.json.
pub fn read_manifest(dir: &Path) -> Result<serde_json::Value, StudyError> {
    let path = dir.join("study.json");
    let text =
        std::fs::read_to_string(&path).map_err(|e| StudyError::ManifestRead(path.clone(), e))?;
    serde_json::from_str(&text).map_err(|e| StudyError::Manifest(path, e))
}

/// The manifest field by which two differ (`spec_file`, where the spec was read
/// from, aside), or `None` if they describe the same study. A study.json of a qipp
/// before specs (no `spec` field) is always another study: that qipp imaged the start
/// cells, so its rows are not this qipp's (`start_image` is what differs).
pub fn manifest_difference(a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    let legacy = |m: &serde_json::Value| m.get("spec").is_none();
    if legacy(a) != legacy(b) {
        return Some("start_image (a folder of a qipp before specs imaged the start cells)".into());
    }
    let fields = |m: &serde_json::Value| -> BTreeMap<String, serde_json::Value> {
        m.as_object()
            .map(|o| {
                o.iter()
                    .filter(|(k, _)| k.as_str() != "spec_file")
                    .map(|(k, v)| (k.clone(), v.clone()))
                    .collect()
            })
            .unwrap_or_default()
    };
    let (fa, fb) = (fields(a), fields(b));
    let names: std::collections::BTreeSet<&String> = fa.keys().chain(fb.keys()).collect();
    let differs = names
        .into_iter()
        .find(|k| fa.get(*k) != fb.get(*k))
        .cloned();
    differs
}

/// Refuses a folder whose study.json describes another study (an earlier run of
/// another spec or other settings): resuming it would mix two studies' rows.
fn check_same_study(out: &Path, manifest: &serde_json::Value) -> Result<(), StudyError> {
    let path = out.join("study.json");
    if !path.exists() {
        return Ok(());
    }
    let old = read_manifest(out)?;
    match manifest_difference(&old, manifest) {
        Some(what) => Err(StudyError::OtherStudy { path, what }),
        None => Ok(()),
    }
}

/// How a caller watches and stops a running study (the CLI does neither).
#[derive(Debug, Clone, Default)]
pub struct Control {
    /// Set it to stop: workers start no new mission, those in flight finish and are
    /// journaled, and the study returns [`StudyError::Stopped`] without writing runs.csv.
    pub stop: Arc<AtomicBool>,
    /// Missions to run in this call, then missions finished (set as they finish).
    pub progress: Option<Arc<(AtomicUsize, AtomicUsize)>>,
}

/// Runs a study: the missions not yet in its journal, then runs.csv, stats.csv and
/// (unless a shard or asked not to) the figures and report.
pub fn run(a: &StudyConfig) -> Result<(), StudyError> {
    run_with(a, &Control::default())
}

/// [`run`], watched and stoppable by `control` (which, when it takes the progress,
/// draws no progress bar of its own).
pub fn run_with(a: &StudyConfig, control: &Control) -> Result<(), StudyError> {
    let plan = &a.plan;
    let mut unique: Vec<Key> = Vec::new();
    let mut seen = HashSet::new();
    for (_, k) in &plan.rows {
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
    // Every mission's settings before anything is written.
    let mut setups: HashMap<Key, MissionSetup> = HashMap::new();
    for k in &mine {
        let s = (plan.resolve)(k).map_err(|e| StudyError::Setting(Box::new(k.clone()), e))?;
        setups.insert(k.clone(), s);
    }
    check_same_study(&a.out, &plan.manifest)?;
    create_dir_writable(&a.out)?;
    write_atomic(
        &a.out.join("study.json"),
        plan.manifest.to_string().as_bytes(),
    )?;
    let journal_path = a.out.join("journal.csv");
    let done = read_journal(&journal_path, &plan.columns);
    let mut todo: Vec<(Key, MissionSetup)> = mine
        .iter()
        .filter(|k| !done.contains_key(k))
        .map(|k| (k.clone(), setups[k].clone()))
        .collect();
    // Longest first, so that no worker is left with a long mission at the end (the
    // results do not depend on the order).
    todo.sort_by_key(|(_, s)| std::cmp::Reverse(planning_steps(s)));
    eprintln!(
        "qipp study: {} rows, {} missions ({} in this shard), {} already done, {} to run",
        plan.rows.len(),
        unique.len(),
        mine.len(),
        mine.len() - todo.len(),
        todo.len()
    );
    let lake_fields = lake_fields(&todo, &a.fields, &a.load)?;
    run_missions(
        &todo,
        &a.fields,
        &lake_fields,
        &journal_path,
        a.jobs,
        control,
    )?;
    let done = read_journal(&journal_path, &plan.columns);
    if control.stop.load(Ordering::SeqCst) && mine.iter().any(|k| !done.contains_key(k)) {
        return Err(StudyError::Stopped {
            journal: journal_path,
            done: done.len(),
        });
    }
    let mine: HashSet<&Key> = mine.iter().collect();
    let my_rows: Vec<(String, Key)> = plan
        .rows
        .iter()
        .filter(|(_, k)| mine.contains(k))
        .cloned()
        .collect();
    finish(
        &a.out,
        plan,
        &my_rows,
        &done,
        &a.fields,
        a.figures && a.shard.is_none(),
    )
}

/// A dataset on a lake's raster: spec and pixels.
type LakeField = (String, (usize, usize));

/// The fields of the missions on lakes other than the paper's: every dataset they name
/// loaded once on each lake's raster.
fn lake_fields(
    todo: &[(Key, MissionSetup)],
    fields: &BTreeMap<String, Field>,
    load: &crate::dataset::LoadOptions,
) -> Result<BTreeMap<LakeField, Field>, StudyError> {
    let mut out = BTreeMap::new();
    for (key, setup) in todo {
        let px = setup.lake.pixels();
        let paper = fields.get(&key.dataset).is_some_and(|f| (f.nx, f.ny) == px);
        let k = (key.dataset.clone(), px);
        if !paper && !out.contains_key(&k) {
            let f = crate::dataset::load(&key.dataset, load, px.0, px.1)
                .map_err(StudyError::Dataset)?;
            out.insert(k, f);
        }
    }
    Ok(out)
}

fn run_missions(
    todo: &[(Key, MissionSetup)],
    fields: &BTreeMap<String, Field>,
    lake_fields: &BTreeMap<LakeField, Field>,
    journal: &Path,
    jobs: Option<usize>,
    control: &Control,
) -> Result<(), StudyError> {
    if let Some(p) = &control.progress {
        p.0.store(todo.len(), Ordering::SeqCst);
    }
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
    let bar = if control.progress.is_none() && std::io::IsTerminal::is_terminal(&std::io::stderr())
    {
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
    let next = AtomicUsize::new(0);
    let workers = pool.current_num_threads();
    pool.scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|_| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some((key, setup)) = todo.get(i) else {
                    break;
                };
                if failure.lock().map(|f| f.is_some()).unwrap_or(true)
                    || control.stop.load(Ordering::SeqCst)
                {
                    break;
                }
                let res = (|| -> Result<Outcome, StudyError> {
                    let px = setup.lake.pixels();
                    let field = fields
                        .get(&key.dataset)
                        .filter(|f| (f.nx, f.ny) == px)
                        .or_else(|| lake_fields.get(&(key.dataset.clone(), px)))
                        .ok_or_else(|| StudyError::NoDataset(key.dataset.clone()))?;
                    let r = fly(field, setup)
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
                        gp_rmse: r.gp_rmse(),
                        plan_ms_median: med,
                        estimates: crate::estimates::Columns::of(&r.estimates),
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
                        if let Some(p) = &control.progress {
                            p.1.fetch_add(1, Ordering::SeqCst);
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
    plan: &StudyPlan,
    rows: &[(String, Key)],
    done: &HashMap<Key, Outcome>,
    fields: &BTreeMap<String, Field>,
    figures: bool,
) -> Result<(), StudyError> {
    let mut text = runs_header(&plan.columns);
    text.push('\n');
    let mut full: Vec<Row> = Vec::new();
    let mut missing = 0;
    for (exp, key) in rows {
        match done.get(key) {
            Some(outcome) => {
                let row = Row {
                    experiment: exp.clone(),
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
    let comparisons = crate::analysis::compare(&full, &plan.compares);
    write_atomic(
        &out.join("stats.csv"),
        crate::analysis::stats_csv(
            &comparisons,
            &crate::analysis::scope_columns(&plan.compares),
        )
        .as_bytes(),
    )?;
    if figures {
        let report = if plan.findings {
            let figs = crate::analysis::figures(out, &full, &comparisons, fields, plan)?;
            crate::analysis::report(&full, &comparisons, &plan.compares, &figs, &plan.flight)
        } else {
            crate::axis_report::write(out, &full, &comparisons, plan)?
        };
        write_atomic(&out.join("report.md"), report.as_bytes())?;
    }
    eprintln!("qipp study: wrote {}", out.display());
    Ok(())
}

/// Joins the journals of shard folders of one study and writes the merged runs, stats
/// and (if asked) figures and report.
pub fn merge(a: &MergeConfig) -> Result<(), StudyError> {
    let plan = &a.plan;
    let mut done: HashMap<Key, Outcome> = HashMap::new();
    for d in &a.dirs {
        let j = d.join("journal.csv");
        if !j.exists() {
            return Err(StudyError::NotAStudyFolder(d.clone()));
        }
        done.extend(read_journal(&j, &plan.columns));
    }
    create_dir_writable(&a.out)?;
    let rows: Vec<(String, Key)> = plan
        .rows
        .iter()
        .filter(|(_, k)| done.contains_key(k))
        .cloned()
        .collect();
    write_atomic(
        &a.out.join("study.json"),
        plan.manifest.to_string().as_bytes(),
    )?;
    // A merged journal, so the merged folder can itself be resumed or merged again.
    let mut j = String::new();
    let mut keys: Vec<&Key> = done.keys().collect();
    keys.sort();
    for k in keys {
        j.push_str(&journal_line(k, &done[k]));
        j.push('\n');
    }
    write_atomic(&a.out.join("journal.csv"), j.as_bytes())?;
    finish(&a.out, plan, &rows, &done, &a.fields, a.figures)
}
