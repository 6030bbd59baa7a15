//! The posterior draws (`qipp_core::estimate::posterior`) against an independent dense
//! numpy reference (`vectors/make_posterior.py`, `vectors/posterior.json`): the fitted
//! prior mean, and the draws' sample mean and covariance of the latent field at six
//! points (near the data and far from it) within Monte Carlo error, for each prior and
//! both scalars; then the estimate's defined behaviour at its capacities, and its
//! determinism.

use qipp_core::capacity::{Capacity, Host, Paper, Zeroed};
use qipp_core::estimate::posterior::{
    posterior_estimate, DrawBuffer, PosteriorDraws, PosteriorError, PosteriorSettings, Prior,
    DRAWS, DRAW_STREAM,
};
use qipp_core::estimate::Estimate;
use qipp_core::geometry::{Mask, Raster};
use qipp_core::gp::{GpSettings, SparseGp};
use qipp_core::objective::{Objective, ObjectiveForm};
use qipp_core::quantile::QuantileSet;
use qipp_core::real::Real;
use serde_json::Value;

fn vectors() -> Value {
    let text = include_str!("vectors/posterior.json");
    serde_json::from_str(text).expect("posterior.json parses")
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// The reference's belief: its settings and points absorbed.
fn belief<C: Capacity>(v: &Value) -> Box<SparseGp<C>> {
    let s = &v["settings"];
    let settings = GpSettings {
        lengthscale_m: s["lengthscale_m"].as_f64().unwrap(),
        signal_var: s["signal_var"].as_f64().unwrap(),
        noise_sd: s["noise_sd"].as_f64().unwrap(),
        prior_mean: s["prior_mean"].as_f64().unwrap(),
        features_x: s["features_x"].as_u64().unwrap() as usize,
        features_y: s["features_y"].as_u64().unwrap() as usize,
    };
    let mut gp: Box<SparseGp<C>> = Box::new(SparseGp::EMPTY);
    gp.reset(
        settings,
        s["width_m"].as_f64().unwrap(),
        s["height_m"].as_f64().unwrap(),
    )
    .unwrap();
    let points: Vec<(f64, f64, f64)> = v["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let p = floats(p);
            (p[0], p[1], p[2])
        })
        .collect();
    gp.absorb_points(&points).unwrap();
    gp
}

/// The field of weights `w` at `(x, y)`: `base + phi^T w / sqrt(s2)`.
fn field_at<C: Capacity>(gp: &SparseGp<C>, base: f64, w: &[C::Real], x: f64, y: f64) -> f64 {
    let mut phi = vec![<C::Real as Zeroed>::ZERO; gp.features()];
    gp.feature_vector(x, y, &mut phi).unwrap();
    let root = gp.settings().signal_var.sqrt();
    base + phi
        .iter()
        .zip(w)
        .map(|(p, w)| p.to_f64() * w.to_f64())
        .sum::<f64>()
        / root
}

