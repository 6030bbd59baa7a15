//! Datasets: the true field over the workspace raster X#, from a file or a built-in.
//!
//! A dataset becomes a [`Field`]: `nx x ny` values on the workspace raster, row-major
//! (`j * nx + i`, column `i` along x, row `j` along y, `j = 0` at `y = 0`, exactly as
//! [`qipp_core::geometry::Raster`]), `NaN` = no-data (land). Getting there takes three steps,
//! each a setting of [`LoadOptions`]:
//!
//! 1. **Read** the file into a [`RawGrid`] (`rows x cols`, row 0 = the first row stored in the
//!    file, i.e. the top of the image). Any non-finite value is no-data, and so is any value
//!    equal to the user's `nodata` (also compared in `f32` for `f32` data, so `0.1` matches
//!    a stored `f32` `0.1`).
//!    * `.npy` ([`read_npy`]): versions 1, 2 and 3; dtypes `<f4 >f4 <f8 >f8` and also `|u1`,
//!      `<u2`, `>u2` (read as their integer values); C or Fortran order; shape 2-D
//!      `(rows, cols)`. Anything else (other dtypes, structured dtypes, 1-D or 3-D shapes,
//!      truncated or trailing data) is an error.
//!    * `.tif` / `.tiff` ([`read_tiff`]): uncompressed, LZW, deflate or PackBits; strips or
//!      tiles; 8/16/32/64-bit integer or 32/64-bit float samples. The GDAL_NODATA tag
//!      (42113, ASCII) is no-data as well as the user's `nodata`. `band` K (1-based): when the
//!      first image has several samples per pixel (RGB/RGBA), K picks the sample of that
//!      image; otherwise K picks the K-th image (page, IFD) of the file, whose first sample
//!      is read. Default 1. Planar (separate) images: any band from strips, band 1 only
//!      from tiles. Orientation must be top-left (tag 274 absent or 1).
//!      Multi-sample *grayscale* TIFFs (GDAL's usual multi-band layout) are refused with a
//!      hint: the `tiff` 0.9 decoder cannot read them.
//!    * `.png` ([`read_png`]): 8 or 16 bits, gray, gray+alpha, RGB, RGBA (palette images are
//!      expanded). `channel` `r | g | b | a | gray | K` (K 1-based over the stored channels).
//!      Default `gray`: the gray channel of a gray image, the Rec. 709 luminance
//!      `0.2126 R + 0.7152 G + 0.0722 B` of a colour one. Values stay on the file's scale
//!      (0-255 or 0-65535). A pixel with alpha = 0 is no-data, whichever channel is read.
//! 2. **Fit** the grid onto the raster ([`fit`], [`Fit`]): nearest-neighbour resampling of
//!    the whole grid ([`Fit::Stretch`], the default) or of a window of it
//!    ([`Fit::Crop`]). The grid's top row goes to the top of the workspace (max y) and its
//!    first column to x = 0, so an image reads the right way up: raster pixel `(i, j)` takes
//!    source cell `(r, c)` with
//!    `c = floor((i + 0.5) cols / nx)` and `r = floor((ny - 1 - j + 0.5) rows / ny)`, the
//!    cell holding the pixel centre. Stretch ignores aspect ratio (the whole grid fills the
//!    `W x H` workspace); pick a window with the aspect you want with a crop. A no-data
//!    source cell gives a no-data pixel.
//! 3. **Normalise** over the data pixels of the fitted raster ([`Normalise`]):
//!    `minmax` (default) maps them onto [0, 1]; `divide:X` divides by X (`divide:255` for
//!    8-bit imagery, the paper's normalisation); `none` keeps the file's units. Quantiles
//!    and the measurement noise (sd 0.05) are defined on these values.
//!
//! A raster with no data pixel left is an error, and so is a constant field under `minmax`.
//!
//! Built-ins ([`builtin`], [`builtin_names`]) need no file:
//! * `synthetic-A`, `synthetic-B`, `synthetic:SEED`: a seeded synthetic lake ([`synthetic`]),
//!   evaluated analytically at the raster's pixel centres (so no fit: a crop is an error).
//! * `st-clair`: NOAA GLERL's modelled significant wave height over Lake St. Clair,
//!   2019-08-22 14:00 UTC (public domain; `host-sim/data/NOTICE.md`), 88 x 85 cells of
//!   500 m, compiled into the binary and fitted like a file.
//!
//! ```
//! use qipp_sim::dataset::{load, LoadOptions};
//! let field = load("synthetic-A", &LoadOptions::default(), 125, 125).unwrap();
//! assert_eq!(field.values.len(), 125 * 125);
//! let (lo, hi) = field.values.iter().filter(|v| !v.is_nan())
//!     .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
//! assert_eq!((lo, hi), (0.0, 1.0)); // min-max normalised
//! assert!(field.data_count() < 125 * 125); // a shore
//! ```

