//! Quantiles (numpy's default `linear` rule) and their Maritz-Jarrett standard errors.
//!
//! Everything here works on data the caller has already cleaned and sorted: no-data
//! values (NaN) are *skipped* before sorting, so they never reach these functions; a
//! non-finite value that does reach them gives [`QuantileError::NotFinite`].
//!
//! - [`quantile_sorted`] is `numpy.quantile(x, p)` (Hyndman-Fan type 7), bit for bit.
//! - [`mj_se_sorted`] is `scipy.stats.mstats.mjci(x, prob=[p])`: with
//!   `m = floor(p n + 0.5)` and `I` the regularised incomplete beta ([`betainc`]),
//!   `W_i = I(i/n; m-1, n-m) - I((i-1)/n; m-1, n-m)`, `C1 = sum W_i x(i)`,
//!   `C2 = sum W_i x(i)^2` and `se = sqrt(C2 - C1^2)`. Only the ranks around `m` whose
//!   weight matters are visited (both left-out tails below 1e-17), so the cost is the
//!   window (about 200 ranks for n = 625), not n.
//! - [`MjWeights`] keeps those weights for a fixed `(n, p)` so that the planner's hot
//!   path, which re-evaluates the standard error of many imagined GP means, is one short
//!   dot-product loop.
//!
//! # Edge cases (where scipy returns nan)
//! scipy gives nan whenever `m <= 1` or `m >= n` (its `beta.cdf` rejects the shapes
//! `m - 1 <= 0` or `n - m = 0`), so always for n = 1 and n = 2. The limits of those
//! beta distributions are point masses at 0 or 1, so we put all weight on rank 1
//! (`m <= 1`, including `m = 0` when `p n < 0.5`) or rank n (`m >= n`) and return
//! `se = 0`. For heavily tied data scipy's unshifted `C2 - C1^2` can round below zero
//! (nan) or leave ~1e-8 of noise; we accumulate about `x(m)`, which is exact for ties, and
//! clamp the variance at 0.
//!
//! # Accuracy
//! [`betainc`] is within 4e-14 relative of mpmath for values above 1e-30 (shapes up to
//! 15624). Our standard errors agree with a careful float64 evaluation of the formula to
//! 1e-14, and with scipy to 4e-11 for n <= 1024 (untied data). At n = 15625 scipy itself
//! is off by up to ~4e-9 relative: it takes the lower boundaries as `i/n - 1/n` rather than
//! `(i-1)/n`, so its weights sum to 1 only within ~1e-12, and its unshifted `C2 - C1^2`
//! multiplies that by `x(m)^2`. `tests/quantile_vectors.rs` checks both.
//!
//! # Example
//! ```
//! use qipp_core::quantile::{mj_se_sorted, quantile_sorted, MjWeights, QuantileSet};
//!
//! let sorted = [0.1, 0.2, 0.2, 0.4, 0.7, 0.9];
//! // numpy.quantile: (n - 1) p = 1.25 lies between x[1] = x[2] = 0.2; the median
//! // (n - 1) p = 2.5 is halfway between 0.2 and 0.4.
//! assert_eq!(quantile_sorted(&sorted, 0.25)?, 0.2);
//! assert!((quantile_sorted(&sorted, 0.5)? - 0.3).abs() < 1e-15);
//!
//! // The weights depend only on (n, p): compute them once, reuse for every data set.
//! let set = QuantileSet::quartiles();
//! for &p in set.as_slice() {
//!     let w = MjWeights::<64>::new(sorted.len(), p)?;
//!     let se = w.se(&sorted)?;
//!     assert!((se - mj_se_sorted(&sorted, p)?).abs() < 1e-12);
//! }
//! # Ok::<(), qipp_core::quantile::QuantileError>(())
//! ```
#![deny(clippy::indexing_slicing)]

use crate::config::MAX_QUANTILES;
use crate::real::Real;
use libm::{exp, floor, fma, lgamma, log, log1p, sqrt};

