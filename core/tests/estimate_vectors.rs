//! `estimate` against numpy: `tests/vectors/estimate.json`, written by
//! `python3 tests/vectors/make_estimate_vectors.py` (pooled quantiles of resampled images,
//! cell-declustering weights, weighted linear quantiles), and the bootstrap's
//! determinism and coverage on independent data.

use qipp_core::estimate::{
    bootstrap, counted, decluster, prepare, weighted_quantile_sorted, Estimate, EstimateError,
    Estimator, Interval, Layout, Sample, Scratch, BOOTSTRAP_RESAMPLES, DECLUSTER_BLOCK_CELLS,
};
use qipp_core::quantile::quantile_sorted;
use qipp_core::rng::{standard_normal, stream};
use serde_json::Value;

const VECTORS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/vectors/estimate.json");

fn f(v: &Value) -> f64 {
    f64::from_bits(v.as_u64().expect("bits"))
}

fn fs(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(f).collect()
}

/// Buffers for `layout`, sized exactly.
struct Buffers {
    per_image: Vec<u32>,
    per_block: Vec<f64>,
    weights: Vec<f64>,
    replicates: Vec<f64>,
}

impl Buffers {
    fn new(layout: Layout, quantiles: usize) -> Self {
        Self {
            per_image: vec![0; layout.images],
            per_block: vec![0.0; layout.blocks],
            weights: vec![0.0; layout.samples],
            replicates: vec![0.0; quantiles * BOOTSTRAP_RESAMPLES],
        }
    }
    fn scratch(&mut self) -> Scratch<'_> {
        Scratch {
            per_image: &mut self.per_image,
            per_block: &mut self.per_block,
            weights: &mut self.weights,
            replicates: &mut self.replicates,
        }
    }
}

fn samples_of(case: &Value) -> Vec<Sample> {
    case["samples"]
        .as_array()
        .expect("samples")
        .iter()
        .map(|s| {
            let u = |i: usize| s[i].as_u64().expect("int");
            Sample::new(f(&s[0]), u(1) as u8, u(2) as u8, u(3) as u32)
        })
        .collect()
}

#[test]
fn pooled_and_declustered_match_numpy() {
    let Ok(text) = std::fs::read_to_string(VECTORS) else {
        panic!("missing {VECTORS}");
    };
    let v: Value = serde_json::from_str(&text).expect("json");
    assert_eq!(
        v["block_cells"].as_u64(),
        Some(u64::from(DECLUSTER_BLOCK_CELLS))
    );
    let (mut worst_pooled, mut worst_decl, mut worst_w) = (0f64, 0f64, 0f64);
    for case in v["cases"].as_array().expect("cases") {
        let mut samples = samples_of(case);
        let layout = prepare(&mut samples, DECLUSTER_BLOCK_CELLS).expect("prepare");
        let q = fs(&case["q"]);
        let counts: Vec<u32> = case["counts"]
            .as_array()
            .expect("counts")
            .iter()
            .map(|c| c.as_u64().expect("count") as u32)
            .collect();
        assert_eq!(layout.images, counts.len());
        let mut buf = Buffers::new(layout, q.len());
        let mut out = vec![0.0; q.len()];
        buf.per_image.copy_from_slice(&counts);
        counted(
            &samples,
            layout,
            Estimator::Pooled,
            &q,
            &mut buf.scratch(),
            &mut out,
        )
        .expect("pooled");
        for (a, b) in out.iter().zip(fs(&case["pooled"])) {
            // numpy.quantile's own arithmetic: equal bit for bit.
            assert_eq!(a.to_bits(), b.to_bits(), "pooled {a} vs numpy {b}");
            worst_pooled = worst_pooled.max((a - b).abs());
        }
        let mut w = vec![0.0; samples.len()];
        decluster(&samples, layout, &counts, &mut buf.per_block, &mut w).expect("weights");
        for (a, b) in w.iter().zip(fs(&case["weights"])) {
            assert!((a - b).abs() <= 1e-15, "weight {a} vs {b}");
            worst_w = worst_w.max((a - b).abs());
        }
        counted(
            &samples,
            layout,
            Estimator::Declustered,
            &q,
            &mut buf.scratch(),
            &mut out,
        )
        .expect("declustered");
        for (a, b) in out.iter().zip(fs(&case["declustered"])) {
            assert!((a - b).abs() <= 1e-12, "declustered {a} vs numpy {b}");
            worst_decl = worst_decl.max((a - b).abs());
        }
    }
    for case in v["weighted"].as_array().expect("weighted") {
        let (x, w) = (fs(&case["values"]), fs(&case["weights"]));
        for (p, want) in fs(&case["q"]).into_iter().zip(fs(&case["expected"])) {
            let got = weighted_quantile_sorted(x.iter().copied().zip(w.iter().copied()), p)
                .expect("weighted");
            assert!((got - want).abs() <= 1e-12, "p {p}: {got} vs {want}");
            worst_decl = worst_decl.max((got - want).abs());
        }
    }
    println!("largest errors: pooled {worst_pooled:e}, weights {worst_w:e}, weighted quantiles {worst_decl:e}");
}

