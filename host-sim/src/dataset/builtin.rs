//! Built-in datasets: seeded synthetic lakes and a real field compiled into the binary.

use super::{check_raster, fit, read_npy, synthetic, DatasetError, Field, Fit, RawGrid, Result};

/// NOAA GLERL GLCFS significant wave height over Lake St. Clair (m), north up, NaN = land;
/// made by `host-sim/data/make_builtin.py` (provenance in `host-sim/data/NOTICE.md`).
const ST_CLAIR_NPY: &[u8] = include_bytes!("../../data/lake-st-clair-hs.npy");

const ST_CLAIR_SOURCE: &str = "NOAA GLERL GLCFS significant wave height (m), Lake St. Clair, \
     2019-08-22 14:00 UTC, 500 m cells, public domain (host-sim/data/NOTICE.md)";

const NAMES: &[(&str, &str)] = &[
    (
        "synthetic-A",
        "synthetic lake, seed 1 (= synthetic:1): skewed bloom of Gaussian blobs, land in one \
         corner; chlorophyll-like units",
    ),
    (
        "synthetic-B",
        "synthetic lake, seed 2 (= synthetic:2): as synthetic-A with another bloom and shore",
    ),
    (
        "st-clair",
        "real: NOAA GLERL modelled significant wave height over Lake St. Clair, 2019-08-22 \
         14:00 UTC, 88 x 85 cells of 500 m, metres, land = no-data (public domain)",
    ),
];

/// The St. Clair grid as stored (88 x 85 cells, metres of wave height, land NaN), for
/// callers that sample it themselves (at resolutions past the raster's limit).
pub fn st_clair_raw() -> Result<RawGrid> {
    let mut raw = read_npy(ST_CLAIR_NPY, "st-clair", None)?;
    raw.source = "st-clair".to_string();
    Ok(raw)
}

/// The built-in names with a one-line description each. `synthetic:SEED` (any u64) is
/// accepted as well.
pub fn builtin_names() -> &'static [(&'static str, &'static str)] {
    NAMES
}

/// A resolved built-in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) enum Builtin {
    Synthetic { seed: u64, name: String },
    StClair,
}

/// The built-in `spec` names, `None` if it names none (a `synthetic:` prefix with a bad
/// seed is an error).
pub(super) fn lookup(spec: &str) -> Result<Option<Builtin>> {
    let synthetic = |seed, name: &str| {
        Ok(Some(Builtin::Synthetic {
            seed,
            name: name.to_string(),
        }))
    };
    if spec.eq_ignore_ascii_case("synthetic-A") {
        return synthetic(1, "synthetic-A");
    }
    if spec.eq_ignore_ascii_case("synthetic-B") {
        return synthetic(2, "synthetic-B");
    }
    if spec.eq_ignore_ascii_case("st-clair") {
        return Ok(Some(Builtin::StClair));
    }
    if let Some(seed) = spec.strip_prefix("synthetic:") {
        let seed = seed
            .trim()
            .parse::<u64>()
            .map_err(|_| DatasetError::Parse {
                what: "synthetic seed",
                input: spec.to_string(),
                expected: "synthetic:SEED with SEED an integer 0..=18446744073709551615",
            })?;
        return synthetic(seed, spec);
    }
    Ok(None)
}

impl Builtin {
    /// The built-in on an `nx x ny` raster, in its own units.
    pub(super) fn field(&self, nx: usize, ny: usize, how: Fit) -> Result<Field> {
        match self {
            Builtin::Synthetic { seed, name } => {
                if how != Fit::Stretch {
                    return Err(DatasetError::Option {
                        file: name.clone(),
                        message: format!(
                            "fit {how}: a synthetic lake is evaluated at the raster's pixel \
                             centres, it has no grid to crop"
                        ),
                    });
                }
                let mut f = synthetic::generate(*seed, nx, ny)?;
                f.name = name.clone();
                Ok(f)
            }
            Builtin::StClair => {
                let mut raw = read_npy(ST_CLAIR_NPY, "st-clair", None)?;
                raw.source = "st-clair".to_string();
                let mut f = fit(&raw, nx, ny, how)?;
                f.source = format!(
                    "{ST_CLAIR_SOURCE}; {} x {} grid, fit {how}",
                    raw.rows, raw.cols
                );
                Ok(f)
            }
        }
    }
}

/// Built-in `name` (see [`builtin_names`], or `synthetic:SEED`) on an `nx x ny` raster,
/// stretched (real fields) and NOT normalised: synthetic lakes in chlorophyll-like units,
/// `st-clair` in metres. [`super::load`] adds fitting and normalisation options.
pub fn builtin(name: &str, nx: usize, ny: usize) -> Result<Field> {
    check_raster(nx, ny)?;
    lookup(name)?
        .ok_or_else(|| DatasetError::UnknownBuiltin {
            name: name.to_string(),
        })?
        .field(nx, ny, Fit::Stretch)
}