/// Why a quantile or standard error could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum QuantileError {
    /// No data (n = 0).
    Empty,
    /// A probability that is NaN or outside `[0, 1]` (outside `(0, 1)` for a
    /// [`QuantileSet`]).
    BadProbability,
    /// The Maritz-Jarrett weights need `needed` ranks but the window holds fewer.
    WindowTooSmall {
        /// Ranks whose weight is not negligible for this `(n, p)`.
        needed: usize,
    },
    /// A data value used by the computation is NaN or infinite (or its square
    /// overflows).
    NotFinite,
    /// The data length differs from the `n` the weights were computed for.
    LengthMismatch {
        /// `n` of the weights.
        expected: usize,
        /// Length of the data given.
        got: usize,
    },
    /// More probabilities than [`MAX_QUANTILES`].
    TooManyQuantiles,
}

/// `numpy.quantile(sorted, p)` with numpy's default `linear` method (Hyndman-Fan 7).
///
/// `sorted` must be ascending (not checked: unsorted data give a meaningless value, never
/// a panic). The virtual index is `(n - 1) p`, and the interpolation between its two
/// neighbours is numpy's `_lerp` (from the nearer end), so the result is bit-identical.
/// `sorted` may be `f32` or `f64` (the interpolation is `f64`).
pub fn quantile_sorted<R: Real>(sorted: &[R], p: f64) -> Result<f64, QuantileError> {
    let last = sorted.len().checked_sub(1).ok_or(QuantileError::Empty)?;
    check_p(p)?;
    let at = |k: usize| finite(sorted.get(k).map(|v| v.to_f64()));
    let h = last as f64 * p;
    if h >= last as f64 {
        return at(last);
    }
    let lo = floor(h) as usize;
    let a = at(lo)?;
    let b = at(lo + 1)?;
    Ok(lerp(a, b, h - lo as f64))
}

/// numpy's `_lerp`: `a + (b - a) g`, computed from the nearer end so that `g = 1` gives
/// `b` exactly.
pub(crate) fn lerp(a: f64, b: f64, g: f64) -> f64 {
    let diff = b - a;
    if g >= 0.5 {
        b - diff * (1.0 - g)
    } else {
        a + diff * g
    }
}

/// The regularised incomplete beta function `I_x(a, b)`.
///
/// Continued fraction (DiDonato and Morris' form, see `beta_frac`) on the side of the
/// mean where it converges fast (`I_x(a, b) = 1 - I_{1-x}(b, a)` for
/// `x > (a+1)/(a+b+2)`). The prefactor
/// `x^a (1-x)^b / B(a, b)` uses Stirling's series for shapes >= 10 so it stays accurate
/// to ~1e-14 relative when a and b are in the ten thousands (plain `lgamma` differences
/// would lose ~1e-11 there).
///
/// Limits (those of `scipy.special.betainc`): `x <= 0` gives 0 and `x >= 1` gives 1;
/// `a = 0` (point mass at 0) gives 1 for `x > 0`; `b = 0` (point mass at 1) gives 0 for
/// `x < 1`; `a = b = 0` inside (0, 1), a negative or non-finite shape, or NaN give NaN.
pub fn betainc(a: f64, b: f64, x: f64) -> f64 {
    betainc_pair(a, b, x).0
}

/// Standard error of the `p` quantile of `sorted` by Maritz-Jarrett, as
/// `scipy.stats.mstats.mjci(sorted, prob=[p])`, with the edge-case rules of the
/// [module docs](self) (`se = 0` where scipy gives nan because `m <= 1` or `m >= n`).
///
/// Allocation-free; visits only the ranks around `m` whose weight is not negligible.
/// For repeated calls with the same `(n, p)` use [`MjWeights`].
pub fn mj_se_sorted(sorted: &[f64], p: f64) -> Result<f64, QuantileError> {
    mj_se_sorted_in(sorted, p)
}

/// [`mj_se_sorted`] of `f32` or `f64` data (the weights and sums in `f64`; for `f64`
/// data exactly `mj_se_sorted`): for a standard error taken once per `(n, p)`, where
/// computing [`MjWeights`] to keep would cost the same.
pub fn mj_se_sorted_in<R: Real>(sorted: &[R], p: f64) -> Result<f64, QuantileError> {
    let n = sorted.len();
    let m = mj_rank(n, p)?;
    let c = finite(sorted.get(m - 1).map(|v| v.to_f64()))?;
    let (mut s1, mut s2) = (0.0, 0.0);
    mj_walk(n, m, |i, w| {
        let d = sorted.get(i).ok_or(QuantileError::Empty)?.to_f64() - c;
        s1 += w * d;
        s2 += w * d * d;
        Ok(())
    })?;
    se_from_sums(s1, s2)
}

