//! Point estimates and the bootstrap over whole images that gives their intervals.
//!
//! A resample draws the mission's images with replacement (as many as it has, each
//! equally likely) and keeps each drawn image's pixels together: pixels of one image
//! share their place and the drone's decision to go there, so resampling single pixels
//! would treat 25 neighbours as 25 independent draws and give intervals far too narrow.
//! The estimator is recomputed on every resample ([`BOOTSTRAP_RESAMPLES`] of them); the
//! interval at [`INTERVAL_LEVEL`] is made from those replicates by one of two rules
//! ([`Interval`]):
//!
//! - [`Interval::Percentile`]: the replicates' numpy-linear quantiles at 5 % and 95 %.
//! - [`Interval::StudentT`]: the estimate plus or minus `t(0.95; images - 1)` times the
//!   replicates' standard deviation, itself scaled by `sqrt(images / (images - 1))`. With
//!   few images the percentile rule under-covers (the resample's spread is that of a
//!   sample of `images` units, smaller than the estimator's by about `(images - 1) /
//!   images`, and its tails are rough); Student's t on `images - 1` degrees of freedom is
//!   the textbook correction for an estimated scale from that many units.
//!
//! Memory (caller-owned, see [`Scratch`]): one `u32` per image, one `f64` per
//! declustering block and per sample, and `quantiles x BOOTSTRAP_RESAMPLES` `f64`
//! (12.5 KiB for 8 quantiles). Work: `BOOTSTRAP_RESAMPLES x quantiles` passes over the
//! samples (plus one declustering pass a resample for the declustered estimator).

use super::decluster::{decluster, weighted_quantile_sorted};
use super::{need, Estimate, EstimateError, Estimator, Layout, Sample, Scratch, Unit};
use crate::config::MAX_QUANTILES;
use crate::quantile::{betainc, lerp, quantile_sorted};
use crate::rng::{stream, uniform_index};

/// Bootstrap resamples per interval. 200 puts the 5 % and 95 % ends of a 90 % interval
/// within about 0.015 in probability of where infinitely many would (binomial sd of
/// a 5 % tail over 200 draws), a small part of the interval's own error.
pub const BOOTSTRAP_RESAMPLES: usize = 200;

/// The intervals' nominal coverage.
pub const INTERVAL_LEVEL: f64 = 0.90;

/// How an interval is made from the bootstrap's replicates (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Interval {
    /// The replicates' 5 % and 95 % quantiles.
    Percentile,
    /// The estimate +- Student's t times the replicates' small-sample-scaled sd.
    StudentT,
    /// [`Interval::StudentT`]'s half-width times the estimator's [`inflation`],
    /// calibrated on the synthetic fields so that 90 % of intervals hold the truth.
    Calibrated,
}

impl Interval {
    /// Both rules, in the order reports list them.
    pub const ALL: [Interval; 3] = [
        Interval::Percentile,
        Interval::StudentT,
        Interval::Calibrated,
    ];

    /// Its name in RUN.json, runs.csv and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Interval::Percentile => "percentile",
            Interval::StudentT => "student-t",
            Interval::Calibrated => "calibrated",
        }
    }
}

/// The purpose of the bootstrap's random stream, derived from the mission seed by
/// [`crate::rng::stream`] (the simulator's other purposes are 1 to 6, 100 and up, and the
/// images' `2^32 + ...`).
pub const BOOTSTRAP_STREAM: u64 = 7;

/// The estimator's value for each probability of `q` into `out`, from the prepared
/// `samples` (each image counted once).
pub fn point(
    samples: &[Sample],
    layout: Layout,
    estimator: Estimator,
    q: &[f64],
    scratch: &mut Scratch<'_>,
    out: &mut [f64],
) -> Result<(), EstimateError> {
    need(scratch.per_image, layout.units(), "per_image")?;
    need(out, q.len(), "out")?;
    scratch.per_image[..layout.units()]
        .iter_mut()
        .for_each(|m| *m = 1);
    counted(samples, layout, estimator, q, scratch, out)
}

