//! A belief over a lake of any size in fixed memory: the sparse GP over a window that
//! moves with the drone, rebuilt on each move from a fixed-size summary of everything
//! measured.
//!
//! # Design
//! * **The window** is a [`SparseGp`] whose inducing grid spans `width x height` metres
//!   (default 80 x 60, the paper's lake: its 14 x 11 features stay at about l/2) at an
//!   origin inside the lake. Every image whose data centroid lies within the window
//!   grown by `halo_m` is absorbed into it exactly, pixel by pixel, as today.
//! * **The summary** ([`ObservationSummary`], `K` points) receives every image too, as
//!   its count, centroid and moments, and coarsens at capacity.
//! * **A move.** When the drone comes within `margin_m` of a window edge that is not the
//!   lake's, [`WindowedGp::follow`] re-centres the window on it (clamped to the lake) and
//!   rebuilds the GP from the summary's points within the grown window: nine weighted
//!   rank-1 updates an image (a three-point rule per axis that keeps the pixels' value
//!   moments), four for a merged tile. The data of the old window are then known
//!   through their moments, no longer pixel by pixel.
//! * **A lake no larger than the window** gets a window that is the lake: the window
//!   never moves and the belief is [`SparseGp::reset`]'s over the lake, bit for bit.
//!
//! Error against the exact GP (`tests/windowed_vs_exact.rs`: flights of 102 images over
//! 320 m x 240 m and 640 m x 480 m, out along a row and back beside it, 5 to 15 window
//! moves): max |mean difference| 4.6e-3 near the drone (the cells a depth-4 search
//! reaches) and 5.6e-3 along the whole flight, each point in a window re-centred on it;
//! variance within 0.3 %. Within the sparse GP's own 0.01 / 5 % on the paper's lake.
//! On real grids stretched over the same lakes (St. Clair, the Baltic days: steps every
//! 4 to 7 m, shores) 0.010 to 0.024, most of it the window's own sparse GP at the steps
//! (the same window absorbing every raw pixel: 0.008 to 0.019 from the exact GP).
//! With the summary at capacity the error grows with its tiles (mean 0.08 and variance
//! 40 % at 96 points for 102 images; 0.14 and 2.5 times at 48): size `K` to a
//! mission's images.
//!
//! # Costs (D features, K summary points)
//! | operation | cost |
//! | --- | --- |
//! | absorb an image | the sparse GP's (25 rank-1 updates, ~0.95 M flops at D = 154), its moments (25 x 12 multiply-adds), and once the summary has coarsened a scan of its K points |
//! | a window move | one reset and 9 weighted rank-1 updates per summary point in the grown window (~1.5 D^2 = 36 k flops each: 0.32 M flops a point, 82 M for all 256) |
//! | mean / variance at a point of the window | the sparse GP's (2 axis features, then D or D^2 / 2 flops) |
//! | summary coarsening | O(K^2) key comparisons, once per halving of its resolution |
//! | memory | `size_of::<SparseGp<C>>() + 72 K + 136` bytes on a 64-bit host (`Paper`, K = 256: 71,016): nothing grows with the lake |
//!
//! Predictions are the window's: inside it they are the sparse GP's, outside it they
//! fall back to the prior within a few lengthscales. Ask [`WindowedGp::covers`] first,
//! or move the window to the point with [`WindowedGp::place`] (as `qipp map` does to
//! map a whole lake one window at a time).

use super::summary::{ObservationSummary, SummaryPoint};
use super::{GpError, GpSettings, SparseGp, MAX_ABS_INPUT};
use crate::capacity::{Capacity, Host, Storage};

/// Summary points of the default windowed belief: 256 (18 KiB), one per image for a
/// 256-image mission before the summary first coarsens.
pub const SUMMARY_POINTS: usize = 256;

/// Where the window is and when it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowSettings {
    /// Window width, metres; the GP's `features_x` span it. Default 80 (the paper's lake).
    pub width_m: f64,
    /// Window height, metres; `features_y` span it. Default 60.
    pub height_m: f64,
    /// The window moves when the drone comes closer than this (metres) to one of its
    /// edges that is not the lake's. Default 20: a depth-4 search reaches 4 cells
    /// (12.8 m), its images 1.6 m beyond, plus about half a lengthscale.
    pub margin_m: f64,
    /// Images whose data centroid is at most this far outside the window (metres) are
    /// absorbed into it, and so are the summary's points at a move. Default 6 (l/2):
    /// data just outside still informs the features at the edge.
    pub halo_m: f64,
    /// Side of the summary's first merge tile, metres. Default 3.2 (a paper cell).
    pub first_tile_m: f64,
}

