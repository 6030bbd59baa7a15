//! The team's estimate of the lake's quantiles from the values it measured, with a 90 %
//! interval for each: the estimators every mission records and their shared types.
//!
//! - [`Estimator::Pooled`] (the paper's): numpy-linear quantiles of every measured pixel
//!   value pooled.
//! - [`Estimator::Declustered`]: the same pixels, each weighted by cell declustering
//!   ([`decluster`]), and weighted linear quantiles ([`weighted_quantile_sorted`]).
//! - [`Estimator::Posterior`]: quantiles of draws from the GP posterior; computed by the
//!   belief's own module, not here ([`EstimateError::NotHere`]).
//!
//! The interval is a bootstrap over whole images or whole 4 x 4-cell blocks
//! ([`bootstrap`], [`Unit`]): an image's pixels share their place and the drone's choice to
//! go there, so they are resampled together, and neighbouring images are alike, so a
//! block is the safer unit. The default interval ([`Interval::Calibrated`]) is the
//! Student-t block interval widened by a factor measured on synthetic fields
//! ([`inflation`]): what the team never flew over is most of the error, and no
//! resampling of what it saw can show it.
//!
//! Everything is `no_std`, allocation-free and panic-free: the caller owns the samples
//! and the [`Scratch`] buffers, whose sizes are checked ([`EstimateError::BufferTooSmall`]).
//! The host and the firmware call the same functions, so they agree bit for bit.
//!
//! # Example
//! ```
//! use qipp_core::estimate::{bootstrap, prepare, Estimate, Estimator, Interval, Sample, Scratch,
//!     DECLUSTER_BLOCK_CELLS, BOOTSTRAP_RESAMPLES};
//!
//! // Four images of 3 pixels: (value, cell col, cell row, image id).
//! let mut samples = [0.0; 12].map(|_| Sample::new(0.0, 0, 0, 0));
//! for (k, s) in samples.iter_mut().enumerate() {
//!     *s = Sample::new(0.1 * k as f64, (k / 3) as u8, 0, (k / 3) as u32);
//! }
//! let layout = prepare(&mut samples, DECLUSTER_BLOCK_CELLS)?;
//! let (mut im, mut bl, mut w) = ([0u32; 4], [0f64; 12], [0f64; 12]);
//! let mut rep = [0f64; 2 * BOOTSTRAP_RESAMPLES];
//! let mut scratch = Scratch { per_image: &mut im, per_block: &mut bl, weights: &mut w,
//!     replicates: &mut rep };
//! let mut out = [Estimate::NAN; 2];
//! let method = (Estimator::Pooled, Interval::StudentT);
//! bootstrap(&samples, layout, method, &[0.25, 0.75], 1, &mut scratch, &mut out)?;
//! assert!(out[0].lower <= out[0].value && out[0].value <= out[0].upper);
//! # Ok::<(), qipp_core::estimate::EstimateError>(())
//! ```

mod bootstrap;
mod decluster;
pub mod posterior;

pub use bootstrap::{
    bootstrap, counted, inflation, point, student_t_quantile, Interval, BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_STREAM, FEW_UNITS, INTERVAL_LEVEL,
};
pub use decluster::{decluster, weighted_quantile_sorted, DECLUSTER_BLOCK_CELLS};

/// Which estimate of the lake's quantiles a mission reports (`--estimator`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Estimator {
    /// Quantiles of every measured value pooled (the paper's).
    Pooled,
    /// Quantiles of the measured values weighted by cell declustering.
    Declustered,
    /// Quantiles of draws from the team's GP posterior over the lake.
    Posterior,
}

impl Estimator {
    /// Every estimator, in the order RUN.json and runs.csv list them.
    pub const ALL: [Estimator; 3] = [
        Estimator::Pooled,
        Estimator::Declustered,
        Estimator::Posterior,
    ];

    /// Its name on the command line, in RUN.json and in runs.csv.
    pub const fn name(self) -> &'static str {
        match self {
            Estimator::Pooled => "pooled",
            Estimator::Declustered => "declustered",
            Estimator::Posterior => "posterior",
        }
    }

    /// The estimator called `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.name() == name)
    }
}

/// One quantile's estimate and its [`INTERVAL_LEVEL`] interval (same units as the field).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Estimate {
    /// The point estimate.
    pub value: f64,
    /// Lower end of the interval.
    pub lower: f64,
    /// Upper end of the interval.
    pub upper: f64,
}

impl Estimate {
    /// Not computed (all NaN).
    pub const NAN: Self = Self {
        value: f64::NAN,
        lower: f64::NAN,
        upper: f64::NAN,
    };

    /// True when the interval holds `truth` (ends included).
    pub fn covers(&self, truth: f64) -> bool {
        self.lower <= truth && truth <= self.upper
    }
}

/// One measured pixel value with where and in which image it was measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    value: f64,
    col: u8,
    row: u8,
    image: u32,
    /// Dense image index (0..images), set by [`prepare`].
    image_ix: u32,
    /// Dense declustering block index (0..blocks), set by [`prepare`].
    block_ix: u32,
}

impl Sample {
    /// The index of its resampling unit under `unit`.
    pub(crate) const fn unit(&self, unit: Unit) -> usize {
        match unit {
            Unit::Image => self.image_ix as usize,
            Unit::Block => self.block_ix as usize,
        }
    }

    /// A pixel value measured in the image `image` (any id, one per image) taken over
    /// the grid cell (`col`, `row`).
    pub const fn new(value: f64, col: u8, row: u8, image: u32) -> Self {
        Self {
            value,
            col,
            row,
            image,
            image_ix: 0,
            block_ix: 0,
        }
    }