/// The Maritz-Jarrett weights of one `(n, p)`, kept for ranks `[start, start + len)`
/// (0-based) in a window of at most `W` ranks.
///
/// Computing the weights costs one incomplete beta per rank of the window; [`se`] is then
/// a dot product over the window only. `W = 384` holds
/// every `p` for `n` up to ~2050 (n = 625: at most 207 ranks, at the median); n = 15625
/// needs 1061 at the median. A profile's objective uses its own `W`
/// ([`crate::capacity::Capacity::MJ_WINDOW`]).
///
/// [`se`]: MjWeights::se
///
/// `R` is the scalar the weights are stored and summed in (computed in `f64`, then
/// rounded): `f32` on the paper profile ([`crate::real`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MjWeights<const W: usize, R = f64> {
    n: usize,
    p: f64,
    m: usize,
    start: usize,
    len: usize,
    tail: f64,
    w: [R; W],
}

impl<const W: usize, R: Real> MjWeights<W, R> {
    /// Placeholder for storage that is filled later (n = 0: [`se`](Self::se) returns
    /// [`QuantileError::Empty`] until replaced by [`new`](Self::new)).
    pub const EMPTY: Self = Self {
        n: 0,
        p: 0.0,
        m: 0,
        start: 0,
        len: 0,
        tail: 0.0,
        w: [R::ZERO; W],
    };

    /// Weights for `n` data and probability `p` in `[0, 1]`.
    ///
    /// Errors: [`QuantileError::Empty`] for n = 0, [`QuantileError::BadProbability`],
    /// and [`QuantileError::WindowTooSmall`] if more than `W` ranks carry weight.
    pub fn new(n: usize, p: f64) -> Result<Self, QuantileError> {
        let m = mj_rank(n, p)?;
        let mut w = [R::ZERO; W];
        let mut count = 0usize;
        let win = mj_walk(n, m, |_, wt| {
            if let Some(slot) = w.get_mut(count) {
                *slot = R::from_f64(wt);
            }
            count += 1;
            Ok(())
        })?;
        if count > W {
            return Err(QuantileError::WindowTooSmall { needed: count });
        }
        // The walk emits rank m, then downwards, then upwards: put the downward part in
        // ascending order.
        if let Some(down) = w.get_mut(..m - win.lo) {
            down.reverse();
        }
        Ok(Self {
            n,
            p,
            m,
            start: win.lo,
            len: count,
            tail: win.tail,
            w,
        })
    }

    /// The standard error of the `p` quantile of `sorted` (ascending, length `n`).
    pub fn se(&self, sorted: &[R]) -> Result<f64, QuantileError> {
        if self.n == 0 {
            return Err(QuantileError::Empty);
        }
        if sorted.len() != self.n {
            return Err(QuantileError::LengthMismatch {
                expected: self.n,
                got: sorted.len(),
            });
        }
        let c = match sorted.get(self.m.wrapping_sub(1)).copied() {
            Some(v) if v.is_finite() => v,
            Some(_) => return Err(QuantileError::NotFinite),
            None => return Err(QuantileError::Empty),
        };
        let xs = sorted
            .get(self.start..self.start + self.len)
            .ok_or(QuantileError::Empty)?;
        let (s1, s2) =
            xs.iter()
                .zip(self.weights())
                .fold((R::ZERO, R::ZERO), |(s1, s2), (&x, &w)| {
                    let d = x - c;
                    (s1 + w * d, s2 + w * d * d)
                });
        // In `R`, as the sums are (for `f64` exactly `se_from_sums`).
        let v = s2 - s1 * s1;
        if v.is_finite() {
            Ok(v.max(R::ZERO).sqrt().to_f64())
        } else {
            Err(QuantileError::NotFinite)
        }
    }

    /// Number of data the weights are for.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The probability.
    pub fn p(&self) -> f64 {
        self.p
    }

    /// scipy's rank `m = floor(p n + 0.5)`, clamped to `[1, n]` (1-based).
    pub fn m(&self) -> usize {
        self.m
    }

    /// First rank kept (0-based index into the sorted data).
    pub fn start(&self) -> usize {
        self.start
    }

