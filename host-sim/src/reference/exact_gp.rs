//! The exact dense Gaussian process in `f64`: the reference that the onboard sparse belief
//! is measured against.
//!
//! Squared-exponential kernel `k(p, q) = s2 exp(-|p - q|^2 / (2 l^2))` on positions in
//! metres, additive Gaussian noise of standard deviation `noise_sd` on every observation,
//! and a constant prior mean. All hyper-parameters are fixed (no fitting), as in the paper.
//! The posterior is the textbook one (Rasmussen and Williams, Alg. 2.1):
//! `mean = m0 + k*^T (K + noise^2 I)^-1 (y - m0)` and the *latent* variance
//! `s2 - k*^T (K + noise^2 I)^-1 k*` (without the noise), the same as sklearn's
//! `GaussianProcessRegressor(kernel=C(s2) * RBF(l), alpha=noise^2)`.
//!
//! ```
//! use qipp_sim::reference::exact_gp::{ExactGp, ExactGpSettings};
//!
//! let mut gp = ExactGp::new(ExactGpSettings {
//!     lengthscale_m: 12.0,
//!     signal_var: 1.0,
//!     noise_sd: 0.05,
//!     prior_mean: 0.5,
//! })?;
//! gp.add(10.0, 20.0, 0.8);
//! gp.add(11.0, 20.0, f64::NAN); // no-data: ignored
//! let (mean, var) = gp.predict(10.0, 20.0)?;
//! assert!((mean - 0.8).abs() < 0.01 && var < 0.01);
//! let far = gp.predict_many(&[(500.0, 500.0)])?;
//! assert!((far[0].0 - 0.5).abs() < 1e-12 && (far[0].1 - 1.0).abs() < 1e-12);
//! # Ok::<(), qipp_sim::reference::exact_gp::ExactGpError>(())
//! ```

use nalgebra::{Cholesky, DMatrix, DMatrixView, DVector};
use rayon::prelude::*;
use std::fmt;

/// Fixed hyper-parameters of the exact GP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExactGpSettings {
    /// Kernel lengthscale `l` in metres (the paper: 12).
    pub lengthscale_m: f64,
    /// Signal variance `s2` (prior variance of the field).
    pub signal_var: f64,
    /// Measurement noise standard deviation (the paper: 0.05).
    pub noise_sd: f64,
    /// Constant prior mean `m0`.
    pub prior_mean: f64,
}

impl From<&qipp_core::gp::GpSettings> for ExactGpSettings {
    /// The exact GP with the onboard GP's hyper-parameters (its features aside).
    fn from(s: &qipp_core::gp::GpSettings) -> Self {
        Self {
            lengthscale_m: s.lengthscale_m,
            signal_var: s.signal_var,
            noise_sd: s.noise_sd,
            prior_mean: s.prior_mean,
        }
    }
}

/// Why the exact GP could not be built or solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExactGpError {
    /// A setting is not finite, or `lengthscale_m`/`signal_var` is not positive, or
    /// `noise_sd` is negative.
    BadSettings,
    /// `K + noise^2 I` was not positive definite even with the jitter
    /// [`ExactGp::JITTER`] `* signal_var` added to its diagonal.
    NotPositiveDefinite {
        /// Observations in the system.
        observations: usize,
    },
}

impl fmt::Display for ExactGpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadSettings => write!(
                f,
                "exact GP settings must be finite, lengthscale and signal variance positive, \
                 noise sd non-negative"
            ),
            Self::NotPositiveDefinite { observations } => write!(
                f,
                "exact GP covariance of {observations} observations is not positive definite \
                 (even with jitter)"
            ),
        }
    }
}

impl std::error::Error for ExactGpError {}

/// The factorised system of the first `l.nrows()` observations.
#[derive(Debug, Clone)]
struct Fit {
    /// Lower Cholesky factor of `K + (noise^2 + jitter) I`.
    l: DMatrix<f64>,
    /// `(K + noise^2 I)^-1 (y - m0)`.
    alpha: DVector<f64>,
    /// Diagonal jitter that was needed (0 or `JITTER * s2`).
    jitter: f64,
}

