//! The posterior estimate: the lake's quantiles from draws of the sparse GP's posterior,
//! with an interval that says how sure.
//!
//! # Model
//! The belief is `f(x) = m0 + phi(x)^T v`, `v ~ N(mu, A^-1)`, `A = I + sigma^-2 Phi^T
//! Phi = L L^T` ([`SparseGp`]). A draw is `v = mu + L^-T z`, `z ~ N(0, I)`: one
//! triangular solve. Each draw's field over the objective raster `X#` (the planner's
//! strided raster, [`Objective`]) gives its quantiles; over `K` draws, per quantile, the
//! estimate is the draws' median (or mean) and the interval their 5th to 95th
//! percentiles (numpy linear). The DTC variance the features miss (`s2 - phi^T phi`, at
//! most 2e-5 `s2` at the defaults) is not drawn.
//!
//! # A prior the data bound ([`Prior`])
//! The planner's prior (mean 0, signal variance 1 on fields in [0, 1]) makes draws run
//! away wherever no image is: there a draw is the prior, `N(0, 1)`, far wider than the
//! lake. So the draws use a prior fitted to the data, after them, at no cost to the
//! planner:
//! * the constant mean `m` by generalised least squares, `1^T S^-1 y / 1^T S^-1 1` with
//!   `S = Phi Phi^T + sigma^2 I`, from the belief's `g = sigma^-2 Phi^T 1` beside its
//!   `b` (Woodbury: `1^T S^-1 1 = n / sigma^2 - |L^-1 g|^2`; in `f64`, the terms cancel),
//!   kept within the values' range; the mean weights become `A^-1 (b - (m - m0) g)`;
//! * ([`Prior::Bounded`]) the amplitude: the deviations `L^-T z` scaled by `lambda =
//!   sqrt(min(1, r / s2))`, `r` the values' spread about `m` beyond the noise. That is
//!   exactly the posterior of the GP with signal variance `lambda^2 s2` and noise
//!   `lambda sigma` (kernel and noise scaled together keep the mean and scale the
//!   covariance): the planner's signal-to-noise ratio, the data's amplitude.
//!
//! # Memory and instructions
//! Caller-owned: a [`DrawBuffer`] of `K x Q` scalars (`Paper`, `K` = [`DRAWS`] = 200,
//! `Q` = 3, `f32`: 2,400 B), and on the stack four `D`-vectors of the profile's scalar
//! (`Paper`: 4 x 616 B) and, while the prior is fitted, one of 196 `f64` (1,568 B). Per draw: `D` normals, one
//! triangular solve (`D^2 / 2`), the raster's grid (`ny Dx Dy + nx ny Dx`, 13 k
//! multiply-adds at the paper's 25 x 25 points and 14 x 11 features) and its sort
//! (radix, `n` = 625); then `Q` sorts of `K` values. The firmware logs what it costs.

use super::{Estimate, INTERVAL_LEVEL};
use crate::capacity::{Capacity, Storage};
use crate::gp::{GpError, SparseGp};
use crate::objective::{Objective, ObjectiveError};
use crate::quantile::{quantile_sorted, QuantileError};
use crate::real::Real;
use crate::rng::{standard_normal_in, stream};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Posterior draws of the default estimate: 200 (the interval's 5 % tails hold 10
/// draws each).
pub const DRAWS: usize = 200;

/// The interval's coverage ([`INTERVAL_LEVEL`], 0.9): from the draws' 5th to their
/// 95th percentile.
pub const LEVEL: f64 = INTERVAL_LEVEL;

/// The stream purpose of the draws ([`crate::rng::stream`] of the caller's seed).
pub const DRAW_STREAM: u64 = 0x706f_7374; // "post"

/// The prior the draws use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Prior {
    /// The belief's own prior (the planner's: mean `m0`, signal variance `s2`).
    AsBuilt,
    /// The constant mean by generalised least squares; the belief's signal variance.
    Gls,
    /// The mean by generalised least squares and the amplitude bounded by the values'
    /// spread (the module docs): the default.
    Bounded,
}

/// What the estimate is of the draws' quantiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Center {
    /// Their median.
    Median,
    /// Their mean.
    Mean,
}