    /// Number of ranks kept (at least 1, 0 only for [`EMPTY`](Self::EMPTY)).
    pub fn len(&self) -> usize {
        self.len
    }

    /// True only for [`EMPTY`](Self::EMPTY): a computed window holds at least rank `m`.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The kept weights, for ranks `start()..start() + len()`.
    pub fn weights(&self) -> &[R] {
        self.w.get(..self.len).unwrap_or(&[])
    }

    /// Total weight of the ranks left out (both tails, below 2e-17).
    pub fn tail_mass(&self) -> f64 {
        self.tail
    }
}

impl<const W: usize, R: Real> crate::capacity::Zeroed for MjWeights<W, R> {
    const ZERO: Self = Self::EMPTY;
}

/// [`MjWeights`] of any window, as a trait: lets a capacity profile name its window as a
/// type ([`crate::capacity::Capacity::Mj`]).
pub trait MjWindow<R>: Sized {
    /// Most ranks kept.
    const WINDOW: usize;
    /// [`MjWeights::new`].
    fn new(n: usize, p: f64) -> Result<Self, QuantileError>;
    /// [`MjWeights::se`].
    fn se(&self, sorted: &[R]) -> Result<f64, QuantileError>;
    /// [`MjWeights::start`].
    fn start(&self) -> usize;
    /// [`MjWeights::len`].
    fn len(&self) -> usize;
    /// [`MjWeights::is_empty`].
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl<const W: usize, R: Real> MjWindow<R> for MjWeights<W, R> {
    const WINDOW: usize = W;
    fn new(n: usize, p: f64) -> Result<Self, QuantileError> {
        MjWeights::new(n, p)
    }
    fn se(&self, sorted: &[R]) -> Result<f64, QuantileError> {
        MjWeights::se(self, sorted)
    }
    fn start(&self) -> usize {
        MjWeights::start(self)
    }
    fn len(&self) -> usize {
        MjWeights::len(self)
    }
}

/// The probabilities whose quantiles the team estimates (at most [`MAX_QUANTILES`]),
/// each finite and strictly inside (0, 1).
#[derive(Debug, Clone, PartialEq)]
pub struct QuantileSet {
    ps: heapless::Vec<f64, MAX_QUANTILES>,
}

impl QuantileSet {
    /// Placeholder for storage that is filled later (no probabilities).
    pub const EMPTY: Self = Self {
        ps: heapless::Vec::new(),
    };

    /// The paper's quartiles: 0.25, 0.5, 0.75.
    pub fn quartiles() -> Self {
        Self::from_array([0.25, 0.5, 0.75])
    }

    /// The paper's extremes: 0.9, 0.95, 0.99.
    pub fn extrema() -> Self {
        Self::from_array([0.9, 0.95, 0.99])
    }

    /// A set from `ps`, in the order given: not empty, at most [`MAX_QUANTILES`], each
    /// finite and strictly inside (0, 1).
    pub fn from_slice(ps: &[f64]) -> Result<Self, QuantileError> {
        if ps.is_empty() {
            return Err(QuantileError::Empty);
        }
        let mut v = heapless::Vec::new();
        for &p in ps {
            if !(p > 0.0 && p < 1.0) {
                return Err(QuantileError::BadProbability);
            }
            v.push(p).map_err(|_| QuantileError::TooManyQuantiles)?;
        }
        Ok(Self { ps: v })
    }

    /// The probabilities.
    pub fn as_slice(&self) -> &[f64] {
        self.ps.as_slice()
    }

    /// Number of probabilities (1 to [`MAX_QUANTILES`]; 0 only for
    /// [`EMPTY`](Self::EMPTY)).
    pub fn len(&self) -> usize {
        self.ps.len()
    }

    /// True only for [`EMPTY`](Self::EMPTY).
    pub fn is_empty(&self) -> bool {
        self.ps.is_empty()
    }

