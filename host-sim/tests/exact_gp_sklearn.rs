//! The exact GP against sklearn's `GaussianProcessRegressor` (fixed kernel
//! `C(s2) * RBF(l)`, `alpha = noise^2`, constant prior mean subtracted):
//! `tests/vectors/gp_sklearn.json`, written by `python3 tests/vectors/make_vectors.py`.

mod support;

use qipp_sim::reference::exact_gp::{ExactGp, ExactGpSettings};
use serde_json::Value;

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn points(v: &Value) -> Vec<(f64, f64)> {
    v.as_array()
        .expect("points")
        .iter()
        .map(|p| {
            let p = f64s(p);
            (p[0], p[1])
        })
        .collect()
}

#[test]
fn exact_gp_matches_sklearn() {
    let v = support::vectors("gp_sklearn.json", "python3 tests/vectors/make_vectors.py");
    let cases = v["cases"].as_array().expect("cases");
    assert!(cases.len() >= 5);
    let (mut worst_mean, mut worst_var) = (0.0f64, 0.0f64);
    for c in cases {
        let name = c["name"].as_str().expect("name");
        let s = &c["settings"];
        let mut gp = ExactGp::new(ExactGpSettings {
            lengthscale_m: s["lengthscale_m"].as_f64().expect("l"),
            signal_var: s["signal_var"].as_f64().expect("s2"),
            noise_sd: s["noise_sd"].as_f64().expect("noise"),
            prior_mean: s["prior_mean"].as_f64().expect("m0"),
        })
        .expect("settings");
        let train = points(&c["train_x"]);
        // null = no-data: becomes NaN and must be ignored.
        let values = c["train_y"]
            .as_array()
            .expect("train_y")
            .iter()
            .map(|y| y.as_f64().unwrap_or(f64::NAN));
        let nan = values.clone().filter(|y| y.is_nan()).count();
        let kept = gp.add_many(train.iter().zip(values).map(|(&(x, y), v)| (x, y, v)));
        assert_eq!(kept, train.len() - nan, "{name}");

        let test = points(&c["test_x"]);
        let (mean, var) = (f64s(&c["mean"]), f64s(&c["var"]));
        let got = gp.predict_many(&test).expect("predict");
        assert_eq!(got.len(), test.len());
        for (i, &(m, s2)) in got.iter().enumerate() {
            let (dm, dv) = ((m - mean[i]).abs(), (s2 - var[i]).abs());
            assert!(
                dm <= 1e-9,
                "{name} point {i}: mean {m} vs sklearn {}",
                mean[i]
            );
            assert!(
                dv <= 1e-9,
                "{name} point {i}: variance {s2} vs sklearn {}",
                var[i]
            );
            worst_mean = worst_mean.max(dm);
            worst_var = worst_var.max(dv);
        }
        let (x, y) = test[0];
        let single = gp.predict(x, y).expect("predict");
        assert!((single.0 - got[0].0).abs() < 1e-12 && (single.1 - got[0].1).abs() < 1e-12);
    }
    println!(
        "exact GP vs sklearn: max |mean error| {worst_mean:e}, max |variance error| {worst_var:e}"
    );
}