/// How the posterior estimate is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosteriorSettings {
    /// Draws, `1..=K` of the [`DrawBuffer`]. Default [`DRAWS`].
    pub draws: usize,
    /// Seed of the draws (a mission's seed): the same seed, the same bits.
    pub seed: u64,
    /// The prior of the draws. Default [`Prior::Bounded`].
    pub prior: Prior,
    /// The estimate of the draws' quantiles. Default [`Center::Median`].
    pub center: Center,
}

impl PosteriorSettings {
    /// The defaults with `seed`.
    pub const fn with_seed(seed: u64) -> Self {
        Self {
            draws: DRAWS,
            seed,
            prior: Prior::Bounded,
            center: Center::Median,
        }
    }
}

/// The prior the draws used.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PriorFit {
    /// Constant mean, normalised units.
    pub mean: f64,
    /// `lambda`: the draws' deviations scaled by it (1: the belief's signal variance).
    pub scale: f64,
    /// Standard deviation of the mean's posterior, `lambda / sqrt(1^T S^-1 1)` (the
    /// mean unknown, flat prior): each draw draws its mean too. 0 when the mean is the
    /// belief's own or the data do not determine it.
    pub mean_sd: f64,
}

/// Why no posterior estimate was made.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PosteriorError {
    /// Draws asked outside `1..=K` of the buffer.
    Draws {
        /// Asked.
        asked: usize,
        /// The buffer's `K`.
        capacity: usize,
    },
    /// More quantiles than the buffer's `Q`, or than `out` holds.
    Quantiles {
        /// The raster's quantiles.
        asked: usize,
        /// What the buffer or `out` holds.
        capacity: usize,
    },
    /// From the GP.
    Gp(GpError),
    /// From the objective raster.
    Objective(ObjectiveError),
    /// From the quantiles (a draw gave no finite value).
    Quantile(QuantileError),
}

impl From<ObjectiveError> for PosteriorError {
    fn from(e: ObjectiveError) -> Self {
        Self::Objective(e)
    }
}

impl From<QuantileError> for PosteriorError {
    fn from(e: QuantileError) -> Self {
        Self::Quantile(e)
    }
}

/// Caller-owned storage of the draws' quantiles: `K` draws of up to `Q` quantiles in
/// the profile's scalar `R`, `K Q size_of::<R>()` bytes.
#[derive(Clone)]
pub struct DrawBuffer<R, const K: usize = DRAWS, const Q: usize = 3> {
    q: [[R; K]; Q],
}

impl<R: Real, const K: usize, const Q: usize> DrawBuffer<R, K, Q> {
    /// An empty buffer (all zero: a `static` of it is `.bss`).
    pub const EMPTY: Self = Self {
        q: [[R::ZERO; K]; Q],
    };
}

/// The prior the data bound, as [`Prior`] says, for the belief `gp`.
pub fn fit_prior<C: Capacity>(gp: &SparseGp<C>, prior: Prior) -> PriorFit {
    let s = gp.settings();
    let as_built = PriorFit {
        mean: s.prior_mean,
        scale: 1.0,
        mean_sd: 0.0,
    };
    let m = gp.moments();
    let (Some(sample_mean), Some(_)) = (m.mean(), m.variance()) else {
        return as_built;
    };
    if prior == Prior::AsBuilt {
        return as_built;
    }
    let (mean, info) = gls_mean(gp).unwrap_or((sample_mean, f64::INFINITY));
    let mean = mean.max(m.min).min(m.max);
    let sd = |scale: f64| scale / libm::sqrt(info);
    if prior == Prior::Gls {
        return PriorFit {
            mean,
            scale: 1.0,
            mean_sd: sd(1.0),
        };
    }
    // Spread about the chosen mean, beyond the noise (at least the noise's, so that a
    // flat field still has an amplitude).
    let noise = s.noise_sd * s.noise_sd;
    let spread = m.sum_sq / m.weight - 2.0 * mean * m.sum / m.weight + mean * mean;
    let r = (spread - noise).max(noise);
    let scale = libm::sqrt((r / s.signal_var).min(1.0));
    PriorFit {
        mean,
        scale,
        mean_sd: sd(scale),
    }
}