/// With every weight equal the weighted quantile is numpy's linear quantile (to rounding),
/// and with each image counted once the pooled estimate is `quantile_sorted` bit for bit.
#[test]
fn equal_weights_are_numpy_linear() {
    let mut rng = stream(3, 1);
    let mut x: Vec<f64> = (0..57).map(|_| standard_normal(&mut rng)).collect();
    x.sort_by(f64::total_cmp);
    for p in [0.0, 0.01, 0.1, 0.5, 0.9, 0.99, 1.0] {
        let w = weighted_quantile_sorted(x.iter().map(|&v| (v, 0.3)), p).expect("wq");
        let t = quantile_sorted(&x, p).expect("q");
        assert!((w - t).abs() < 1e-12, "{p}: {w} vs {t}");
    }
    let mut samples: Vec<Sample> = x
        .iter()
        .enumerate()
        .map(|(k, &v)| Sample::new(v, (k % 7) as u8, 0, (k / 3) as u32))
        .collect();
    let layout = prepare(&mut samples, DECLUSTER_BLOCK_CELLS).expect("prepare");
    let mut buf = Buffers::new(layout, 1);
    let mut out = [Estimate::NAN];
    for p in [0.0, 0.3, 0.5, 0.95, 1.0] {
        bootstrap(
            &samples,
            layout,
            (Estimator::Pooled, Interval::Percentile),
            &[p],
            1,
            &mut buf.scratch(),
            &mut out,
        )
        .expect("bootstrap");
        assert_eq!(
            out[0].value.to_bits(),
            quantile_sorted(&x, p).expect("q").to_bits()
        );
    }
}

/// Images of 9 independent normal pixels: the estimate and interval of each quantile.
fn iid_mission(
    seed: u64,
    images: usize,
    q: &[f64],
    estimator: Estimator,
    interval: Interval,
) -> Vec<Estimate> {
    let mut rng = stream(seed, 1);
    let mut samples = Vec::new();
    for im in 0..images {
        for _ in 0..9 {
            let cell = ((im * 7) % 30) as u8;
            samples.push(Sample::new(
                standard_normal(&mut rng),
                cell,
                cell / 3,
                im as u32,
            ));
        }
    }
    let layout = prepare(&mut samples, DECLUSTER_BLOCK_CELLS).expect("prepare");
    let mut buf = Buffers::new(layout, q.len());
    let mut out = vec![Estimate::NAN; q.len()];
    bootstrap(
        &samples,
        layout,
        (estimator, interval),
        q,
        seed,
        &mut buf.scratch(),
        &mut out,
    )
    .expect("bootstrap");
    out
}

#[test]
fn bootstrap_is_deterministic_and_ordered() {
    let q = [0.1, 0.5, 0.9];
    for est in [Estimator::Pooled, Estimator::Declustered] {
        let a = iid_mission(5, 40, &q, est, Interval::Percentile);
        let b = iid_mission(5, 40, &q, est, Interval::Percentile);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.value.to_bits(), y.value.to_bits());
            assert_eq!(x.lower.to_bits(), y.lower.to_bits());
            assert_eq!(x.upper.to_bits(), y.upper.to_bits());
            assert!(x.lower <= x.upper && x.lower.is_finite());
        }
        let c = iid_mission(6, 40, &q, est, Interval::Percentile);
        assert_ne!(a[1].lower.to_bits(), c[1].lower.to_bits());
    }
}

