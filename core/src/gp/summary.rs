//! A fixed-size summary of every measurement a belief has seen: what a moving window
//! ([`super::WindowedGp`]) rebuilds itself from when it moves.
//!
//! Each image (or any batch of measurements) enters as one [`SummaryPoint`]: the count of
//! its data pixels, their centroid, the second and fourth moments of their offsets
//! from it along each axis, and the nine value moments `mean(v dx^a dy^b)`, `a, b < 3`.
//!
//! At a window move each point is given back to the GP as nine pseudo-observations: the
//! tensor product of a three-point rule per axis, at offsets `-s, 0, +s` with weights
//! `w, 1 - 2w, w` (`s^2 = m4 / m2`, `w = m2 / (2 s^2)`: the rule with the pixels'
//! second and fourth moments), valued so that the nine reproduce the pixels' count and
//! all nine value moments. For a whole rectangular image (offsets whose cross moments
//! factorise) of a field quadratic along each axis across it, that carries the pixels'
//! whole information; what is lost is only higher order within 3.2 m, a quarter of the
//! paper's lengthscale, and with no-data pixels the cross moments. Along an axis of two
//! pixel columns the rule has two points (the quadratic moment lost), of one column one
//! point (the slope too); a merged point gives less again (below). Measured on a flight line while
//! designing this (`tests/windowed_vs_exact.rs` has the flights): 9 m beside the line,
//! raw pixels give mean 0.533 and variance 0.00516; these nine points 0.535 and
//! 0.00515; four points (a two-point rule) 0.496 and 0.00682; one point per image at its
//! centroid 0.663 and 0.173 (the gradient across the line is lost).
//!
//! Two points merge into the statistics of their union, the moments moved to the new
//! centroid by the binomial (parallel-axis) rule; the third position moments are not
//! kept, so a merged point's fourth moments are approximate.
//!
//! At capacity the summary *coarsens*: it merges the points that share a square tile of
//! side `first_tile_m` (then twice that, and so on, until at most half the capacity is
//! used), and from then on a new image joins the point of its tile if there is one. The
//! points where the drone is (`add_keeping`: the window's, for a [`super::WindowedGp`])
//! are kept whole while they hold at most a quarter of the capacity: they are the ones
//! its next window is rebuilt from (merging them too doubled the error beside the drone
//! at twice the capacity, measured). So it never refuses an image: it keeps every measurement's count and mean, at a
//! resolution that coarsens as the data grow. Memory: `72 K + 40` bytes for `K` points,
//! whatever the lake.

use super::GpError;
use crate::capacity::{Storage, Zeroed};

/// The statistics of `count` measurements (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SummaryPoint {
    /// Measurements summarised (data pixels).
    pub count: u32,
    /// Centroid, metres.
    pub x_m: f32,
    /// Centroid, metres.
    pub y_m: f32,
    /// Mean of `dx^2` and `dx^4` (offsets from the centroid), m^2 and m^4.
    pub mx: [f32; 2],
    /// Mean of `dy^2` and `dy^4`.
    pub my: [f32; 2],
    /// `v[3 a + b] = mean(value dx^a dy^b)`.
    pub v: [f32; 9],
    /// Mean of value squared.
    pub v2: f32,
    /// Batches (images) merged into this point: 1 for an image's own.
    pub parts: u32,
}

/// Binomial coefficients `C(a, i)` for `a, i < 3`.
const BINOM: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 2.0, 1.0]];

/// Least weight a point of a three-point rule may have (a fraction of the whole). A
/// point of tiny weight would need a huge value to carry a moment, and a huge value of
/// tiny precision moves a GP's mean by its product: at a merged point, whose fourth
/// moments are approximate, that moved a mean by 8 (measured). Below it the rule drops
/// to two points (centre too light) or one (sides too light). A 5 x 5 image's rule has
/// weights 0.29, 0.41, 0.29.
const MIN_RULE_WEIGHT: f64 = 0.1;

