//! A study: the missions of a plan (a spec's experiments over every dataset and
//! quantile set, K seeds each; the paper's Table I is one such spec), run in parallel,
//! then the one-sided Wilcoxon comparisons, box plots and a report.
//!
//! # Durability and determinism
//! Every finished mission is appended at once, as one line, to `DIR/journal.csv`
//! (flushed and synced), so a study killed at any moment loses no finished mission. The
//! next start reads it as bytes ([`crate::journal`]): every whole, readable row is
//! kept, a torn or unreadable line is moved to `DIR/journal.bad` (and said) and its
//! mission runs again. Rerunning the same command keeps the finished missions and runs
//! only the rest. One process at a time writes a folder ([`crate::folder_lock`]). `DIR/runs.csv` is then
//! written (atomically) in the canonical order of the study's enumeration, so it is
//! byte-identical whatever `--jobs` or interruptions, wall-time columns aside.
//! `--shard I/N` runs only the missions whose index in the enumeration is `I - 1`
//! modulo `N` (study.json records `I/N`); `qipp merge` joins shards' journals and
//! refuses unless every mission of the study is there (or `--partial`).

use crate::analysis::FiguresError;
use crate::dataset::{DatasetError, Field};
use crate::folder_lock::{self, FolderLock, LockError};
use crate::journal::{self, Journal};
use crate::mission::{fly, MissionError, MissionSetup};
use crate::output::{create_dir_writable, write_atomic, OutputError};
use crate::quantile_set::NamedQuantiles;
use crate::read_capped::{read_capped, read_capped_text, ReadError};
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
    /// Merge what there is when missions are missing (the report says which), instead
    /// of refusing.
    pub partial: bool,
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
    /// A file could not be read whole.
    Read(ReadError),
    /// The folder is another process's.
    Lock(LockError),
    /// The folder holds finished rows but no study.json.
    NoManifest(PathBuf),
    /// The folder holds another shard of the study.
    OtherShard {
        /// The manifest.
        path: PathBuf,
        /// The shard it holds.
        held: String,
        /// The shard this run is.
        this: String,
    },
    /// runs.csv holds more rows than this run would write.
    FewerRows {
        /// runs.csv.
        path: PathBuf,
        /// Its rows.
        held: usize,
        /// This run's rows.
        this: usize,
    },
    /// Two folders hold different results for one mission.
    Conflict {
        /// The mission.
        key: Box<Key>,
        /// One folder.
        a: PathBuf,
        /// The other.
        b: PathBuf,
    },
    /// One shard index given in two folders.
    ShardTwice {
        /// `I/N`.
        shard: String,
        /// The first folder.
        a: PathBuf,
        /// The second.
        b: PathBuf,
    },
    /// Shards of two splits (`--shard I/N` with different N).
    ShardCounts {
        /// A folder and its N.
        a: (PathBuf, usize),
        /// Another and its N.
        b: (PathBuf, usize),
    },
    /// A merge lacks missions (what, in words).
    Incomplete(String),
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
            Self::Read(e) => write!(f, "{e}"),
            Self::Lock(e) => write!(f, "{e}"),
            Self::NoManifest(d) => write!(
                f,
                "{}: finished rows but no study.json, so the settings they flew are unknown: put study.json back, or use another folder",
                d.display()
            ),
            Self::OtherShard { path, held, this } => write!(
                f,
                "{}: holds {held} of this study, this run is {this}: give each shard its own folder",
                path.display()
            ),
            Self::FewerRows { path, held, this } => write!(
                f,
                "{}: holds {held} rows, this run has only {this}: kept as it is (were finished rows lost from journal.csv?)",
                path.display()
            ),
            Self::Conflict { key, a, b } => write!(
                f,
                "{} and {} hold different results for one mission ({}): shards of different qipp builds?",
                a.display(),
                b.display(),
                key.describe()
            ),
            Self::ShardTwice { shard, a, b } => write!(
                f,
                "shard {shard} given twice: {} and {}",
                a.display(),
                b.display()
            ),
            Self::ShardCounts { a, b } => write!(
                f,
                "{} is a shard of {} and {} of {}: merge the shards of one split",
                a.0.display(),
                a.1,
                b.0.display(),
                b.1
            ),
            Self::Incomplete(what) => write!(
                f,
                "{what}: give every shard's folder (an unfinished shard: rerun its command), or --partial to merge what there is"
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
pub(crate) fn journal_line(key: &Key, o: &Outcome) -> String {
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
pub(crate) fn parse_mission(line: &str, columns: &[String]) -> Option<(Key, Outcome)> {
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

/// Most bytes a journal or runs.csv may hold (at about 150 bytes a line, several times
/// [`crate::spec::MAX_ROWS`] missions).
pub const MAX_JOURNAL_BYTES: u64 = 1 << 30;

/// Reads the journal (or runs.csv) at `path` of a study with these columns; a missing
/// file holds nothing.
pub fn read_journal(path: &Path, columns: &[String]) -> Result<Journal, StudyError> {
    match read_capped(path, MAX_JOURNAL_BYTES, "a study journal") {
        Ok(bytes) => Ok(journal::parse(&bytes, columns)),
        Err(ReadError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
            Ok(Journal::default())
        }
        Err(e) => Err(StudyError::Read(e)),
    }
}

/// The journal of the study folder `out`, made whole before a run: unreadable lines
/// are appended to `journal.bad` (and said), rows of runs.csv the journal lacks are
/// taken back into it, and the journal is rewritten with only its readable rows.
fn recover_journal(out: &Path, columns: &[String]) -> Result<Journal, StudyError> {
    let path = out.join("journal.csv");
    let mut j = read_journal(&path, columns)?;
    let runs = read_journal(&out.join("runs.csv"), columns)?;
    let mut taken = 0;
    let mut runs_done: Vec<(&Key, &Outcome)> = runs.done.iter().collect();
    runs_done.sort_by(|a, b| a.0.cmp(b.0));
    for (k, o) in runs_done {
        taken += usize::from(j.add(k, o));
    }
    if j.bad.is_empty() && taken == 0 {
        return Ok(j);
    }
    if !j.bad.is_empty() {
        let bad_path = out.join("journal.bad");
        let mut set_aside = Vec::new();
        for (_, line) in &j.bad {
            set_aside.extend_from_slice(line);
            set_aside.push(b'\n');
        }
        let appended = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&bad_path)
            .and_then(|mut f| f.write_all(&set_aside).and_then(|_| f.sync_all()));
        appended.map_err(|source| StudyError::Journal {
            path: bad_path.clone(),
            action: "append",
            source,
        })?;
        let n = j.bad.len();
        eprintln!(
            "qipp study: {}: {n} line{} not readable (line {}) set aside in {}; any mission they held runs again",
            path.display(),
            if n == 1 { "" } else { "s" },
            j.bad_lines(8),
            bad_path.display()
        );
    }
    if taken > 0 {
        eprintln!(
            "qipp study: {}: {taken} finished mission{} taken back from runs.csv",
            path.display(),
            if taken == 1 { "" } else { "s" }
        );
    }
    write_atomic(&path, &j.kept)?;
    j.bad.clear();
    Ok(j)
}

/// Most bytes a study.json may hold (it holds its spec: [`crate::spec::MAX_SPEC_BYTES`]).
pub const MAX_MANIFEST_BYTES: u64 = 2 * crate::spec::MAX_SPEC_BYTES;

/// Reads a folder's study.json.
pub fn read_manifest(dir: &Path) -> Result<serde_json::Value, StudyError> {
    let path = dir.join("study.json");
    let text =
        read_capped_text(&path, MAX_MANIFEST_BYTES, "a study.json").map_err(|e| match e {
            ReadError::Io { source, .. } => StudyError::ManifestRead(path.clone(), source),
            other => StudyError::Read(other),
        })?;
    serde_json::from_str(&text).map_err(|e| StudyError::Manifest(path, e))
}

/// The manifest field by which two differ (`spec_file`, where the spec was read
/// from, and `shard`, the slice a folder ran, aside), or `None` if they describe the same study. A study.json of a qipp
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
                    .filter(|(k, _)| !matches!(k.as_str(), "spec_file" | "shard"))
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

/// `manifest` with the shard it runs (`"I/N"`, or null for the whole study).
fn with_shard(manifest: &serde_json::Value, shard: Option<(usize, usize)>) -> serde_json::Value {
    let mut m = manifest.clone();
    if let Some(o) = m.as_object_mut() {
        let s = shard.map_or(serde_json::Value::Null, |(i, n)| format!("{i}/{n}").into());
        o.insert("shard".into(), s);
    }
    m
}

/// The shard a study.json records: `Some(None)` for a whole study, `None` if it
/// records none (a qipp before shards were recorded) or one that does not read.
fn shard_of(manifest: &serde_json::Value) -> Option<Option<(usize, usize)>> {
    match manifest.get("shard")? {
        serde_json::Value::Null => Some(None),
        serde_json::Value::String(s) => {
            let (i, n) = s.split_once('/')?;
            let (i, n) = (i.parse().ok()?, n.parse().ok()?);
            (1 <= i && i <= n).then_some(Some((i, n)))
        }
        _ => None,
    }
}

/// A shard as a user reads it.
fn shard_text(shard: Option<(usize, usize)>) -> String {
    shard.map_or("the whole study".into(), |(i, n)| format!("shard {i}/{n}"))
}

/// Refuses a folder whose study.json describes another study (an earlier run of
/// another spec or other settings) or another shard of it: resuming it would mix two
/// studies' rows. A folder with finished rows but no study.json is refused too: what
/// its rows flew is unknown.
fn check_same_study(out: &Path, manifest: &serde_json::Value) -> Result<(), StudyError> {
    let path = out.join("study.json");
    if !path.exists() {
        let has_rows = ["journal.csv", "runs.csv"]
            .iter()
            .any(|f| std::fs::metadata(out.join(f)).is_ok_and(|m| m.len() > 0));
        return match has_rows {
            true => Err(StudyError::NoManifest(out.to_path_buf())),
            false => Ok(()),
        };
    }
    let old = read_manifest(out)?;
    if let Some(what) = manifest_difference(&old, manifest) {
        return Err(StudyError::OtherStudy { path, what });
    }
    match (shard_of(&old), shard_of(manifest)) {
        (Some(a), Some(b)) if a != b => Err(StudyError::OtherShard {
            path,
            held: shard_text(a),
            this: shard_text(b),
        }),
        _ => Ok(()),
    }
}

/// The study's missions (each key once), in the order of its rows: mission `i` is in
/// shard `i % N + 1` of `N`.
fn missions(plan: &StudyPlan) -> Vec<Key> {
    let mut unique: Vec<Key> = Vec::new();
    let mut seen = HashSet::new();
    for (_, k) in &plan.rows {
        if seen.insert(k) {
            unique.push(k.clone());
        }
    }
    unique
}

/// Creates and locks the output folder for this process, refusing a folder in use or
/// another study's (checked before anything is created in it, and again under the
/// lock), and writes its study.json.
fn claim_folder(out: &Path, manifest: &serde_json::Value) -> Result<FolderLock, StudyError> {
    if out.is_dir() {
        folder_lock::check_free(out).map_err(StudyError::Lock)?;
    }
    check_same_study(out, manifest)?;
    create_dir_writable(out)?;
    let lock = folder_lock::lock(out).map_err(StudyError::Lock)?;
    check_same_study(out, manifest)?;
    write_atomic(&out.join("study.json"), manifest.to_string().as_bytes())?;
    Ok(lock)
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
    let unique = missions(plan);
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
    let _lock = claim_folder(&a.out, &with_shard(&plan.manifest, a.shard))?;
    let journal_path = a.out.join("journal.csv");
    let done = recover_journal(&a.out, &plan.columns)?.done;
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
    let done = read_journal(&journal_path, &plan.columns)?.done;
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
        None,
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
    // The journal ends in a line end: `recover_journal` left only whole lines.
    let file = Mutex::new(file);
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

/// Writes runs.csv (canonical order), stats.csv, figures and the report (`note`, if
/// any, at its top). A runs.csv with more rows than this one is never written over.
fn finish(
    out: &Path,
    plan: &StudyPlan,
    rows: &[(String, Key)],
    done: &HashMap<Key, Outcome>,
    fields: &BTreeMap<String, Field>,
    figures: bool,
    note: Option<&str>,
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
    let runs_path = out.join("runs.csv");
    let held = read_journal(&runs_path, &plan.columns)?.rows;
    if held > full.len() {
        return Err(StudyError::FewerRows {
            path: runs_path,
            held,
            this: full.len(),
        });
    }
    write_atomic(&runs_path, text.as_bytes())?;
    if missing > 0 && note.is_none() {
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
        let report = match note {
            Some(n) => format!("> **{n}**\n\n{report}"),
            None => report,
        };
        write_atomic(&out.join("report.md"), report.as_bytes())?;
    }
    eprintln!("qipp study: wrote {}", out.display());
    Ok(())
}

/// Whether two runs of one mission gave the same result (wall time aside).
fn same_outcome(a: &Outcome, b: &Outcome) -> bool {
    a.rmse.to_bits() == b.rmse.to_bits()
        && a.measurements == b.measurements
        && a.gp_rmse.to_bits() == b.gp_rmse.to_bits()
}

/// What a merge lacks, in words: how many missions, and which shards (not given, or
/// given but unfinished) they belong to. `n` is the shards' count, if they record one;
/// `given` the folder of each shard index given.
fn describe_missing(
    missing: &[usize],
    total: usize,
    n: Option<usize>,
    given: &BTreeMap<usize, PathBuf>,
) -> String {
    let mut s = format!("{} of {total} missions missing", missing.len());
    let Some(n) = n else {
        return s;
    };
    let mut per_shard: BTreeMap<usize, usize> = BTreeMap::new();
    for &i in missing {
        *per_shard.entry(i % n + 1).or_default() += 1;
    }
    let parts: Vec<String> = per_shard
        .iter()
        .map(|(&i, &k)| match given.get(&i) {
            Some(d) => format!("shard {i}/{n} ({}) is unfinished, {k} missing", d.display()),
            None => format!("shard {i}/{n} not given ({k} missions)"),
        })
        .collect();
    s.push_str(": ");
    s.push_str(&parts.join("; "));
    s
}

/// Joins the journals of shard folders of one study and writes the merged runs, stats
/// and (if asked) figures and report. Every mission of the study must be there, exactly
/// once, unless `partial`.
pub fn merge(a: &MergeConfig) -> Result<(), StudyError> {
    let plan = &a.plan;
    let manifest = with_shard(&plan.manifest, None);
    let out_canon = a.out.canonicalize().ok();
    let mut done: HashMap<Key, (Outcome, usize)> = HashMap::new();
    let mut counts: BTreeMap<usize, PathBuf> = BTreeMap::new();
    let mut given: BTreeMap<usize, PathBuf> = BTreeMap::new();
    for (di, d) in a.dirs.iter().enumerate() {
        let j = d.join("journal.csv");
        if !j.exists() {
            return Err(StudyError::NotAStudyFolder(d.clone()));
        }
        if d.canonicalize().ok() != out_canon || out_canon.is_none() {
            folder_lock::check_free(d).map_err(StudyError::Lock)?;
        }
        if let Some(Some((i, n))) = shard_of(&read_manifest(d)?) {
            counts.entry(n).or_insert_with(|| d.clone());
            if let Some(first) = given.insert(i, d.clone()) {
                return Err(StudyError::ShardTwice {
                    shard: format!("{i}/{n}"),
                    a: first,
                    b: d.clone(),
                });
            }
        }
        let journal = read_journal(&j, &plan.columns)?;
        if !journal.bad.is_empty() {
            eprintln!(
                "qipp merge: {}: {} lines not readable (line {}), not merged",
                j.display(),
                journal.bad.len(),
                journal.bad_lines(8)
            );
        }
        for (k, o) in journal.done {
            match done.get(&k) {
                Some((prev, pi)) if !same_outcome(prev, &o) => {
                    return Err(StudyError::Conflict {
                        key: Box::new(k),
                        a: a.dirs[*pi].clone(),
                        b: d.clone(),
                    })
                }
                Some(_) => {}
                None => {
                    done.insert(k, (o, di));
                }
            }
        }
    }
    if counts.len() > 1 {
        let mut it = counts.iter();
        let ((n1, d1), (n2, d2)) = (it.next().expect("2"), it.next().expect("2"));
        return Err(StudyError::ShardCounts {
            a: (d1.clone(), *n1),
            b: (d2.clone(), *n2),
        });
    }
    let n = counts.keys().next().copied();
    let unique = missions(plan);
    let missing: Vec<usize> = (0..unique.len())
        .filter(|&i| !done.contains_key(&unique[i]))
        .collect();
    let note = if missing.is_empty() {
        None
    } else {
        let what = describe_missing(&missing, unique.len(), n, &given);
        if !a.partial {
            return Err(StudyError::Incomplete(what));
        }
        eprintln!("qipp merge: partial: {what}");
        Some(format!(
            "Partial merge: {what}. The statistics and figures are for the rows here; missing.csv lists the rows missing."
        ))
    };
    let _lock = claim_folder(&a.out, &manifest)?;
    let done: HashMap<Key, Outcome> = done.into_iter().map(|(k, (o, _))| (k, o)).collect();
    let missing_path = a.out.join("missing.csv");
    if note.is_some() {
        let mut m = csv_line(
            ["experiment", "dataset", "quantiles"]
                .into_iter()
                .map(String::from)
                .chain(plan.columns.iter().cloned())
                .chain(["seed".to_string()]),
        );
        m.push('\n');
        for (e, k) in plan.rows.iter().filter(|(_, k)| !done.contains_key(k)) {
            let fields = [e.clone(), k.dataset.clone(), k.quantiles.name().to_string()];
            m.push_str(&csv_line(
                fields
                    .into_iter()
                    .chain(k.settings.iter().map(|(_, v)| v.0.clone()))
                    .chain([k.seed.to_string()]),
            ));
            m.push('\n');
        }
        write_atomic(&missing_path, m.as_bytes())?;
    } else if missing_path.exists() {
        std::fs::remove_file(&missing_path)
            .map_err(|e| StudyError::Output(OutputError::Write(missing_path.clone(), e)))?;
    }
    let rows: Vec<(String, Key)> = plan
        .rows
        .iter()
        .filter(|(_, k)| done.contains_key(k))
        .cloned()
        .collect();
    // A merged journal, so the merged folder can itself be resumed or merged again.
    let mut j = String::new();
    let mut keys: Vec<&Key> = done.keys().collect();
    keys.sort();
    for k in keys {
        j.push_str(&journal_line(k, &done[k]));
        j.push('\n');
    }
    write_atomic(&a.out.join("journal.csv"), j.as_bytes())?;
    finish(
        &a.out,
        plan,
        &rows,
        &done,
        &a.fields,
        a.figures,
        note.as_deref(),
    )
}