/// Point estimates and [`INTERVAL_LEVEL`] bootstrap intervals over whole images, for
/// each probability of `q`, into `out`. The resamples are drawn from
/// `stream(seed, BOOTSTRAP_STREAM)`, so the same seed gives the same intervals.
pub fn bootstrap(
    samples: &[Sample],
    layout: Layout,
    (estimator, interval): (Estimator, Interval),
    q: &[f64],
    seed: u64,
    scratch: &mut Scratch<'_>,
    out: &mut [Estimate],
) -> Result<(), EstimateError> {
    let nq = q.len();
    need(out, nq, "out")?;
    need(scratch.replicates, nq * BOOTSTRAP_RESAMPLES, "replicates")?;
    let mut values = [0.0; MAX_QUANTILES];
    if nq > MAX_QUANTILES {
        return Err(EstimateError::BufferTooSmall {
            buffer: "out",
            needed: nq,
        });
    }
    let values = &mut values[..nq];
    point(samples, layout, estimator, q, scratch, values)?;
    let mut rng = stream(seed, BOOTSTRAP_STREAM);
    for b in 0..BOOTSTRAP_RESAMPLES {
        let units = layout.units();
        let counts = &mut scratch.per_image[..units];
        counts.iter_mut().for_each(|m| *m = 0);
        for _ in 0..units {
            if let Some(m) = counts.get_mut(uniform_index(&mut rng, units)) {
                *m += 1;
            }
        }
        let mut rep = [0.0; MAX_QUANTILES];
        counted(samples, layout, estimator, q, scratch, &mut rep[..nq])?;
        for (j, r) in rep[..nq].iter().enumerate() {
            scratch.replicates[j * BOOTSTRAP_RESAMPLES + b] = *r;
        }
    }
    let tail = (1.0 - INTERVAL_LEVEL) / 2.0;
    for ((j, e), &v) in out.iter_mut().enumerate().zip(values.iter()) {
        let reps = &mut scratch.replicates[j * BOOTSTRAP_RESAMPLES..(j + 1) * BOOTSTRAP_RESAMPLES];
        *e = match interval {
            Interval::Percentile => {
                reps.sort_unstable_by(f64::total_cmp);
                let at = |p| quantile_sorted(reps, p).map_err(|_| EstimateError::NotFinite);
                Estimate {
                    value: v,
                    lower: at(tail)?,
                    upper: at(1.0 - tail)?,
                }
            }
            Interval::StudentT | Interval::Calibrated => {
                let scale = if interval == Interval::Calibrated {
                    inflation(estimator, layout.units())
                } else {
                    1.0
                };
                let half = scale * student_t_half_width(reps, layout.units());
                Estimate {
                    value: v,
                    lower: v - half,
                    upper: v + half,
                }
            }
        };
    }
    Ok(())
}

/// Below this many resampling units an interval is "few-unit" and widened by the larger
/// factor of [`inflation`].
pub const FEW_UNITS: usize = 10;

/// The factor [`Interval::Calibrated`] widens [`Interval::StudentT`] by, for `estimator`
/// over `units` resampling units (1 for the posterior, whose draws give their own
/// interval).
///
/// A path's images are a selective sample of a spatially correlated lake, and most of the
/// lake is never seen, so a bootstrap of what was seen is too narrow; more so when the
/// path covers few blocks (one drone's 15 images span 3 to 9 blocks of 4 x 4 cells). The
/// factors are the 90 % quantiles of `|estimate - truth| / half-width` of the Student-t
/// block bootstrap over 240 missions on the synthetic fields (synthetic-A and -B, seeds
/// 100 to 104, teams of 1, 4 and 8, the four planners, both quantile sets, noise sd
/// 0.05; `docs/results/estimators/calibrate.sh`), split at [`FEW_UNITS`] blocks; they
/// are checked on St. Clair and the Baltic days, which took no part in the fit.
pub const fn inflation(estimator: Estimator, units: usize) -> f64 {
    let few = units < FEW_UNITS;
    match estimator {
        Estimator::Pooled if few => 15.3,
        Estimator::Pooled => 1.70,
        Estimator::Declustered if few => 18.7,
        Estimator::Declustered => 2.00,
        Estimator::Posterior => 1.0,
    }
}