/// The three-point rule of an axis with moments `m2`, `m4`: offsets `(-s, 0, s)` and
/// weights `(w, 1 - 2w, w)`; two points (`w = 1/2`) or one (`w = 0`) when a weight would
/// be under [`MIN_RULE_WEIGHT`].
fn rule(m2: f64, m4: f64) -> ([f64; 3], [f64; 3]) {
    if !(m2 > 1e-8 && m4 > 0.0) {
        return ([0.0; 3], [0.0, 1.0, 0.0]);
    }
    let w = (m2 * m2 / (2.0 * m4)).min(0.5);
    if w < MIN_RULE_WEIGHT {
        return ([0.0; 3], [0.0, 1.0, 0.0]);
    }
    if 1.0 - 2.0 * w < MIN_RULE_WEIGHT {
        // Two points at +-sqrt(m2), half the weight each: the second moment kept.
        let s = libm::sqrt(m2);
        return ([-s, 0.0, s], [0.5, 0.0, 0.5]);
    }
    let s = libm::sqrt(m4 / m2);
    ([-s, 0.0, s], [w, 1.0 - 2.0 * w, w])
}

/// The values `u` at the rule's points `(t, w)` with `sum_k w_k t_k^a u_k = m[a]`.
fn solve_rule((t, w): &([f64; 3], [f64; 3]), m: [f64; 3]) -> [f64; 3] {
    let (s, wo) = (t[2], w[0]);
    if wo < MIN_RULE_WEIGHT {
        // One point: only the level.
        return [0.0, m[0], 0.0];
    }
    let diff = m[1] / (s * wo);
    let centre = w[1];
    if centre < MIN_RULE_WEIGHT {
        // Two points (the centre has no weight): the level and the slope.
        let sum = m[0] / wo;
        return [(sum - diff) / 2.0, 0.0, (sum + diff) / 2.0];
    }
    let sum = m[2] / (s * s * wo);
    [
        (sum - diff) / 2.0,
        (m[0] - wo * sum) / centre,
        (sum + diff) / 2.0,
    ]
}

impl Zeroed for SummaryPoint {
    const ZERO: Self = SummaryPoint::ZERO;
}

impl SummaryPoint {
    /// The placeholder of unused slots.
    pub const ZERO: Self = Self {
        count: 0,
        x_m: 0.0,
        y_m: 0.0,
        mx: [0.0; 2],
        my: [0.0; 2],
        v: [0.0; 9],
        v2: 0.0,
        parts: 0,
    };

    /// The statistics of the measured points `(x m, y m, value)` (NaN values skipped);
    /// `None` when none has a value. Inputs must be finite (checked by the caller).
    pub fn of_points(points: impl Iterator<Item = (f64, f64, f64)> + Clone) -> Option<Self> {
        let data = points.filter(|p| !p.2.is_nan());
        let (mut n, mut sx, mut sy) = (0u32, 0.0, 0.0);
        for (x, y, _) in data.clone() {
            n = n.saturating_add(1);
            sx += x;
            sy += y;
        }
        if n == 0 {
            return None;
        }
        let c = f64::from(n);
        let (cx, cy) = (sx / c, sy / c);
        let (mut mx, mut my, mut v, mut v2) = ([0.0f64; 2], [0.0f64; 2], [0.0f64; 9], 0.0);
        for (x, y, val) in data {
            v2 += val * val;
            let (dx, dy) = (x - cx, y - cy);
            let (px, py) = ([1.0, dx, dx * dx], [1.0, dy, dy * dy]);
            mx[0] += px[2];
            mx[1] += px[2] * px[2];
            my[0] += py[2];
            my[1] += py[2] * py[2];
            for a in 0..3 {
                for b in 0..3 {
                    v[3 * a + b] += val * px[a] * py[b];
                }
            }
        }
        Some(Self {
            count: n,
            x_m: cx as f32,
            y_m: cy as f32,
            mx: mx.map(|t| (t / c) as f32),
            my: my.map(|t| (t / c) as f32),
            v: v.map(|t| (t / c) as f32),
            v2: (v2 / c) as f32,
            parts: 1,
        })
    }

