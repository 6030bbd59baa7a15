//! `qipp bench --belief`: what the windowed belief of a lake costs on this machine, per
//! image, per window move and per prediction, beside the sparse GP of the paper's lake.
//!
//! A drone's flight is simulated over a `W x H` metre lake: a boustrophedon of rows
//! six cells (14.4 m) apart from `(20 m, H / 2)`, east to 20 m from the shore, six
//! cells north, west, and so on, one image a cell (the paper's 3.2 m x 2.4 m cells and
//! 5 x 5 pixels of 0.64 m x 0.48 m), valued `0.5 + 0.3 sin(x / 25) cos(y / 30)` plus
//! noise 0.05. For each profile (`Host`, `f64`; `Paper`, `f32`) a `WindowedGp` follows
//! it; the same images are absorbed by a `SparseGp` over the paper's 80 m x 60 m (their
//! coordinates folded into it), the belief a drone has today. Every call is timed in
//! CPU seconds; the table gives medians, measured in one run, side by side.

use crate::cpu_clock::Stamp;
use qipp_core::capacity::{Capacity, Host, Paper};
use qipp_core::gp::{GpSettings, SparseGp, WindowSettings, WindowedGp};
use qipp_core::rng::{standard_normal, stream};
use serde::Serialize;
use std::hint::black_box;

/// One timed operation of one profile.
#[derive(Debug, Clone, Serialize)]
pub struct BeliefRow {
    /// `Host` or `Paper`.
    pub profile: &'static str,
    /// What was timed.
    pub operation: &'static str,
    /// Calls timed.
    pub calls: usize,
    /// Median CPU time of a call, microseconds.
    pub median_us: f64,
}

/// The belief bench's result.
#[derive(Debug, Clone, Serialize)]
pub struct BeliefBench {
    /// The lake, metres.
    pub workspace_m: (f64, f64),
    /// Images flown.
    pub images: usize,
    /// Window moves (the same in both profiles).
    pub moves: u32,
    /// Summary points at the end, and its coarsenings.
    pub summary_points: usize,
    /// Times the summary coarsened.
    pub coarsenings: u32,
    /// `size_of` of each profile's windowed belief, bytes.
    pub bytes: Vec<(&'static str, usize)>,
    /// The timings.
    pub rows: Vec<BeliefRow>,
}

/// The flight's image centres over a `w x h` metre lake.
pub fn boustrophedon(w: f64, h: f64, images: usize) -> Vec<(f64, f64)> {
    let (cell_x, cell_y) = (3.2, 2.4);
    let (mut x, mut y, mut east) = (20.0, h / 2.0, true);
    let mut out = Vec::with_capacity(images);
    let mut north = 0;
    while out.len() < images {
        out.push((x, y));
        if north > 0 {
            y = (y + cell_y).min(h - 1.2);
            north -= 1;
            continue;
        }
        let next = if east { x + cell_x } else { x - cell_x };
        if next > w - 20.0 || next < 20.0 {
            east = !east;
            north = 6;
            y = (y + cell_y).min(h - 1.2);
            if y >= h - 1.2 {
                y = h / 2.0;
            }
        } else {
            x = next;
        }
    }
    out
}

/// Image `t` at `(cx, cy)`: 25 pixels with noise.
fn image(t: usize, (cx, cy): (f64, f64)) -> Vec<(f64, f64, f64)> {
    let mut rng = stream(99, t as u64);
    (0..25)
        .map(|k| {
            let x = cx + 0.64 * ((k % 5) as f64 - 2.0);
            let y = cy + 0.48 * ((k / 5) as f64 - 2.0);
            let v = 0.5 + 0.3 * libm::sin(x / 25.0) * libm::cos(y / 30.0);
            (x, y, v + 0.05 * standard_normal(&mut rng))
        })
        .collect()
}

fn median_us(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let m = match n {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    };
    m * 1e6
}

/// What a flight left in the windowed belief: window moves, summary points,
/// coarsenings.
type FlightStats = (u32, usize, u32);

/// Times one profile; returns its rows and the flight's stats.
fn profile<C: Capacity>(
    lake: (f64, f64),
    flight: &[(f64, f64)],
    reps: usize,
) -> Result<(Vec<BeliefRow>, FlightStats), String> {
    let gs = GpSettings::default();
    let mut w: Box<WindowedGp<C>> = Box::new(WindowedGp::EMPTY);
    w.reset(gs, WindowSettings::default(), lake)
        .map_err(|e| format!("windowed GP: {e:?}"))?;
    let mut sparse: Box<SparseGp<C>> = Box::new(SparseGp::EMPTY);
    sparse
        .reset(gs, 80.0, 60.0)
        .map_err(|e| format!("sparse GP: {e:?}"))?;
    let (mut absorb, mut moves, mut absorb_sparse) = (Vec::new(), Vec::new(), Vec::new());
    for (t, &c) in flight.iter().enumerate() {
        let s = Stamp::now();
        let moved = w.follow(c.0, c.1).map_err(|e| format!("follow: {e:?}"))?;
        let span = s.elapsed().cpu;
        if moved {
            moves.push(span);
        }
        let img = image(t, c);
        let s = Stamp::now();
        w.absorb_image(img.iter().copied())
            .map_err(|e| format!("absorb: {e:?}"))?;
        absorb.push(s.elapsed().cpu);
        // The same image in the paper's lake (coordinates folded into 80 m x 60 m).
        let folded: Vec<_> = img
            .iter()
            .map(|&(x, y, v)| (x.rem_euclid(80.0), y.rem_euclid(60.0), v))
            .collect();
        let s = Stamp::now();
        sparse
            .absorb_points(&folded)
            .map_err(|e| format!("sparse absorb: {e:?}"))?;
        absorb_sparse.push(s.elapsed().cpu);
    }
    // Predictions at the window's points, `reps` batches of 100.
    let (x0, y0, ww, wh) = w.window_m();
    let points: Vec<(f64, f64)> = (0..100)
        .map(|k| {
            let (i, j) = ((k % 10) as f64 + 0.5, (k / 10) as f64 + 0.5);
            (x0 + ww * i / 10.0, y0 + wh * j / 10.0)
        })
        .collect();
    let (mut mean, mut var) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        let s = Stamp::now();
        for &(x, y) in &points {
            black_box(w.mean_at(black_box(x), y));
        }
        mean.push(s.elapsed().cpu / points.len() as f64);
        let s = Stamp::now();
        for &(x, y) in &points {
            black_box(w.variance_at(black_box(x), y));
        }
        var.push(s.elapsed().cpu / points.len() as f64);
    }
    let row = |operation, v: Vec<f64>| BeliefRow {
        profile: C::NAME,
        calls: v.len(),
        operation,
        median_us: median_us(v),
    };
    let stats = (
        w.moves(),
        w.summary().points().len(),
        w.summary().coarsenings(),
    );
    Ok((
        vec![
            row("absorb an image (windowed)", absorb),
            row("absorb an image (sparse GP, paper lake)", absorb_sparse),
            row("window move (rebuild from the summary)", moves),
            row("mean at a point", mean),
            row("variance at a point", var),
        ],
        stats,
    ))
}