impl Default for WindowSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl WindowSettings {
    /// The defaults (see each field).
    pub const DEFAULT: Self = Self {
        width_m: 80.0,
        height_m: 60.0,
        margin_m: 20.0,
        halo_m: 6.0,
        first_tile_m: 3.2,
    };

    /// All zero: a placeholder for const-initialised storage.
    pub const ZERO: Self = Self {
        width_m: 0.0,
        height_m: 0.0,
        margin_m: 0.0,
        halo_m: 0.0,
        first_tile_m: 0.0,
    };

    /// Checks that every length is finite and positive (the halo may be 0) and the
    /// margin under half the window.
    pub fn validate(&self) -> Result<(), GpError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(pos(self.width_m)
            && pos(self.height_m)
            && self.margin_m.is_finite()
            && self.margin_m >= 0.0
            && self.halo_m.is_finite()
            && self.halo_m >= 0.0
            && pos(self.first_tile_m))
        {
            return Err(GpError::BadSettings);
        }
        if 2.0 * self.margin_m >= self.width_m.min(self.height_m) {
            return Err(GpError::BadSettings);
        }
        Ok(())
    }
}

/// The windowed belief (see the [module docs](self)): a [`SparseGp`] of profile `C` over
/// a window and a summary of `K` points.
#[derive(Clone)]
pub struct WindowedGp<C: Capacity = Host, S: Storage<SummaryPoint> = [SummaryPoint; SUMMARY_POINTS]>
{
    gp: SparseGp<C>,
    summary: ObservationSummary<S>,
    settings: WindowSettings,
    lake_m: (f64, f64),
    /// The window's origin and extent, metres.
    origin_m: (f64, f64),
    extent_m: (f64, f64),
    moves: u32,
}

impl<C: Capacity, S: Storage<SummaryPoint>> WindowedGp<C, S> {
    /// An unset belief; call [`WindowedGp::reset`] before use.
    pub const EMPTY: Self = Self {
        gp: SparseGp::EMPTY,
        summary: ObservationSummary::EMPTY,
        settings: WindowSettings::ZERO,
        lake_m: (0.0, 0.0),
        origin_m: (0.0, 0.0),
        extent_m: (0.0, 0.0),
        moves: 0,
    };

    /// The prior over a `width x height` metre lake, the window at its origin corner
    /// (then [`follow`](Self::follow) the drone). Where the lake is no larger than the
    /// window along an axis, the window is the lake along it. On an error the belief is
    /// unchanged, as [`SparseGp::reset`].
    pub fn reset(
        &mut self,
        gp: GpSettings,
        window: WindowSettings,
        lake_m: (f64, f64),
    ) -> Result<(), GpError> {
        window.validate()?;
        let pos = |v: f64| v.is_finite() && v > 0.0 && v <= MAX_ABS_INPUT;
        if !(pos(lake_m.0) && pos(lake_m.1)) {
            return Err(GpError::BadSettings);
        }
        let extent = (window.width_m.min(lake_m.0), window.height_m.min(lake_m.1));
        self.gp.reset_window(gp, (0.0, 0.0), extent)?;
        // Cannot fail: the first tile was validated above.
        let _ = self.summary.reset(window.first_tile_m);
        self.settings = window;
        self.lake_m = lake_m;
        self.origin_m = (0.0, 0.0);
        self.extent_m = extent;
        self.moves = 0;
        Ok(())
    }

    /// The window's belief: the sparse GP every planner and objective reads.
    pub fn gp(&self) -> &SparseGp<C> {
        &self.gp
    }

    /// The summary of everything absorbed.
    pub fn summary(&self) -> &ObservationSummary<S> {
        &self.summary
    }

    /// The window settings.
    pub fn settings(&self) -> &WindowSettings {
        &self.settings
    }

    /// The lake, metres.
    pub fn lake_m(&self) -> (f64, f64) {
        self.lake_m
    }

    /// The window: `(x0, y0, width, height)` metres.
    pub fn window_m(&self) -> (f64, f64, f64, f64) {
        (
            self.origin_m.0,
            self.origin_m.1,
            self.extent_m.0,
            self.extent_m.1,
        )
    }