    /// The statistics of the union of `self` and `other` (see the [module docs](self)).
    fn merged(self, other: Self) -> Self {
        let (na, nb) = (f64::from(self.count), f64::from(other.count));
        let n = na + nb;
        if n == 0.0 {
            return self;
        }
        let f = |t: f32| f64::from(t);
        let cx = (f(self.x_m) * na + f(other.x_m) * nb) / n;
        let cy = (f(self.y_m) * na + f(other.y_m) * nb) / n;
        let (mut mx, mut my, mut v) = ([0.0f64; 2], [0.0f64; 2], [0.0f64; 9]);
        for (p, w) in [(&self, na), (&other, nb)] {
            let (ex, ey) = (f(p.x_m) - cx, f(p.y_m) - cy);
            let moved = |m: [f32; 2], e: f64| {
                let (m2, m4) = (f(m[0]), f(m[1]));
                [m2 + e * e, m4 + 6.0 * e * e * m2 + e * e * e * e]
            };
            let (qx, qy) = (moved(p.mx, ex), moved(p.my, ey));
            for k in 0..2 {
                mx[k] += w * qx[k];
                my[k] += w * qy[k];
            }
            let (px, py) = ([1.0, ex, ex * ex], [1.0, ey, ey * ey]);
            for a in 0..3 {
                for b in 0..3 {
                    let mut t = 0.0;
                    for i in 0..=a {
                        for j in 0..=b {
                            t += BINOM[a][i]
                                * BINOM[b][j]
                                * px[a - i]
                                * py[b - j]
                                * f(p.v[3 * i + j]);
                        }
                    }
                    v[3 * a + b] += w * t;
                }
            }
        }
        Self {
            count: self.count.saturating_add(other.count),
            x_m: cx as f32,
            y_m: cy as f32,
            mx: mx.map(|t| (t / n) as f32),
            my: my.map(|t| (t / n) as f32),
            v: v.map(|t| (t / n) as f32),
            v2: ((na * f(self.v2) + nb * f(other.v2)) / n) as f32,
            parts: self.parts.saturating_add(other.parts),
        }
    }