/// The input order does not change any number.
#[test]
fn input_order_does_not_matter() {
    let mut samples: Vec<Sample> = (0..60)
        .map(|k| {
            Sample::new(
                ((k * 37) % 23) as f64 * 0.1,
                (k % 9) as u8,
                (k % 5) as u8,
                (k / 4) as u32,
            )
        })
        .collect();
    let mut reversed: Vec<Sample> = samples.iter().rev().copied().collect();
    let la = prepare(&mut samples, DECLUSTER_BLOCK_CELLS).expect("a");
    let lb = prepare(&mut reversed, DECLUSTER_BLOCK_CELLS).expect("b");
    assert_eq!(samples, reversed);
    assert_eq!(la, lb);
}

/// Student's t quantiles against scipy.stats.t.ppf(0.95, df).
#[test]
fn student_t_matches_scipy() {
    for (df, want) in [
        (1.0, 6.313_751_514_675_043),
        (9.0, 1.833_112_932_653_634_7),
        (29.0, 1.699_127_026_533_497_3),
        (199.0, 1.652_546_746_165_939),
    ] {
        let got = qipp_core::estimate::student_t_quantile(0.95, df);
        assert!((got - want).abs() < 1e-9, "df {df}: {got} vs {want}");
    }
}

/// On independent data (30 images of 9 pixels) the Student-t interval holds the true
/// quantile of N(0, 1) in 82 % to 96 % of 300 missions (measured: 0.85 to 0.88; the
/// binomial sd of a share of 300 is 1.7 %; the percentile rule gives 0.83 to 0.88).
#[test]
fn bootstrap_covers_on_iid_data() {
    let q = [0.5, 0.9];
    let truth = [0.0, 1.281_551_565_544_600_5]; // scipy.stats.norm.ppf
    let missions = 300;
    for est in [Estimator::Pooled, Estimator::Declustered] {
        let mut held = [0usize; 2];
        for seed in 0..missions {
            let out = iid_mission(1000 + seed as u64, 30, &q, est, Interval::StudentT);
            for j in 0..2 {
                held[j] += usize::from(out[j].covers(truth[j]));
            }
        }
        for h in held {
            let share = h as f64 / missions as f64;
            assert!((0.82..=0.96).contains(&share), "{est:?}: coverage {share}");
        }
    }
}

#[test]
fn errors_are_typed_and_nothing_panics() {
    let mut empty: [Sample; 0] = [];
    assert_eq!(prepare(&mut empty, 4), Err(EstimateError::Empty));
    let mut s = [Sample::new(f64::NAN, 0, 0, 0)];
    assert_eq!(prepare(&mut s, 4), Err(EstimateError::NotFinite));
    let mut s = [Sample::new(1.0, 0, 0, 0), Sample::new(2.0, 1, 0, 1)];
    assert_eq!(prepare(&mut s, 0), Err(EstimateError::BadBlock));
    let layout = prepare(&mut s, 4).expect("prepare");
    let mut buf = Buffers::new(layout, 1);
    let mut out = [Estimate::NAN];
    assert_eq!(
        bootstrap(
            &s,
            layout,
            (Estimator::Posterior, Interval::Percentile),
            &[0.5],
            1,
            &mut buf.scratch(),
            &mut out
        ),
        Err(EstimateError::NotHere)
    );
    assert_eq!(
        bootstrap(
            &s,
            layout,
            (Estimator::Pooled, Interval::Percentile),
            &[1.5],
            1,
            &mut buf.scratch(),
            &mut out
        ),
        Err(EstimateError::BadProbability)
    );
    let mut short = Buffers::new(layout, 1);
    short.replicates.truncate(3);
    assert!(matches!(
        bootstrap(
            &s,
            layout,
            (Estimator::Pooled, Interval::Percentile),
            &[0.5],
            1,
            &mut short.scratch(),
            &mut out
        ),
        Err(EstimateError::BufferTooSmall {
            buffer: "replicates",
            ..
        })
    ));
    let mut none = Buffers::new(layout, 1);
    none.per_image.clear();
    assert!(matches!(
        bootstrap(
            &s,
            layout,
            (Estimator::Declustered, Interval::Percentile),
            &[0.5],
            1,
            &mut none.scratch(),
            &mut out
        ),
        Err(EstimateError::BufferTooSmall {
            buffer: "per_image",
            ..
        })
    ));
    assert_eq!(
        weighted_quantile_sorted([(1.0, 0.0)].into_iter(), 0.5),
        Err(EstimateError::Empty)
    );
    // One image, one value: the interval is that value.
    let mut one = [Sample::new(0.7, 0, 0, 9)];
    let layout = prepare(&mut one, 4).expect("one");
    let mut buf = Buffers::new(layout, 1);
    bootstrap(
        &one,
        layout,
        (Estimator::Declustered, Interval::StudentT),
        &[0.5],
        1,
        &mut buf.scratch(),
        &mut out,
    )
    .expect("one");
    assert_eq!((out[0].value, out[0].lower, out[0].upper), (0.7, 0.7, 0.7));
}