/// Runs the belief bench over a `lake` of `images` images, predictions in `reps`
/// batches.
pub fn run(lake: (f64, f64), images: usize, reps: usize) -> Result<BeliefBench, String> {
    if images == 0 || reps == 0 {
        return Err("bench --belief: --images and --reps must be >= 1".into());
    }
    let flight = boustrophedon(lake.0, lake.1, images);
    let (mut rows, stats) = profile::<Host>(lake, &flight, reps)?;
    let (paper, _) = profile::<Paper>(lake, &flight, reps)?;
    rows.extend(paper);
    Ok(BeliefBench {
        workspace_m: lake,
        images,
        moves: stats.0,
        summary_points: stats.1,
        coarsenings: stats.2,
        bytes: vec![
            ("Host", std::mem::size_of::<WindowedGp<Host>>()),
            ("Paper", std::mem::size_of::<WindowedGp<Paper>>()),
        ],
        rows,
    })
}

impl BeliefBench {
    /// The human-readable table.
    pub fn table(&self) -> String {
        let mut t = format!(
            "windowed belief over {} m x {} m: {} images, {} window moves, summary {} points ({} coarsenings)\n",
            self.workspace_m.0,
            self.workspace_m.1,
            self.images,
            self.moves,
            self.summary_points,
            self.coarsenings
        );
        for (p, b) in &self.bytes {
            t.push_str(&format!("size_of::<WindowedGp<{p}>>() = {b} bytes\n"));
        }
        t.push_str(&format!(
            "{:<8} {:<42} {:>7} {:>12}\n",
            "profile", "operation", "calls", "median us"
        ));
        for r in &self.rows {
            t.push_str(&format!(
                "{:<8} {:<42} {:>7} {:>12.2}\n",
                r.profile, r.operation, r.calls, r.median_us
            ));
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_belief_bench_reports_every_operation() {
        let b = run((320.0, 240.0), 40, 2).unwrap();
        assert_eq!(b.rows.len(), 10);
        assert!(b.moves >= 1, "{}", b.table());
        assert!(b.rows.iter().all(|r| r.calls > 0 && r.median_us > 0.0));
        assert!(run((320.0, 240.0), 0, 2).is_err());
    }

    #[test]
    fn the_flight_stays_on_the_lake() {
        for (w, h) in [(80.0, 60.0), (640.0, 480.0)] {
            for (x, y) in boustrophedon(w, h, 500) {
                assert!(
                    (0.0..=w).contains(&x) && (0.0..=h).contains(&y),
                    "({x}, {y})"
                );
            }
        }
    }
}