    /// The nine pseudo-observations `(x m, y m, value, weight)` that carry this point's
    /// statistics for a GP of noise variance `noise_var` (see the [module docs](self));
    /// along an axis with no spread the rule has one point, and the others weigh 0
    /// (skipped by the GP). A merged point gives four, at `+-sqrt(m2)` along each axis,
    /// valued by its level and slopes alone (clamped to two standard deviations of its
    /// values), their count discounted by its
    /// values' spread beyond the noise ([`SummaryPoint::effective_count`]): its images
    /// lie apart (two passes 14 m apart share a 25.6 m tile), and the three-point rule's
    /// quadratic between them, with fourth moments only approximate, was wrong with a
    /// confidence that moved a mean beside them by 8 (measured).
    pub fn pseudo_observations(&self, noise_var: f64) -> [(f64, f64, f64, f64); 9] {
        let f = |t: f32| f64::from(t);
        let mut out = [(0.0, 0.0, 0.0, 0.0); 9];
        if !self.is_finite() {
            // Statistics no `add` would take: nothing to give (every weight 0).
            return out;
        }
        let rx = rule(f(self.mx[0]), f(self.mx[1]));
        let ry = rule(f(self.my[0]), f(self.my[1]));
        // Along x first (for each power b of dy: column b of `ub`), then along y.
        let ub: [[f64; 3]; 3] = core::array::from_fn(|b| {
            solve_rule(&rx, [f(self.v[b]), f(self.v[3 + b]), f(self.v[6 + b])])
        });
        // ux[k][b]: x point k, y moment b.
        let ux: [[f64; 3]; 3] = core::array::from_fn(|k| core::array::from_fn(|b| ub[b][k]));
        let n = self.effective_count(noise_var);
        if self.parts > 1 {
            // Two points an axis at +-sqrt(m2): the level and the slopes, each value
            // within two standard deviations of the values summarised.
            let (sx, sy) = (libm::sqrt(f(self.mx[0])), libm::sqrt(f(self.my[0])));
            let slope = |m: f32, s: f64| if s > 1e-3 { f(m) / s } else { 0.0 };
            let (gx, gy) = (slope(self.v[3], sx), slope(self.v[1], sy));
            let mean = f(self.v[0]);
            let spread = 2.0 * libm::sqrt((f(self.v2) - mean * mean).max(0.0));
            for (k, (a, b)) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]
                .into_iter()
                .enumerate()
            {
                let u = mean + a * gx + b * gy;
                out[k] = (
                    f(self.x_m) + a * sx,
                    f(self.y_m) + b * sy,
                    // max / min, not clamp: clamp panics on a NaN bound.
                    u.max(mean - spread).min(mean + spread),
                    n / 4.0,
                );
            }
            return out;
        }
        for k in 0..3 {
            let u = solve_rule(&ry, ux[k]);
            for l in 0..3 {
                out[3 * k + l] = (
                    f(self.x_m) + rx.0[k],
                    f(self.y_m) + ry.0[l],
                    u[l],
                    n * rx.1[k] * ry.1[l],
                );
            }
        }
        out
    }

    /// The count the pseudo-observations carry: the count itself for one image's
    /// point; for a merged one, `count sigma^2 / (sigma^2 + r)` with `r` the values'
    /// variance beyond the noise (`mean(v^2) - mean(v)^2 - sigma^2`, at least 0). A
    /// merged point stands for images spread over a tile, and its nine points are
    /// where no pixel was: given the whole count they claim a precision the data do not
    /// have there, and beside raw pixels of the same area that moved a mean by 8
    /// (measured). Discounted, they say what the tile's spread allows.
    pub fn effective_count(&self, noise_var: f64) -> f64 {
        let n = f64::from(self.count);
        if self.parts <= 1 {
            return n;
        }
        let m = f64::from(self.v[0]);
        let r = (f64::from(self.v2) - m * m - noise_var).max(0.0);
        if noise_var + r > 0.0 {
            n * noise_var / (noise_var + r)
        } else {
            n
        }
    }

    /// True when every statistic is finite.
    pub fn is_finite(&self) -> bool {
        let stats = [
            self.x_m, self.y_m, self.mx[0], self.mx[1], self.my[0], self.my[1], self.v2,
        ];
        stats.iter().chain(&self.v).all(|t| t.is_finite())
    }

    /// The mean value.
    pub fn mean(&self) -> f32 {
        self.v[0]
    }
}

/// Coarsenings at most (the first sets the first tile, the others double it): after 39
/// doublings even a 1 cm tile is 5 million km wide, so
/// the points of any lake (coordinates up to [`super::MAX_ABS_INPUT`]) share at most
/// four tiles (the quadrants about the origin); with `K < 4` a point may then find no
/// room, and is counted in [`ObservationSummary::dropped`].
pub const MAX_COARSENINGS: u32 = 40;

/// The first merge tile of an [`ObservationSummary::EMPTY`] never reset, metres: a
/// paper cell.
pub const DEFAULT_FIRST_TILE_M: f64 = 3.2;

/// Up to `K` pseudo-observations (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationSummary<S: Storage<SummaryPoint> = [SummaryPoint; 256]> {
    len: usize,
    /// Side of the merge tiles, metres; 0 while the summary has never been full.
    tile_m: f64,
    /// The first merge tile, metres; 0 stands for [`DEFAULT_FIRST_TILE_M`] (so that
    /// [`ObservationSummary::EMPTY`] is all zero bytes, and a `static` of it `.bss`).
    first_tile_m: f64,
    coarsenings: u32,
    dropped: u64,
    points: S,
}

impl<S: Storage<SummaryPoint>> ObservationSummary<S> {
    /// Capacity, points.
    pub const CAPACITY: usize = S::LEN;

    /// An empty summary whose first merge tile is 3.2 m (a paper cell).
    pub const EMPTY: Self = Self {
        len: 0,
        tile_m: 0.0,
        first_tile_m: 0.0,
        coarsenings: 0,
        dropped: 0,
        points: S::ZERO,
    };