/// `t(1 - tail; images - 1) sqrt(images / (images - 1)) sd(reps)`; 0 for one image
/// (nothing to resample).
fn student_t_half_width(reps: &[f64], images: usize) -> f64 {
    if images < 2 || reps.len() < 2 {
        return 0.0;
    }
    let n = reps.len() as f64;
    let mean = reps.iter().sum::<f64>() / n;
    let var = reps.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / (n - 1.0);
    let k = images as f64;
    let df = k - 1.0;
    libm::sqrt(var * k / df) * student_t_quantile(0.5 + INTERVAL_LEVEL / 2.0, df)
}

/// Student's t quantile at `p` in (0.5, 1) for `df` degrees of freedom, by bisection on
/// the cdf `1 - I(df / (df + t^2); df/2, 1/2) / 2` (to 1e-12 in t after 64 halvings).
pub fn student_t_quantile(p: f64, df: f64) -> f64 {
    let cdf = |t: f64| 1.0 - 0.5 * betainc(df / 2.0, 0.5, df / (df + t * t));
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut grow = 0;
    while cdf(hi) < p && grow < 64 {
        hi *= 2.0;
        grow += 1;
    }
    for _ in 0..64 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The estimator's value for each probability of `q` into `out`, with image `i`
/// counted `scratch.per_image[i]` times (what a bootstrap resample computes; all 1 is
/// [`point`]).
pub fn counted(
    samples: &[Sample],
    layout: Layout,
    estimator: Estimator,
    q: &[f64],
    scratch: &mut Scratch<'_>,
    out: &mut [f64],
) -> Result<(), EstimateError> {
    if layout.samples != samples.len() {
        return Err(EstimateError::NotPrepared);
    }
    match estimator {
        Estimator::Pooled => {
            for (o, &p) in out.iter_mut().zip(q) {
                *o = pooled_quantile(samples, layout.unit, scratch.per_image, p)?;
            }
        }
        Estimator::Declustered => {
            decluster(
                samples,
                layout,
                scratch.per_image,
                scratch.per_block,
                scratch.weights,
            )?;
            let weights = &scratch.weights[..samples.len()];
            let pairs = samples.iter().zip(weights).map(|(s, &w)| (s.value, w));
            for (o, &p) in out.iter_mut().zip(q) {
                *o = weighted_quantile_sorted(pairs.clone(), p)?;
            }
        }
        Estimator::Posterior => return Err(EstimateError::NotHere),
    }
    Ok(())
}

/// `numpy.quantile(x, p)` of the value-sorted samples with image `i` repeated
/// `per_image[i]` times, without building that array: bit for bit
/// [`quantile_sorted`] of it (the same index and interpolation).
fn pooled_quantile(
    samples: &[Sample],
    unit: Unit,
    per_image: &[u32],
    p: f64,
) -> Result<f64, EstimateError> {
    if !(0.0..=1.0).contains(&p) {
        return Err(EstimateError::BadProbability);
    }
    let count = |s: &Sample| {
        per_image
            .get(s.unit(unit))
            .map(|&m| u64::from(m))
            .ok_or(EstimateError::NotPrepared)
    };
    let mut n = 0u64;
    for s in samples {
        n += count(s)?;
    }
    let last = n.checked_sub(1).ok_or(EstimateError::Empty)?;
    let h = last as f64 * p;
    let lo = if h >= last as f64 {
        last
    } else {
        libm::floor(h) as u64
    };
    let (mut a, mut b) = (None, None);
    let mut cum = 0u64;
    for s in samples {
        cum += count(s)?;
        if a.is_none() && lo < cum {
            a = Some(s.value);
        }
        if lo + 1 < cum {
            b = Some(s.value);
            break;
        }
    }
    let a = a.ok_or(EstimateError::Empty)?;
    if lo == last {
        return Ok(a);
    }
    let b = b.ok_or(EstimateError::Empty)?;
    Ok(lerp(a, b, h - lo as f64))
}
