//! Properties of the windowed belief (`gp::WindowedGp`) on arbitrary input: it never
//! panics, a refused image changes nothing, the summary keeps every measurement's count
//! at any capacity, the window stays on the lake, and every value it gives is finite.

use proptest::prelude::*;
use qipp_core::capacity::{Host, Paper};
use qipp_core::gp::{GpError, GpSettings, SummaryPoint, WindowSettings, WindowedGp};

/// One call on the belief.
#[derive(Debug, Clone)]
enum Op {
    /// An image of up to 25 points near `(x, y)`, values from `v` (NaN, infinite and
    /// huge ones included).
    Image { x: f64, y: f64, v: Vec<f64> },
    /// The drone at `(x, y)`.
    Follow { x: f64, y: f64 },
    /// The window put at `(x, y)`.
    Place { x: f64, y: f64 },
}

fn coord() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -50.0..700.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-1e7),
        1 => Just(2e6),
    ]
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        12 => -0.5..1.5f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(3e6),
    ]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        6 => (coord(), coord(), prop::collection::vec(value(), 0..25))
            .prop_map(|(x, y, v)| Op::Image { x, y, v }),
        3 => (coord(), coord()).prop_map(|(x, y)| Op::Follow { x, y }),
        1 => (coord(), coord()).prop_map(|(x, y)| Op::Place { x, y }),
    ]
}

/// Runs `ops` on a belief of capacity `K` over a `lake`, checking the properties.
fn check<const K: usize>(lake: (f64, f64), ops: &[Op]) -> Result<(), TestCaseError> {
    let mut w: Box<WindowedGp<Paper, [SummaryPoint; K]>> = Box::new(WindowedGp::EMPTY);
    w.reset(GpSettings::default(), WindowSettings::default(), lake)
        .unwrap();
    let mut counted = 0u64;
    for op in ops {
        match op {
            Op::Image { x, y, v } => {
                let points: Vec<(f64, f64, f64)> = v
                    .iter()
                    .enumerate()
                    .map(|(k, &v)| (x + 0.64 * (k % 5) as f64, y + 0.48 * (k / 5) as f64, v))
                    .collect();
                let before = (w.gp().mean_weights().to_vec(), w.summary().count());
                match w.absorb_image(points.iter().copied()) {
                    Ok(_) => counted += points.iter().filter(|p| !p.2.is_nan()).count() as u64,
                    Err(e) => {
                        prop_assert!(matches!(e, GpError::NotFinite | GpError::OutOfRange));
                        let after = (w.gp().mean_weights().to_vec(), w.summary().count());
                        prop_assert_eq!(before, after, "a refused image changed the belief");
                    }
                }
            }
            Op::Follow { x, y } => {
                let r = w.follow(*x, *y);
                prop_assert_eq!(r.is_err(), !(x.is_finite() && y.is_finite()));
            }
            Op::Place { x, y } => {
                let r = w.place((*x, *y));
                prop_assert_eq!(r.is_err(), !(x.is_finite() && y.is_finite()));
            }
        }
        let (x0, y0, ww, wh) = w.window_m();
        prop_assert!(x0 >= 0.0 && y0 >= 0.0, "window {:?}", w.window_m());
        prop_assert!(x0 + ww <= lake.0 + 1e-9 && y0 + wh <= lake.1 + 1e-9);
        prop_assert_eq!(w.summary().count() + w.summary().dropped(), counted);
        prop_assert!(w.summary().points().len() <= K);
        let (cx, cy) = (x0 + ww / 2.0, y0 + wh / 2.0);
        prop_assert!(w.mean_at(cx, cy).is_finite() && w.variance_at(cx, cy).is_finite());
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn windowed_belief_never_panics_and_keeps_its_counts(
        ops in prop::collection::vec(op(), 1..60),
        big in any::<bool>(),
    ) {
        let lake = if big { (640.0, 480.0) } else { (80.0, 60.0) };
        check::<256>(lake, &ops)?;
        check::<4>(lake, &ops)?;
        check::<1>(lake, &ops)?;
    }
}

/// The settings a belief refuses, each named, and a belief left as it was.
#[test]
fn bad_window_settings_are_refused() {
    let mut w: Box<WindowedGp<Host>> = Box::new(WindowedGp::EMPTY);
    let lake = (640.0, 480.0);
    w.reset(GpSettings::default(), WindowSettings::default(), lake)
        .unwrap();
    w.follow(300.0, 200.0).unwrap();
    let before = w.window_m();
    for bad in [
        WindowSettings {
            width_m: f64::NAN,
            ..WindowSettings::default()
        },
        WindowSettings {
            margin_m: -1.0,
            ..WindowSettings::default()
        },
        WindowSettings {
            halo_m: f64::INFINITY,
            ..WindowSettings::default()
        },
        WindowSettings {
            first_tile_m: 0.0,
            ..WindowSettings::default()
        },
    ] {
        assert_eq!(
            w.reset(GpSettings::default(), bad, lake),
            Err(GpError::BadSettings),
            "{bad:?}"
        );
        assert_eq!(w.window_m(), before);
    }
    for lake in [(f64::NAN, 10.0), (-1.0, 10.0), (10.0, 2e6)] {
        assert_eq!(
            w.reset(GpSettings::default(), WindowSettings::default(), lake),
            Err(GpError::BadSettings)
        );
    }
}