    fn from_array<const K: usize>(ps: [f64; K]) -> Self {
        let mut v = heapless::Vec::new();
        for p in ps {
            // K <= MAX_QUANTILES for the fixed sets above.
            let _ = v.push(p);
        }
        Self { ps: v }
    }
}

/// Both tails below this are left out of a Maritz-Jarrett window. That moves `se^2` by at
/// most ~6e-17 times the squared data range: below 1e-12 relative for the paper's data,
/// and an absolute floor of a few 1e-9 range when the true se is itself that small.
const MJ_TAIL: f64 = 1e-17;

/// Shapes at or above this use Stirling's series in the beta prefactor.
const STIRLING_MIN: f64 = 10.0;

/// Upper bound on continued-fraction iterations (a few hundred suffice for shapes ~1e4).
const CF_MAX_ITER: usize = 10_000;

/// ln(sqrt(2 pi)).
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

fn check_p(p: f64) -> Result<(), QuantileError> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(QuantileError::BadProbability)
    }
}

fn finite(x: Option<f64>) -> Result<f64, QuantileError> {
    match x {
        Some(v) if v.is_finite() => Ok(v),
        Some(_) => Err(QuantileError::NotFinite),
        None => Err(QuantileError::Empty),
    }
}

/// scipy's `m = int(p n + 0.5)`, clamped to `[1, n]` (see the module docs).
fn mj_rank(n: usize, p: f64) -> Result<usize, QuantileError> {
    if n == 0 {
        return Err(QuantileError::Empty);
    }
    check_p(p)?;
    let m = floor(p * n as f64 + 0.5) as usize;
    Ok(m.clamp(1, n))
}

/// `sqrt(C2 - C1^2)` from sums taken about a shift; the variance is clamped at 0.
fn se_from_sums(s1: f64, s2: f64) -> Result<f64, QuantileError> {
    let v = s2 - s1 * s1;
    if v.is_finite() {
        Ok(sqrt(v.max(0.0)))
    } else {
        Err(QuantileError::NotFinite)
    }
}

/// A Maritz-Jarrett window: its first rank (0-based) and the weight left out of both
/// tails.
struct Window {
    lo: usize,
    tail: f64,
}

/// Calls `emit(index, weight)` for the 0-based rank `m - 1`, then downwards, then upwards,
/// until both tails left out are below [`MJ_TAIL`]. `1 <= m <= n`.
fn mj_walk<F>(n: usize, m: usize, mut emit: F) -> Result<Window, QuantileError>
where
    F: FnMut(usize, f64) -> Result<(), QuantileError>,
{
    if m <= 1 || m >= n {
        // Beta(0, n - 1) or Beta(m - 1, 0): a point mass on rank 1 or rank n.
        let i = if m <= 1 { 0 } else { n - 1 };
        emit(i, 1.0)?;
        return Ok(Window { lo: i, tail: 0.0 });
    }
    let (a, b, nf) = ((m - 1) as f64, (n - m) as f64, n as f64);
    let cdf = |k: usize| betainc_pair(a, b, k as f64 / nf);
    let (mut lo, mut hi) = (m - 1, m);
    let (mut f_lo, mut f_hi) = (cdf(lo), cdf(hi));
    emit(m - 1, rank_weight(f_lo, f_hi))?;
    while lo > 0 && f_lo.0 >= MJ_TAIL {
        let f = cdf(lo - 1);
        emit(lo - 1, rank_weight(f, f_lo))?;
        lo -= 1;
        f_lo = f;
    }
    while hi < n && f_hi.1 >= MJ_TAIL {
        let f = cdf(hi + 1);
        emit(hi, rank_weight(f_hi, f))?;
        hi += 1;
        f_hi = f;
    }
    Ok(Window {
        lo,
        tail: f_lo.0 + f_hi.1,
    })
}

/// `I(hi) - I(lo)` from `(I, 1 - I)` pairs, differencing the smaller side.
fn rank_weight(lo: (f64, f64), hi: (f64, f64)) -> f64 {
    let w = if hi.0 <= 0.5 {
        hi.0 - lo.0
    } else {
        lo.1 - hi.1
    };
    w.max(0.0)
}

