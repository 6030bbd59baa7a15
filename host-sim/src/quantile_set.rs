//! Quantile sets by name, as flags and files write them: `quartiles`, `extrema` or a
//! comma-separated list of probabilities.

use qipp_core::quantile::QuantileSet;

/// Why a quantile set's name does not name one.
#[derive(Debug, Clone, PartialEq)]
pub enum QuantilesError {
    /// A part of the list is not a number.
    NotANumber(String),
    /// A probability outside (0, 1).
    Outside(f64),
    /// The list is not a set the core takes (too many values, say).
    Set {
        /// The list as given.
        spec: String,
        /// The core's reason.
        reason: String,
    },
}

impl std::fmt::Display for QuantilesError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotANumber(part) => write!(f, "'{part}' is not a number"),
            Self::Outside(p) => write!(f, "{p} is outside (0, 1)"),
            Self::Set { spec, reason } => write!(
                f,
                "'{spec}': {reason} (1 to {} values in (0, 1))",
                qipp_core::config::MAX_QUANTILES
            ),
        }
    }
}

impl std::error::Error for QuantilesError {}

/// Parses `quartiles | extrema | 0.1,0.5,...` (`extremes` is taken for `extrema`).
pub fn parse_quantiles(s: &str) -> Result<QuantileSet, QuantilesError> {
    match s {
        "quartiles" => Ok(QuantileSet::quartiles()),
        "extrema" | "extremes" => Ok(QuantileSet::extrema()),
        _ => {
            let mut ps = Vec::new();
            for part in s.split(',') {
                let p: f64 = part
                    .trim()
                    .parse()
                    .map_err(|_| QuantilesError::NotANumber(part.to_string()))?;
                if !(p > 0.0 && p < 1.0) {
                    return Err(QuantilesError::Outside(p));
                }
                ps.push(p);
            }
            QuantileSet::from_slice(&ps).map_err(|e| QuantilesError::Set {
                spec: s.to_string(),
                reason: crate::core_words::quantile(e),
            })
        }
    }
}

/// Name of a quantile set for CSV: `quartiles`, `extrema` or the list.
pub fn quantiles_name(q: &QuantileSet) -> String {
    if *q == QuantileSet::quartiles() {
        "quartiles".into()
    } else if *q == QuantileSet::extrema() {
        "extrema".into()
    } else {
        q.as_slice()
            .iter()
            .map(|p| p.to_string())
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// A quantile set with its name ([`quantiles_name`]): what a study's key holds. Equal,
/// hashed and ordered by the name, which spells the probabilities exactly (`quartiles`,
/// `extrema`, or each probability's shortest round-trip decimal).
#[derive(Debug, Clone)]
pub struct NamedQuantiles {
    set: QuantileSet,
    name: String,
}

impl NamedQuantiles {
    /// The set, named.
    pub fn new(set: QuantileSet) -> Self {
        let name = quantiles_name(&set);
        Self { set, name }
    }

    /// [`parse_quantiles`], named.
    pub fn parse(s: &str) -> Result<Self, QuantilesError> {
        parse_quantiles(s).map(Self::new)
    }

    /// The set.
    pub fn set(&self) -> &QuantileSet {
        &self.set
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl PartialEq for NamedQuantiles {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl Eq for NamedQuantiles {}

impl std::hash::Hash for NamedQuantiles {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.name.hash(h);
    }
}

impl std::fmt::Display for NamedQuantiles {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name)
    }
}
