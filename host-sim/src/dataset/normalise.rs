//! Value scaling over the data pixels of the fitted raster.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{DatasetError, Field, Result};

/// How values are scaled once fitted. Quantiles and the measurement noise (sd 0.05) are
/// defined on the scaled values, so the choice sets how hard the noise is.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Normalise {
    /// `(v - min) / (max - min)` over the raster's data pixels: onto [0, 1]. `"minmax"`.
    #[default]
    MinMax,
    /// `v / X`, X finite and > 0 (`"divide:255"` for 8-bit imagery, as in the paper).
    Divide(f64),
    /// Values as stored, in the file's units. `"none"`.
    None,
}

const NORMALISE_EXPECTED: &str = "minmax, none or divide:X (X finite and > 0)";

impl FromStr for Normalise {
    type Err = DatasetError;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || DatasetError::Parse {
            what: "normalisation",
            input: s.to_string(),
            expected: NORMALISE_EXPECTED,
        };
        let t = s.trim().to_ascii_lowercase();
        match t.as_str() {
            "minmax" => Ok(Normalise::MinMax),
            "none" => Ok(Normalise::None),
            _ => {
                let x: f64 = t
                    .strip_prefix("divide:")
                    .ok_or_else(bad)?
                    .trim()
                    .parse()
                    .map_err(|_| bad())?;
                if x.is_finite() && x > 0.0 {
                    Ok(Normalise::Divide(x))
                } else {
                    Err(bad())
                }
            }
        }
    }
}

impl TryFrom<String> for Normalise {
    type Error = DatasetError;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}

impl fmt::Display for Normalise {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Normalise::MinMax => f.write_str("minmax"),
            Normalise::Divide(x) => write!(f, "divide:{x}"),
            Normalise::None => f.write_str("none"),
        }
    }
}

impl From<Normalise> for String {
    fn from(n: Normalise) -> String {
        n.to_string()
    }
}

impl Normalise {
    /// Scale `field`'s data pixels in place (no-data stays `NaN`). Errors for min-max: no
    /// data pixel at all, or a constant field.
    pub fn apply(&self, field: &mut Field) -> Result<()> {
        match *self {
            Normalise::None => {}
            Normalise::Divide(x) => {
                if !(x.is_finite() && x > 0.0) {
                    return Err(DatasetError::Parse {
                        what: "normalisation",
                        input: self.to_string(),
                        expected: NORMALISE_EXPECTED,
                    });
                }
                field.values.iter_mut().for_each(|v| *v /= x);
            }
            Normalise::MinMax => {
                let (lo, hi) = field
                    .data_values()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v), hi.max(v))
                    });
                if lo > hi {
                    return Err(DatasetError::NoData {
                        file: field.name.clone(),
                    });
                }
                if lo == hi {
                    return Err(DatasetError::Constant {
                        file: field.name.clone(),
                        value: lo,
                    });
                }
                let span = hi - lo;
                if !span.is_finite() {
                    return Err(DatasetError::Format {
                        file: field.name.clone(),
                        message: format!("value range {lo} to {hi} overflows min-max"),
                    });
                }
                field.values.iter_mut().for_each(|v| *v = (*v - lo) / span);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_round_trips() {
        for s in ["minmax", "none", "divide:255", "divide:0.5"] {
            assert_eq!(s.parse::<Normalise>().unwrap().to_string(), s);
        }
        for s in [
            "divide:0",
            "divide:-1",
            "divide:nan",
            "divide:inf",
            "divide:",
            "max",
            "",
        ] {
            assert!(s.parse::<Normalise>().is_err(), "{s}");
        }
    }
}
