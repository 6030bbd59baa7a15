//! Every estimator's answer for one mission: the values the team measured (with the
//! cell and image of each) scored by `qipp_core::estimate`, so that one flight is scored
//! by all of them (RUN.json `estimates`, runs.csv `rmse_*`, `cover_*`, `width_*`).
//!
//! Also the oracle: the pooled estimate of the noise-free field at the pixels imaged, so
//! a result splits into sampling error (`oracle_rmse`) and what the noise adds.

use crate::mission::rmse_of;
use qipp_core::estimate::{
    bootstrap, prepare, Estimate, EstimateError, Estimator, Interval, Sample, Scratch, Unit,
    BOOTSTRAP_RESAMPLES, DECLUSTER_BLOCK_CELLS,
};

/// The estimator `qipp run`, `qipp fly` and the report take by default (the lowest
/// RMSE never worse than pooled for a planner: docs/results/estimators).
pub const DEFAULT_ESTIMATOR: EstimatorChoice = EstimatorChoice::Pooled;

/// The interval RUN.json's `lower` / `upper` and runs.csv's `cover_*` / `width_*` give,
/// and what its bootstrap resamples.
pub const DEFAULT_INTERVAL: (Interval, Unit) = (Interval::Calibrated, Unit::Block);

/// The other interval rule, recorded for comparison (runs.csv `cover_t_*`): Student-t
/// over whole images, not calibrated.
pub const OTHER_INTERVAL: (Interval, Unit) = (Interval::StudentT, Unit::Image);

/// How `--estimator` spells the estimators (the same in RUN.json and runs.csv).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorChoice {
    /// Quantiles of every measured value pooled (the paper's).
    #[value(help = None)]
    Pooled,
    /// Cell-declustered weighted quantiles of the measured values.
    Declustered,
    /// Quantiles of draws from the team's GP posterior.
    Posterior,
}

impl EstimatorChoice {
    /// The core's estimator.
    pub fn core(self) -> Estimator {
        match self {
            EstimatorChoice::Pooled => Estimator::Pooled,
            EstimatorChoice::Declustered => Estimator::Declustered,
            EstimatorChoice::Posterior => Estimator::Posterior,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        self.core().name()
    }
}

/// One estimator's answer: values and default intervals per quantile, its RMSE, the
/// share of quantiles each interval rule's interval holds, and the default intervals'
/// mean width.
#[derive(Debug, Clone, PartialEq)]
pub struct Scored {
    /// Point estimate and [`DEFAULT_INTERVAL`] interval, per quantile.
    pub estimates: Vec<Estimate>,
    /// RMSE of the values over the quantiles.
    pub rmse: f64,
    /// Share of quantiles whose [`DEFAULT_INTERVAL`] interval holds the truth.
    pub cover: f64,
    /// Mean width of the [`DEFAULT_INTERVAL`] intervals over the quantiles.
    pub width: f64,
    /// Share of quantiles whose [`OTHER_INTERVAL`] interval holds the truth.
    pub cover_other: f64,
}

/// Every estimator's answer for a mission (`None`: not computed).
#[derive(Debug, Clone, PartialEq)]
pub struct Estimates {
    /// By [`Estimator::ALL`]'s order.
    pub by: [Option<Scored>; 3],
    /// RMSE of the pooled quantiles of the noise-free field at the imaged pixels.
    pub oracle_rmse: f64,
}

impl Estimates {
    /// Records `scored` as `estimator`'s answer.
    pub fn set(&mut self, estimator: Estimator, scored: Scored) {
        if let Some(i) = Estimator::ALL.iter().position(|&e| e == estimator) {
            if let Some(slot) = self.by.get_mut(i) {
                *slot = Some(scored);
            }
        }
    }

    /// `estimator`'s answer, if computed.
    pub fn of(&self, estimator: Estimator) -> Option<&Scored> {
        let i = Estimator::ALL.iter().position(|&e| e == estimator)?;
        self.by.get(i)?.as_ref()
    }

