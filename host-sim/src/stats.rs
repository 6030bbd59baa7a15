//! Statistics for the study: the paired Wilcoxon signed-rank test, significance stars and
//! box-plot summaries.
//!
//! The test reproduces `scipy.stats.wilcoxon(x, y, alternative=...)` with scipy's defaults
//! (`zero_method="wilcox"`, `correction=False`, `method="auto"`) as in scipy 1.17, so that
//! the numbers we report can be checked against the paper's Python pipeline
//! (`tests/vectors/make_wilcoxon.py` writes the reference values, `tests/stats_scipy.rs`
//! compares them).
//!
//! # Which alternative the study uses
//! The study asks "is the error under setting B lower than under setting A?" for errors
//! paired by seed. With `a` the errors under A and `b` those under B, that is
//! `d = a - b > 0`, i.e. [`Alternative::Greater`] with `x = a, y = b`
//! ([`lower_error_test`] wraps exactly this).

use core::fmt;
use serde::{Deserialize, Serialize};

/// Alternative hypothesis about the differences `d = x - y` (scipy's `alternative`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Alternative {
    /// `d` is not symmetric about 0.
    TwoSided,
    /// `d` is shifted below 0 (`x` tends to be smaller than `y`).
    Less,
    /// `d` is shifted above 0 (`x` tends to be larger than `y`).
    Greater,
}

/// How the p-value was computed (scipy's `method="auto"` rule picks one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WilcoxonMethod {
    /// Exact null distribution of `R+` (no ties, no zeros, at most 50 pairs).
    Exact,
    /// Exhaustive sign-flip permutation test, i.e. the exact null distribution
    /// conditional on the tied ranks (ties or zeros present, at most 13 pairs).
    Permutation,
    /// Normal approximation with tie correction and no continuity correction.
    Asymptotic,
}

/// Result of [`wilcoxon_signed_rank`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Wilcoxon {
    /// scipy's `statistic`: `R+` (sum of ranks of positive differences) for one-sided
    /// tests, `min(R+, R-)` for the two-sided test.
    pub statistic: f64,
    /// scipy's `pvalue`.
    pub p_value: f64,
    /// Pairs used: non-zero differences (zero differences are dropped, "wilcox").
    pub n: usize,
    /// Zero differences that were dropped.
    pub zeros: usize,
    /// Whether some non-zero `|d|` were tied (average ranks were used).
    pub has_ties: bool,
    /// How the p-value was computed.
    pub method: WilcoxonMethod,
    /// Sum of ranks of the positive differences.
    pub r_plus: f64,
    /// Sum of ranks of the negative differences.
    pub r_minus: f64,
    /// `(R+ - n(n+1)/4) / se` for [`WilcoxonMethod::Asymptotic`], not sign-folded
    /// (scipy reports `-|z|` for two-sided tests), `None` otherwise.
    pub z: Option<f64>,
}

/// Why a test could not be computed. scipy returns NaN or raises for these; a typed
/// error keeps NaN out of the study's tables.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StatsError {
    /// `x` and `y` differ in length (scipy raises `ValueError`).
    LengthMismatch {
        /// Length of `x`.
        x: usize,
        /// Length of `y`.
        y: usize,
    },
    /// No pairs at all (scipy returns NaN).
    Empty,
    /// A difference is NaN, from a NaN input or `inf - inf` (scipy's
    /// `nan_policy="propagate"` returns NaN).
    NotANumber {
        /// Index of the first NaN difference.
        index: usize,
    },
    /// Every difference is zero, so no pair is left. scipy returns `p = 1` for at most 13
    /// pairs, NaN above, and raises for a single pair; callers should read it as "ns".
    AllZeroDifferences {
        /// Number of pairs given.
        pairs: usize,
    },
}

impl fmt::Display for StatsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LengthMismatch { x, y } => {
                write!(f, "paired samples differ in length ({x} vs {y})")
            }
            Self::Empty => write!(f, "no pairs to test"),
            Self::NotANumber { index } => write!(f, "difference {index} is NaN"),
            Self::AllZeroDifferences { pairs } => {
                write!(f, "all {pairs} paired differences are zero")
            }
        }
    }
}

impl std::error::Error for StatsError {}

/// scipy's `method="auto"` uses the exact distribution only up to this many pairs
/// (counted before dropping zeros).
const EXACT_MAX_PAIRS: usize = 50;
/// With ties or zeros, scipy enumerates all `2^len` sign flips up to this many pairs
/// (`2^13 < 9999`, its default number of resamples); above it falls back to the normal
/// approximation.
const PERMUTATION_MAX_PAIRS: usize = 13;