/// The generalised least squares constant mean of the belief's data and the information
/// about it, `1^T S^-1 1`; `None` when the data do not determine it (no data, or the
/// information cancels to rounding).
#[inline(never)]
fn gls_mean<C: Capacity>(gp: &SparseGp<C>) -> Option<(f64, f64)> {
    let d = gp.features();
    let s = gp.settings();
    let var_n = s.noise_sd * s.noise_sd;
    let m = gp.moments();
    // One f64 vector: u = L^-1 g gives |L^-1 g|^2, then L^-T u = A^-1 g gives b^T A^-1 g.
    let mut u = [0.0f64; crate::gp::MAX_AXIS * crate::gp::MAX_AXIS];
    let u = u.get_mut(..d)?;
    for (u, g) in u.iter_mut().zip(gp.ones_vector()) {
        *u = g.to_f64();
    }
    gp.solve_lower_f64(u);
    let uu: f64 = u.iter().map(|a| a * a).sum();
    gp.solve_upper_f64(u);
    let ut: f64 = u
        .iter()
        .zip(gp.information_vector())
        .map(|(a, b)| a * b.to_f64())
        .sum();
    let raw = m.weight / var_n;
    let den = raw - uu;
    let num = m.sum / var_n - ut - s.prior_mean * uu;
    // Below 1e-9 of the raw information the difference is rounding, not information.
    (den > 1e-9 * raw && num.is_finite()).then(|| (num / den, den))
}

/// The posterior estimate of the raster's quantiles ([`Objective::quantiles`]) from
/// `settings.draws` draws of the belief `gp` under the prior [`fit_prior`] gives, into
/// `out[..|Q|]`; returns that prior. `raster` is the objective raster `X#` (the drone's
/// own, or one built with [`Objective::reset`] over a lake's raster and mask); only its
/// scratch is used. No allocation, no panic; the same inputs and seed give the same
/// bits.
pub fn posterior_estimate<C: Capacity, const K: usize, const Q: usize>(
    gp: &SparseGp<C>,
    raster: &mut Objective<C>,
    settings: &PosteriorSettings,
    buf: &mut DrawBuffer<C::Real, K, Q>,
    out: &mut [Estimate],
) -> Result<PriorFit, PosteriorError> {
    posterior_estimate_mapped(gp, raster, settings, |v| v, buf, out)
}

/// [`posterior_estimate`] of a belief over transformed values: each draw's quantiles
/// go through the increasing `map` back to the field's units before they are
/// summarised (a quantile of an increasing transform of a field is that transform of
/// its quantile, so this is the draws of the field itself). With a belief over the
/// normal scores of the measured values, `map` the measured values' quantile function
/// of the normal CDF, the draws take the measured values' marginal (Gaussian
/// anamorphosis, as geostatistics simulates skewed fields). `map` must be increasing.
pub fn posterior_estimate_mapped<C: Capacity, const K: usize, const Q: usize>(
    gp: &SparseGp<C>,
    raster: &mut Objective<C>,
    settings: &PosteriorSettings,
    map: impl Fn(f64) -> f64,
    buf: &mut DrawBuffer<C::Real, K, Q>,
    out: &mut [Estimate],
) -> Result<PriorFit, PosteriorError> {
    let nq = raster.quantiles().len();
    if settings.draws == 0 || settings.draws > K {
        return Err(PosteriorError::Draws {
            asked: settings.draws,
            capacity: K,
        });
    }
    if nq > Q.min(out.len()) || nq > crate::config::MAX_QUANTILES {
        return Err(PosteriorError::Quantiles {
            asked: nq,
            capacity: Q.min(out.len()),
        });
    }
    let d = gp.features();
    if d > C::Features::LEN {
        return Err(PosteriorError::Gp(GpError::BufferTooSmall));
    }
    let draws = PosteriorDraws::new(gp, settings.prior);
    let mut rng = stream(settings.seed, DRAW_STREAM);
    let mut w = C::Features::ZERO;
    let mut scratch = C::Features::ZERO;
    let mut q = [0.0; crate::config::MAX_QUANTILES];
    for k in 0..settings.draws {
        let w = &mut w.as_mut_slice()[..d];
        let dm = draws.draw(gp, &mut rng, w);
        let base = draws.base() + dm;
        raster.quantiles_of_weights(gp, w, base, scratch.as_mut_slice(), &mut q[..nq])?;
        for (col, v) in buf.q.iter_mut().zip(&q[..nq]) {
            if let Some(slot) = col.get_mut(k) {
                *slot = C::Real::from_f64(map(*v));
            }
        }
    }
    let tail = (1.0 - LEVEL) / 2.0;
    for (col, o) in buf.q.iter_mut().zip(out.iter_mut()).take(nq) {
        let draws = &mut col[..settings.draws];
        draws.sort_unstable_by_key(|v| v.order_key());
        let value = match settings.center {
            Center::Median => quantile_sorted(draws, 0.5)?,
            Center::Mean => draws.iter().map(|v| v.to_f64()).sum::<f64>() / settings.draws as f64,
        };
        *o = Estimate {
            value,
            lower: quantile_sorted(draws, tail)?,
            upper: quantile_sorted(draws, 1.0 - tail)?,
        };
    }
    Ok(draws.fit())
}