/// `(I_x(a, b), 1 - I_x(a, b))`, the side that the continued fraction gives directly
/// computed to full relative accuracy.
fn betainc_pair(a: f64, b: f64, x: f64) -> (f64, f64) {
    let bad = (f64::NAN, f64::NAN);
    if x.is_nan() || !(a >= 0.0 && b >= 0.0 && a.is_finite() && b.is_finite()) {
        return bad;
    }
    if x <= 0.0 {
        return (0.0, 1.0);
    }
    if x >= 1.0 {
        return (1.0, 0.0);
    }
    match (a == 0.0, b == 0.0) {
        (true, true) => return bad,
        (true, false) => return (1.0, 0.0),
        (false, true) => return (0.0, 1.0),
        (false, false) => {}
    }
    let c = a + b;
    // c is rounded when a + b is not representable (e.g. b = 3.7); Knuth's two-sum
    // recovers the lost part so that u = x (a + b) - a is accurate to full precision.
    let cb = c - a;
    let c_err = (a - (c - cb)) + (b - cb);
    let u = fma(x, c, -a) + x * c_err;
    let front = exp(ln_front(a, b, x, c, u));
    let y = 1.0 - x;
    if x <= (a + 1.0) / (a + b + 2.0) {
        let v = (front * beta_frac(a, b, x, y, -u)).clamp(0.0, 1.0);
        (v, 1.0 - v)
    } else {
        // (1 - x) c - b = -u.
        let v = (front * beta_frac(b, a, y, x, u)).clamp(0.0, 1.0);
        (1.0 - v, v)
    }
}

/// `ln[x^a (1-x)^b / B(a, b)]` for a, b > 0 and 0 < x < 1, given `c = a + b` and
/// `u = x (a + b) - a` (so `(1-x)(a + b) - b = -u`).
///
/// Stirling's `lgamma(z) = (z - 1/2) ln z - z + ln sqrt(2 pi) + corr(z)` turns the
/// large, nearly cancelling `lgamma` terms into `a ln(x c / a) + b ln((1-x) c / b)`,
/// which are small near the mean and computed by `log1p(u / a)` there.
fn ln_front(a: f64, b: f64, x: f64, c: f64, u: f64) -> f64 {
    let lx = log(x);
    let ly = log1p(-x);
    // ln(x c / a) and ln((1 - x) c / b), accurate near 1 and elsewhere.
    let ta = || {
        if u.abs() <= 0.5 * a {
            log1p(u / a)
        } else {
            lx + log(c / a)
        }
    };
    let tb = || {
        if u.abs() <= 0.5 * b {
            log1p(-u / b)
        } else {
            ly + log(c / b)
        }
    };
    match (a >= STIRLING_MIN, b >= STIRLING_MIN) {
        (true, true) => {
            a * ta() + b * tb() + 0.5 * log(a / c * b)
                - LN_SQRT_2PI
                - (stirling_corr(a) + stirling_corr(b) - stirling_corr(c))
        }
        (false, true) => {
            a * (lx + log(c)) - a + b * tb() - 0.5 * log1p(a / b) - lgamma(a)
                + (stirling_corr(c) - stirling_corr(b))
        }
        (true, false) => {
            b * (ly + log(c)) - b + a * ta() - 0.5 * log1p(b / a) - lgamma(b)
                + (stirling_corr(c) - stirling_corr(a))
        }
        (false, false) => a * lx + b * ly - (lgamma(a) + lgamma(b) - lgamma(c)),
    }
}

/// `lgamma(z) - [(z - 1/2) ln z - z + ln sqrt(2 pi)]` for z >= 10 (error < 1e-17).
fn stirling_corr(z: f64) -> f64 {
    let r = 1.0 / z;
    let r2 = r * r;
    r * (1.0 / 12.0
        - r2 * (1.0 / 360.0
            - r2 * (1.0 / 1260.0
                - r2 * (1.0 / 1680.0
                    - r2 * (1.0 / 1188.0
                        - r2 * (691.0 / 360_360.0
                            - r2 * (1.0 / 156.0 - r2 * (3617.0 / 122_400.0))))))))
}