    /// RUN.json's `estimates` object: `{name: {values, lower, upper, rmse, cover, width}
    /// or null}`, and `oracle_rmse`, `interval`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        for (e, s) in Estimator::ALL.iter().zip(&self.by) {
            let v = match s {
                None => serde_json::Value::Null,
                Some(s) => serde_json::json!({
                    "values": s.estimates.iter().map(|e| e.value).collect::<Vec<_>>(),
                    "lower": s.estimates.iter().map(|e| e.lower).collect::<Vec<_>>(),
                    "upper": s.estimates.iter().map(|e| e.upper).collect::<Vec<_>>(),
                    "rmse": s.rmse,
                    "cover": s.cover,
                    "width": s.width,
                }),
            };
            m.insert(e.name().to_string(), v);
        }
        m.insert("interval".into(), DEFAULT_INTERVAL.0.name().into());
        m.insert("oracle_rmse".into(), self.oracle_rmse.into());
        serde_json::Value::Object(m)
    }
}

/// Scores every estimator computed from samples on the mission's `samples` (their
/// noise-free values in `oracle`, same order) for the probabilities `q` against
/// `truth`; the bootstrap draws from the mission `seed`. The posterior needs the team's
/// GP, not the samples alone: the mission sets it ([`posterior_scored`]; here `None`).
/// No samples: every estimate is `None` and the oracle NaN.
pub fn score(samples: &[Sample], oracle: &[f64], q: &[f64], truth: &[f64], seed: u64) -> Estimates {
    let oracle_rmse = {
        let mut o = oracle.to_vec();
        o.sort_by(f64::total_cmp);
        let est: Vec<f64> = q
            .iter()
            .map(|&p| qipp_core::quantile::quantile_sorted(&o, p).unwrap_or(f64::NAN))
            .collect();
        rmse_of(&est, truth)
    };
    let mut by = [None, None, None];
    for (slot, e) in by.iter_mut().zip(Estimator::ALL) {
        if e != Estimator::Posterior {
            *slot = scored(samples, e, q, truth, seed).ok();
        }
    }
    Estimates { by, oracle_rmse }
}

/// The team's posterior estimate (values and its own 90 % interval per quantile)
/// scored against `truth`. It has no other interval rule: `cover_other` is NaN.
pub fn posterior_scored(estimates: Vec<Estimate>, truth: &[f64]) -> Scored {
    let (rmse, covered, widths) = crate::posterior_check::score(&estimates, truth);
    let n = estimates.len().max(1) as f64;
    Scored {
        rmse,
        cover: covered.iter().filter(|&&c| c).count() as f64 / n,
        width: widths.iter().sum::<f64>() / n,
        cover_other: f64::NAN,
        estimates,
    }
}

/// One estimator under both interval rules.
fn scored(
    samples: &[Sample],
    estimator: Estimator,
    q: &[f64],
    truth: &[f64],
    seed: u64,
) -> Result<Scored, EstimateError> {
    let mut s = samples.to_vec();
    let layout = prepare(&mut s, DECLUSTER_BLOCK_CELLS)?;
    let mut per_image = vec![0u32; layout.images.max(layout.blocks)];
    let mut per_block = vec![0.0; layout.blocks];
    let mut weights = vec![0.0; layout.samples];
    let mut replicates = vec![0.0; q.len() * BOOTSTRAP_RESAMPLES];
    let mut scratch = Scratch {
        per_image: &mut per_image,
        per_block: &mut per_block,
        weights: &mut weights,
        replicates: &mut replicates,
    };
    let mut run = |(interval, unit)| {
        let mut out = vec![Estimate::NAN; q.len()];
        let layout = qipp_core::estimate::Layout { unit, ..layout };
        bootstrap(
            &s,
            layout,
            (estimator, interval),
            q,
            seed,
            &mut scratch,
            &mut out,
        )
        .map(|()| out)
    };
    let estimates = run(DEFAULT_INTERVAL)?;
    let other = run(OTHER_INTERVAL)?;
    let share = |es: &[Estimate]| {
        es.iter().zip(truth).filter(|(e, &t)| e.covers(t)).count() as f64 / q.len().max(1) as f64
    };
    let values: Vec<f64> = estimates.iter().map(|e| e.value).collect();
    Ok(Scored {
        rmse: rmse_of(&values, truth),
        cover: share(&estimates),
        width: estimates.iter().map(|e| e.upper - e.lower).sum::<f64>() / q.len().max(1) as f64,
        cover_other: share(&other),
        estimates,
    })
}

