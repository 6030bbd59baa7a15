//! One axis of the separable Nystrom features: inducing coordinates and the Cholesky
//! factor of their 1-D kernel matrix.

use super::GpError;

/// Most inducing coordinates on either axis, in every profile: 14, the paper's x axis
/// (80 m at about l / 2). It sizes the axis factors and the rows of the axis tables.
pub const MAX_AXIS: usize = 14;

/// Inducing coordinates `u_0..u_{d-1}` evenly over `[0, extent]` and the lower Cholesky
/// factor `L` of `K_ab = exp(-(u_a - u_b)^2 / (2 l^2)) + jitter`. The axis feature of a
/// coordinate `t` is `L^-1 k(u, t)`; 2-D features are outer products of two axes.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisFactor {
    d: usize,
    inv_two_l2: f64,
    u: [f64; MAX_AXIS],
    l: [[f64; MAX_AXIS]; MAX_AXIS],
}

impl AxisFactor {
    /// An unset axis (d = 0).
    pub const EMPTY: Self = Self {
        d: 0,
        inv_two_l2: 0.0,
        u: [0.0; MAX_AXIS],
        l: [[0.0; MAX_AXIS]; MAX_AXIS],
    };

    /// Checks the arguments of [`AxisFactor::set`] without touching any factor.
    pub fn check(d: usize, extent_m: f64, l_m: f64) -> Result<(), GpError> {
        if !(2..=MAX_AXIS).contains(&d) {
            return Err(GpError::TooManyFeatures);
        }
        if !(extent_m.is_finite() && extent_m > 0.0 && l_m.is_finite() && l_m > 0.0) {
            return Err(GpError::BadSettings);
        }
        if extent_m / (d - 1) as f64 > l_m {
            return Err(GpError::SpacingTooCoarse);
        }
        Ok(())
    }

    /// Sets `d` inducing coordinates over `[0, extent_m]` for lengthscale `l_m`, in
    /// place (a drone has no stack to spare for a second factor). The jitter starts at
    /// 1e-10 and grows tenfold up to 1e-4 until the factorisation succeeds. On an
    /// argument error ([`AxisFactor::check`]) `self` is unchanged; if even the largest
    /// jitter fails (an SE kernel matrix never does) it is left unset (`d = 0`).
    pub fn set(&mut self, d: usize, extent_m: f64, l_m: f64) -> Result<(), GpError> {
        Self::check(d, extent_m, l_m)?;
        let spacing = extent_m / (d - 1) as f64;
        self.d = d;
        self.inv_two_l2 = 1.0 / (2.0 * l_m * l_m);
        for (a, u) in self.u.iter_mut().enumerate() {
            *u = if a < d { a as f64 * spacing } else { 0.0 };
        }
        self.l.iter_mut().for_each(|row| row.fill(0.0));
        let mut jitter = 1e-10;
        while jitter <= 1e-4 {
            if self.factor(jitter) {
                return Ok(());
            }
            jitter *= 10.0;
        }
        self.d = 0;
        Err(GpError::IllConditioned)
    }

    /// Unsets the axis (`d = 0`).
    pub fn unset(&mut self) {
        self.d = 0;
    }

    fn factor(&mut self, jitter: f64) -> bool {
        let d = self.d;
        for i in 0..d {
            for j in 0..=i {
                let du = self.u[i] - self.u[j];
                let mut s =
                    libm::exp(-du * du * self.inv_two_l2) + if i == j { jitter } else { 0.0 };
                for k in 0..j {
                    s -= self.l[i][k] * self.l[j][k];
                }
                if i == j {
                    if s.is_nan() || s <= 0.0 {
                        return false;
                    }
                    self.l[i][i] = libm::sqrt(s);
                } else {
                    self.l[i][j] = s / self.l[j][j];
                }
            }
        }
        true
    }

    /// Number of inducing coordinates.
    pub fn len(&self) -> usize {
        self.d
    }

    /// True when unset.
    pub fn is_empty(&self) -> bool {
        self.d == 0
    }

    /// The inducing coordinates, metres.
    pub fn coords(&self) -> &[f64] {
        &self.u[..self.d]
    }

    /// Writes the axis feature `L^-1 k(u, t)` of coordinate `t` (metres) into `out[..d]`.
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let d = self.d;
        let out = match out.get_mut(..d) {
            Some(o) => o,
            None => return,
        };
        for a in 0..d {
            let du = t - self.u[a];
            let mut s = libm::exp(-du * du * self.inv_two_l2);
            for (k, ok) in out.iter().enumerate().take(a) {
                s -= self.l[a][k] * ok;
            }
            out[a] = s / self.l[a][a];
        }
    }
}