    /// Times the window has moved since the reset.
    pub fn moves(&self) -> u32 {
        self.moves
    }

    /// True when the window is the whole lake (it never moves).
    pub fn covers_lake(&self) -> bool {
        self.extent_m.0 >= self.lake_m.0 && self.extent_m.1 >= self.lake_m.1
    }

    /// True when `(x, y)` metres lies inside the window.
    pub fn covers(&self, x_m: f64, y_m: f64) -> bool {
        let (x0, y0, w, h) = self.window_m();
        x_m >= x0 && x_m <= x0 + w && y_m >= y0 && y_m <= y0 + h
    }

    /// True when `(x, y)` lies within the window grown by the halo.
    fn in_halo(&self, x_m: f64, y_m: f64) -> bool {
        let (x0, y0, w, h) = self.window_m();
        let e = self.settings.halo_m;
        x_m >= x0 - e && x_m <= x0 + w + e && y_m >= y0 - e && y_m <= y0 + h + e
    }

    /// Absorbs one image's measured points `(x m, y m, value)` (NaN = no-data): into the
    /// window's GP when their centroid is in its halo, and into the summary always.
    /// Returns the points the GP absorbed. Errors as [`SparseGp::absorb_iter`]; on an
    /// error nothing is absorbed anywhere.
    pub fn absorb_image<I>(&mut self, points: I) -> Result<usize, GpError>
    where
        I: Iterator<Item = (f64, f64, f64)> + Clone,
    {
        check_points(points.clone())?;
        let Some(stats) = SummaryPoint::of_points(points.clone()) else {
            return Ok(0);
        };
        // A window that is the lake takes every image, as the sparse GP over it would.
        let near = self.covers_lake() || self.in_halo(f64::from(stats.x_m), f64::from(stats.y_m));
        let absorbed = if near {
            self.gp.absorb_iter(points)?
        } else {
            0
        };
        // The summary keeps the images of the window's halo at full resolution.
        let (x0, y0, w, h) = self.window_m();
        let e = self.settings.halo_m;
        self.summary
            .add_keeping(stats, Some((x0 - e, y0 - e, x0 + w + e, y0 + h + e)))?;
        Ok(absorbed)
    }

    /// Moves the window when `(x, y)` (the drone, metres) is closer than the margin to
    /// an edge of the window that is not the lake's: re-centred on the drone along that
    /// axis, clamped to the lake, and rebuilt from the summary. Returns whether it moved.
    pub fn follow(&mut self, x_m: f64, y_m: f64) -> Result<bool, GpError> {
        if !(x_m.is_finite() && y_m.is_finite()) {
            return Err(GpError::NotFinite);
        }
        let m = self.settings.margin_m;
        let axis = |p: f64, o: f64, e: f64, lake: f64| -> Option<f64> {
            let near_low = p - o < m && o > 0.0;
            let near_high = o + e - p < m && o + e < lake;
            (near_low || near_high).then(|| (p - e / 2.0).min(lake - e).max(0.0))
        };
        let nx = axis(x_m, self.origin_m.0, self.extent_m.0, self.lake_m.0);
        let ny = axis(y_m, self.origin_m.1, self.extent_m.1, self.lake_m.1);
        if nx.is_none() && ny.is_none() {
            return Ok(false);
        }
        let origin = (nx.unwrap_or(self.origin_m.0), ny.unwrap_or(self.origin_m.1));
        self.place(origin)?;
        Ok(true)
    }