mod builtin;
mod fit;
mod normalise;
mod npy;
mod png_file;
pub mod synthetic;
mod tiff_file;

use crate::read_capped::{read_capped, ReadError};
use std::fmt;
use std::path::Path;

use qipp_core::config::{MAX_CAMERA_SIDE, MAX_LAKE_SIDE};

/// Most field columns or rows: the largest lake's pixels (`MAX_LAKE_SIDE` cells of
/// `MAX_CAMERA_SIDE` pixels). A field up to the core's `MAX_RASTER_SIDE` a side is a
/// workspace's; a larger one is a lake's, flown in a planning window.
pub const MAX_FIELD_SIDE: usize = MAX_LAKE_SIDE * MAX_CAMERA_SIDE;
use qipp_core::geometry::Mask;
use serde::{Deserialize, Serialize};

pub use builtin::{builtin, builtin_names, st_clair_raw};
pub use fit::{fit, Fit};
pub use normalise::Normalise;
pub use npy::read_npy;
pub use png_file::{read_png, Channel};
pub use tiff_file::read_tiff;

/// Largest grid a file may hold, in cells (4096 x 4096): bounds memory (8 bytes a cell) on
/// hostile headers.
pub const MAX_GRID_CELLS: usize = 1 << 24;

/// Largest file read, bytes (1 GiB).
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// Why a dataset could not be loaded. Every variant names the file (or setting) and the
/// problem; nothing in this module panics on bad bytes.
#[derive(Debug, Clone, PartialEq)]
pub enum DatasetError {
    /// The file could not be read from disk.
    Io {
        /// The path.
        file: String,
        /// The OS error.
        message: String,
    },
    /// The bytes are not a valid or supported grid of the file's format.
    Format {
        /// The path (or built-in name).
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The extension is none of `.npy`, `.tif`, `.tiff`, `.png`.
    UnknownFormat {
        /// The path.
        file: String,
    },
    /// An option does not apply to this source, or is out of its range.
    Option {
        /// The path (or built-in name).
        file: String,
        /// What is wrong.
        message: String,
    },
    /// A setting string did not parse.
    Parse {
        /// Which setting.
        what: &'static str,
        /// The string given.
        input: String,
        /// What is accepted.
        expected: &'static str,
    },
    /// Neither a built-in name nor a path with an extension.
    UnknownBuiltin {
        /// The name given.
        name: String,
    },
    /// Raster side outside `1..=MAX_FIELD_SIDE`.
    Raster {
        /// Columns asked for.
        nx: usize,
        /// Rows asked for.
        ny: usize,
    },
    /// Every pixel of the fitted raster is no-data.
    NoData {
        /// The source.
        file: String,
    },
    /// Every data pixel has the same value, so min-max normalisation is undefined.
    Constant {
        /// The source.
        file: String,
        /// The value.
        value: f64,
    },
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { file, message } => write!(f, "{file}: cannot read: {message}"),
            Self::Format { file, message } | Self::Option { file, message } => {
                write!(f, "{file}: {message}")
            }
            Self::UnknownFormat { file } => write!(
                f,
                "{file}: unknown file extension (want .npy, .tif, .tiff or .png)"
            ),
            Self::Parse {
                what,
                input,
                expected,
            } => write!(f, "bad {what} '{input}': want {expected}"),
            Self::UnknownBuiltin { name } => write!(
                f,
                "unknown dataset '{name}': want a file (.npy, .tif, .tiff, .png) or a built-in \
                 ({}, synthetic:SEED)",
                builtin_names()
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Self::Raster { nx, ny } => write!(
                f,
                "raster {nx} x {ny}: each side must be 1..={MAX_FIELD_SIDE} pixels"
            ),
            Self::NoData { file } => write!(
                f,
                "{file}: no data pixels on the raster (all no-data after fitting)"
            ),
            Self::Constant { file, value } => write!(
                f,
                "{file}: constant field (every data pixel = {value}): min-max normalisation \
                 is undefined; normalise with none or divide:X"
            ),
        }
    }
}

impl std::error::Error for DatasetError {}

/// Shorthand for this module's results.
pub type Result<T> = std::result::Result<T, DatasetError>;

/// The true field on the workspace raster. Equality treats no-data pixels as equal.
#[derive(Debug, Clone)]
pub struct Field {
    /// Raster columns (x).
    pub nx: usize,
    /// Raster rows (y).
    pub ny: usize,
    /// Values, row-major `j * nx + i`, `j = 0` at `y = 0`; `NaN` = no-data.
    pub values: Vec<f64>,
    /// Short name for reports: the built-in name or the file name.
    pub name: String,
    /// Provenance: path, band/channel, fit, normalisation, or the built-in's origin.
    pub source: String,
}