/// Draws of a belief's posterior under a fitted prior: a mean `c = m + mean_sd z0`
/// (universal kriging: the mean unknown under a flat prior, `m` its GLS estimate), then
/// the field `c + (fx (x) fy)^T w` of weights `w = w_m - (c - m) sqrt(s2) A^-1 g +
/// lambda sqrt(s2) L^-T z` (`w_m` the mean weights under `m`). Holds two `D`-vectors.
pub struct PosteriorDraws<C: Capacity> {
    fit: PriorFit,
    mean_w: C::Features,
    /// `sqrt(s2) A^-1 g`: the mean weights' change per unit of prior mean (negated).
    per_mean: C::Features,
}

impl<C: Capacity> PosteriorDraws<C> {
    /// The draws of `gp` under [`fit_prior`]`(gp, prior)`.
    pub fn new(gp: &SparseGp<C>, prior: Prior) -> Self {
        let fit = fit_prior(gp, prior);
        let s = gp.settings();
        let d = gp.features().min(C::Features::LEN);
        let mut per_mean = C::Features::ZERO;
        let ag = &mut per_mean.as_mut_slice()[..d];
        let root = C::Real::from_f64(libm::sqrt(s.signal_var));
        ag.iter_mut()
            .zip(gp.ones_vector())
            .for_each(|(a, g)| *a = *g);
        gp.solve(ag);
        ag.iter_mut().for_each(|a| *a *= root);
        // The mean weights under the prior mean `fit.mean`: w - (m - m0) sqrt(s2) A^-1 g.
        let mut mean_w = C::Features::ZERO;
        let w = &mut mean_w.as_mut_slice()[..d];
        let shift = C::Real::from_f64(fit.mean - s.prior_mean);
        for ((w, m), a) in w.iter_mut().zip(gp.mean_weights()).zip(ag.iter()) {
            *w = *m - shift * *a;
        }
        Self {
            fit,
            mean_w,
            per_mean,
        }
    }

    /// The prior fitted.
    pub fn fit(&self) -> PriorFit {
        self.fit
    }

    /// The constant every draw adds: the fitted mean, in the profile's scalar.
    pub fn base(&self) -> C::Real {
        C::Real::from_f64(self.fit.mean)
    }

    /// The posterior mean's weights under the fitted mean.
    pub fn mean_weights(&self) -> &[C::Real] {
        self.mean_w.as_slice()
    }

    /// One draw's weights into `w[..D]` (`D` standard normals from `rng`, one triangular
    /// solve, and one normal more for the mean when [`PriorFit::mean_sd`] > 0); returns
    /// the draw's mean less [`Self::base`] (its field is `base + dm + (fx (x) fy)^T w`).
    /// A shorter `w` gets its first entries of the mean only (and 0).
    pub fn draw(
        &self,
        gp: &SparseGp<C>,
        rng: &mut Xoshiro256PlusPlus,
        w: &mut [C::Real],
    ) -> C::Real {
        let d = gp.features();
        let Some(z) = w.get_mut(..d) else {
            w.iter_mut()
                .zip(self.mean_w.as_slice())
                .for_each(|(w, m)| *w = *m);
            return C::Real::from_f64(0.0);
        };
        // The mean first (when it is unknown), then the weights given it.
        let dm = if self.fit.mean_sd > 0.0 {
            C::Real::from_f64(self.fit.mean_sd) * standard_normal_in::<C::Real>(rng)
        } else {
            C::Real::from_f64(0.0)
        };
        z.iter_mut()
            .for_each(|z| *z = standard_normal_in::<C::Real>(rng));
        gp.solve_upper(z);
        let dev = C::Real::from_f64(self.fit.scale * libm::sqrt(gp.settings().signal_var));
        let means = self.mean_w.as_slice().iter().zip(self.per_mean.as_slice());
        for (z, (m, a)) in z.iter_mut().zip(means) {
            *z = *m - dm * *a + dev * *z;
        }
        dm
    }
}