    /// Puts the window's origin at `origin_m` (clamped to the lake) and rebuilds the GP
    /// from the summary's points in the grown window. The data then absorbed pixel by
    /// pixel are known at the summary's resolution instead.
    pub fn place(&mut self, origin_m: (f64, f64)) -> Result<(), GpError> {
        if !(origin_m.0.is_finite() && origin_m.1.is_finite()) {
            return Err(GpError::NotFinite);
        }
        // max / min, not clamp (which panics on a NaN bound: never in core).
        let clamp = |o: f64, e: f64, lake: f64| o.min(lake - e).max(0.0);
        let origin = (
            clamp(origin_m.0, self.extent_m.0, self.lake_m.0),
            clamp(origin_m.1, self.extent_m.1, self.lake_m.1),
        );
        let settings = *self.gp.settings();
        self.gp.reset_window(settings, origin, self.extent_m)?;
        self.origin_m = origin;
        self.moves = self.moves.saturating_add(1);
        let points = self.summary.points();
        let (x0, y0, w, h) = (origin.0, origin.1, self.extent_m.0, self.extent_m.1);
        let e = self.settings.halo_m;
        let inside = points.iter().filter(move |p| {
            let (x, y) = (f64::from(p.x_m), f64::from(p.y_m));
            x >= x0 - e && x <= x0 + w + e && y >= y0 - e && y <= y0 + h + e
        });
        // The summary's statistics are finite (checked when added), but the rule's
        // points and values may land past the GP's input limits (an image spread over
        // 1e6 m, values near 1e6): those are skipped, so this cannot fail, and a move
        // never leaves the window half built.
        let noise_var = settings.noise_sd * settings.noise_sd;
        let lim = |t: f64| t.is_finite() && t.abs() <= MAX_ABS_INPUT;
        let obs = inside
            .flat_map(move |p| p.pseudo_observations(noise_var))
            .filter(move |&(x, y, v, w)| lim(x) && lim(y) && lim(v) && w <= super::MAX_WEIGHT);
        self.gp.absorb_weighted_iter(obs)?;
        Ok(())
    }

    /// Posterior mean at `(x, y)` metres (meaningful where [`covers`](Self::covers)).
    pub fn mean_at(&self, x_m: f64, y_m: f64) -> f64 {
        self.gp.mean_at(x_m, y_m)
    }

    /// Posterior latent variance at `(x, y)` metres (meaningful where
    /// [`covers`](Self::covers)).
    pub fn variance_at(&self, x_m: f64, y_m: f64) -> f64 {
        self.gp.variance_at(x_m, y_m)
    }
}

