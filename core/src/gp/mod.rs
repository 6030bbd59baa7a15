//! Gaussian-process belief over the lake: the squared-exponential kernel and a sparse,
//! separable, fixed-size approximation of the exact GP.
//!
//! # Design: what *sparse* and *windowed* mean here
//!
//! *Sparse.* The latent field is written as `f(x) = m0 + phi(x)^T v` with `v ~ N(0, I)`
//! and `D = Dx * Dy` inducing features on a regular grid `U = ux x uy` over the workspace
//! (default 14 x 11 = 154, spacing about 6 m = l/2 for the paper's l = 12 m). The features
//! are the whitened Nystrom features of the SE kernel,
//! `phi(x) = sqrt(s2) (Lx^-1 kx(ux, x)) (x) (Ly^-1 ky(uy, y))`, where `Kx = Lx Lx^T` is the
//! `Dx x Dx` kernel matrix of the x inducing coordinates (the SE kernel is separable, so the
//! 2-D inducing kernel matrix is `Kx (x) Ky` and its Cholesky factor is `Lx (x) Ly`). This is
//! the DTC / subset-of-regressors GP with inducing points on `U`, in information form:
//! the belief is the Cholesky factor `L` of `A = I + sigma^-2 Phi^T Phi` and the vector
//! `b = sigma^-2 Phi^T (y - m0)`. Each measured pixel is one rank-1 update of `L`
//! (stable, O(D^2)); nothing grows with the number of images absorbed.
//! Posterior mean `m0 + phi(x)^T A^-1 b`; latent variance
//! `s2 - phi^T phi + phi^T A^-1 phi` (the DTC variance: the first two terms restore the
//! prior variance that the features miss, at most 2e-5 s2 at the defaults).
//!
//! *Windowed / separable.* Because `phi(x)` is an outer product of an x part and a y part,
//! the mean over a whole raster is two small matrix products
//! (`mu = m0 + Fx W Fy^T`, `W` the `Dx x Dy` weight matrix): O(ny Dx Dy + nx ny Dx)
//! instead of O(nx ny D). The planner evaluates its objective on a window of the raster
//! (a strided subset, see [`crate::objective`]) and only ever touches the features
//! through these axis tables.
//!
//! # Costs and memory (defaults, D = 154)
//! | operation | cost |
//! | --- | --- |
//! | absorb one pixel | one rank-1 Cholesky update, ~1.5 D^2 = 36 k flops |
//! | absorb one 25-pixel image | 25 updates + 2 triangular solves, ~0.95 M flops |
//! | mean over the 125 x 125 raster | ny Dx Dy + nx ny Dx = 0.24 M flops |
//! | latent variance at one pixel | one triangular solve, D^2 / 2 = 12 k flops |
//! | memory of [`SparseGp`] | `f64`: 95,480 B factor + 2 x 1,232 B vectors + axis factors, ~100 KB; `f32` (paper profile): ~52 KB |
//!
//! Error against the exact GP (measured by `host-sim` tests on the Baltic fields, see
//! the README): mean within 0.01 and latent variance within 5 % up to 120 images.
//!
//! # Lakes larger than the features reach
//! The inducing grid must be finer than the lengthscale, so 14 x 11 features cover at
//! most about 85 m x 66 m at l = 12 m. [`WindowedGp`] ([`window`]) covers a lake of any
//! size in fixed memory: this sparse GP over a window that moves with the drone,
//! rebuilt at each move from an [`ObservationSummary`] ([`summary`]) of every image's
//! moments. On a lake no larger than its window it is the sparse GP, bit for bit.

mod belief;
mod cholesky;
mod features;
pub mod summary;
pub mod window;

pub use belief::{outer, GRID_BLOCK, MAX_ABS_INPUT, MAX_WEIGHT};
pub use belief::{AxisTable, GridOrder, SparseGp, ValueMoments};
pub use cholesky::{PackedCholesky, RANK_BLOCK};
pub use features::{AxisFactor, MAX_AXIS};
pub use summary::{ObservationSummary, SummaryPoint, MAX_COARSENINGS};
pub use window::{WindowSettings, WindowedGp, SUMMARY_POINTS};

/// Why a GP could not be built or updated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum GpError {
    /// A setting is not finite and positive (lengthscale, signal variance, noise) or the
    /// prior mean is not finite.
    BadSettings,
    /// More inducing features asked than the profile holds
    /// ([`crate::capacity::Capacity::FEATURES_X`] / `FEATURES_Y`, at most [`MAX_AXIS`]),
    /// or fewer than 2 along an axis.
    TooManyFeatures,
    /// The inducing spacing exceeds the lengthscale: the features cannot represent the
    /// kernel (use a larger workspace capacity or a longer lengthscale).
    SpacingTooCoarse,
    /// The inducing kernel matrix could not be factorised even with jitter.
    IllConditioned,
    /// An input coordinate or value is not finite.
    NotFinite,
    /// An input coordinate or value exceeds [`MAX_ABS_INPUT`] in magnitude.
    OutOfRange,
    /// A buffer passed in is shorter than needed.
    BufferTooSmall,
}

/// The GP's fixed hyper-parameters (the paper fits none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpSettings {
    /// SE kernel lengthscale, metres. Paper: 12.
    pub lengthscale_m: f64,
    /// Signal (prior) variance of the latent field, in squared normalised units. The paper
    /// does not state it; 1.0 is scikit-learn's default kernel amplitude.
    pub signal_var: f64,
    /// Measurement noise standard deviation, normalised units. Paper: 0.05.
    pub noise_sd: f64,
    /// Constant prior mean, normalised units. 0.0 is scikit-learn's default
    /// (`normalize_y=False`).
    pub prior_mean: f64,
    /// Inducing features along x (2..=the profile's `FEATURES_X`), spread evenly over
    /// `[0, W]`. Default 14: spacing 80/13 = 6.2 m, about l/2, which keeps the posterior
    /// mean within 0.01 of the exact GP after 120 images.
    pub features_x: usize,
    /// Inducing features along y (2..=the profile's `FEATURES_Y`), spread evenly over
    /// `[0, H]`. Default 11: spacing 60/10 = 6 m.
    pub features_y: usize,
}

impl Default for GpSettings {
    fn default() -> Self {
        Self {
            lengthscale_m: 12.0,
            signal_var: 1.0,
            noise_sd: 0.05,
            prior_mean: 0.0,
            features_x: 14,
            features_y: 11,
        }
    }
}

impl GpSettings {
    /// Checks finiteness and positivity.
    pub fn validate(&self) -> Result<(), GpError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(pos(self.lengthscale_m)
            && pos(self.signal_var)
            && pos(self.noise_sd)
            && self.prior_mean.is_finite())
        {
            return Err(GpError::BadSettings);
        }
        if self.features_x < 2
            || self.features_y < 2
            || self.features_x > MAX_AXIS
            || self.features_y > MAX_AXIS
        {
            return Err(GpError::TooManyFeatures);
        }
        Ok(())
    }
}