/// Wilcoxon signed-rank test on the paired samples `x` and `y` (`d = x - y`), matching
/// `scipy.stats.wilcoxon(x, y, alternative=alt)` with its defaults in scipy 1.17.
///
/// Method (scipy's "auto"), with `len` the number of pairs *including* zero differences:
/// - `len > 50`: normal approximation;
/// - otherwise, no ties and no zeros: exact distribution of `R+`;
/// - otherwise, `len <= 13`: exhaustive sign-flip permutation test;
/// - otherwise: normal approximation.
///
/// Zeros are dropped before ranking; ties get average ranks and, in the normal
/// approximation, the tie correction `sum(t^3 - t) / 48` of the variance. Exact and
/// permutation p-values are computed by counting sign assignments with dynamic
/// programming, so they are exact dyadic rationals.
pub fn wilcoxon_signed_rank(
    x: &[f64],
    y: &[f64],
    alt: Alternative,
) -> Result<Wilcoxon, StatsError> {
    if x.len() != y.len() {
        return Err(StatsError::LengthMismatch {
            x: x.len(),
            y: y.len(),
        });
    }
    if x.is_empty() {
        return Err(StatsError::Empty);
    }
    let d: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
    if let Some(index) = d.iter().position(|v| v.is_nan()) {
        return Err(StatsError::NotANumber { index });
    }
    let len = d.len();
    let mut nonzero: Vec<f64> = d.into_iter().filter(|&v| v != 0.0).collect();
    let zeros = len - nonzero.len();
    let n = nonzero.len();
    if n == 0 {
        return Err(StatsError::AllZeroDifferences { pairs: len });
    }

    // Rank |d| (average ranks for ties). Ranks are kept doubled so they stay integers.
    nonzero.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let mut doubled_ranks = Vec::with_capacity(n);
    let mut r_plus2: u64 = 0;
    let mut tie_sum: u128 = 0;
    let mut has_ties = false;
    let mut start = 0;
    while start < n {
        let mut end = start + 1;
        while end < n && nonzero[end].abs() == nonzero[start].abs() {
            end += 1;
        }
        let t = (end - start) as u64;
        // Ranks start+1 ..= end, average (start + 1 + end) / 2.
        let rank2 = (start + 1 + end) as u64;
        if t > 1 {
            has_ties = true;
            tie_sum += u128::from(t) * u128::from(t) * u128::from(t) - u128::from(t);
        }
        for v in &nonzero[start..end] {
            doubled_ranks.push(rank2);
            if *v > 0.0 {
                r_plus2 += rank2;
            }
        }
        start = end;
    }
    let total2 = (n * (n + 1)) as u64;
    let r_plus = r_plus2 as f64 / 2.0;
    let r_minus = (total2 - r_plus2) as f64 / 2.0;

    let method = if len > EXACT_MAX_PAIRS {
        WilcoxonMethod::Asymptotic
    } else if !has_ties && zeros == 0 {
        WilcoxonMethod::Exact
    } else if len <= PERMUTATION_MAX_PAIRS {
        WilcoxonMethod::Permutation
    } else {
        WilcoxonMethod::Asymptotic
    };

    let (p_value, z) = match method {
        WilcoxonMethod::Exact | WilcoxonMethod::Permutation => {
            (exact_p_value(&doubled_ranks, r_plus2, alt), None)
        }
        WilcoxonMethod::Asymptotic => {
            // Same operation order as scipy so z agrees to the last bit.
            let c = n as f64;
            let mn = c * (c + 1.0) * 0.25;
            let se = c * (c + 1.0) * (2.0 * c + 1.0);
            let se = ((se - tie_sum as f64 / 2.0) / 24.0).sqrt();
            let z = (r_plus - mn) / se;
            let p = match alt {
                Alternative::Greater => ndtr(-z),
                Alternative::Less => ndtr(z),
                Alternative::TwoSided => 2.0 * ndtr(-z.abs()),
            };
            (p, Some(z))
        }
    };

    let statistic = match alt {
        Alternative::TwoSided => r_plus.min(r_minus),
        Alternative::Less | Alternative::Greater => r_plus,
    };
    Ok(Wilcoxon {
        statistic,
        p_value,
        n,
        zeros,
        has_ties,
        method,
        r_plus,
        r_minus,
        z,
    })
}

/// One-sided test of "errors `b` are lower than errors `a`" (paired by seed): scipy's
/// `wilcoxon(a, b, alternative="greater")`.
pub fn lower_error_test(a: &[f64], b: &[f64]) -> Result<Wilcoxon, StatsError> {
    wilcoxon_signed_rank(a, b, Alternative::Greater)
}