fn draws_match_reference<C: Capacity>(gls_tol: f64) {
    let v = vectors();
    let gp = belief::<C>(&v);
    let tests: Vec<(f64, f64)> = v["tests"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let p = floats(p);
            (p[0], p[1])
        })
        .collect();
    const N: usize = 4000;
    for (name, prior) in [
        ("as_built", Prior::AsBuilt),
        ("gls", Prior::Gls),
        ("bounded", Prior::Bounded),
    ] {
        let r = &v["priors"][name];
        let draws = PosteriorDraws::new(&gp, prior);
        let fit = draws.fit();
        let want_mean = r["prior_mean"].as_f64().unwrap();
        assert!(
            (fit.mean - want_mean).abs() <= gls_tol,
            "{name}: prior mean {} against numpy {want_mean}",
            fit.mean
        );
        let want_scale = r["scale"].as_f64().unwrap();
        assert!(
            (fit.scale - want_scale).abs() <= 1e-3 * want_scale.max(1e-3),
            "{name}: scale {} against numpy {want_scale}",
            fit.scale
        );
        let want_sd = r["mean_sd"].as_f64().unwrap();
        assert!(
            (fit.mean_sd - want_sd).abs() <= 2e-3 * want_sd.max(1e-3),
            "{name}: mean sd {} against numpy {want_sd}",
            fit.mean_sd
        );
        let mu = floats(&r["mean"]);
        let cov: Vec<Vec<f64>> = r["cov"].as_array().unwrap().iter().map(floats).collect();
        let mut rng = qipp_core::rng::stream(7, DRAW_STREAM);
        let mut w = vec![<C::Real as Zeroed>::ZERO; gp.features()];
        let base = draws.base().to_f64();
        let mut samples = vec![vec![0.0; tests.len()]; N];
        for s in samples.iter_mut() {
            let dm = draws.draw(&gp, &mut rng, &mut w).to_f64();
            for (o, &(x, y)) in s.iter_mut().zip(&tests) {
                *o = field_at(&gp, base + dm, &w, x, y);
            }
        }
        let t = tests.len();
        let mean: Vec<f64> = (0..t)
            .map(|i| samples.iter().map(|s| s[i]).sum::<f64>() / N as f64)
            .collect();
        // The posterior mean itself, drawn or not: within the scalar's rounding.
        let mean_w = draws.mean_weights();
        let eps = if C::Real::BITS == 32 { 2e-3 } else { 1e-7 };
        for (i, &(x, y)) in tests.iter().enumerate() {
            let m = field_at(&gp, base, mean_w, x, y);
            assert!(
                (m - mu[i]).abs() <= eps,
                "{name}: mean at {:?}: {m} against numpy {}",
                tests[i],
                mu[i]
            );
            let _ = (x, y);
        }
        for i in 0..t {
            // Five standard errors of a sample mean, and the scalar's rounding.
            let se = (cov[i][i] / N as f64).sqrt();
            assert!(
                (mean[i] - mu[i]).abs() <= 5.0 * se + eps,
                "{name}: sample mean at {:?}: {} against {} (se {se})",
                tests[i],
                mean[i],
                mu[i]
            );
            for j in 0..t {
                let c = samples
                    .iter()
                    .map(|s| (s[i] - mean[i]) * (s[j] - mean[j]))
                    .sum::<f64>()
                    / (N - 1) as f64;
                // The sample covariance's standard error for a Gaussian pair.
                let se = ((cov[i][i] * cov[j][j] + cov[i][j] * cov[i][j]) / N as f64).sqrt();
                let round = if C::Real::BITS == 32 {
                    1e-4 * cov[i][i].max(cov[j][j])
                } else {
                    0.0
                };
                assert!(
                    (c - cov[i][j]).abs() <= 5.0 * se + round + 1e-12,
                    "{name}: sample cov ({i}, {j}) {c} against {} (se {se})",
                    cov[i][j]
                );
            }
        }
    }
}

#[test]
fn host_draws_match_numpy() {
    draws_match_reference::<Host>(1e-9);
}

#[test]
fn paper_draws_match_numpy() {
    draws_match_reference::<Paper>(5e-4);
}

/// The objective raster of the reference's lake (80 m x 60 m, 125 x 100 pixels, all
/// water) at stride 5, with `q`.
fn raster<C: Capacity>(gp: &SparseGp<C>, q: &QuantileSet) -> Box<Objective<C>> {
    let raster = Raster::new(80.0, 60.0, 125, 100).unwrap();
    let mask = Mask::all_data(raster.len());
    let mut obj: Box<Objective<C>> = Box::new(Objective::EMPTY);
    obj.reset(&raster, &mask, 5, ObjectiveForm::GpMean, gp, q)
        .unwrap();
    obj
}