/// The checks of [`SparseGp::absorb_iter`], so that an image is refused before either
/// the GP or the summary sees it.
fn check_points<I: Iterator<Item = (f64, f64, f64)>>(mut points: I) -> Result<(), GpError> {
    let mut range = Ok(());
    for (x, y, v) in points.by_ref() {
        if !x.is_finite() || !y.is_finite() || v.is_infinite() {
            return Err(GpError::NotFinite);
        }
        if x.abs() > MAX_ABS_INPUT || y.abs() > MAX_ABS_INPUT || v.abs() > MAX_ABS_INPUT {
            range = Err(GpError::OutOfRange);
        }
    }
    range
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capacity::Paper;
    extern crate std;
    use std::boxed::Box;

    fn image(cx: f64, cy: f64, v: f64) -> impl Iterator<Item = (f64, f64, f64)> + Clone {
        (0..25).map(move |k| {
            let (i, j) = ((k % 5) as f64, (k / 5) as f64);
            (
                cx + 0.64 * (i - 2.0),
                cy + 0.64 * (j - 2.0),
                v + 0.001 * k as f64,
            )
        })
    }

    /// On a lake no larger than the window the windowed belief is the sparse GP's over
    /// the lake, bit for bit, and never moves.
    #[test]
    fn small_lake_is_the_sparse_gp() {
        let mut w: Box<WindowedGp<Paper>> = Box::new(WindowedGp::EMPTY);
        let mut g: Box<SparseGp<Paper>> = Box::new(SparseGp::EMPTY);
        w.reset(
            GpSettings::default(),
            WindowSettings::default(),
            (80.0, 60.0),
        )
        .unwrap();
        g.reset(GpSettings::default(), 80.0, 60.0).unwrap();
        for k in 0..12 {
            let (x, y) = (5.0 + 6.0 * f64::from(k), 30.0 + f64::from(k % 3));
            w.absorb_image(image(x, y, 0.3)).unwrap();
            g.absorb_iter(image(x, y, 0.3)).unwrap();
            assert!(!w.follow(x, y).unwrap());
        }
        assert!(w.covers_lake());
        assert_eq!(w.gp().mean_weights(), g.mean_weights());
        assert_eq!(w.variance_at(40.0, 30.0), g.variance_at(40.0, 30.0));
        assert_eq!(w.moves(), 0);
    }

    /// On a larger lake the window follows the drone and keeps it `margin` from every
    /// inner edge; a bad image changes nothing.
    #[test]
    fn window_follows_the_drone() {
        let mut w: Box<WindowedGp<Paper, [SummaryPoint; 64]>> = Box::new(WindowedGp::EMPTY);
        let ws = WindowSettings::default();
        w.reset(GpSettings::default(), ws, (640.0, 480.0)).unwrap();
        assert!(!w.covers_lake());
        let mut x = 10.0;
        while x < 630.0 {
            w.follow(x, 240.0).unwrap();
            let (x0, _, width, _) = w.window_m();
            assert!(x - x0 >= ws.margin_m || x0 == 0.0, "{x} in {x0}");
            assert!(x0 + width - x >= ws.margin_m || x0 + width >= 640.0);
            w.absorb_image(image(x, 240.0, 0.5)).unwrap();
            x += 3.2;
        }
        assert!(w.moves() > 10);
        assert!(w.summary().count() > 0);
        // The last window knows the drone's recent data, not the prior.
        assert!((w.mean_at(x - 3.2, 240.0) - 0.5).abs() < 0.05);
        let before = w.gp().mean_weights().to_vec();
        let bad = [(1.0, 2.0, 0.5), (f64::NAN, 2.0, 0.5)];
        assert_eq!(w.absorb_image(bad.iter().copied()), Err(GpError::NotFinite));
        assert_eq!(w.gp().mean_weights(), &before[..]);
        w.place((0.0, 200.0)).unwrap();
        // Back at the start: rebuilt from the summary (194 images in 64 points, the
        // old ones merged in tiles of 51 m), the old data are still known (0.40 where
        // they were 0.5; the prior is 0), coarsely.
        let back = w.mean_at(10.0, 240.0);
        assert!((back - 0.5).abs() < 0.15, "{back}");
    }

    /// Input at the limits: a pseudo-observation weight past [`super::MAX_WEIGHT`] is
    /// refused and changes nothing; an image spread over 1e6 m (its rule's points past
    /// the input limit) still lets the window move, whole; statistics no summary would
    /// take give nothing, and never panic.
    #[test]
    fn limits_are_errors_or_skipped_never_panics() {
        use crate::gp::SummaryPoint;
        let mut g: Box<SparseGp<Paper>> = Box::new(SparseGp::EMPTY);
        g.reset(GpSettings::default(), 80.0, 60.0).unwrap();
        let heavy = [(40.0, 30.0, 0.5, 1e20)];
        assert_eq!(
            g.absorb_weighted_iter(heavy.iter().copied()),
            Err(GpError::OutOfRange)
        );
        assert_eq!(g.absorbed(), 0);
        let mut w: Box<WindowedGp<Paper>> = Box::new(WindowedGp::EMPTY);
        w.reset(GpSettings::default(), WindowSettings::default(), (1e6, 1e6))
            .unwrap();
        let spread: std::vec::Vec<(f64, f64, f64)> = (0..10)
            .map(|k| (if k < 3 { 0.0 } else { 1e6 }, 10.0, 0.5))
            .collect();
        w.absorb_image(spread.iter().copied()).unwrap();
        w.place((0.0, 0.0)).unwrap();
        assert_eq!(w.window_m().0, 0.0);
        let mut bad = SummaryPoint::of_points(spread.iter().copied()).unwrap();
        bad.v[0] = f32::NAN;
        bad.parts = 2;
        assert!(bad.pseudo_observations(0.0025).iter().all(|o| o.3 == 0.0));
        // A merged point of equal values under zero noise keeps its count (not 0 / 0).
        let mut flat = SummaryPoint::of_points(spread.iter().copied()).unwrap();
        flat.parts = 2;
        assert_eq!(flat.effective_count(0.0), 10.0);
    }

    #[test]
    fn bad_settings_are_refused() {
        let mut w: Box<WindowedGp<Paper>> = Box::new(WindowedGp::EMPTY);
        let ws = WindowSettings {
            margin_m: 30.0,
            ..WindowSettings::default()
        };
        assert_eq!(
            w.reset(GpSettings::default(), ws, (640.0, 480.0)),
            Err(GpError::BadSettings)
        );
        let wide = WindowSettings {
            width_m: 400.0,
            ..WindowSettings::default()
        };
        assert_eq!(
            w.reset(GpSettings::default(), wide, (640.0, 480.0)),
            Err(GpError::SpacingTooCoarse)
        );
        assert_eq!(
            w.reset(GpSettings::default(), WindowSettings::default(), (0.0, 1.0)),
            Err(GpError::BadSettings)
        );
        assert_eq!(w.follow(f64::NAN, 0.0), Err(GpError::NotFinite));
    }
}