/// Holm's step-down adjustment of `p` for a family of `p.len()` tests (Holm 1979;
/// `statsmodels.stats.multitest.multipletests(p, method="holm")[1]`): the `i`-th
/// smallest p-value is multiplied by `m - i + 1`, then made non-decreasing in that order
/// and capped at 1. Returned in the input order. NaN sorts last and stays NaN.
pub fn holm_adjust(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut adjusted = vec![f64::NAN; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = if p[i].is_nan() { f64::NAN } else { running };
    }
    adjusted
}

/// p-value from the null distribution of `2 R+` under uniform random signs, found by
/// counting the subsets of `doubled_ranks` with each sum. Only called with at most 50
/// ranks, so every count is below `2^50` and the division by `2^n` is exact in f64.
fn exact_p_value(doubled_ranks: &[u64], r_plus2: u64, alt: Alternative) -> f64 {
    let max_sum: u64 = doubled_ranks.iter().sum();
    let mut counts = vec![0u64; max_sum as usize + 1];
    counts[0] = 1;
    let mut reach = 0usize;
    for &w in doubled_ranks {
        let w = w as usize;
        for s in (0..=reach).rev() {
            let c = counts[s];
            if c != 0 {
                counts[s + w] += c;
            }
        }
        reach += w;
    }
    let total = 2f64.powi(doubled_ranks.len() as i32);
    let obs = r_plus2 as usize;
    // scipy compares the permutation null with a 100-ulp relative tolerance; sums of
    // half-integer ranks are exact, so the plain integer comparison is the same.
    let le: u64 = counts[..=obs].iter().sum();
    let ge: u64 = counts[obs..].iter().sum();
    let p_less = le as f64 / total;
    let p_greater = ge as f64 / total;
    match alt {
        Alternative::Less => p_less,
        Alternative::Greater => p_greater,
        Alternative::TwoSided => (2.0 * p_less.min(p_greater)).min(1.0),
    }
}

/// Standard normal CDF, as cephes' `ndtr` (scipy.special.ndtr): `erf` near 0, `erfc`
/// elsewhere so that far tails keep full relative accuracy.
fn ndtr(a: f64) -> f64 {
    let x = a * core::f64::consts::FRAC_1_SQRT_2;
    let z = x.abs();
    if z < core::f64::consts::FRAC_1_SQRT_2 {
        0.5 + 0.5 * libm::erf(x)
    } else {
        let y = 0.5 * libm::erfc(z);
        if x > 0.0 {
            1.0 - y
        } else {
            y
        }
    }
}

/// Significance stars as in the paper: `***` p <= 0.001, `**` p <= 0.01, `*` p <= 0.05,
/// `ns` otherwise (also for NaN).
pub fn stars(p: f64) -> &'static str {
    if p <= 1e-3 {
        "***"
    } else if p <= 1e-2 {
        "**"
    } else if p <= 5e-2 {
        "*"
    } else {
        "ns"
    }
}