#[test]
fn estimate_is_deterministic_and_ordered() {
    let v = vectors();
    let gp = belief::<Paper>(&v);
    let q = QuantileSet::quartiles();
    let mut obj = raster(&gp, &q);
    let settings = PosteriorSettings::with_seed(11);
    let mut buf: Box<DrawBuffer<f32>> = Box::new(DrawBuffer::EMPTY);
    let mut a = [Estimate::NAN; 3];
    let mut b = [Estimate::NAN; 3];
    posterior_estimate(&gp, &mut obj, &settings, &mut buf, &mut a).unwrap();
    posterior_estimate(&gp, &mut obj, &settings, &mut buf, &mut b).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.value.to_bits(), y.value.to_bits());
        assert_eq!(x.lower.to_bits(), y.lower.to_bits());
        assert_eq!(x.upper.to_bits(), y.upper.to_bits());
        assert!(x.lower <= x.value && x.value <= x.upper, "{x:?}");
        assert!(x.upper - x.lower > 0.0, "{x:?}");
    }
    for w in a.windows(2) {
        assert!(w[0].value <= w[1].value, "{a:?}");
    }
    let other = PosteriorSettings::with_seed(12);
    posterior_estimate(&gp, &mut obj, &other, &mut buf, &mut b).unwrap();
    assert_ne!(a, b, "another seed draws otherwise");
    // The planner's own estimate is untouched by the draws (scratch only).
    let mut before = [0.0; 3];
    let mut after = [0.0; 3];
    obj.base_quantiles(&mut before).unwrap();
    posterior_estimate(&gp, &mut obj, &settings, &mut buf, &mut b).unwrap();
    obj.base_quantiles(&mut after).unwrap();
    assert_eq!(before, after);
}

#[test]
fn estimate_at_its_capacities() {
    let v = vectors();
    let gp = belief::<Host>(&v);
    let q = QuantileSet::quartiles();
    let mut obj = raster(&gp, &q);
    let mut small: Box<DrawBuffer<f64, 8, 3>> = Box::new(DrawBuffer::EMPTY);
    let mut out = [Estimate::NAN; 3];
    let at = |draws| PosteriorSettings {
        draws,
        ..PosteriorSettings::with_seed(1)
    };
    // Exactly K draws fill the buffer; one more, or none, is refused naming K.
    posterior_estimate(&gp, &mut obj, &at(8), &mut small, &mut out).unwrap();
    for draws in [0, 9] {
        assert_eq!(
            posterior_estimate(&gp, &mut obj, &at(draws), &mut small, &mut out),
            Err(PosteriorError::Draws {
                asked: draws,
                capacity: 8
            })
        );
    }
    // More quantiles than the buffer or `out` holds.
    let mut two: Box<DrawBuffer<f64, 8, 2>> = Box::new(DrawBuffer::EMPTY);
    assert_eq!(
        posterior_estimate(&gp, &mut obj, &at(8), &mut two, &mut out),
        Err(PosteriorError::Quantiles {
            asked: 3,
            capacity: 2
        })
    );
    assert_eq!(
        posterior_estimate(&gp, &mut obj, &at(8), &mut small, &mut out[..1]),
        Err(PosteriorError::Quantiles {
            asked: 3,
            capacity: 1
        })
    );
    // A belief with no data: the prior as built (nothing to fit), still an estimate.
    let mut empty: Box<SparseGp<Host>> = Box::new(SparseGp::EMPTY);
    empty.reset(*gp.settings(), 80.0, 60.0).unwrap();
    let mut buf: Box<DrawBuffer<f64>> = Box::new(DrawBuffer::EMPTY);
    let fit = posterior_estimate(
        &empty,
        &mut obj,
        &PosteriorSettings::with_seed(1),
        &mut buf,
        &mut out,
    )
    .unwrap();
    assert_eq!((fit.mean, fit.scale), (0.0, 1.0));
    assert!(out.iter().all(|e| e.lower < e.upper), "{out:?}");
    assert_eq!(DRAWS, 200);
}