/// `I_x(a, b) / [x^a y^b / B(a, b)]` by the continued fraction of DiDonato and Morris
/// (ACM TOMS 708, `BFRAC`), for `x <= (a+1)/(a+b+2)`; `y = 1 - x` and
/// `lambda = a - (a + b) x` computed accurately by the caller.
///
/// This even contraction of the classic fraction, run as a forward recurrence with
/// rescaling, keeps ~4e-15 relative accuracy where the Numerical Recipes / Lentz form
/// loses up to ~2e-12 (large a near the switch point, where its partial denominators
/// nearly cancel).
fn beta_frac(a: f64, b: f64, x: f64, y: f64, lambda: f64) -> f64 {
    let c = 1.0 + lambda;
    let c0 = b / a;
    let c1 = 1.0 + 1.0 / a;
    let yp1 = y + 1.0;
    let (mut p, mut s) = (1.0, a + 1.0);
    let (mut an, mut bn, mut anp1, mut bnp1) = (0.0, 1.0, 1.0, c / c1);
    let mut r = c1 / c;
    for i in 1..=CF_MAX_ITER {
        let n = i as f64;
        let t = n / a;
        let w = n * (b - n) * x;
        let e = a / s;
        let alpha = (p * (p + c0) * e * e) * (w * x);
        let e = (1.0 + t) / (c1 + t + t);
        let beta = n + w / s + e * (c + n * yp1);
        p = 1.0 + t;
        s += 2.0;
        (an, anp1) = (anp1, alpha * an + beta * anp1);
        (bn, bnp1) = (bnp1, alpha * bn + beta * bnp1);
        let r0 = r;
        r = anp1 / bnp1;
        if (r - r0).abs() <= f64::EPSILON * r || !r.is_finite() {
            break;
        }
        // Rescale so the recurrence neither overflows nor underflows.
        an /= bnp1;
        bn /= bnp1;
        anp1 = r;
        bnp1 = 1.0;
    }
    r
}

