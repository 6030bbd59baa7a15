//! The posterior estimate measured on flown missions: the team's GP over every value
//! measured, drawn under each prior ([`Prior`]), scored against the true quantiles
//! (RMSE, and whether each 90 % interval holds the truth), beside the pooled estimate
//! of the same missions. `posterior-check` (a binary of this crate) prints the table;
//! [`team_posterior`] is the team's estimate a mission records.

use crate::dataset::Field;
use crate::mission::{lake_image, rmse_of, MissionResult};
use qipp_core::capacity::Host;
use qipp_core::estimate::posterior::{
    posterior_estimate_mapped, DrawBuffer, PosteriorSettings, Prior, PriorFit, DRAWS,
};
use qipp_core::estimate::Estimate;
use qipp_core::geometry::{Cell, Lake, Mask, Raster};
use qipp_core::gp::{GpSettings, SparseGp};
use qipp_core::objective::{Objective, ObjectiveForm};
use qipp_core::quantile::quantile_sorted;
use qipp_core::quantile::QuantileSet;

/// Every pixel value the team of `result` measured, `(x m, y m, value)`, its images
/// taken again from the field along the drones' paths with the mission's noise streams
/// (no-data pixels dropped; the values are not quantised to the frames' 16 bits).
pub fn measured_points(
    field: &Field,
    lake: &Lake,
    result: &MissionResult,
    noise_sd: f64,
    seed: u64,
    start_image: bool,
) -> Vec<(f64, f64, f64)> {
    let mut points = Vec::new();
    for log in &result.robots {
        for (step, c) in log.path.iter().enumerate() {
            if step == 0 && !start_image {
                continue;
            }
            let cell = Cell::new(c[0], c[1]);
            let values = lake_image(field, lake, cell, noise_sd, seed, log.id, step as u16);
            for ((i, j), v) in lake.footprint(cell).zip(values) {
                if !v.is_nan() {
                    points.push((lake.x_m(i), lake.y_m(j), v));
                }
            }
        }
    }
    points
}

/// The team's posterior estimate of `quantiles` over the objective raster of `raster`
/// and `mask` at `stride` (the planner's `X#`): a GP of `gp` over `extent_m` metres
/// that absorbs every one of `points`, drawn as `settings` says. Returns the estimates
/// and the prior the draws used.
///
/// With `normal_scores` the GP is over the values' normal scores (Blom's
/// `(r - 3/8) / (n + 1/4)`, ties by order) with the prior `N(0, s2 = 1)` as built, each
/// draw mapped back through the measured values' quantile function of the normal CDF
/// (`settings.prior` is then [`Prior::AsBuilt`]: the scores' prior is right by
/// construction).
pub fn team_posterior(
    gp: GpSettings,
    extent_m: (f64, f64),
    points: &[(f64, f64, f64)],
    (raster, mask, stride): (&Raster, &Mask, usize),
    quantiles: &QuantileSet,
    settings: &PosteriorSettings,
    normal_scores: bool,
) -> Result<(Vec<Estimate>, PriorFit), String> {
    let mut sorted: Vec<f64> = points.iter().map(|p| p.2).collect();
    sorted.sort_by(f64::total_cmp);
    let (gp, settings, absorbed) = if normal_scores {
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by(|&a, &b| points[a].2.total_cmp(&points[b].2));
        let n = points.len() as f64;
        let mut scored = points.to_vec();
        for (r, &k) in order.iter().enumerate() {
            scored[k].2 = probit((r as f64 + 1.0 - 0.375) / (n + 0.25));
        }
        let gp = GpSettings {
            prior_mean: 0.0,
            signal_var: 1.0,
            ..gp
        };
        let settings = PosteriorSettings {
            prior: Prior::AsBuilt,
            ..*settings
        };
        (gp, settings, scored)
    } else {
        (gp, *settings, points.to_vec())
    };
    let mut belief: Box<SparseGp<Host>> = Box::new(SparseGp::EMPTY);
    belief
        .reset(gp, extent_m.0, extent_m.1)
        .map_err(|e| format!("the team's GP: {e:?}"))?;
    belief
        .absorb_points(&absorbed)
        .map_err(|e| format!("the team's GP: {e:?}"))?;
    let back = |z: f64| {
        if normal_scores {
            let p = 0.5 * libm::erfc(-z / std::f64::consts::SQRT_2);
            quantile_sorted(&sorted, p.clamp(0.0, 1.0)).unwrap_or(f64::NAN)
        } else {
            z
        }
    };
    let settings = &settings;
    let mut obj: Box<Objective<Host>> = Box::new(Objective::EMPTY);
    obj.reset(
        raster,
        mask,
        stride,
        ObjectiveForm::GpMean,
        &belief,
        quantiles,
    )
    .map_err(|e| format!("the objective raster: {e:?}"))?;
    let mut buf: Box<DrawBuffer<f64, DRAWS, { qipp_core::config::MAX_QUANTILES }>> =
        Box::new(DrawBuffer::EMPTY);
    let mut out = vec![Estimate::NAN; quantiles.len()];
    let fit = posterior_estimate_mapped(&belief, &mut obj, settings, back, &mut buf, &mut out)
        .map_err(|e| format!("the posterior estimate: {e:?}"))?;
    Ok((out, fit))
}

/// One estimate scored: its RMSE over the quantiles and, per quantile, whether the
/// interval holds the truth, and the interval's width.
pub fn score(estimates: &[Estimate], truth: &[f64]) -> (f64, Vec<bool>, Vec<f64>) {
    let values: Vec<f64> = estimates.iter().map(|e| e.value).collect();
    let covered = estimates
        .iter()
        .zip(truth)
        .map(|(e, &t)| e.covers(t))
        .collect();
    let widths = estimates.iter().map(|e| e.upper - e.lower).collect();
    (rmse_of(&values, truth), covered, widths)
}

/// The standard normal quantile function (Acklam's rational approximation, relative
/// error below 1.2e-9), for `p` in (0, 1).
pub fn probit(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    /// Against scipy.stats.norm.ppf.
    #[test]
    fn probit_matches_scipy() {
        for (p, z) in [
            (0.001, -3.090232306167813),
            (0.025, -1.959963984540054),
            (0.3, -0.5244005127080407),
            (0.5, 0.0),
            (0.9, 1.2815515655446004),
            (0.999, 3.090232306167813),
        ] {
            assert!((super::probit(p) - z).abs() < 1e-8, "{p}");
        }
    }
}