/// The block bootstrap resamples whole 4 x 4-cell blocks: with every image in one block
/// there is nothing to resample (a zero-width interval, before calibration), and the
/// calibrated rule widens the Student-t half-width by the documented factor.
#[test]
fn block_units_and_calibration() {
    use qipp_core::estimate::{inflation, Unit, FEW_UNITS};
    let mut rng = stream(9, 1);
    let mut one_block: Vec<Sample> = (0..40)
        .map(|k| Sample::new(standard_normal(&mut rng), (k % 4) as u8, 0, (k / 4) as u32))
        .collect();
    let layout = prepare(&mut one_block, DECLUSTER_BLOCK_CELLS).expect("prepare");
    assert_eq!((layout.images, layout.blocks), (10, 1));
    let blocks = Layout {
        unit: Unit::Block,
        ..layout
    };
    assert_eq!(blocks.units(), 1);
    let mut buf = Buffers::new(layout, 1);
    let mut out = [Estimate::NAN];
    let method = (Estimator::Pooled, Interval::StudentT);
    bootstrap(
        &one_block,
        blocks,
        method,
        &[0.5],
        3,
        &mut buf.scratch(),
        &mut out,
    )
    .expect("b");
    assert_eq!(out[0].lower, out[0].upper);
    // Twelve blocks: the calibrated interval is the Student-t one widened by the factor.
    let mut many: Vec<Sample> = (0..96)
        .map(|k| {
            let cell = (k / 8) as u8;
            Sample::new(standard_normal(&mut rng), cell * 4, 0, (k / 4) as u32)
        })
        .collect();
    let layout = prepare(&mut many, DECLUSTER_BLOCK_CELLS).expect("prepare");
    let layout = Layout {
        unit: Unit::Block,
        ..layout
    };
    assert_eq!(layout.units(), 12);
    assert!(layout.units() >= FEW_UNITS);
    let mut buf = Buffers::new(layout, 1);
    buf.per_image.resize(layout.units(), 0);
    let (mut t, mut c) = ([Estimate::NAN], [Estimate::NAN]);
    for (interval, o) in [(Interval::StudentT, &mut t), (Interval::Calibrated, &mut c)] {
        bootstrap(
            &many,
            layout,
            (Estimator::Declustered, interval),
            &[0.5],
            3,
            &mut buf.scratch(),
            o,
        )
        .expect("bootstrap");
    }
    let k = inflation(Estimator::Declustered, 12);
    assert!(k > 1.0 && inflation(Estimator::Declustered, 9) > k);
    let (ht, hc) = (t[0].upper - t[0].value, c[0].upper - c[0].value);
    assert!(
        ht > 0.0 && (hc - k * ht).abs() < 1e-12 * hc,
        "{hc} vs {k} x {ht}"
    );
}