/// The exact dense GP over observations at positions in metres.
///
/// Observations accumulate with [`add`](Self::add); the Cholesky factor is brought up to
/// date lazily by the first prediction after a change (or explicitly by
/// [`fit`](Self::fit)): `O(n^3)` once, then `O(n^2)` per observation added. Predictions
/// cost `O(n^2)` a point; the batch [`predict_many`](Self::predict_many) uses blocked
/// matrix products on all cores.
#[derive(Debug, Clone)]
pub struct ExactGp {
    settings: ExactGpSettings,
    pos: Vec<(f64, f64)>,
    values: Vec<f64>,
    fit: Option<Fit>,
}

/// Test points per batch in `predict_many` (one `n x CHUNK` block of `k*` per task).
const CHUNK: usize = 256;

/// Rows per block of the blocked triangular solve.
const BLOCK: usize = 128;

/// Observations per block of the blocked Cholesky factorisation in [`ExactGp::fit`].
pub const FIT_BLOCK: usize = 256;

/// `m <- L^-1 m` for lower-triangular `L` with a positive diagonal, a block of rows at a
/// time: each block subtracts the rows already solved (one matrix product) and then
/// solves its small diagonal block.
fn forward_substitute(l: &DMatrixView<'_, f64>, m: &mut DMatrix<f64>) {
    let n = l.nrows();
    for r0 in (0..n).step_by(BLOCK) {
        let rb = BLOCK.min(n - r0);
        let (solved, mut rows) = m.rows_range_pair_mut(0..r0, r0..r0 + rb);
        if r0 > 0 {
            rows.gemm(-1.0, &l.view((r0, 0), (rb, r0)), &solved, 1.0);
        }
        // A Cholesky factor's diagonal is positive, so this solve cannot fail.
        let _ = l
            .view((r0, r0), (rb, rb))
            .solve_lower_triangular_mut(&mut rows);
    }
}

impl ExactGp {
    /// Relative diagonal jitter of the one retry when `K + noise^2 I` does not factorise
    /// (rounding with noise 0 or many coincident points): `JITTER * signal_var`.
    pub const JITTER: f64 = 1e-10;