/// Sorted copy of the non-NaN values (NaN are dropped, as seaborn does for box plots).
fn sorted_finite(x: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = x.iter().copied().filter(|v| !v.is_nan()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Quantile `q` of sorted, NaN-free data: the core's `numpy.quantile` (linear, bit for
/// bit); `None` if empty, `q` is outside `[0, 1]` or a value it reads is infinite.
fn quantile_sorted(v: &[f64], q: f64) -> Option<f64> {
    qipp_core::quantile::quantile_sorted(v, q).ok()
}

/// Quantile `q` in `[0, 1]` like `numpy.quantile(x, q)` (linear), ignoring NaN; `None`
/// if no value is left, `q` is outside `[0, 1]` or a value it reads is infinite.
pub fn quantile(x: &[f64], q: f64) -> Option<f64> {
    quantile_sorted(&sorted_finite(x), q)
}

/// Median as `numpy.percentile(x, 50)` (what matplotlib's box plot uses), ignoring NaN.
pub fn median(x: &[f64]) -> Option<f64> {
    quantile(x, 0.5)
}

/// `(Q1, median, Q3)` as `numpy.percentile(x, [25, 50, 75])`, ignoring NaN.
pub fn quartiles(x: &[f64]) -> Option<(f64, f64, f64)> {
    let v = sorted_finite(x);
    if v.is_empty() {
        return None;
    }
    Some((
        quantile_sorted(&v, 0.25)?,
        quantile_sorted(&v, 0.5)?,
        quantile_sorted(&v, 0.75)?,
    ))
}

/// `(min, max)`, ignoring NaN.
pub fn min_max(x: &[f64]) -> Option<(f64, f64)> {
    let v = sorted_finite(x);
    Some((*v.first()?, *v.last()?))
}

/// Everything a box needs, computed like matplotlib's `cbook.boxplot_stats(whis=1.5)`
/// (which seaborn's box plots use).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxStats {
    /// Number of values (NaN excluded).
    pub n: usize,
    /// Smallest value.
    pub min: f64,
    /// First quartile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Third quartile.
    pub q3: f64,
    /// Largest value.
    pub max: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Lower whisker end: smallest value `>= q1 - 1.5 IQR` (never above `q1`).
    pub whisker_lo: f64,
    /// Upper whisker end: largest value `<= q3 + 1.5 IQR` (never below `q3`).
    pub whisker_hi: f64,
    /// Values beyond the whiskers, ascending.
    pub outliers: Vec<f64>,
}

/// Box-plot summary of `x` (NaN ignored); `None` if no value is left or a quartile reads
/// an infinite value.
pub fn box_stats(x: &[f64]) -> Option<BoxStats> {
    let v = sorted_finite(x);
    if v.is_empty() {
        return None;
    }
    let q1 = quantile_sorted(&v, 0.25)?;
    let median = quantile_sorted(&v, 0.5)?;
    let q3 = quantile_sorted(&v, 0.75)?;
    let iqr = q3 - q1;
    let lo_limit = q1 - 1.5 * iqr;
    let hi_limit = q3 + 1.5 * iqr;
    let whisker_hi = match v.iter().rev().find(|&&t| t <= hi_limit) {
        Some(&t) if t >= q3 => t,
        _ => q3,
    };
    let whisker_lo = match v.iter().find(|&&t| t >= lo_limit) {
        Some(&t) if t <= q1 => t,
        _ => q1,
    };
    let outliers = v
        .iter()
        .copied()
        .filter(|&t| t < whisker_lo || t > whisker_hi)
        .collect();
    Some(BoxStats {
        n: v.len(),
        min: v[0],
        q1,
        median,
        q3,
        max: v[v.len() - 1],
        mean: v.iter().sum::<f64>() / v.len() as f64,
        whisker_lo,
        whisker_hi,
        outliers,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stars_thresholds_are_inclusive() {
        assert_eq!(stars(1e-3), "***");
        assert_eq!(stars(0.0011), "**");
        assert_eq!(stars(1e-2), "**");
        assert_eq!(stars(0.05), "*");
        assert_eq!(stars(0.0500001), "ns");
        assert_eq!(stars(f64::NAN), "ns");
    }

    #[test]
    fn exact_small_case() {
        // All 5 differences positive: p = 2^-5 one-sided.
        let a = [1.0, 2.0, 3.0, 4.0, 5.0];
        let b = [0.0; 5];
        let r = wilcoxon_signed_rank(&a, &b, Alternative::Greater).unwrap();
        assert_eq!(r.method, WilcoxonMethod::Exact);
        assert_eq!(r.statistic, 15.0);
        assert_eq!(r.p_value, 1.0 / 32.0);
        let r = wilcoxon_signed_rank(&a, &b, Alternative::Less).unwrap();
        assert_eq!(r.p_value, 1.0);
        let r = wilcoxon_signed_rank(&a, &b, Alternative::TwoSided).unwrap();
        assert_eq!((r.statistic, r.p_value), (0.0, 1.0 / 16.0));
    }

    #[test]
    fn errors() {
        use StatsError::*;
        let g = Alternative::Greater;
        assert_eq!(
            wilcoxon_signed_rank(&[1.0], &[], g),
            Err(LengthMismatch { x: 1, y: 0 })
        );
        assert_eq!(wilcoxon_signed_rank(&[], &[], g), Err(Empty));
        assert_eq!(
            wilcoxon_signed_rank(&[1.0, f64::NAN], &[0.0, 0.0], g),
            Err(NotANumber { index: 1 })
        );
        assert_eq!(
            wilcoxon_signed_rank(&[f64::INFINITY], &[f64::INFINITY], g),
            Err(NotANumber { index: 0 })
        );
        assert_eq!(
            wilcoxon_signed_rank(&[1.0, 2.0], &[1.0, 2.0], g),
            Err(AllZeroDifferences { pairs: 2 })
        );
    }

    #[test]
    fn box_stats_like_matplotlib() {
        let x = [1.0, 2.0, 3.0, 4.0, 100.0, f64::NAN];
        let s = box_stats(&x).unwrap();
        assert_eq!(s.n, 5);
        assert_eq!((s.q1, s.median, s.q3), (2.0, 3.0, 4.0));
        assert_eq!((s.whisker_lo, s.whisker_hi), (1.0, 4.0));
        assert_eq!(s.outliers, vec![100.0]);
        assert_eq!(min_max(&x), Some((1.0, 100.0)));
        assert_eq!(median(&[1.0, 2.0]), Some(1.5));
        assert_eq!(box_stats(&[f64::NAN]), None);
        assert_eq!(quantile(&[1.0], 2.0), None);
    }
}
