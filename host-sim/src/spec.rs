//! A study described as data: a TOML file naming its datasets, quantile sets, seeds and
//! experiments, each a cross product of axes over fixed settings, with the comparisons
//! to test. Settings are named as `qipp run` names them; which names exist, their
//! defaults and what a value means are the [`Catalog`]'s (the CLI's `qipp run` flags),
//! so the spec, the docs and `qipp run --help` cannot drift apart.
//!
//! Every error is one [`SpecError`]: the file, the line and the key, and the problem,
//! found before anything runs.
//!
//! ```toml
//! name = "c-sweep"
//! seeds = 10
//! datasets = ["st-clair"]
//! quantiles = ["quartiles", "extrema"]
//! [fixed]
//! budget = 15
//! [axes]
//! robots = [1, 4]
//! variance_weight = [0.001, 0.01, 0.1]
//! [[compare]]
//! axis = "variance_weight"
//! pairs = [[0.01, 0.001], [0.01, 0.1]]
//! by = ["robots"]
//! ```
//!
//! An axis value may carry other settings that go with it, e.g. Table I's
//! `comm = ["none", { value = "partitioned", spread = 1 }]`: those settings are set for
//! its rows and left out of the pairing. A comparison's `where` keeps only rows whose
//! axes have the values given.

use crate::dataset::{self, Field, LoadOptions};
use crate::mission::MissionSetup;
use crate::quantile_set::NamedQuantiles;
use crate::study::{CompareSpec, Key, SettingValue};
use qipp_core::geometry::Workspace;
use std::collections::BTreeMap;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// The paper's Table I as a spec (`studies/paper-table-1.toml`), built into the binary.
pub const PAPER_TABLE_1: &str = include_str!("../../studies/paper-table-1.toml");

/// Most bytes a spec file may hold.
pub const MAX_SPEC_BYTES: u64 = 16 << 20;

/// Most rows (experiment x dataset x quantile set x seed x axis combination) a study
/// may have: about 1 KB of memory each before a mission runs, and far more missions
/// than one machine flies (Table I has 3,600). A larger study is refused before
/// anything is built.
pub const MAX_ROWS: u64 = 250_000;

/// The longest study or experiment name, in characters (it names files).
pub const MAX_NAME_LEN: usize = 100;

/// How [`PAPER_TABLE_1`] is named in errors and study.json.
pub const PAPER_TABLE_1_FILE: &str = "studies/paper-table-1.toml";

/// What a spec can name and how a set of settings becomes a mission.
pub trait Catalog {
    /// The canonical name (`_`-separated) of the setting `key` names (with `-` or `_`),
    /// or why it names none.
    fn setting(&self, key: &str) -> Result<String, String>;
    /// Where the setting's column goes in runs.csv (smaller first).
    fn position(&self, name: &str) -> usize;
    /// The value a mission has unless the spec sets it.
    fn base_value(&self, name: &str) -> String;
    /// The mission of these settings over the base ones (dataset, quantiles and seed
    /// aside), or why not, naming the setting.
    fn resolve(&self, settings: &[(String, String)]) -> Result<MissionSetup, String>;
}

/// A bad spec: where and what.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError {
    /// The spec file as the user named it.
    pub file: String,
    /// 1-based line (0: not from a line of the file, e.g. a flag's override).
    pub line: usize,
    /// The key (dotted path) at fault.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for SpecError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}: {}", self.file, self.key, self.message)
        } else {
            write!(
                f,
                "{}:{}: {}: {}",
                self.file, self.line, self.key, self.message
            )
        }
    }
}

impl std::error::Error for SpecError {}

/// One value of an axis: its text and the settings that come with it.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisValue {
    /// The value (canonical text).
    pub value: String,
    /// Settings set for this value's rows, by canonical name.
    pub carries: Vec<(String, String)>,
    /// Its line.
    pub line: usize,
}

/// An axis: a setting and its values, in the order given.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Canonical setting name.
    pub setting: String,
    /// Its values.
    pub values: Vec<AxisValue>,
    /// The line of its key.
    pub line: usize,
}

/// A `[[compare]]` table.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareTable {
    /// Name in stats.csv (the experiment's name unless given).
    pub name: String,
    /// The compared axis.
    pub axis: String,
    /// `(a, b)`: H1 error under b < error under a.
    pub pairs: Vec<(String, String)>,
    /// Axes also compared per value.
    pub by: Vec<String>,
    /// Also compared in each dataset x quantile-set cell (pooled over `by`, and per
    /// value of each `by` axis within the cell).
    pub cells: bool,
    /// Only rows whose axes have these values.
    pub filter: Vec<(String, Vec<String>)>,
}

