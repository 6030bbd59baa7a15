//! Grid to raster: nearest-neighbour resampling, the grid's top row at the workspace's top.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{check_raster, DatasetError, Field, RawGrid, Result};

/// How a [`RawGrid`] is laid onto the raster.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Fit {
    /// The whole grid onto the whole workspace (aspect ratio not kept). `"stretch"`.
    #[default]
    Stretch,
    /// The window of `rows x cols` cells whose top-left cell is (`row0`, `col0`), rows
    /// counted from the grid's first (top) row, then stretched. `"crop:ROW0,COL0,ROWS,COLS"`.
    Crop {
        /// First row of the window (0 = the top row of the file).
        row0: usize,
        /// First column (0 = the left column).
        col0: usize,
        /// Rows in the window.
        rows: usize,
        /// Columns in the window.
        cols: usize,
    },
}

const FIT_EXPECTED: &str = "stretch or crop:ROW0,COL0,ROWS,COLS (ROWS, COLS > 0)";

impl FromStr for Fit {
    type Err = DatasetError;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || DatasetError::Parse {
            what: "fit",
            input: s.to_string(),
            expected: FIT_EXPECTED,
        };
        let t = s.trim().to_ascii_lowercase();
        if t == "stretch" {
            return Ok(Fit::Stretch);
        }
        let rest = t.strip_prefix("crop:").ok_or_else(bad)?;
        let n: Vec<usize> = rest
            .split(',')
            .map(|p| p.trim().parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad())?;
        match n[..] {
            [row0, col0, rows, cols] if rows > 0 && cols > 0 => Ok(Fit::Crop {
                row0,
                col0,
                rows,
                cols,
            }),
            _ => Err(bad()),
        }
    }
}

impl TryFrom<String> for Fit {
    type Error = DatasetError;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}

impl fmt::Display for Fit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fit::Stretch => f.write_str("stretch"),
            Fit::Crop {
                row0,
                col0,
                rows,
                cols,
            } => write!(f, "crop:{row0},{col0},{rows},{cols}"),
        }
    }
}

impl From<Fit> for String {
    fn from(f: Fit) -> String {
        f.to_string()
    }
}

/// The source index (0..n) whose cell holds the centre of target cell `t` of `m`:
/// `floor((t + 0.5) n / m)`, in exact integer arithmetic.
fn nearest(t: usize, m: usize, n: usize) -> usize {
    (((2 * t + 1) * n) / (2 * m)).min(n - 1)
}

/// Lay `raw` onto an `nx x ny` raster by nearest neighbour (see the module docs for the
/// exact mapping): the grid's row 0 becomes the raster's top row `j = ny - 1`, column 0
/// becomes `i = 0`. Errors: a raster side outside `1..=MAX_FIELD_SIDE`, an empty grid or a
/// crop window not inside the grid.
pub fn fit(raw: &RawGrid, nx: usize, ny: usize, how: Fit) -> Result<Field> {
    check_raster(nx, ny)?;
    if raw.rows == 0 || raw.cols == 0 || raw.values.len() != raw.rows * raw.cols {
        return Err(DatasetError::Format {
            file: raw.source.clone(),
            message: format!(
                "grid {} x {} with {} values is empty or inconsistent",
                raw.rows,
                raw.cols,
                raw.values.len()
            ),
        });
    }
    let (row0, col0, rows, cols) = match how {
        Fit::Stretch => (0, 0, raw.rows, raw.cols),
        Fit::Crop {
            row0,
            col0,
            rows,
            cols,
        } => {
            let inside = rows > 0
                && cols > 0
                && row0.checked_add(rows).is_some_and(|e| e <= raw.rows)
                && col0.checked_add(cols).is_some_and(|e| e <= raw.cols);
            if !inside {
                return Err(DatasetError::Option {
                    file: raw.source.clone(),
                    message: format!(
                        "{how} is not inside the {} x {} (rows x cols) grid",
                        raw.rows, raw.cols
                    ),
                });
            }
            (row0, col0, rows, cols)
        }
    };
    let col_of: Vec<usize> = (0..nx).map(|i| col0 + nearest(i, nx, cols)).collect();
    let mut values = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        let r = row0 + nearest(ny - 1 - j, ny, rows);
        values.extend(col_of.iter().map(|&c| raw.get(r, c)));
    }
    Ok(Field {
        nx,
        ny,
        values,
        name: raw.source.clone(),
        source: format!(
            "{}; {} x {} grid, fit {how}",
            raw.source, raw.rows, raw.cols
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_is_centre_sampling() {
        assert_eq!(
            (0..4).map(|t| nearest(t, 4, 4)).collect::<Vec<_>>(),
            [0, 1, 2, 3]
        );
        assert_eq!((0..2).map(|t| nearest(t, 2, 4)).collect::<Vec<_>>(), [1, 3]);
        assert_eq!(
            (0..4).map(|t| nearest(t, 4, 2)).collect::<Vec<_>>(),
            [0, 0, 1, 1]
        );
        assert_eq!(nearest(124, 125, 1), 0);
    }

    #[test]
    fn parse_round_trips() {
        for s in ["stretch", "crop:1,2,3,4"] {
            assert_eq!(s.parse::<Fit>().unwrap().to_string(), s);
        }
        for s in [
            "crop:1,2,3",
            "crop:1,2,0,4",
            "crop:a,b,c,d",
            "fill",
            "crop:1,2,3,4,5",
        ] {
            assert!(s.parse::<Fit>().is_err(), "{s}");
        }
    }
}
