//! `stats` against scipy/numpy: `tests/vectors/wilcoxon.json` is written by
//! `tests/vectors/make_wilcoxon.py` (scipy 1.17). Inputs and expected values are stored
//! as IEEE-754 bit patterns so nothing is lost in decimal parsing.

mod support;

use qipp_sim::stats::{
    box_stats, median, min_max, quartiles, wilcoxon_signed_rank, Alternative, StatsError,
    WilcoxonMethod,
};
use serde_json::Value;

fn vectors() -> Value {
    support::vectors("wilcoxon.json", "tests/vectors/make_wilcoxon.py")
}

fn f(v: &Value) -> f64 {
    f64::from_bits(u64::from_str_radix(v.as_str().unwrap(), 16).unwrap())
}

fn fs(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}

/// Accept 1e-12 relative or 1e-14 absolute error (scipy computes the upper tail of the
/// exact distribution as `1 - cdf`, which is only accurate in absolute terms).
fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= (1e-12 * want.abs()).max(1e-14)
}

#[test]
fn wilcoxon_matches_scipy() {
    let v = vectors();
    let cases = v["wilcoxon"].as_array().unwrap();
    assert!(cases.len() > 100);
    // Worst (absolute, relative) error per method: exact, permutation, asymptotic.
    let mut worst = [(0f64, 0f64); 3];
    let mut checked = 0;
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let x = fs(&case["x_bits"]);
        let y = fs(&case["y_bits"]);
        if case.get("expect_error").is_some() {
            for alt in [
                Alternative::Greater,
                Alternative::Less,
                Alternative::TwoSided,
            ] {
                assert_eq!(
                    wilcoxon_signed_rank(&x, &y, alt),
                    Err(StatsError::AllZeroDifferences { pairs: x.len() }),
                    "{name}"
                );
            }
            continue;
        }
        let method = match case["method"].as_str().unwrap() {
            "exact" => WilcoxonMethod::Exact,
            "permutation" => WilcoxonMethod::Permutation,
            "asymptotic" => WilcoxonMethod::Asymptotic,
            m => panic!("unknown method {m}"),
        };
        for (key, alt) in [
            ("greater", Alternative::Greater),
            ("less", Alternative::Less),
            ("two-sided", Alternative::TwoSided),
        ] {
            let want = &case["results"][key];
            let r = wilcoxon_signed_rank(&x, &y, alt).unwrap();
            let (stat, p) = (f(&want["statistic_bits"]), f(&want["pvalue_bits"]));
            assert_eq!(r.method, method, "{name}/{key}");
            assert_eq!(r.n as u64, case["n_nonzero"].as_u64().unwrap(), "{name}");
            assert_eq!(r.statistic, stat, "{name}/{key} statistic");
            assert!(
                close(r.p_value, p),
                "{name}/{key}: p {} vs scipy {p} ({:?})",
                r.p_value,
                r.method
            );
            let abs = (r.p_value - p).abs();
            let w = &mut worst[r.method as usize];
            w.0 = w.0.max(abs);
            if p > 0.0 {
                w.1 = w.1.max(abs / p);
            }
            checked += 1;
        }
    }
    eprintln!("{checked} p-values vs scipy, max (abs, rel) error: exact {:?}, permutation {:?}, asymptotic {:?}", worst[0], worst[1], worst[2]);
}

#[test]
fn box_stats_match_numpy_and_matplotlib() {
    let v = vectors();
    for case in v["box"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let x = fs(&case["x_bits"]);
        let s = box_stats(&x).unwrap();
        // Same interpolation formula as numpy, so exact equality.
        assert_eq!(s.q1, f(&case["q1_bits"]), "{name} q1");
        assert_eq!(s.median, f(&case["median_bits"]), "{name} median");
        assert_eq!(s.q3, f(&case["q3_bits"]), "{name} q3");
        assert_eq!(s.whisker_lo, f(&case["whisker_lo_bits"]), "{name}");
        assert_eq!(s.whisker_hi, f(&case["whisker_hi_bits"]), "{name}");
        assert_eq!(s.outliers, fs(&case["outliers_bits"]), "{name} outliers");
        assert_eq!(
            min_max(&x),
            Some((f(&case["min_bits"]), f(&case["max_bits"])))
        );
        assert_eq!(quartiles(&x), Some((s.q1, s.median, s.q3)));
        assert_eq!(median(&x), Some(s.median));
    }
}

/// Holm's adjustment against statsmodels (`tests/vectors/make_holm.py`): the same
/// floating-point products and maxima, so equal to the last bit or within 1e-15.
#[test]
fn holm_adjust_matches_statsmodels() {
    let v = support::vectors("holm.json", "tests/vectors/make_holm.py");
    let cases = v["cases"].as_array().unwrap();
    assert!(cases.len() >= 10);
    for c in cases {
        let p = fs(&c["p"]);
        let want = fs(&c["adjusted"]);
        let got = qipp_sim::stats::holm_adjust(&p);
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g - w).abs() <= 1e-15,
                "{p:?}: got {got:?}, statsmodels {want:?}"
            );
        }
    }
    assert!(qipp_sim::stats::holm_adjust(&[]).is_empty());
}