    /// An empty GP (predicts the prior) after checking the settings.
    pub fn new(settings: ExactGpSettings) -> Result<Self, ExactGpError> {
        let s = settings;
        let finite = [s.lengthscale_m, s.signal_var, s.noise_sd, s.prior_mean]
            .iter()
            .all(|v| v.is_finite());
        if !finite || s.lengthscale_m <= 0.0 || s.signal_var <= 0.0 || s.noise_sd < 0.0 {
            return Err(ExactGpError::BadSettings);
        }
        Ok(Self {
            settings,
            pos: Vec::new(),
            values: Vec::new(),
            fit: None,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &ExactGpSettings {
        &self.settings
    }

    /// Adds one observation at `(x_m, y_m)` metres. A non-finite value (NaN = no-data)
    /// or position is ignored; returns whether it was kept.
    pub fn add(&mut self, x_m: f64, y_m: f64, value: f64) -> bool {
        if !(value.is_finite() && x_m.is_finite() && y_m.is_finite()) {
            return false;
        }
        self.pos.push((x_m, y_m));
        self.values.push(value);
        true
    }

    /// Adds `(x_m, y_m, value)` observations; returns how many were kept.
    pub fn add_many<I: IntoIterator<Item = (f64, f64, f64)>>(&mut self, obs: I) -> usize {
        obs.into_iter()
            .map(|(x, y, v)| self.add(x, y, v))
            .filter(|&kept| kept)
            .count()
    }

    /// Number of observations kept.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True before the first kept observation.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Diagonal jitter the last factorisation needed (0 normally), or `None` before the
    /// first.
    pub fn jitter(&self) -> Option<f64> {
        self.fit.as_ref().map(|f| f.jitter)
    }

    /// Factorises `K + noise^2 I` if observations changed since the last call.
    ///
    /// The lower Cholesky factor is grown a block of [`FIT_BLOCK`] observations at a time
    /// (left-looking blocked Cholesky: matrix products plus one small factorisation a
    /// block), so observations added after a fit only cost `O(n^2)` each, not a new
    /// `O(n^3)` factorisation. If a block does not factorise, the whole factor is rebuilt
    /// once with [`JITTER`](Self::JITTER)` * signal_var` added to the diagonal, then
    /// [`ExactGpError::NotPositiveDefinite`] is returned.
    pub fn fit(&mut self) -> Result<(), ExactGpError> {
        let n = self.len();
        if self.fit.as_ref().is_some_and(|f| f.l.nrows() == n) {
            return Ok(());
        }
        let old = self.fit.take();
        let grown = old.and_then(|f| self.grow(Some(&f.l), f.jitter).map(|l| (l, f.jitter)));
        let (l, jitter) = match grown {
            Some(done) => done,
            None => [0.0, Self::JITTER * self.settings.signal_var]
                .into_iter()
                .find_map(|j| self.grow(None, j).map(|l| (l, j)))
                .ok_or(ExactGpError::NotPositiveDefinite { observations: n })?,
        };
        let m0 = self.settings.prior_mean;
        let resid = DVector::from_iterator(n, self.values.iter().map(|v| v - m0));
        let mut alpha = l
            .solve_lower_triangular(&resid)
            .ok_or(ExactGpError::NotPositiveDefinite { observations: n })?;
        if !l.tr_solve_lower_triangular_mut(&mut alpha) {
            return Err(ExactGpError::NotPositiveDefinite { observations: n });
        }
        self.fit = Some(Fit { l, alpha, jitter });
        Ok(())
    }

    /// The lower Cholesky factor of `K + (noise^2 + jitter) I` over all observations,
    /// extending `done` (the factor of the first observations) if given; `None` if a
    /// block is not positive definite.
    fn grow(&self, done: Option<&DMatrix<f64>>, jitter: f64) -> Option<DMatrix<f64>> {
        let n = self.len();
        let diag = self.settings.noise_sd * self.settings.noise_sd + jitter;
        let mut l = DMatrix::zeros(n, n);
        let mut n0 = 0;
        if let Some(d) = done {
            n0 = d.nrows();
            l.view_mut((0, 0), (n0, n0)).copy_from(d);
        }
        while n0 < n {
            let k = FIT_BLOCK.min(n - n0);
            // B = L11^-1 K12, S = K22 + diag I - B^T B = C C^T.
            let mut b = DMatrix::from_fn(n0, k, |i, j| self.kernel(self.pos[i], self.pos[n0 + j]));
            forward_substitute(&l.view((0, 0), (n0, n0)), &mut b);
            let bt = b.transpose();
            let mut s = DMatrix::from_fn(k, k, |i, j| {
                let kij = self.kernel(self.pos[n0 + i], self.pos[n0 + j]);
                if i == j {
                    kij + diag
                } else {
                    kij
                }
            });
            s.gemm(-1.0, &bt, &b, 1.0);
            let c = Cholesky::new(s)?.unpack();
            l.view_mut((n0, 0), (k, n0)).copy_from(&bt);
            l.view_mut((n0, n0), (k, k)).copy_from(&c);
            n0 += k;
        }
        Some(l)
    }

    /// Posterior `(mean, latent variance)` at `(x_m, y_m)` metres; fits first if needed.
    pub fn predict(&mut self, x_m: f64, y_m: f64) -> Result<(f64, f64), ExactGpError> {
        Ok(self.predict_many(&[(x_m, y_m)])?[0])
    }

    /// Posterior `(mean, latent variance)` at each point (metres); fits first if needed.
    ///
    /// Points are processed in chunks on all cores: for each chunk the `n x chunk` cross
    /// covariance `k*` is built once, the means are `k*^T alpha`, and `V = L^-1 k*` is a
    /// blocked forward substitution (matrix products plus small triangular solves), so
    /// the cost is about `n^2` flops a point at BLAS-3 speed. Variances are clamped at 0.
    pub fn predict_many(&mut self, points: &[(f64, f64)]) -> Result<Vec<(f64, f64)>, ExactGpError> {
        self.fit()?;
        let Some(fit) = self.fit.as_ref() else {
            return Err(ExactGpError::NotPositiveDefinite {
                observations: self.len(),
            });
        };
        let chunks: Vec<Vec<(f64, f64)>> = points
            .par_chunks(CHUNK)
            .map(|chunk| self.predict_chunk(fit, chunk))
            .collect();
        Ok(chunks.concat())
    }

    fn predict_chunk(&self, fit: &Fit, points: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let s = self.settings;
        let n = self.pos.len();
        let mut ks = DMatrix::from_fn(n, points.len(), |i, j| self.kernel(self.pos[i], points[j]));
        let means = ks.tr_mul(&fit.alpha);
        forward_substitute(&fit.l.view((0, 0), (n, n)), &mut ks);
        points
            .iter()
            .enumerate()
            .map(|(j, _)| {
                let v = ks.column(j).norm_squared();
                (s.prior_mean + means[j], (s.signal_var - v).max(0.0))
            })
            .collect()
    }

    fn kernel(&self, p: (f64, f64), q: (f64, f64)) -> f64 {
        se_kernel(&self.settings, p, q)
    }
}

/// The squared-exponential kernel of `s` between points `p` and `q` (metres): the exact
/// models' one (the exact GP's and the exact planning problem's).
pub fn se_kernel(s: &ExactGpSettings, p: (f64, f64), q: (f64, f64)) -> f64 {
    let (dx, dy) = (p.0 - q.0, p.1 - q.1);
    let l2 = s.lengthscale_m * s.lengthscale_m;
    s.signal_var * (-0.5 * (dx * dx + dy * dy) / l2).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> ExactGpSettings {
        ExactGpSettings {
            lengthscale_m: 12.0,
            signal_var: 1.0,
            noise_sd: 0.05,
            prior_mean: 0.5,
        }
    }

    #[test]
    fn prior_and_bad_settings() {
        let mut gp = ExactGp::new(settings()).unwrap();
        assert!(gp.is_empty());
        assert_eq!(gp.predict(3.0, 4.0).unwrap(), (0.5, 1.0));
        for bad in [
            ExactGpSettings {
                lengthscale_m: 0.0,
                ..settings()
            },
            ExactGpSettings {
                signal_var: -1.0,
                ..settings()
            },
            ExactGpSettings {
                noise_sd: f64::NAN,
                ..settings()
            },
        ] {
            assert_eq!(ExactGp::new(bad).unwrap_err(), ExactGpError::BadSettings);
        }
    }

    #[test]
    fn no_data_ignored_and_batch_matches_single() {
        let mut gp = ExactGp::new(settings()).unwrap();
        let obs: Vec<(f64, f64, f64)> = (0..700)
            .map(|i| {
                let (x, y) = ((i % 37) as f64 * 2.1, (i / 37) as f64 * 3.1);
                let v = if i % 11 == 0 {
                    f64::NAN
                } else {
                    (x / 9.0).sin() * 0.3 + 0.5
                };
                (x, y, v)
            })
            .collect();
        assert_eq!(gp.add_many(obs.iter().copied()), 700 - 64);
        let pts: Vec<(f64, f64)> = (0..600)
            .map(|i| (i as f64 * 0.13, 60.0 - i as f64 * 0.1))
            .collect();
        let batch = gp.predict_many(&pts).unwrap();
        assert_eq!(gp.jitter(), Some(0.0));
        for (&(x, y), &(m, v)) in pts.iter().zip(&batch).step_by(37) {
            let (m1, v1) = gp.predict(x, y).unwrap();
            assert!((m - m1).abs() < 1e-12 && (v - v1).abs() < 1e-12);
        }
    }

    #[test]
    fn growing_the_factor_matches_a_fresh_fit() {
        let obs = |i: usize| {
            let (x, y) = (
                (i * 7919 % 800) as f64 * 0.1,
                (i * 104_729 % 600) as f64 * 0.1,
            );
            (x, y, (x / 7.0).cos() * 0.2 + 0.5)
        };
        let mut grown = ExactGp::new(settings()).unwrap();
        grown.add_many((0..300).map(obs));
        grown.fit().unwrap();
        grown.add_many((300..700).map(obs));
        let mut fresh = ExactGp::new(settings()).unwrap();
        fresh.add_many((0..700).map(obs));
        let pts: Vec<(f64, f64)> = (0..50).map(|i| (i as f64 * 1.6, i as f64 * 1.2)).collect();
        let (a, b) = (
            grown.predict_many(&pts).unwrap(),
            fresh.predict_many(&pts).unwrap(),
        );
        for (p, q) in a.iter().zip(&b) {
            assert!((p.0 - q.0).abs() < 1e-10 && (p.1 - q.1).abs() < 1e-10);
        }
    }

    #[test]
    fn jitter_rescues_coincident_noise_free_points() {
        let mut gp = ExactGp::new(ExactGpSettings {
            noise_sd: 0.0,
            ..settings()
        })
        .unwrap();
        for _ in 0..3 {
            gp.add(1.0, 1.0, 0.7);
        }
        let (m, v) = gp.predict(1.0, 1.0).unwrap();
        assert_eq!(gp.jitter(), Some(1e-10));
        assert!((m - 0.7).abs() < 1e-6 && v < 1e-6);
    }
}
