//! Seeded synthetic lakes: a skewed bloom field with a shore, the same on every machine.
//!
//! The lake is defined in metres on a fixed `80 m x 60 m` workspace (the paper's), whatever
//! the raster: pixel `(i, j)` of an `nx x ny` raster is evaluated at its centre
//! `x = (i + 0.5) 80 / nx`, `y = (j + 0.5) 60 / ny`, so a finer raster shows the same lake.
//! Only `+ - * /`, `sqrt` and the `libm` crate's functions are used (never the platform's
//! maths library), so values are bit-for-bit the same everywhere.
//!
//! From `Xoshiro256PlusPlus::seed_from_u64(seed)`, with `u` = the next output's top 53 bits
//! over 2^53 (uniform on [0, 1)), drawn in this order:
//! 1. the land corner `next_u64() >> 62`: 0 = (0, 0), 1 = (W, 0), 2 = (0, H), 3 = (W, H);
//! 2. the land fraction `f = 0.06 + 0.06 u`, setting the shore radius
//!    `R0 = sqrt(4 f W H / pi)` (a quarter disc of area `f W H`);
//! 3. for `k = 1..=4`: amplitude `b_k = 0.15 u / k`, then phase `p_k = 2 pi u` of the shore's
//!    wobble;
//! 4. the gradient `gx = 0.6 (u - 0.5)`, then `gy = 0.6 (u - 0.5)`;
//! 5. the blob count `3 + floor(4 u)` (3 to 6);
//! 6. for each blob: centre `cx = W u`, `cy = H u`; standard deviations `sa = 6 + 10 u`,
//!    `sb = 6 + 10 u` metres (so features are 10-25 m across); orientation `theta = pi u`;
//!    amplitude `a = 0.5 + 2 u`.
//!
//! A point at distance `d` and angle `phi = atan2(|y - oy|, |x - ox|)` from the land
//! corner `(ox, oy)` is land (no-data) when `d < R0 (1 + sum_k b_k cos(2 pi k t + p_k))`,
//! `t = phi / (pi / 2)`: an irregular shore cutting off about 5-13 % of the workspace.
//! Elsewhere, with `s = gx (x / W - 0.5) + gy (y / H - 0.5) + sum a exp(-(u'^2 / sa^2 +
//! v'^2 / sb^2) / 2)` (`u', v'` the offset from the blob centre rotated by `theta`), the
//! value is `2 exp(3.5 tanh(s / 3.5))`: chlorophyll-like units (mg m^-3), a floor near 2,
//! blooms up to about 60 and a heavy upper tail (p99 / median about 3-13).

use core::f64::consts::PI;

use qipp_core::rng::uniform_f64;
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{check_raster, Field, Result};

/// Workspace width the lake is defined on, metres.
pub const WIDTH_M: f64 = 80.0;
/// Workspace height the lake is defined on, metres.
pub const HEIGHT_M: f64 = 60.0;

/// One anisotropic Gaussian bloom.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Blob {
    cx: f64,
    cy: f64,
    sa: f64,
    sb: f64,
    cos: f64,
    sin: f64,
    amp: f64,
}

/// A synthetic lake: its shore and bloom, drawn from a seed (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Lake {
    corner: u8,
    r0: f64,
    wobble: [(f64, f64); 4],
    gx: f64,
    gy: f64,
    blobs: Vec<Blob>,
}

impl Lake {
    /// The lake of `seed`.
    pub fn new(seed: u64) -> Self {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let corner = (rng.next_u64() >> 62) as u8;
        let f = 0.06 + 0.06 * uniform_f64(&mut rng);
        let r0 = libm::sqrt(4.0 * f * WIDTH_M * HEIGHT_M / PI);
        let mut wobble = [(0.0, 0.0); 4];
        for (k, w) in wobble.iter_mut().enumerate() {
            let b = 0.15 * uniform_f64(&mut rng) / (k + 1) as f64;
            let p = 2.0 * PI * uniform_f64(&mut rng);
            *w = (b, p);
        }
        let gx = 0.6 * (uniform_f64(&mut rng) - 0.5);
        let gy = 0.6 * (uniform_f64(&mut rng) - 0.5);
        let count = 3 + (4.0 * uniform_f64(&mut rng)) as usize;
        let blobs = (0..count)
            .map(|_| {
                let cx = WIDTH_M * uniform_f64(&mut rng);
                let cy = HEIGHT_M * uniform_f64(&mut rng);
                let sa = 6.0 + 10.0 * uniform_f64(&mut rng);
                let sb = 6.0 + 10.0 * uniform_f64(&mut rng);
                let theta = PI * uniform_f64(&mut rng);
                let amp = 0.5 + 2.0 * uniform_f64(&mut rng);
                Blob {
                    cx,
                    cy,
                    sa,
                    sb,
                    cos: libm::cos(theta),
                    sin: libm::sin(theta),
                    amp,
                }
            })
            .collect();
        Self {
            corner,
            r0,
            wobble,
            gx,
            gy,
            blobs,
        }
    }

    /// True when the point `(x, y)` metres is land.
    pub fn is_land(&self, x: f64, y: f64) -> bool {
        let ox = if self.corner & 1 != 0 { WIDTH_M } else { 0.0 };
        let oy = if self.corner & 2 != 0 { HEIGHT_M } else { 0.0 };
        let (dx, dy) = ((x - ox).abs(), (y - oy).abs());
        let d = libm::sqrt(dx * dx + dy * dy);
        let t = libm::atan2(dy, dx) / (0.5 * PI);
        let mut wob = 0.0;
        for (k, &(b, p)) in self.wobble.iter().enumerate() {
            wob += b * libm::cos(2.0 * PI * (k + 1) as f64 * t + p);
        }
        d < self.r0 * (1.0 + wob)
    }

    /// The value at `(x, y)` metres, `NaN` on land.
    pub fn value(&self, x: f64, y: f64) -> f64 {
        if self.is_land(x, y) {
            return f64::NAN;
        }
        let mut s = self.gx * (x / WIDTH_M - 0.5) + self.gy * (y / HEIGHT_M - 0.5);
        for b in &self.blobs {
            let (u, v) = (x - b.cx, y - b.cy);
            let (u2, v2) = (b.cos * u + b.sin * v, -b.sin * u + b.cos * v);
            s += b.amp * libm::exp(-0.5 * (u2 * u2 / (b.sa * b.sa) + v2 * v2 / (b.sb * b.sb)));
        }
        2.0 * libm::exp(3.5 * libm::tanh(s / 3.5))
    }
}

/// The lake of `seed` on an `nx x ny` raster, in its own units (not normalised).
pub fn generate(seed: u64, nx: usize, ny: usize) -> Result<Field> {
    check_raster(nx, ny)?;
    let lake = Lake::new(seed);
    let mut values = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        let y = (j as f64 + 0.5) * HEIGHT_M / ny as f64;
        for i in 0..nx {
            let x = (i as f64 + 0.5) * WIDTH_M / nx as f64;
            values.push(lake.value(x, y));
        }
    }
    Ok(Field {
        nx,
        ny,
        values,
        name: format!("synthetic:{seed}"),
        source: format!(
            "synthetic lake, seed {seed} (Xoshiro256++), {WIDTH_M} x {HEIGHT_M} m on {nx} x {ny} pixels"
        ),
    })
}