    /// The measured value.
    pub const fn value(&self) -> f64 {
        self.value
    }

    /// The image's id as given to [`Sample::new`].
    pub const fn image(&self) -> u32 {
        self.image
    }
}

/// What the bootstrap resamples: whole images, or whole declustering blocks (every
/// image in a block of [`DECLUSTER_BLOCK_CELLS`] x [`DECLUSTER_BLOCK_CELLS`] cells together:
/// a spatial block bootstrap, for paths whose neighbouring images are alike).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Unit {
    /// Each image is a unit.
    Image,
    /// Each occupied declustering block is a unit.
    Block,
}

/// What [`prepare`] found: the number of distinct images and occupied declustering
/// blocks, and the resampling unit ([`Unit::Image`] unless changed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Distinct images among the samples.
    pub images: usize,
    /// Distinct declustering blocks holding a sample.
    pub blocks: usize,
    /// Samples.
    pub samples: usize,
    /// What the bootstrap resamples.
    pub unit: Unit,
}

impl Layout {
    /// Resampling units: [`Scratch::per_image`]'s length needed.
    pub const fn units(&self) -> usize {
        match self.unit {
            Unit::Image => self.images,
            Unit::Block => self.blocks,
        }
    }
}

/// The caller's working memory for [`point`] and [`bootstrap`].
pub struct Scratch<'a> {
    /// One count per resampling unit: at least [`Layout::units`].
    pub per_image: &'a mut [u32],
    /// One total per declustering block: at least [`Layout::blocks`].
    pub per_block: &'a mut [f64],
    /// One weight per sample: at least [`Layout::samples`].
    pub weights: &'a mut [f64],
    /// The bootstrap's replicates: at least quantiles x [`BOOTSTRAP_RESAMPLES`].
    pub replicates: &'a mut [f64],
}

/// Why an estimate could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EstimateError {
    /// No samples.
    Empty,
    /// A sample value is NaN or infinite.
    NotFinite,
    /// A probability is NaN or outside `[0, 1]`.
    BadProbability,
    /// A caller-owned buffer is shorter than needed.
    BufferTooSmall {
        /// Which buffer: "per_image", "per_block", "weights", "replicates" or "out".
        buffer: &'static str,
        /// Its length needed.
        needed: usize,
    },
    /// The samples were not [`prepare`]d (or were changed since).
    NotPrepared,
    /// The estimator is not computed from samples alone (the posterior's draws come from
    /// the GP belief).
    NotHere,
    /// A declustering block side of 0 cells.
    BadBlock,
}

impl core::fmt::Display for EstimateError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EstimateError::Empty => f.write_str("no values were measured"),
            EstimateError::NotFinite => f.write_str("a measured value is not a finite number"),
            EstimateError::BadProbability => f.write_str("a quantile level is outside 0..1"),
            EstimateError::BufferTooSmall { buffer, needed } => {
                write!(f, "the estimate's {buffer} buffer needs {needed} entries")
            }
            EstimateError::NotPrepared => f.write_str("the samples were not prepared"),
            EstimateError::NotHere => {
                f.write_str("the posterior estimate is computed from the GP belief")
            }
            EstimateError::BadBlock => f.write_str("the declustering block side is 0 cells"),
        }
    }
}

/// Readies `samples` for [`point`] and [`bootstrap`]: checks every value is finite,
/// numbers the images and the declustering blocks (`block_cells` x `block_cells` grid
/// cells, [`DECLUSTER_BLOCK_CELLS`] by default) densely, and sorts the samples by value
/// (ties by image id, then cell), so the result does not depend on the input order.
pub fn prepare(samples: &mut [Sample], block_cells: u8) -> Result<Layout, EstimateError> {
    if samples.is_empty() {
        return Err(EstimateError::Empty);
    }
    if block_cells == 0 {
        return Err(EstimateError::BadBlock);
    }
    if samples.iter().any(|s| !s.value.is_finite()) {
        return Err(EstimateError::NotFinite);
    }
    samples.sort_unstable_by_key(|s| s.image);
    let images = number_runs(samples, |s| s.image, |s, ix| s.image_ix = ix);
    let block = |s: &Sample| (s.row / block_cells, s.col / block_cells);
    samples.sort_unstable_by_key(block);
    let blocks = number_runs(samples, block, |s, ix| s.block_ix = ix);
    samples.sort_unstable_by(|a, b| {
        a.value
            .total_cmp(&b.value)
            .then(a.image.cmp(&b.image))
            .then((a.row, a.col).cmp(&(b.row, b.col)))
    });
    Ok(Layout {
        images,
        blocks,
        samples: samples.len(),
        unit: Unit::Image,
    })
}

/// Gives each run of equal `key` in the (key-sorted) `samples` the next index; returns
/// the number of runs.
fn number_runs<K: PartialEq>(
    samples: &mut [Sample],
    key: impl Fn(&Sample) -> K,
    mut set: impl FnMut(&mut Sample, u32),
) -> usize {
    let mut runs = 0u32;
    let mut prev: Option<K> = None;
    for s in samples.iter_mut() {
        let k = key(s);
        if prev.as_ref() != Some(&k) {
            runs += 1;
            prev = Some(k);
        }
        set(s, runs - 1);
    }
    runs as usize
}

/// `Err(BufferTooSmall)` unless `buf` holds at least `needed` entries.
fn need<T>(buf: &[T], needed: usize, buffer: &'static str) -> Result<(), EstimateError> {
    if buf.len() < needed {
        Err(EstimateError::BufferTooSmall { buffer, needed })
    } else {
        Ok(())
    }
}