/// An `[[experiment]]` (or the whole file when it has none).
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentSpec {
    /// Name (runs.csv's experiment column).
    pub name: String,
    /// Fixed settings (the file's top-level ones included).
    pub fixed: Vec<(String, String)>,
    /// Where each fixed setting is: (line, dotted key), for errors.
    pub fixed_at: Vec<(usize, String)>,
    /// Axes, outermost first.
    pub axes: Vec<Axis>,
    /// Comparisons.
    pub compares: Vec<CompareTable>,
    /// Line of its table (1 for a file without experiments).
    pub line: usize,
    /// Its keys' prefix in errors (`experiment[2].`, or empty).
    pub path: String,
}

/// A parsed spec.
#[derive(Debug, Clone)]
pub struct Spec {
    /// The file as named (for errors and study.json).
    pub file: String,
    /// Its text.
    pub text: String,
    /// Study name.
    pub name: String,
    /// Seeds per setting.
    pub seeds: u64,
    /// Datasets with their lines.
    pub datasets: Vec<(String, usize)>,
    /// Quantile sets.
    pub quantiles: Vec<NamedQuantiles>,
    /// Experiments in file order.
    pub experiments: Vec<ExperimentSpec>,
}

/// Turns a TOML value into a setting's text: strings as given, numbers as Rust prints
/// them (so `1.0` and `1` are the same value, and the text reads back to the same f64),
/// booleans as `true`/`false`.
fn scalar_text(v: &DeValue<'_>) -> Option<String> {
    match v {
        DeValue::String(s) => Some(s.to_string()),
        DeValue::Integer(i) => {
            let digits = i.as_str().replace('_', "");
            let digits = digits
                .trim_start_matches('+')
                .trim_start_matches("0x")
                .trim_start_matches("0o")
                .trim_start_matches("0b");
            i64::from_str_radix(digits, i.radix())
                .ok()
                .map(|n| n.to_string())
        }
        DeValue::Float(f) => f
            .as_str()
            .replace('_', "")
            .parse::<f64>()
            .ok()
            .map(|x| x.to_string()),
        DeValue::Boolean(b) => Some(b.to_string()),
        _ => None,
    }
}

fn type_name(v: &DeValue<'_>) -> &'static str {
    match v {
        DeValue::String(_) => "a string",
        DeValue::Integer(_) => "an integer",
        DeValue::Float(_) => "a float",
        DeValue::Boolean(_) => "a boolean",
        DeValue::Datetime(_) => "a date",
        DeValue::Array(_) => "an array",
        DeValue::Table(_) => "a table",
    }
}

/// The parser's state: the file and its text, for errors.
struct Parser<'a> {
    file: &'a str,
    text: &'a str,
    catalog: &'a dyn Catalog,
    /// The byte offset of every line end of `text`, so that a span's line is a binary
    /// search (an axis of 10^5 values is not a quadratic count).
    line_ends: Vec<usize>,
}

/// What a value means, for the duplicate check: numbers by value, also each side of a
/// `WxH` pair (`1` and `"01"`, `80x60` and `80.0x60.0` are one value); other text as
/// written.
fn same_value(v: &str) -> String {
    let parts: Option<Vec<f64>> = v.split('x').map(|p| p.trim().parse().ok()).collect();
    match parts {
        Some(nums) if !v.trim().is_empty() => nums
            .iter()
            .map(|n| format!("{n}"))
            .collect::<Vec<_>>()
            .join("x"),
        _ => v.to_string(),
    }
}

/// A fixed setting as parsed: name, value, line, dotted key.
type FixedEntry = (String, String, usize, String);

type Entry<'i> = (
    &'i Spanned<toml::de::DeString<'i>>,
    &'i Spanned<DeValue<'i>>,
);

impl<'a> Parser<'a> {
    fn line(&self, span: std::ops::Range<usize>) -> usize {
        let end = span.start.min(self.text.len());
        self.line_ends.partition_point(|&p| p < end) + 1
    }

    fn error(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        message: impl Into<String>,
    ) -> SpecError {
        SpecError {
            file: self.file.to_string(),
            line: self.line(span),
            key: key.to_string(),
            message: message.into(),
        }
    }