    /// Empties the summary; its first merge tile becomes `first_tile_m` metres (finite,
    /// at least 0.01).
    pub fn reset(&mut self, first_tile_m: f64) -> Result<(), GpError> {
        if !(first_tile_m.is_finite() && first_tile_m >= 0.01) {
            return Err(GpError::BadSettings);
        }
        *self = Self::EMPTY;
        self.first_tile_m = first_tile_m;
        Ok(())
    }

    /// The points held.
    pub fn points(&self) -> &[SummaryPoint] {
        self.points.as_slice().get(..self.len).unwrap_or(&[])
    }

    /// Side of the merge tiles, metres (0 before the summary first filled).
    pub fn tile_m(&self) -> f64 {
        self.tile_m
    }

    /// Times the summary has coarsened.
    pub fn coarsenings(&self) -> u32 {
        self.coarsenings
    }

    /// Measurements that found no room: never with `K >= 4` (see [`MAX_COARSENINGS`]).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Measurements summarised in all.
    pub fn count(&self) -> u64 {
        self.points().iter().map(|p| u64::from(p.count)).sum()
    }

    /// Adds the statistics `p` of a batch of measurements (an image). Non-finite
    /// statistics are an error and change nothing; a zero count adds nothing.
    pub fn add(&mut self, p: SummaryPoint) -> Result<(), GpError> {
        self.add_keeping(p, None)
    }

    /// [`add`](Self::add), keeping the points whose centroid lies in `keep` (`(x0, y0,
    /// x1, y1)` metres: where the drone is) at an image's resolution: a new image there
    /// joins no tile, and a coarsening merges only the points outside it, as long as
    /// those inside leave room for 8 outside in half the capacity (else it merges all).
    pub fn add_keeping(
        &mut self,
        p: SummaryPoint,
        keep: Option<(f64, f64, f64, f64)>,
    ) -> Result<(), GpError> {
        if !p.is_finite() {
            return Err(GpError::NotFinite);
        }
        if p.count == 0 {
            return Ok(());
        }
        let kept = self.points().iter().filter(|q| inside(keep, q)).count();
        let keep = keep.filter(|_| kept <= S::LEN / 4);
        if !inside(keep, &p) && self.join(p, keep) {
            return Ok(());
        }
        if self.len >= S::LEN {
            self.coarsen(keep);
            if self.join(p, None) {
                return Ok(());
            }
        }
        match self.points.as_mut_slice().get_mut(self.len) {
            Some(slot) => {
                *slot = p;
                self.len += 1;
            }
            None => self.dropped = self.dropped.saturating_add(u64::from(p.count)),
        }
        Ok(())
    }

    /// Merges `p` into the point of its tile outside `keep`, if tiles are in use and
    /// one is there.
    fn join(&mut self, p: SummaryPoint, keep: Option<(f64, f64, f64, f64)>) -> bool {
        if self.tile_m == 0.0 {
            return false;
        }
        let key = self.key(p);
        let found = self
            .points()
            .iter()
            .position(|q| !inside(keep, q) && self.key(*q) == key);
        match found {
            Some(k) => {
                let pts = self.points.as_mut_slice();
                if let Some(q) = pts.get_mut(k) {
                    *q = q.merged(p);
                }
                true
            }
            None => false,
        }
    }

    /// The tile of a point.
    fn key(&self, p: SummaryPoint) -> (i64, i64) {
        tile_of(self.tile_m, p)
    }

    /// Doubles the tile (or starts at `first_tile_m`) and merges the points outside
    /// `keep` sharing a tile, until at most half the capacity is used.
    fn coarsen(&mut self, keep: Option<(f64, f64, f64, f64)>) {
        while self.coarsenings < MAX_COARSENINGS {
            self.tile_m = if self.tile_m == 0.0 {
                if self.first_tile_m > 0.0 {
                    self.first_tile_m
                } else {
                    DEFAULT_FIRST_TILE_M
                }
            } else {
                self.tile_m * 2.0
            };
            self.coarsenings += 1;
            self.merge_all(keep);
            if self.len <= S::LEN / 2 {
                break;
            }
        }
    }