/// What runs.csv and the study's journal keep of a mission's [`Estimates`], in
/// [`Columns::HEADER`] order (NaN: not computed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Columns(pub [f64; Columns::LEN]);

impl Columns {
    /// Number of columns.
    pub const LEN: usize = 12;

    /// runs.csv's names, after the study's own columns. `cover_*` and `width_*` are the
    /// [`DEFAULT_INTERVAL`]'s (the share of the mission's quantiles it holds, and its
    /// mean width), `cover_t_*` the [`OTHER_INTERVAL`]'s share. The last is always a
    /// number, so a torn line is still told from a whole one.
    pub const HEADER: [&'static str; Columns::LEN] = [
        "rmse_pooled",
        "rmse_declustered",
        "rmse_posterior",
        "oracle_rmse",
        "cover_pooled",
        "cover_declustered",
        "cover_posterior",
        "width_pooled",
        "width_declustered",
        "width_posterior",
        "cover_t_pooled",
        "cover_t_declustered",
    ];

    /// None computed.
    pub const NONE: Self = Self([f64::NAN; Columns::LEN]);

    /// The columns of `e`. An estimator that measured nothing covers nothing (0).
    pub fn of(e: &Estimates) -> Self {
        let get = |est, f: fn(&Scored) -> f64| e.of(est).map_or(f64::NAN, f);
        let (p, d, g) = (
            Estimator::Pooled,
            Estimator::Declustered,
            Estimator::Posterior,
        );
        let or0 = |x: f64| if x.is_nan() { 0.0 } else { x };
        Self([
            get(p, |s| s.rmse),
            get(d, |s| s.rmse),
            get(g, |s| s.rmse),
            e.oracle_rmse,
            or0(get(p, |s| s.cover)),
            or0(get(d, |s| s.cover)),
            get(g, |s| s.cover),
            get(p, |s| s.width),
            get(d, |s| s.width),
            get(g, |s| s.width),
            or0(get(p, |s| s.cover_other)),
            or0(get(d, |s| s.cover_other)),
        ])
    }

    /// As CSV fields (`%.17e`, so they read back bit for bit).
    pub fn csv(&self) -> impl Iterator<Item = String> + '_ {
        self.0.iter().map(|v| format!("{v:.17e}"))
    }

    /// From CSV fields (`None` unless exactly [`Columns::LEN`] numbers).
    pub fn parse<'a>(fields: impl IntoIterator<Item = &'a str>) -> Option<Self> {
        let mut out = [0.0; Columns::LEN];
        let mut n = 0;
        for f in fields {
            *out.get_mut(n)? = f.parse().ok()?;
            n += 1;
        }
        (n == Columns::LEN).then_some(Self(out))
    }

    /// The column called `name`, if any.
    pub fn get(&self, name: &str) -> Option<f64> {
        let i = Self::HEADER.iter().position(|&h| h == name)?;
        self.0.get(i).copied()
    }
}

/// The pooled estimate alone (`values`, its `rmse`), without intervals (NaN): what a
/// flight that keeps bare values, not their images, can report.
pub fn pooled_only(values: &[f64], rmse: f64) -> Estimates {
    let estimates = values
        .iter()
        .map(|&value| Estimate {
            value,
            ..Estimate::NAN
        })
        .collect();
    Estimates {
        by: [
            Some(Scored {
                estimates,
                rmse,
                cover: f64::NAN,
                width: f64::NAN,
                cover_other: f64::NAN,
            }),
            None,
            None,
        ],
        oracle_rmse: f64::NAN,
    }
}