    /// The table at `v`, or a wrong-type error for `key`.
    fn table<'i>(
        &self,
        v: &'i Spanned<DeValue<'i>>,
        key: &str,
    ) -> Result<&'i DeTable<'i>, SpecError> {
        match v.get_ref() {
            DeValue::Table(t) => Ok(t),
            other => Err(self.error(
                v.span(),
                key,
                format!("want a table, got {}", type_name(other)),
            )),
        }
    }

    fn array<'i>(
        &self,
        v: &'i Spanned<DeValue<'i>>,
        key: &str,
    ) -> Result<&'i [Spanned<DeValue<'i>>], SpecError> {
        match v.get_ref() {
            DeValue::Array(a) => Ok(a),
            other => Err(self.error(
                v.span(),
                key,
                format!("want an array, got {}", type_name(other)),
            )),
        }
    }

    fn string(&self, v: &Spanned<DeValue<'_>>, key: &str) -> Result<String, SpecError> {
        match v.get_ref() {
            DeValue::String(s) => Ok(s.to_string()),
            other => Err(self.error(
                v.span(),
                key,
                format!("want a string, got {}", type_name(other)),
            )),
        }
    }

    /// A study's or experiment's name: it names files and folders (study.json, a shard's
    /// folder), so it must be one: 1 to [`MAX_NAME_LEN`] letters, digits, `-`, `_` or `.`,
    /// not starting with `.`.
    fn file_name(&self, v: &Spanned<DeValue<'_>>, key: &str) -> Result<String, SpecError> {
        let s = self.string(v, key)?;
        let ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
        if s.is_empty() || s.len() > MAX_NAME_LEN || s.starts_with('.') || !s.chars().all(ok) {
            let shown: String = s.chars().take(40).collect();
            let more = if s.chars().count() > 40 { "..." } else { "" };
            return Err(self.error(
                v.span(),
                key,
                format!(
                    "\"{shown}{more}\" ({} characters) cannot name a file: use 1 to \
                     {MAX_NAME_LEN} letters, digits, '-', '_' or '.', not starting with '.'",
                    s.chars().count()
                ),
            ));
        }
        Ok(s)
    }

    /// A non-empty array of strings.
    fn strings(
        &self,
        v: &Spanned<DeValue<'_>>,
        key: &str,
    ) -> Result<Vec<(String, usize)>, SpecError> {
        let a = self.array(v, key)?;
        if a.is_empty() {
            return Err(self.error(v.span(), key, "empty: give at least one"));
        }
        a.iter()
            .map(|x| Ok((self.string(x, key)?, self.line(x.span()))))
            .collect()
    }

    /// A setting's value (a scalar).
    fn value(&self, v: &Spanned<DeValue<'_>>, key: &str) -> Result<String, SpecError> {
        scalar_text(v.get_ref()).ok_or_else(|| {
            self.error(
                v.span(),
                key,
                format!(
                    "want a string, number or boolean, got {}",
                    type_name(v.get_ref())
                ),
            )
        })
    }

    /// The setting a key names.
    fn setting(
        &self,
        k: &Spanned<toml::de::DeString<'_>>,
        path: &str,
    ) -> Result<String, SpecError> {
        self.catalog
            .setting(k.get_ref())
            .map_err(|m| self.error(k.span(), &format!("{path}{}", k.get_ref()), m))
    }

    /// `[fixed]`: setting = value.
    fn fixed(&self, t: &DeTable<'_>, path: &str) -> Result<Vec<FixedEntry>, SpecError> {
        let mut out: Vec<FixedEntry> = Vec::new();
        for (k, v) in t.iter() {
            let name = self.setting(k, path)?;
            let key = format!("{path}{}", k.get_ref());
            if out.iter().any(|(n, _, _, _)| *n == name) {
                return Err(self.error(k.span(), &key, "set twice"));
            }
            let value = self.value(v, &key)?;
            out.push((name, value, self.line(v.span()), key));
        }
        Ok(out)
    }

    /// `[axes]`: setting = [values].
    fn axes(&self, t: &DeTable<'_>, path: &str) -> Result<Vec<Axis>, SpecError> {
        let mut out: Vec<Axis> = Vec::new();
        for (k, v) in t.iter() {
            let setting = self.setting(k, path)?;
            let key = format!("{path}{}", k.get_ref());
            if out.iter().any(|a| a.setting == setting) {
                return Err(self.error(k.span(), &key, "an axis twice"));
            }
            let items = self.array(v, &key)?;
            if items.is_empty() {
                return Err(self.error(v.span(), &key, "an axis with no values"));
            }
            let mut values: Vec<AxisValue> = Vec::new();
            // Values seen, hashed: the duplicate check is linear in the axis' length.
            let mut seen = std::collections::HashMap::new();
            for item in items {
                let value = match item.get_ref() {
                    DeValue::Table(t) => self.carrying_value(t, item, &key, &setting)?,
                    _ => AxisValue {
                        value: self.value(item, &key)?,
                        carries: vec![],
                        line: self.line(item.span()),
                    },
                };
                if let Some(first) = seen.insert(same_value(&value.value), value.value.clone()) {
                    let same = if first == value.value {
                        String::new()
                    } else {
                        format!(" (the same as {first})")
                    };
                    return Err(self.error(
                        item.span(),
                        &key,
                        format!("value {} twice{same}", value.value),
                    ));
                }
                values.push(value);
            }
            out.push(Axis {
                setting,
                values,
                line: self.line(k.span()),
            });
        }
        Ok(out)
    }

    /// `{ value = X, other = Y }`: an axis value that carries other settings.
    fn carrying_value(
        &self,
        t: &DeTable<'_>,
        item: &Spanned<DeValue<'_>>,
        key: &str,
        axis: &str,
    ) -> Result<AxisValue, SpecError> {
        let mut value = None;
        let mut carries = Vec::new();
        for (k, v) in t.iter() {
            if k.get_ref() == "value" {
                value = Some(self.value(v, &format!("{key}.value"))?);
                continue;
            }
            let name = self.setting(k, &format!("{key}."))?;
            if name == axis {
                return Err(self.error(
                    k.span(),
                    &format!("{key}.{}", k.get_ref()),
                    "the axis itself: give it as `value`",
                ));
            }
            carries.push((name, self.value(v, &format!("{key}.{}", k.get_ref()))?));
        }
        let value = value
            .ok_or_else(|| self.error(item.span(), key, "a table value needs `value = ...`"))?;
        Ok(AxisValue {
            value,
            carries,
            line: self.line(item.span()),
        })
    }

    /// `[[compare]]` tables of an experiment.
    fn compares(
        &self,
        v: &Spanned<DeValue<'_>>,
        path: &str,
        exp: &str,
        axes: &[Axis],
    ) -> Result<Vec<CompareTable>, SpecError> {
        let key = format!("{path}compare");
        let mut out = Vec::new();
        for c in self.array(v, &key)? {
            let t = self.table(c, &key)?;
            out.push(self.compare(t, c, &key, exp, axes)?);
        }
        Ok(out)
    }

    fn compare(
        &self,
        t: &DeTable<'_>,
        at: &Spanned<DeValue<'_>>,
        key: &str,
        exp: &str,
        axes: &[Axis],
    ) -> Result<CompareTable, SpecError> {
        let find = |name: &Spanned<DeValue<'_>>, k: &str| -> Result<&Axis, SpecError> {
            let s = self.string(name, k)?;
            let setting = self
                .catalog
                .setting(&s)
                .map_err(|m| self.error(name.span(), k, m))?;
            axes.iter().find(|a| a.setting == setting).ok_or_else(|| {
                self.error(
                    name.span(),
                    k,
                    format!("{s} is not an axis of experiment {exp}"),
                )
            })
        };
        let on_axis =
            |axis: &Axis, v: &Spanned<DeValue<'_>>, k: &str| -> Result<String, SpecError> {
                let text = self.value(v, k)?;
                if axis.values.iter().any(|x| x.value == text) {
                    Ok(text)
                } else {
                    Err(self.error(
                        v.span(),
                        k,
                        format!(
                            "{text} is not on axis {} ({})",
                            axis.setting,
                            axis.values
                                .iter()
                                .map(|x| x.value.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ))
                }
            };
        let mut name = exp.to_string();
        let mut axis: Option<&Axis> = None;
        let mut pairs = Vec::new();
        let mut by = Vec::new();
        let mut cells = false;
        let mut filter = Vec::new();
        let mut pairs_at = None;
        for (k, v) in t.iter() {
            let kk = format!("{key}.{}", k.get_ref());
            match k.get_ref().as_ref() {
                "name" => name = self.string(v, &kk)?,
                "axis" => axis = Some(find(v, &kk)?),
                "pairs" => pairs_at = Some((v, kk)),
                "by" => {
                    for b in self.array(v, &kk)? {
                        by.push(find(b, &kk)?.setting.clone());
                    }
                }
                "cells" => {
                    cells = v
                        .get_ref()
                        .as_bool()
                        .ok_or_else(|| self.error(v.span(), &kk, "want true or false"))?
                }
                "where" => {
                    for (wk, wv) in self.table(v, &kk)?.iter() {
                        let wkk = format!("{kk}.{}", wk.get_ref());
                        let setting = self.setting(wk, &format!("{kk}."))?;
                        let a = axes.iter().find(|a| a.setting == setting).ok_or_else(|| {
                            self.error(
                                wk.span(),
                                &wkk,
                                format!("{} is not an axis of experiment {exp}", wk.get_ref()),
                            )
                        })?;
                        let values = match wv.get_ref() {
                            DeValue::Array(items) => items
                                .iter()
                                .map(|x| on_axis(a, x, &wkk))
                                .collect::<Result<Vec<_>, _>>()?,
                            _ => vec![on_axis(a, wv, &wkk)?],
                        };
                        filter.push((setting, values));
                    }
                }
                other => {
                    return Err(self.error(
                        k.span(),
                        &kk,
                        format!(
                        "unknown key {other} (a compare has name, axis, pairs, by, cells, where)"
                    ),
                    ))
                }
            }
        }
        let axis = axis.ok_or_else(|| self.error(at.span(), key, "no `axis = ...`"))?;
        let (pv, pk) =
            pairs_at.ok_or_else(|| self.error(at.span(), key, "no `pairs = [[a, b], ...]`"))?;
        let items = self.array(pv, &pk)?;
        if items.is_empty() {
            return Err(self.error(pv.span(), &pk, "no pairs"));
        }
        for p in items {
            let pair = self.array(p, &pk)?;
            if pair.len() != 2 {
                return Err(self.error(
                    p.span(),
                    &pk,
                    "a pair is [a, b]: H1 error under b < error under a",
                ));
            }
            pairs.push((on_axis(axis, &pair[0], &pk)?, on_axis(axis, &pair[1], &pk)?));
        }
        if let Some(b) = by.iter().find(|b| **b == axis.setting) {
            return Err(self.error(
                at.span(),
                &format!("{key}.by"),
                format!("{b} is the compared axis"),
            ));
        }
        if filter.iter().any(|(s, _)| *s == axis.setting) {
            return Err(self.error(
                at.span(),
                &format!("{key}.where"),
                format!("{} is the compared axis", axis.setting),
            ));
        }
        Ok(CompareTable {
            name,
            axis: axis.setting.clone(),
            pairs,
            by,
            cells,
            filter,
        })
    }

    /// An `[[experiment]]` table, or the file's top level when it has none.
    fn experiment(
        &self,
        entries: &[Entry<'_>],
        path: &str,
        default_name: &str,
        shared_fixed: &[FixedEntry],
        line: usize,
    ) -> Result<ExperimentSpec, SpecError> {
        let mut name = default_name.to_string();
        let mut fixed: Vec<FixedEntry> = shared_fixed.to_vec();
        let mut axes = Vec::new();
        let mut compare_at = None;
        for (k, v) in entries {
            let kk = format!("{path}{}", k.get_ref());
            match k.get_ref().as_ref() {
                "name" if !path.is_empty() => name = self.file_name(v, &kk)?,
                "fixed" => {
                    for f in self.fixed(self.table(v, &kk)?, &format!("{kk}."))? {
                        fixed.retain(|(n, _, _, _)| *n != f.0);
                        fixed.push(f);
                    }
                }
                "axes" => axes = self.axes(self.table(v, &kk)?, &format!("{kk}."))?,
                "compare" => compare_at = Some(*v),
                other if !path.is_empty() => {
                    return Err(self.error(
                        k.span(),
                        &kk,
                        format!(
                            "unknown key {other} (an experiment has name, fixed, axes, compare)"
                        ),
                    ))
                }
                _ => {}
            }
        }
        if axes.is_empty() {
            return Err(SpecError {
                file: self.file.into(),
                line,
                key: if path.is_empty() {
                    "axes".into()
                } else {
                    format!("{path}axes")
                },
                message: format!("experiment {name} has no axes"),
            });
        }
        for (n, _, l, _) in &fixed {
            if let Some(a) = axes.iter().find(|a| a.setting == *n) {
                return Err(SpecError {
                    file: self.file.into(),
                    line: a.line.max(*l),
                    key: format!("{path}axes.{n}"),
                    message: format!("{n} is both fixed and an axis"),
                });
            }
        }
        for a in &axes {
            for v in &a.values {
                for (c, _) in &v.carries {
                    if axes.iter().any(|b| b.setting == *c) {
                        return Err(SpecError {
                            file: self.file.into(),
                            line: v.line,
                            key: format!("{path}axes.{}", a.setting),
                            message: format!("value {} carries {c}, which is an axis", v.value),
                        });
                    }
                }
            }
        }
        let compares = match compare_at {
            Some(v) => self.compares(v, path, &name, &axes)?,
            None => vec![],
        };
        Ok(ExperimentSpec {
            name,
            fixed_at: fixed.iter().map(|f| (f.2, f.3.clone())).collect(),
            fixed: fixed.into_iter().map(|(n, v, _, _)| (n, v)).collect(),
            axes,
            compares,
            line,
            path: path.to_string(),
        })
    }
}

