//! `quantile` against numpy, scipy and mpmath: `tests/vectors/quantiles.json`, written
//! by `python3 tests/vectors/make_vectors.py`. Run with `--nocapture` to see the largest
//! errors measured.
//!
//! Maritz-Jarrett values are checked twice: tightly against a careful float64
//! computation of the same formula (stored by the script), and against
//! `scipy.stats.mstats.mjci` to 1e-9 relative or within scipy's own rounding, which
//! reaches ~4e-9 relative at n = 15625 (its weights sum to 1 only within ~1e-12).

use qipp_core::capacity::{Capacity, Host};

const MJ_WINDOW: usize = Host::MJ_WINDOW;
use qipp_core::quantile::{betainc, mj_se_sorted, quantile_sorted, MjWeights, QuantileError};
use serde_json::Value;

const VECTORS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/vectors/quantiles.json"
);

/// A window large enough for every case in the file (n = 15625 needs ~1100).
const BIG: usize = 2048;

struct Case {
    name: String,
    /// Data without the no-data (null) entries, ascending.
    sorted: Vec<f64>,
    p: Vec<f64>,
    /// numpy's values, exactly (from their IEEE-754 bits).
    quantile: Vec<f64>,
    /// scipy's mjci, `None` where scipy gives nan.
    mjci: Vec<Option<f64>>,
    /// scipy's sum of weights minus 1 (its own rounding).
    wsum_err: Vec<f64>,
    /// The same se without scipy's rounding (0 where m <= 1 or m >= n).
    careful: Vec<f64>,
    m: Vec<usize>,
}

fn load() -> Value {
    let text = std::fs::read_to_string(VECTORS).expect("run python3 tests/vectors/make_vectors.py");
    serde_json::from_str(&text).expect("valid JSON")
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn cases() -> Vec<Case> {
    load()["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .map(|c| {
            let mut sorted: Vec<f64> = c["data"]
                .as_array()
                .expect("data")
                .iter()
                .filter_map(Value::as_f64) // null = no-data: skipped
                .collect();
            sorted.sort_by(f64::total_cmp);
            assert_eq!(sorted.len() as u64, c["n"].as_u64().expect("n"));
            Case {
                name: c["name"].as_str().expect("name").to_string(),
                sorted,
                p: f64s(&c["p"]),
                quantile: c["quantile_bits"]
                    .as_array()
                    .expect("quantile_bits")
                    .iter()
                    .map(from_bits)
                    .collect(),
                mjci: c["mjci"]
                    .as_array()
                    .expect("mjci")
                    .iter()
                    .map(Value::as_f64)
                    .collect(),
                wsum_err: f64s(&c["mjci_wsum_err"]),
                careful: f64s(&c["mj_careful"]),
                m: c["m"]
                    .as_array()
                    .expect("m")
                    .iter()
                    .map(|v| v.as_u64().expect("m") as usize)
                    .collect(),
            }
        })
        .collect()
}

fn from_bits(v: &Value) -> f64 {
    f64::from_bits(u64::from_str_radix(v.as_str().expect("hex"), 16).expect("hex bits"))
}

/// Bit-identical to numpy (the data are short decimals that parse exactly).
#[test]
fn quantile_sorted_matches_numpy() {
    let mut count = 0;
    for c in cases() {
        for (&p, &want) in c.p.iter().zip(&c.quantile) {
            let got = quantile_sorted(&c.sorted, p).expect("quantile");
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "{} p={p}: {got} vs numpy {want}",
                c.name
            );
            count += 1;
        }
    }
    println!("quantile_sorted vs numpy.quantile: {count} values, all bit-identical");
}

/// Largest relative errors seen: (vs careful reference, vs scipy n <= 1024, vs scipy
/// n = 15625).
#[derive(Default)]
struct Worst {
    careful: f64,
    scipy_small: f64,
    scipy_large: f64,
    checked: usize,
}

/// One Maritz-Jarrett value against the careful reference and against scipy.
fn check_mj(c: &Case, i: usize, got: f64, what: &str, worst: &mut Worst) {
    let n = c.sorted.len();
    let (p, m) = (c.p[i], c.m[i]);
    let ctx = format!("{} {what} p={p} (n={n}, m={m})", c.name);
    let scale2 = c.sorted.iter().map(|x| x * x).fold(0.0, f64::max);
    let range = c.sorted[n - 1] - c.sorted[0];

    // 1. The careful float64 reference. Our only approximation is the window: both
    // tails left out weigh < 1e-17 each, which moves se^2 by at most ~3 * 2e-17 * range^2.
    let want = c.careful[i];
    let trunc = 6e-17 * range * range;
    let err = (got - want).abs();
    assert!(
        err <= 1e-12 * want || (got * got - want * want).abs() <= trunc,
        "{ctx}: {got} vs careful reference {want}"
    );
    if want * want > 1e6 * trunc {
        worst.careful = worst.careful.max(err / want);
    }

    // 2. scipy. Its weights sum to 1 only within |wsum_err| + n eps, and its unshifted
    // C2 - C1^2 turns that into a variance error of about that times max x^2.
    let scipy_noise = 4.0 * (c.wsum_err[i].abs() + n as f64 * f64::EPSILON) * scale2;
    match c.mjci[i] {
        None if m <= 1 || m >= n => assert_eq!(got, 0.0, "{ctx}: point-mass rule gives 0"),
        // scipy took the sqrt of a variance rounded below zero.
        None => assert!(got * got <= scipy_noise, "{ctx}: {got}, scipy nan"),
        Some(want) => {
            let err = (got - want).abs();
            let ok = err <= 1e-9 * want
                || err <= 1e-12
                || (got * got - want * want).abs() <= scipy_noise;
            assert!(ok, "{ctx}: {got} vs scipy {want}");
            if want * want > 1e2 * scipy_noise {
                worst.checked += 1;
                let w = if n <= 1024 {
                    &mut worst.scipy_small
                } else {
                    &mut worst.scipy_large
                };
                *w = w.max(err / want);
            }
        }
    }
}