    /// Merges every pair of points outside `keep` in one tile (each into the earlier
    /// one; the last point moves into a freed slot): `O(len^2)` key comparisons, only
    /// at capacity.
    fn merge_all(&mut self, keep: Option<(f64, f64, f64, f64)>) {
        let t = self.tile_m;
        let mut len = self.len.min(S::LEN);
        let pts = self.points.as_mut_slice();
        let mut i = 0;
        while i < len {
            if inside(keep, &pts[i]) {
                i += 1;
                continue;
            }
            let key = tile_of(t, pts[i]);
            let mut j = i + 1;
            while j < len {
                if !inside(keep, &pts[j]) && tile_of(t, pts[j]) == key {
                    pts[i] = pts[i].merged(pts[j]);
                    len -= 1;
                    pts[j] = pts[len];
                    pts[len] = SummaryPoint::ZERO;
                } else {
                    j += 1;
                }
            }
            i += 1;
        }
        self.len = len;
    }
}

/// The tile of side `t` metres holding `p`'s centroid.
fn tile_of(t: f64, p: SummaryPoint) -> (i64, i64) {
    (
        libm::floor(f64::from(p.x_m) / t) as i64,
        libm::floor(f64::from(p.y_m) / t) as i64,
    )
}

/// True when `q`'s centroid lies in `keep`.
fn inside(keep: Option<(f64, f64, f64, f64)>, q: &SummaryPoint) -> bool {
    keep.is_some_and(|(x0, y0, x1, y1)| {
        let (x, y) = (f64::from(q.x_m), f64::from(q.y_m));
        x >= x0 && x <= x1 && y >= y0 && y <= y1
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec::Vec;

    fn at(x: f64, y: f64, v: f64, n: u32) -> SummaryPoint {
        let mut p = SummaryPoint {
            count: n,
            x_m: x as f32,
            y_m: y as f32,
            ..SummaryPoint::ZERO
        };
        p.v[0] = v as f32;
        p
    }

    /// A 5 x 5 image of a field quadratic along each axis: the nine pseudo-observations
    /// reproduce its count and value moments, and lie on the field; merging two parts
    /// gives the statistics of the whole.
    #[test]
    fn pseudo_observations_keep_a_quadratic_image() {
        let field = |x: f64, y: f64| {
            let (dx, dy) = (x - 11.0, y - 6.0);
            0.4 + 0.03 * dx - 0.02 * dy + 0.004 * dx * dy + 0.01 * dx * dx - 0.006 * dy * dy
                + 0.002 * dx * dx * dy * dy
        };
        let pts: Vec<(f64, f64, f64)> = (0..25)
            .map(|k| {
                let (x, y) = (10.0 + 0.64 * (k % 5) as f64, 5.0 + 0.64 * (k / 5) as f64);
                (x, y, field(x, y))
            })
            .collect();
        let p = SummaryPoint::of_points(pts.iter().copied()).unwrap();
        assert_eq!(p.count, 25);
        let obs = p.pseudo_observations(0.0025);
        let w: f64 = obs.iter().map(|o| o.3).sum();
        assert!((w - 25.0).abs() < 1e-9);
        for (x, y, u, _) in obs {
            assert!(
                (u - field(x, y)).abs() < 1e-5,
                "({x}, {y}): {u} vs {}",
                field(x, y)
            );
        }
        // The nine reproduce every value moment.
        for a in 0..3 {
            for b in 0..3 {
                let (cx, cy) = (f64::from(p.x_m), f64::from(p.y_m));
                let m: f64 = obs
                    .iter()
                    .map(|o| o.3 * o.2 * (o.0 - cx).powi(a) * (o.1 - cy).powi(b))
                    .sum::<f64>()
                    / 25.0;
                let want = f64::from(p.v[3 * a as usize + b as usize]);
                assert!((m - want).abs() < 1e-5, "moment ({a}, {b}): {m} vs {want}");
            }
        }
        let (a, b) = pts.split_at(10);
        let merged = SummaryPoint::of_points(a.iter().copied())
            .unwrap()
            .merged(SummaryPoint::of_points(b.iter().copied()).unwrap());
        let close = |s: f32, t: f32| (s - t).abs() <= 1e-5 * (1.0 + t.abs());
        assert_eq!(merged.count, p.count);
        assert!(close(merged.x_m, p.x_m) && close(merged.y_m, p.y_m));
        assert!(close(merged.mx[0], p.mx[0]) && close(merged.my[0], p.my[0]));
        assert!(close(merged.v2, p.v2) && merged.parts == 2);
        for (s, t) in merged.v.iter().zip(&p.v) {
            assert!(close(*s, *t), "{s} vs {t}");
        }
        let none = [(1.0, 1.0, f64::NAN)];
        assert_eq!(SummaryPoint::of_points(none.iter().copied()), None);
        // One column of data: one point along x carries it all.
        let column: Vec<(f64, f64, f64)> = (0..5).map(|j| (3.0, f64::from(j), 0.5)).collect();
        let obs = SummaryPoint::of_points(column.iter().copied())
            .unwrap()
            .pseudo_observations(0.0025);
        let w: f64 = obs.iter().map(|o| o.3).sum();
        assert!((w - 5.0).abs() < 1e-9);
        assert!(obs
            .iter()
            .filter(|o| o.3 > 0.0)
            .all(|o| (o.2 - 0.5).abs() < 1e-6));
    }

    #[test]
    fn keeps_every_measurement_at_capacity() {
        let mut s: ObservationSummary<[SummaryPoint; 8]> = ObservationSummary::EMPTY;
        s.reset(1.0).unwrap();
        let mut want = (0u64, 0.0f64);
        for k in 0..100u32 {
            let (x, y) = (f64::from(k % 10) * 1.5, f64::from(k / 10) * 1.5);
            let v = 0.01 * f64::from(k);
            s.add(at(x, y, v, 25)).unwrap();
            want.0 += 25;
            want.1 += 25.0 * v;
            assert!(s.points().len() <= 8);
        }
        assert_eq!(s.count(), want.0);
        let got: f64 = s
            .points()
            .iter()
            .map(|p| f64::from(p.mean()) * f64::from(p.count))
            .sum();
        assert!((got - want.1).abs() < 1e-3 * want.1, "{got} vs {}", want.1);
        assert!(s.coarsenings() >= 1 && s.tile_m() >= 1.0);
        assert_eq!(s.dropped(), 0);
    }

    #[test]
    fn below_capacity_one_point_per_add() {
        let mut s: ObservationSummary<[SummaryPoint; 4]> = ObservationSummary::EMPTY;
        s.add(at(1.0, 2.0, 0.5, 25)).unwrap();
        s.add(at(1.0, 2.0, 0.5, 0)).unwrap();
        assert_eq!(s.add(at(f64::NAN, 2.0, 0.5, 1)), Err(GpError::NotFinite));
        assert_eq!(
            s.add(at(1.0, 2.0, f64::INFINITY, 1)),
            Err(GpError::NotFinite)
        );
        assert_eq!(s.points(), &[at(1.0, 2.0, 0.5, 25)]);
        assert_eq!(s.reset(0.0), Err(GpError::BadSettings));
    }

    #[test]
    fn zero_capacity_counts_what_it_drops() {
        let mut s: ObservationSummary<[SummaryPoint; 0]> = ObservationSummary::EMPTY;
        s.add(at(1.0, 2.0, 0.5, 25)).unwrap();
        assert_eq!((s.points().len(), s.dropped()), (0, 25));
        let mut one: ObservationSummary<[SummaryPoint; 1]> = ObservationSummary::EMPTY;
        for k in 0..5 {
            one.add(at(1e5 * f64::from(k), 0.0, 0.5, 1)).unwrap();
        }
        assert_eq!((one.points().len(), one.count(), one.dropped()), (1, 5, 0));
    }
}
