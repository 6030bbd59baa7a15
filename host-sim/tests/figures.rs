//! Figures: each kind renders to SVG and PNG, the PNG decodes at the spec's size, the SVG
//! carries the title and the stars, and output is byte-for-byte deterministic.
//! Set `QIPP_FIG_DIR=/some/dir` to also keep the figures there for a look.

use qipp_sim::figures::{box_plot, path_plot, BoxPlotSpec, FigureError, PathPlotSpec, RegionGrid};
use qipp_sim::stats::{lower_error_test, stars};
use std::path::{Path, PathBuf};

/// Deterministic pseudo-random numbers in [0, 1) (xorshift), no extra dependency.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn alpha_spec() -> BoxPlotSpec {
    let mut rng = Lcg(0x9e37_79b9_7f4a_7c15);
    let alphas = ["0", "0.33", "0.66", "1"];
    let mut spec = BoxPlotSpec::new("Error vs. initial location spread (no communication)", "α");
    let mut per_alpha: Vec<Vec<f64>> = Vec::new();
    let base: Vec<f64> = (0..48).map(|_| 0.05 + 0.1 * rng.next()).collect();
    for (k, a) in alphas.iter().enumerate() {
        let v: Vec<f64> = base
            .iter()
            .map(|b| b * (1.0 - 0.15 * k as f64) + 0.02 * rng.next())
            .collect();
        for &x in &v {
            spec.data.push((a.to_string(), None, x));
        }
        per_alpha.push(v);
    }
    spec.data.push(("0".into(), None, 0.45)); // an outlier

    for (i, j) in [(0, 1), (1, 2), (2, 3), (0, 3)] {
        let p = lower_error_test(&per_alpha[i], &per_alpha[j])
            .unwrap()
            .p_value;
        spec.brackets
            .push((alphas[i].into(), alphas[j].into(), None, stars(p).into()));
    }
    // A comparison that is not significant, to show "ns".
    spec.brackets
        .push((alphas[3].into(), alphas[2].into(), None, "ns".into()));
    spec
}

fn hue_spec() -> BoxPlotSpec {
    let mut rng = Lcg(12345);
    let comms = ["none", "stochastic", "full", "partitioned"];
    let mut spec = BoxPlotSpec::new("Error vs. communication type by team size", "communication");
    spec.hue_label = "N".into();
    spec.size = (1000, 600);
    for (c, comm) in comms.iter().enumerate() {
        for (h, n) in ["1", "2", "4", "8"].iter().enumerate() {
            for _ in 0..30 {
                let v = 0.2 - 0.02 * h as f64 - 0.01 * c as f64 + 0.08 * rng.next().powi(3);
                spec.data
                    .push((comm.to_string(), Some(format!("N={n}")), v));
            }
        }
    }
    spec.hues = vec!["N=1".into(), "N=2".into(), "N=4".into(), "N=8".into()];
    spec.brackets = vec![
        (
            "none".into(),
            "stochastic".into(),
            Some("N=8".into()),
            "***".into(),
        ),
        (
            "none".into(),
            "full".into(),
            Some("N=8".into()),
            "**".into(),
        ),
        (
            "none".into(),
            "stochastic".into(),
            Some("N=2".into()),
            "ns".into(),
        ),
        ("full".into(), "partitioned".into(), None, "*".into()),
    ];
    spec
}

fn path_spec(partitioned: bool) -> PathPlotSpec {
    let (nx, ny) = (125, 100);
    let mut field = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (i as f64 / nx as f64, j as f64 / ny as f64);
            // Land in the top-left corner (NaN), a bright blob at the bottom right.
            if x < 0.2 && y > 0.75 {
                field.push(f64::NAN);
            } else {
                let d = (x - 0.7).powi(2) + (y - 0.3).powi(2);
                field.push((-d * 8.0).exp() + 0.2 * (10.0 * x).sin() * (7.0 * y).cos());
            }
        }
    }
    let title = if partitioned {
        "Example paths, 4 drones, partitioned"
    } else {
        "Example paths, 4 drones, B_T = 10"
    };
    let mut spec = PathPlotSpec::new(title, nx, ny, field, (125.0, 100.0));
    // Planning grid 25 x 20 cells of 5 m; cell centres at 2.5 + 5 k.
    let c = |i: usize, j: usize| (2.5 + 5.0 * i as f64, 2.5 + 5.0 * j as f64);
    spec.paths = vec![
        (0..8).map(|k| c(2 + k, 2)).collect(),
        (0..8).map(|k| c(20, 3 + k)).collect(),
        vec![
            c(10, 15),
            c(11, 15),
            c(11, 16),
            c(12, 16),
            c(13, 16),
            c(13, 17),
        ],
        vec![
            c(5, 8),
            c(5, 9),
            c(6, 9),
            c(6, 10),
            c(7, 10),
            c(8, 10),
            c(8, 11),
        ],
    ];
    if partitioned {
        let (cols, rows) = (25, 20);
        let ids = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| u32::from(c >= 12) + 2 * u32::from(r >= 10)))
            .collect();
        spec.regions = Some(RegionGrid { cols, rows, ids });
    }
    spec
}