#[test]
fn mj_se_matches_scipy() {
    let (mut walk, mut table) = (Worst::default(), Worst::default());
    for c in cases() {
        let n = c.sorted.len();
        for i in 0..c.p.len() {
            let p = c.p[i];
            let se = mj_se_sorted(&c.sorted, p).expect("mj_se_sorted");
            check_mj(&c, i, se, "mj_se_sorted", &mut walk);
            let big = MjWeights::<BIG>::new(n, p).expect("window");
            assert!(big.tail_mass() < 2e-17, "{} p={p}", c.name);
            let se = big.se(&c.sorted).expect("se");
            check_mj(&c, i, se, "MjWeights", &mut table);
            if n <= 1024 {
                let small = MjWeights::<MJ_WINDOW>::new(n, p).expect("MJ_WINDOW fits n <= 1024");
                assert_eq!(small.se(&c.sorted), Ok(se));
            }
        }
    }
    assert!(walk.checked > 60);
    for (name, w) in [("mj_se_sorted", walk), ("MjWeights::se", table)] {
        println!(
            "{name}: max relative error vs careful reference {:e}, vs scipy mjci {:e} \
             (n <= 1024) and {:e} (n = 15625; scipy's own rounding), {} scipy values",
            w.careful, w.scipy_small, w.scipy_large, w.checked
        );
    }
}

/// `betainc` against mpmath at 40 digits (scipy's Boost values, stored beside them, are off
/// by up to ~6e-13 on this grid and underflow below ~1e-270).
#[test]
fn betainc_matches_mpmath() {
    let v = load();
    let grid = v["betainc"].as_array().expect("betainc");
    assert!(grid.len() > 500);
    let mut worst = (0.0f64, 0.0, 0.0, 0.0);
    let (mut scipy_worst, mut tiny_worst) = (0.0f64, 0.0f64);
    for g in grid {
        let (a, b, x) = (
            from_bits(&g["a_bits"]),
            from_bits(&g["b_bits"]),
            from_bits(&g["x_bits"]),
        );
        let want = g["value"].as_f64().expect("value");
        let got = betainc(a, b, x);
        let err = (got - want).abs() / want;
        // 1e-13, plus what exp(ln prefactor) must lose: ~eps |ln I| for tiny values.
        let tol = 1e-13 + 4.0 * f64::EPSILON * want.ln().abs();
        assert!(err < tol, "I({x}; {a}, {b}) = {got} vs mpmath {want}");
        if want > 1e-30 && err > worst.0 {
            worst = (err, a, b, x);
        }
        tiny_worst = tiny_worst.max(err);
        let scipy = g["scipy"].as_f64().expect("scipy");
        if want > 1e-30 {
            scipy_worst = scipy_worst.max((scipy - want).abs() / want);
        }
    }
    println!(
        "betainc vs mpmath ({} values): max relative error {:e} for I > 1e-30 (at a={} b={} \
         x={}), {:e} down to 1e-280; scipy.special.betainc for I > 1e-30: {:e}",
        grid.len(),
        worst.0,
        worst.1,
        worst.2,
        worst.3,
        tiny_worst,
        scipy_worst
    );
}

#[test]
fn window_capacity() {
    // Every paper quantile fits MJ_WINDOW for the planner's 625 points, with a tiny tail.
    for &p in &[0.001, 0.01, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.999] {
        let w = MjWeights::<MJ_WINDOW>::new(625, p).expect("fits");
        assert!(w.tail_mass() < 2e-17 && w.len() <= MJ_WINDOW);
        let total: f64 = w.weights().iter().sum();
        assert!((total + w.tail_mass() - 1.0).abs() < 1e-13);
    }
    match MjWeights::<64>::new(625, 0.5) {
        Err(QuantileError::WindowTooSmall { needed }) => {
            assert!(needed > 64);
            // The needed size is exact: a window of that size works.
            let w = MjWeights::<256>::new(625, 0.5).expect("fits");
            assert_eq!(w.len(), needed);
        }
        other => panic!("expected WindowTooSmall, got {other:?}"),
    }
    match MjWeights::<MJ_WINDOW>::new(15625, 0.5) {
        Err(QuantileError::WindowTooSmall { needed }) => {
            assert!(needed > MJ_WINDOW && needed <= BIG);
            println!("n = 15625, p = 0.5 needs a window of {needed}");
        }
        other => panic!("expected WindowTooSmall, got {other:?}"),
    }
}