impl PartialEq for Field {
    fn eq(&self, other: &Self) -> bool {
        self.nx == other.nx
            && self.ny == other.ny
            && self.name == other.name
            && self.source == other.source
            && self.values.len() == other.values.len()
            && self
                .values
                .iter()
                .zip(&other.values)
                .all(|(a, b)| a == b || (a.is_nan() && b.is_nan()))
    }
}

impl Field {
    /// Number of pixels with data.
    pub fn data_count(&self) -> usize {
        self.values.iter().filter(|v| !v.is_nan()).count()
    }

    /// The no-data mask of the raster (a set bit = no-data). Fields built by this module
    /// never exceed the mask's capacity.
    pub fn mask(&self) -> Mask {
        let mut m = Mask::all_data(self.values.len());
        for (k, v) in self.values.iter().enumerate() {
            if v.is_nan() {
                m.set_no_data(k, true);
            }
        }
        m
    }

    /// The value of pixel `(i, j)`; `None` for no-data or outside the raster.
    pub fn value(&self, i: usize, j: usize) -> Option<f64> {
        if i >= self.nx || j >= self.ny {
            return None;
        }
        let v = *self.values.get(j * self.nx + i)?;
        (!v.is_nan()).then_some(v)
    }

    /// The data values (no-data skipped), in raster order.
    pub fn data_values(&self) -> impl Iterator<Item = f64> + '_ {
        self.values.iter().copied().filter(|v| !v.is_nan())
    }
}

/// A 2-D grid as read from a file, before fitting: `rows x cols`, row-major, row 0 = the
/// first row stored in the file (the top of an image). `NaN` = no-data.
#[derive(Debug, Clone, PartialEq)]
pub struct RawGrid {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Values, `r * cols + c`.
    pub values: Vec<f64>,
    /// Where it came from (path and band/channel), carried into [`Field::source`].
    pub source: String,
}

impl RawGrid {
    /// The value at row `r`, column `c` (`NaN` outside).
    pub fn get(&self, r: usize, c: usize) -> f64 {
        if r >= self.rows || c >= self.cols {
            return f64::NAN;
        }
        self.values
            .get(r * self.cols + c)
            .copied()
            .unwrap_or(f64::NAN)
    }
}

/// How to read, fit and normalise a dataset. `None` = not given.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadOptions {
    /// TIFF only: 1-based sample (multi-sample image) or page (single-sample pages).
    pub band: Option<u32>,
    /// PNG only: which channel; default gray (luminance of a colour image).
    pub channel: Option<Channel>,
    /// Files only: a value that also means no-data.
    pub nodata: Option<f64>,
    /// Grid to raster.
    pub fit: Fit,
    /// Value scaling.
    pub normalise: Normalise,
}

/// The file formats read, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Npy,
    Tiff,
    Png,
}

fn format_of(path: &Path) -> Option<Format> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "npy" => Some(Format::Npy),
        "tif" | "tiff" => Some(Format::Tiff),
        "png" => Some(Format::Png),
        _ => None,
    }
}

/// Check a raster size against [`MAX_FIELD_SIDE`].
pub(crate) fn check_raster(nx: usize, ny: usize) -> Result<()> {
    if nx == 0 || ny == 0 || nx > MAX_FIELD_SIDE || ny > MAX_FIELD_SIDE {
        return Err(DatasetError::Raster { nx, ny });
    }
    Ok(())
}

/// True when `v` is no-data: non-finite, or equal to `nodata` (also compared in `f32` when
/// the source stored `f32`, so a user's `-9999.1` matches the stored `f32` `-9999.1`).
pub(crate) fn is_nodata(v: f64, nodata: Option<f64>, stored_f32: bool) -> bool {
    if !v.is_finite() {
        return true;
    }
    match nodata {
        Some(nd) => v == nd || (stored_f32 && (v as f32) == (nd as f32)),
        None => false,
    }
}

fn reject(file: &str, what: &str, applies: &str) -> DatasetError {
    DatasetError::Option {
        file: file.to_string(),
        message: format!("{what} applies to {applies} only"),
    }
}