fn check_outputs(stem: &Path, size: (u32, u32), texts: &[&str]) {
    let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
    for t in texts {
        assert!(svg.contains(t), "{} lacks {t:?}", stem.display());
    }
    assert!(svg.contains("font-family=\"sans-serif\""));
    let png = image::open(stem.with_extension("png")).unwrap();
    assert_eq!((png.width(), png.height()), size);
    // Not blank: text and boxes put dark pixels on the white background.
    let dark = png
        .to_rgb8()
        .pixels()
        .filter(|p| p.0.iter().all(|&c| c < 80))
        .count();
    assert!(dark > 500, "{} looks blank", stem.display());
}

/// Renders into a temp dir, checks, renders again to compare bytes, and keeps a copy in
/// `$QIPP_FIG_DIR` if set.
fn render_and_check(
    name: &str,
    draw: impl Fn(&Path) -> Result<(), FigureError>,
    size: (u32, u32),
    texts: &[&str],
) {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join(name);
    draw(&stem).unwrap();
    check_outputs(&stem, size, texts);
    let again = dir.path().join("again").join(name);
    draw(&again).unwrap();
    for ext in ["svg", "png"] {
        assert_eq!(
            std::fs::read(stem.with_extension(ext)).unwrap(),
            std::fs::read(again.with_extension(ext)).unwrap(),
            "{name}.{ext} is not deterministic"
        );
    }
    if let Some(keep) = std::env::var_os("QIPP_FIG_DIR") {
        let keep = PathBuf::from(keep).join(name);
        draw(&keep).unwrap();
    }
}

#[test]
fn box_plot_without_hue() {
    let spec = alpha_spec();
    let texts: Vec<&str> = spec.brackets.iter().map(|b| b.3.as_str()).collect();
    let mut texts = texts;
    texts.push(&spec.title);
    texts.push("RMSE (normalised intensity)");
    texts.push("0.33");
    render_and_check("box_alpha", |s| box_plot(s, &spec), spec.size, &texts);
}

#[test]
fn box_plot_with_hues() {
    let spec = hue_spec();
    let texts = [spec.title.as_str(), "***", "**", "ns", "N=8", "partitioned"];
    render_and_check("box_comm_by_n", |s| box_plot(s, &spec), spec.size, &texts);
}

#[test]
fn path_plots() {
    let spec = path_spec(false);
    render_and_check(
        "paths_budget",
        |s| path_plot(s, &spec),
        spec.size,
        &[&spec.title, "drone 4", "land"],
    );
    let spec = path_spec(true);
    render_and_check(
        "paths_partition",
        |s| path_plot(s, &spec),
        spec.size,
        &[&spec.title, "partition"],
    );
}

#[test]
fn stem_with_dots_keeps_them() {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("alpha_0.66");
    box_plot(&stem, &alpha_spec()).unwrap();
    assert!(dir.path().join("alpha_0.66.svg").exists());
    assert!(dir.path().join("alpha_0.66.png").exists());
}

#[test]
fn bad_specs_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("bad");
    let mut spec = alpha_spec();
    spec.brackets
        .push(("0".into(), "2".into(), None, "*".into()));
    assert!(matches!(box_plot(&stem, &spec), Err(FigureError::Spec(_))));
    let mut spec = alpha_spec();
    spec.data.push(("0".into(), Some("N=2".into()), 0.1));
    assert!(matches!(box_plot(&stem, &spec), Err(FigureError::Spec(_))));
    let mut spec = path_spec(false);
    spec.field.pop();
    assert!(matches!(path_plot(&stem, &spec), Err(FigureError::Spec(_))));
    assert!(!dir.path().join("bad.svg").exists());
}

#[test]
fn degenerate_groups_render() {
    // One value, constant values, and a category with only NaN (drawn as no box).
    let mut spec = BoxPlotSpec::new("Degenerate groups", "setting");
    spec.categories = vec!["one".into(), "flat".into(), "empty".into()];
    spec.data = vec![
        ("one".into(), None, 0.2),
        ("flat".into(), None, 0.2),
        ("flat".into(), None, 0.2),
        ("empty".into(), None, f64::NAN),
    ];
    spec.brackets = vec![("one".into(), "flat".into(), None, "ns".into())];
    render_and_check(
        "box_degenerate",
        |s| box_plot(s, &spec),
        spec.size,
        &["Degenerate groups", "ns", "empty"],
    );
}