#[cfg(test)]
#[allow(clippy::indexing_slicing)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn quantile_matches_numpy_small() {
        let x = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(quantile_sorted(&x, 0.0), Ok(1.0));
        assert_eq!(quantile_sorted(&x, 1.0), Ok(8.0));
        assert_eq!(quantile_sorted(&x, 0.5), Ok(3.0));
        // (n-1) p = 2.25: 4 + 0.25 * 4.
        assert_eq!(quantile_sorted(&x, 0.75), Ok(5.0));
        assert_eq!(quantile_sorted(&[7.0], 0.3), Ok(7.0));
        assert_eq!(quantile_sorted::<f64>(&[], 0.3), Err(QuantileError::Empty));
        assert_eq!(quantile_sorted(&x, 1.5), Err(QuantileError::BadProbability));
        assert_eq!(
            quantile_sorted(&x, f64::NAN),
            Err(QuantileError::BadProbability)
        );
        assert_eq!(
            quantile_sorted(&[1.0, f64::INFINITY], 0.5),
            Err(QuantileError::NotFinite)
        );
    }

    #[test]
    fn betainc_closed_forms() {
        for &x in &[1e-9, 0.01, 0.3, 0.5, 0.77, 0.999] {
            assert!(close(betainc(1.0, 1.0, x), x, 1e-14));
            assert!(close(betainc(3.0, 1.0, x), x * x * x, 1e-14));
            let upper = -libm::expm1(4.0 * log1p(-x));
            assert!(close(betainc(1.0, 4.0, x), upper, 1e-14));
            // I_x(1/2, 1/2) = (2 / pi) asin(sqrt x).
            let arc = 2.0 / core::f64::consts::PI * libm::asin(sqrt(x));
            assert!(close(betainc(0.5, 0.5, x), arc, 1e-14));
            // Symmetry with large shapes.
            let s = betainc(700.0, 300.0, x) + betainc(300.0, 700.0, 1.0 - x);
            assert!(close(s, 1.0, 1e-14));
        }
        assert!(close(betainc(5000.0, 5000.0, 0.5), 0.5, 1e-13));
    }

    #[test]
    fn betainc_limits() {
        assert_eq!(betainc(2.0, 3.0, 0.0), 0.0);
        assert_eq!(betainc(2.0, 3.0, -1.0), 0.0);
        assert_eq!(betainc(2.0, 3.0, 1.0), 1.0);
        assert_eq!(betainc(0.0, 3.0, 0.0), 0.0);
        assert_eq!(betainc(0.0, 3.0, 1e-300), 1.0);
        assert_eq!(betainc(3.0, 0.0, 0.999), 0.0);
        assert_eq!(betainc(3.0, 0.0, 1.0), 1.0);
        assert!(betainc(0.0, 0.0, 0.5).is_nan());
        assert!(betainc(-1.0, 2.0, 0.5).is_nan());
        assert!(betainc(1.0, f64::INFINITY, 0.5).is_nan());
        assert!(betainc(1.0, 2.0, f64::NAN).is_nan());
    }

    #[test]
    fn mj_small_and_degenerate() {
        // n = 3, m = 2: Beta(1, 1) gives weight 1/3 each: the population sd.
        let x = [1.0, 2.0, 4.0];
        let se = mj_se_sorted(&x, 0.5).unwrap();
        assert!(close(se, 1.247_219_128_924_647, 1e-14));
        // m <= 1 or m >= n: point mass, se = 0 (scipy: nan).
        assert_eq!(mj_se_sorted(&[3.0], 0.5), Ok(0.0));
        assert_eq!(mj_se_sorted(&[1.0, 2.0], 0.5), Ok(0.0));
        assert_eq!(mj_se_sorted(&x, 0.01), Ok(0.0));
        assert_eq!(mj_se_sorted(&x, 0.99), Ok(0.0));
        assert_eq!(mj_se_sorted(&x, 0.0), Ok(0.0));
        assert_eq!(mj_se_sorted(&x, 1.0), Ok(0.0));
        assert_eq!(mj_se_sorted(&[], 0.5), Err(QuantileError::Empty));
        assert_eq!(mj_se_sorted(&x, -0.1), Err(QuantileError::BadProbability));
        assert_eq!(
            mj_se_sorted(&[1.0, f64::NAN, 3.0], 0.5),
            Err(QuantileError::NotFinite)
        );
        assert_eq!(mj_se_sorted(&[2.0; 50], 0.5), Ok(0.0));
    }

    #[test]
    fn weights_match_walk() {
        let n = 625;
        let mut x = [0.0; 625];
        for (i, v) in x.iter_mut().enumerate() {
            let t = (i as f64 + 0.5) / n as f64;
            *v = libm::tan(core::f64::consts::PI * (t - 0.5)) * 0.1 + 0.4;
        }
        for &p in &[0.001, 0.01, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.999] {
            let w = MjWeights::<384>::new(n, p).unwrap();
            let a = w.se(&x).unwrap();
            let b = mj_se_sorted(&x, p).unwrap();
            assert!(close(a, b, 1e-12) || (a - b).abs() < 1e-15, "{p} {a} {b}");
            let total: f64 = w.weights().iter().sum();
            assert!((total + w.tail_mass() - 1.0).abs() < 1e-13);
            assert!(w.tail_mass() < 2e-17);
            assert!(w.start() + w.len() <= n && !w.is_empty());
            assert_eq!(w.n(), n);
            assert_eq!(w.p(), p);
        }
        assert_eq!(
            MjWeights::<384>::new(n, 0.5).unwrap().se(&x[..624]),
            Err(QuantileError::LengthMismatch {
                expected: 625,
                got: 624
            })
        );
        match MjWeights::<64>::new(n, 0.5) {
            Err(QuantileError::WindowTooSmall { needed }) => assert!(needed > 150),
            other => panic!("{other:?}"),
        }
        assert_eq!(
            MjWeights::<0>::new(1, 0.5),
            Err(QuantileError::WindowTooSmall { needed: 1 })
        );
        let one = MjWeights::<1>::new(1, 0.5).unwrap();
        assert_eq!(one.se(&[4.0]), Ok(0.0));
    }

    #[test]
    fn quantile_sets() {
        assert_eq!(QuantileSet::quartiles().as_slice(), &[0.25, 0.5, 0.75]);
        assert_eq!(QuantileSet::extrema().as_slice(), &[0.9, 0.95, 0.99]);
        assert_eq!(QuantileSet::extrema().len(), 3);
        assert!(!QuantileSet::extrema().is_empty());
        let s = QuantileSet::from_slice(&[0.1, 0.5]).unwrap();
        assert_eq!(s.as_slice(), &[0.1, 0.5]);
        assert_eq!(QuantileSet::from_slice(&[]), Err(QuantileError::Empty));
        for bad in [0.0, 1.0, -0.5, f64::NAN, f64::INFINITY] {
            assert_eq!(
                QuantileSet::from_slice(&[0.5, bad]),
                Err(QuantileError::BadProbability)
            );
        }
        assert_eq!(
            QuantileSet::from_slice(&[0.5; MAX_QUANTILES + 1]),
            Err(QuantileError::TooManyQuantiles)
        );
        assert!(QuantileSet::from_slice(&[0.5; MAX_QUANTILES]).is_ok());
    }
}