/// Read a file into a grid by its extension, with `opts.band` / `opts.channel` /
/// `opts.nodata` (a band for a PNG, or a channel for a TIFF, is an error).
pub fn load_raw(path: &Path, opts: &LoadOptions) -> Result<RawGrid> {
    let file = path.display().to_string();
    let format =
        format_of(path).ok_or_else(|| DatasetError::UnknownFormat { file: file.clone() })?;
    if opts.band.is_some() && format != Format::Tiff {
        return Err(reject(&file, "band", "TIFF files"));
    }
    if opts.channel.is_some() && format != Format::Png {
        return Err(reject(&file, "channel", "PNG files"));
    }
    let io = |e: std::io::Error| DatasetError::Io {
        file: file.clone(),
        message: e.to_string(),
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(DatasetError::Format {
            file,
            message: format!("{len} bytes is more than the {MAX_FILE_BYTES}-byte limit"),
        });
    }
    // Read capped whatever the file is (a symlink to a device reports no size).
    let bytes = read_capped(path, MAX_FILE_BYTES, "a dataset").map_err(|e| match e {
        ReadError::TooLarge { .. } => DatasetError::Format {
            file: file.clone(),
            message: format!("more than the {MAX_FILE_BYTES}-byte limit"),
        },
        ReadError::Io { source, .. } => io(source),
        other => DatasetError::Io {
            file: file.clone(),
            message: other.to_string(),
        },
    })?;
    match format {
        Format::Npy => read_npy(&bytes, &file, opts.nodata),
        Format::Tiff => read_tiff(&bytes, &file, opts.band, opts.nodata),
        Format::Png => read_png(&bytes, &file, opts.channel, opts.nodata),
    }
}

/// Load a dataset onto an `nx x ny` raster: `spec` is a built-in name (see
/// [`builtin_names`], or `synthetic:SEED`) or a file path ending `.npy`, `.tif`, `.tiff` or
/// `.png`. Reads, fits and normalises as `opts` says (see the module docs).
pub fn load(spec: &str, opts: &LoadOptions, nx: usize, ny: usize) -> Result<Field> {
    check_raster(nx, ny)?;
    let field = match builtin::lookup(spec)? {
        Some(b) => {
            for (set, what) in [
                (opts.band.is_some(), "band"),
                (opts.channel.is_some(), "channel"),
                (opts.nodata.is_some(), "nodata"),
            ] {
                if set {
                    return Err(reject(spec, what, "files"));
                }
            }
            b.field(nx, ny, opts.fit)?
        }
        None => {
            let path = Path::new(spec);
            if path.extension().is_none() {
                return Err(DatasetError::UnknownBuiltin {
                    name: spec.to_string(),
                });
            }
            let raw = load_raw(path, opts)?;
            let mut field = fit(&raw, nx, ny, opts.fit)?;
            field.name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| spec.to_string());
            field
        }
    };
    normalised(field, opts)
}

/// A grid held in memory (`rows x cols` values, row-major, row 0 at the top, as a file's)
/// onto an `nx x ny` raster, as [`load`] does a file: non-finite values and `opts.nodata`
/// are no-data (`stored_f32`: the values were `f32`, so `nodata` matches in `f32` too),
/// then fitted and normalised. `name` names it in errors and [`Field::name`].
pub fn load_grid(
    values: Vec<f64>,
    rows: usize,
    cols: usize,
    stored_f32: bool,
    name: &str,
    opts: &LoadOptions,
    (nx, ny): (usize, usize),
) -> Result<Field> {
    check_raster(nx, ny)?;
    for (set, what) in [
        (opts.band.is_some(), "band"),
        (opts.channel.is_some(), "channel"),
    ] {
        if set {
            return Err(reject(name, what, "files"));
        }
    }
    if rows.checked_mul(cols).is_none_or(|n| n > MAX_GRID_CELLS) {
        return Err(DatasetError::Format {
            file: name.to_string(),
            message: format!("{rows} x {cols} is more than the {MAX_GRID_CELLS}-cell limit"),
        });
    }
    let raw = RawGrid {
        rows,
        cols,
        values: values
            .into_iter()
            .map(|v| match is_nodata(v, opts.nodata, stored_f32) {
                true => f64::NAN,
                false => v,
            })
            .collect(),
        source: name.to_string(),
    };
    let mut field = fit(&raw, nx, ny, opts.fit)?;
    field.name = name.to_string();
    normalised(field, opts)
}

/// A fitted field checked for data and normalised as `opts` says.
fn normalised(mut field: Field, opts: &LoadOptions) -> Result<Field> {
    if field.data_count() == 0 {
        return Err(DatasetError::NoData { file: field.name });
    }
    opts.normalise.apply(&mut field)?;
    field.source = format!("{}; normalise {}", field.source, opts.normalise);
    Ok(field)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodata_matches_f32_storage() {
        let stored = 0.1f32 as f64;
        assert!(is_nodata(stored, Some(0.1), true));
        assert!(!is_nodata(stored, Some(0.1), false));
        assert!(is_nodata(f64::INFINITY, None, false));
        assert!(!is_nodata(3.0, Some(f64::NAN), false));
    }
}