impl Spec {
    /// Parses and checks `text` (named `file` in errors): keys, types, settings and
    /// every value against the catalog, every mission of the study resolvable.
    pub fn parse(file: &str, text: &str, catalog: &dyn Catalog) -> Result<Spec, SpecError> {
        let p = Parser {
            file,
            text,
            catalog,
            line_ends: text
                .bytes()
                .enumerate()
                .filter(|&(_, b)| b == b'\n')
                .map(|(i, _)| i)
                .collect(),
        };
        let doc = DeTable::parse(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            let message = e.message().lines().next().unwrap_or("not TOML").to_string();
            p.error(span, "(toml)", message)
        })?;
        let top: Vec<Entry<'_>> = doc.get_ref().iter().collect();
        let mut name = None;
        let mut seeds = 10;
        let mut datasets = Vec::new();
        let mut quantiles = Vec::new();
        let mut shared_fixed = Vec::new();
        let mut experiments_at = None;
        for (k, v) in &top {
            let key = k.get_ref().to_string();
            match key.as_str() {
                "name" => name = Some(p.file_name(v, &key)?),
                "seeds" => {
                    seeds = match v.get_ref() {
                        DeValue::Integer(_) => scalar_text(v.get_ref())
                            .and_then(|s| s.parse::<u64>().ok())
                            .filter(|&n| n >= 1)
                            .ok_or_else(|| p.error(v.span(), &key, "want an integer >= 1"))?,
                        other => return Err(p.error(v.span(), &key, format!("want an integer >= 1, got {}", type_name(other)))),
                    }
                }
                "datasets" => datasets = p.strings(v, &key)?,
                "quantiles" => {
                    for (q, line) in p.strings(v, &key)? {
                        let set = NamedQuantiles::parse(&q).map_err(|e| SpecError {
                            file: file.into(),
                            line,
                            key: key.clone(),
                            message: e.to_string(),
                        })?;
                        quantiles.push(set);
                    }
                }
                "fixed" => shared_fixed = p.fixed(p.table(v, &key)?, "fixed.")?,
                "experiment" => experiments_at = Some(*v),
                "axes" | "compare" => {}
                other => {
                    return Err(p.error(
                        k.span(),
                        other,
                        "unknown key (a spec has name, seeds, datasets, quantiles, fixed, axes, compare, experiment)",
                    ))
                }
            }
        }
        let name = name.ok_or_else(|| p.error(0..0, "name", "missing: name = \"...\""))?;
        if datasets.is_empty() {
            return Err(p.error(0..0, "datasets", "missing: datasets = [\"st-clair\", ...]"));
        }
        if quantiles.is_empty() {
            quantiles = vec![NamedQuantiles::parse("quartiles").expect("a named set")];
        }
        let experiments = match experiments_at {
            Some(v) => {
                if let Some((k, _)) = top
                    .iter()
                    .find(|(k, _)| matches!(k.get_ref().as_ref(), "axes" | "compare"))
                {
                    return Err(p.error(
                        k.span(),
                        k.get_ref(),
                        "with [[experiment]] tables, give axes and compare in each experiment",
                    ));
                }
                let mut out: Vec<ExperimentSpec> = Vec::new();
                let items = p.array(v, "experiment")?;
                for (i, e) in items.iter().enumerate() {
                    let t = p.table(e, "experiment")?;
                    let entries: Vec<Entry<'_>> = t.iter().collect();
                    let path = format!("experiment[{}].", i + 1);
                    let line = entries
                        .first()
                        .map_or(p.line(e.span()), |(k, _)| p.line(k.span()));
                    let default = format!("{name}-{}", i + 1);
                    let exp = p.experiment(&entries, &path, &default, &shared_fixed, line)?;
                    if out.iter().any(|x| x.name == exp.name) {
                        return Err(SpecError {
                            file: file.into(),
                            line,
                            key: format!("{path}name"),
                            message: format!("experiment {} twice", exp.name),
                        });
                    }
                    out.push(exp);
                }
                out
            }
            None => vec![p.experiment(&top, "", &name, &shared_fixed, 1)?],
        };
        let mut names: Vec<&str> = Vec::new();
        for e in &experiments {
            for c in &e.compares {
                if names.contains(&c.name.as_str()) {
                    return Err(SpecError {
                        file: file.into(),
                        line: e.line,
                        key: "compare.name".into(),
                        message: format!(
                            "two comparisons named {}: give each its own `name`",
                            c.name
                        ),
                    });
                }
                names.push(&c.name);
            }
        }
        let spec = Spec {
            file: file.to_string(),
            text: text.to_string(),
            name,
            seeds,
            datasets,
            quantiles,
            experiments,
        };
        spec.check_size().map_err(|message| SpecError {
            file: file.into(),
            line: 1,
            key: "seeds".into(),
            message,
        })?;
        spec.check_values(catalog)?;
        Ok(spec)
    }

    /// The study's rows (experiment x dataset x quantile set x seed x axis
    /// combination), or `None` if they overflow a u64; counted, nothing built.
    pub fn rows(&self) -> Option<u64> {
        let cell = (self.datasets.len() as u64)
            .checked_mul(self.quantiles.len() as u64)?
            .checked_mul(self.seeds)?;
        let mut total: u64 = 0;
        for e in &self.experiments {
            let combos = e
                .axes
                .iter()
                .try_fold(1u64, |p, a| p.checked_mul(a.values.len() as u64))?;
            total = total.checked_add(combos.checked_mul(cell)?)?;
        }
        Some(total)
    }

    /// Refuses a study of more than [`MAX_ROWS`] rows, naming the product, before
    /// anything is built.
    pub fn check_size(&self) -> Result<(), String> {
        let rows = self.rows();
        if rows.is_some_and(|r| r <= MAX_ROWS) {
            return Ok(());
        }
        let per: Vec<String> = self
            .experiments
            .iter()
            .map(|e| {
                let axes: Vec<String> = e.axes.iter().map(|a| a.values.len().to_string()).collect();
                let axes = if axes.is_empty() {
                    "1".into()
                } else {
                    axes.join(" x ")
                };
                format!("{} ({axes} settings)", e.name)
            })
            .collect();
        Err(format!(
            "{} rows ({} datasets x {} quantile sets x {} seeds x the settings of {}), more than a study may have ({MAX_ROWS}): fewer seeds, values or datasets, or several studies",
            rows.map_or("more than 2^64".to_string(), |r| r.to_string()),
            self.datasets.len(),
            self.quantiles.len(),
            self.seeds,
            per.join(" + ")
        ))
    }

    /// Every value the spec gives, each over its experiment's fixed settings and the
    /// first value of every other axis, then every combination the experiments make.
    fn check_values(&self, catalog: &dyn Catalog) -> Result<(), SpecError> {
        for e in &self.experiments {
            let first: Vec<(String, String)> = e
                .axes
                .iter()
                .map(|a| (a.setting.clone(), a.values[0].value.clone()))
                .collect();
            let check = |settings: Vec<(String, String)>, line: usize, key: &str| {
                catalog
                    .resolve(&settings)
                    .map(|_| ())
                    .map_err(|message| SpecError {
                        file: self.file.clone(),
                        line,
                        key: key.to_string(),
                        message,
                    })
            };
            // Each fixed value alone, so that a bad one is named at its line; one that
            // needs another fixed setting (`reboot = "1@2"` needs `robots = 2`) is
            // checked with them all.
            for ((n, v), (line, key)) in e.fixed.iter().zip(&e.fixed_at) {
                let alone = check(vec![(n.clone(), v.clone())], *line, key);
                if alone.is_err() && check(e.fixed.clone(), *line, key).is_err() {
                    return alone;
                }
            }
            // Each value alone over the fixed settings first, so that a bad value is
            // named at its own line and key, not at another axis checked with it.
            for a in &e.axes {
                for v in &a.values {
                    let mut s = e.fixed.clone();
                    s.push((a.setting.clone(), v.value.clone()));
                    s.extend(v.carries.iter().cloned());
                    check(s, v.line, &format!("{}axes.{}", e.path, a.setting))?;
                }
            }
            for a in &e.axes {
                for v in &a.values {
                    let mut s = e.fixed.clone();
                    s.extend(first.iter().filter(|(n, _)| *n != a.setting).cloned());
                    s.push((a.setting.clone(), v.value.clone()));
                    s.extend(v.carries.iter().cloned());
                    check(s, v.line, &format!("{}axes.{}", e.path, a.setting))?;
                }
            }
            for combo in cross(e) {
                catalog.resolve(&combo).map_err(|message| SpecError {
                    file: self.file.clone(),
                    line: e.line,
                    key: format!("experiment {}", e.name),
                    message: format!(
                        "{message} (with {})",
                        combo
                            .iter()
                            .map(|(n, v)| format!("{n} = {v}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                })?;
            }
        }
        Ok(())
    }

    /// Loads every dataset once; one that does not load is an error at its line.
    pub fn load_fields(&self, opts: &LoadOptions) -> Result<BTreeMap<String, Field>, SpecError> {
        let ws = Workspace::paper();
        let mut out = BTreeMap::new();
        for (d, line) in &self.datasets {
            let f = dataset::load(d, opts, ws.raster.nx, ws.raster.ny).map_err(|e| SpecError {
                file: self.file.clone(),
                line: *line,
                key: "datasets".into(),
                message: e.to_string(),
            })?;
            out.insert(d.clone(), f);
        }
        Ok(out)
    }

    /// The study's columns: every setting an experiment names, in runs.csv order.
    pub fn columns(&self, catalog: &dyn Catalog) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        let mut add = |n: &String| {
            if !names.contains(n) {
                names.push(n.clone());
            }
        };
        for e in &self.experiments {
            e.fixed.iter().for_each(|(n, _)| add(n));
            for a in &e.axes {
                add(&a.setting);
                a.values
                    .iter()
                    .flat_map(|v| &v.carries)
                    .for_each(|(n, _)| add(n));
            }
        }
        names.sort_by_key(|n| catalog.position(n));
        names
    }

    /// The study's rows in canonical order: experiment, dataset, quantile set, seed, then
    /// the axes' cross product (the first axis outermost); `columns` are the study's
    /// ([`Spec::columns`] before any experiment was left out).
    pub fn enumerate(&self, columns: &[String], catalog: &dyn Catalog) -> Vec<(String, Key)> {
        let mut out = Vec::new();
        for e in &self.experiments {
            let combos = cross(e);
            for (ds, _) in &self.datasets {
                for q in &self.quantiles {
                    for seed in 0..self.seeds {
                        for combo in &combos {
                            let settings = columns
                                .iter()
                                .map(|c| {
                                    let v = combo
                                        .iter()
                                        .rev()
                                        .find(|(n, _)| n == c)
                                        .map_or_else(|| catalog.base_value(c), |(_, v)| v.clone());
                                    (c.clone(), SettingValue(v))
                                })
                                .collect();
                            out.push((
                                e.name.clone(),
                                Key {
                                    dataset: ds.clone(),
                                    quantiles: q.clone(),
                                    settings,
                                    seed,
                                },
                            ));
                        }
                    }
                }
            }
        }
        out
    }

    /// The comparisons of the study, for the analysis.
    pub fn comparisons(&self) -> Vec<CompareSpec> {
        let mut out = Vec::new();
        for e in &self.experiments {
            for c in &e.compares {
                let axis = e
                    .axes
                    .iter()
                    .find(|a| a.setting == c.axis)
                    .expect("checked");
                let mut ignore: Vec<String> = vec![c.axis.clone()];
                for v in &axis.values {
                    for (n, _) in &v.carries {
                        if !ignore.contains(n) {
                            ignore.push(n.clone());
                        }
                    }
                }
                let by =
                    c.by.iter()
                        .map(|b| {
                            let a = e.axes.iter().find(|a| a.setting == *b).expect("checked");
                            let kept = c.filter.iter().find(|(n, _)| n == b).map(|(_, v)| v);
                            let values = a
                                .values
                                .iter()
                                .map(|v| v.value.clone())
                                .filter(|v| kept.is_none_or(|k| k.contains(v)))
                                .map(SettingValue)
                                .collect();
                            (b.clone(), values)
                        })
                        .collect();
                out.push(CompareSpec {
                    name: c.name.clone(),
                    experiment: e.name.clone(),
                    axis: c.axis.clone(),
                    values: axis
                        .values
                        .iter()
                        .map(|v| SettingValue(v.value.clone()))
                        .collect(),
                    pairs: c
                        .pairs
                        .iter()
                        .map(|(a, b)| (SettingValue(a.clone()), SettingValue(b.clone())))
                        .collect(),
                    by,
                    cells: c.cells,
                    filter: c
                        .filter
                        .iter()
                        .map(|(n, v)| (n.clone(), v.iter().cloned().map(SettingValue).collect()))
                        .collect(),
                    ignore,
                });
            }
        }
        out
    }

    /// Keeps the experiments named (`None`: all); an unknown name is an error.
    pub fn select(&mut self, names: Option<&[String]>) -> Result<(), String> {
        let Some(names) = names else { return Ok(()) };
        for n in names {
            if !self.experiments.iter().any(|e| e.name == *n) {
                return Err(format!(
                    "no experiment {n} in {} (it has {})",
                    self.file,
                    self.experiments
                        .iter()
                        .map(|e| e.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        }
        self.experiments.retain(|e| names.contains(&e.name));
        Ok(())
    }
}

/// Every combination of an experiment's axes (first outermost), each as its settings:
/// the fixed ones, then each axis value and what it carries (later entries win).
fn cross(e: &ExperimentSpec) -> Vec<Vec<(String, String)>> {
    let mut combos: Vec<Vec<(String, String)>> = vec![e.fixed.clone()];
    for a in &e.axes {
        let mut next = Vec::with_capacity(combos.len() * a.values.len());
        for c in &combos {
            for v in &a.values {
                let mut s = c.clone();
                s.push((a.setting.clone(), v.value.clone()));
                s.extend(v.carries.iter().cloned());
                next.push(s);
            }
        }
        combos = next;
    }
    combos
}
