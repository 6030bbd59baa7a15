//! Cell declustering and weighted linear quantiles.
//!
//! A planner that returns to where the field is uncertain (POMCPOW does) measures some
//! places many times and others never: pooled pixels over-represent the places it liked.
//! Geostatistics corrects such clustered samples by *cell declustering* (Journel 1983;
//! Deutsch 1989): lay blocks over the area, give every block holding data the same total
//! weight, and share it equally among the values in it. We use blocks of
//! [`DECLUSTER_BLOCK_CELLS`] x [`DECLUSTER_BLOCK_CELLS`] grid cells: a pixel's weight is
//! the inverse of the number of pixels measured in its block (each re-visit counts
//! again). Four cells is about the spacing of a sparse path over the built-in lakes, the
//! block size cell declustering picks (the one that most changes the estimate), and the
//! size at which declustering lowered POMCPOW's error in the measurements
//! without hurting the other planners.

use super::{need, EstimateError, Layout, Sample};
use crate::quantile::lerp;

/// Side of a declustering block, in grid cells.
pub const DECLUSTER_BLOCK_CELLS: u8 = 4;

/// Declustering weights of the [`super::prepare`]d `samples` when image `i` is counted
/// `per_image[i]` times (all 1 for the mission's own data; a bootstrap resample's
/// multiplicities otherwise): sample `k` gets `m(k) / M(block of k)`, with `M` the sum of
/// `m` over the block's samples, so every block holding a counted sample weighs 1.
/// `per_block` is working memory.
pub fn decluster(
    samples: &[Sample],
    layout: Layout,
    per_image: &[u32],
    per_block: &mut [f64],
    weights: &mut [f64],
) -> Result<(), EstimateError> {
    need(per_image, layout.units(), "per_image")?;
    need(per_block, layout.blocks, "per_block")?;
    need(weights, samples.len(), "weights")?;
    per_block.iter_mut().for_each(|b| *b = 0.0);
    for s in samples {
        let m = per_image
            .get(s.unit(layout.unit))
            .ok_or(EstimateError::NotPrepared)?;
        let b = per_block
            .get_mut(s.block_ix as usize)
            .ok_or(EstimateError::NotPrepared)?;
        *b += f64::from(*m);
    }
    for (s, w) in samples.iter().zip(weights.iter_mut()) {
        let m = f64::from(per_image.get(s.unit(layout.unit)).copied().unwrap_or(0));
        let total = per_block.get(s.block_ix as usize).copied().unwrap_or(0.0);
        *w = if m > 0.0 && total > 0.0 {
            m / total
        } else {
            0.0
        };
    }
    Ok(())
}

/// The `p` quantile of values with weights, `pairs` = `(value, weight)` ascending by
/// value; weights that are not positive (or NaN) are left out.
///
/// The rule generalises numpy's `linear` (Hyndman-Fan 7) to weights: the value of
/// weight `w_k` sits at the centre of its share of the cumulative weight,
/// `c_k = w_1 + ... + w_(k-1) + w_k / 2`; the positions are rescaled so the first
/// value is at p = 0 and the last at p = 1, and the quantile interpolates linearly
/// between neighbours (numpy's `_lerp`). With equal weights `c_k` is `(k - 1/2) w` and the
/// rule is numpy's `(n - 1) p` (equal to `numpy.quantile` to rounding).
pub fn weighted_quantile_sorted(
    pairs: impl Iterator<Item = (f64, f64)> + Clone,
    p: f64,
) -> Result<f64, EstimateError> {
    if !(0.0..=1.0).contains(&p) {
        return Err(EstimateError::BadProbability);
    }
    let positive = pairs.filter(|&(_, w)| w > 0.0);
    let (mut total, mut first, mut last) = (0.0, None, 0.0);
    for (x, w) in positive.clone() {
        if !x.is_finite() || !w.is_finite() {
            return Err(EstimateError::NotFinite);
        }
        first.get_or_insert(w);
        total += w;
        last = w;
    }
    let Some(first) = first else {
        return Err(EstimateError::Empty);
    };
    let (c_first, c_last) = (first / 2.0, total - last / 2.0);
    let target = c_first + p * (c_last - c_first);
    let mut cum = 0.0;
    let mut prev: Option<(f64, f64)> = None;
    let mut value = 0.0;
    for (x, w) in positive {
        let c = cum + w / 2.0;
        cum += w;
        value = x;
        if c >= target {
            let Some((c0, x0)) = prev else {
                return Ok(x);
            };
            let g = if c > c0 {
                (target - c0) / (c - c0)
            } else {
                1.0
            };
            return Ok(lerp(x0, x, g));
        }
        prev = Some((c, x));
    }
    // The target rounded past the last centre: the largest value.
    Ok(value)
}
