//! The team's set-up: start cells by Lloyd's algorithm, budgets, Voronoi partitions.

use crate::cells::Cells;
use qipp_core::geometry::{Cell, Lake};
use qipp_core::rng::uniform_f64;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Lloyd iterations (the paper's 100).
pub const LLOYD_ITERATIONS: usize = 100;
/// Samples per robot (the paper's 100 N).
pub const LLOYD_SAMPLES_PER_ROBOT: usize = 100;

/// Start cells of `n` robots spread by `alpha` in `[0, 1]`: Lloyd's algorithm over
/// `100 n` uniform samples in the rectangle centred on the workspace whose sides are
/// `alpha` times the workspace's (100 iterations), each site then snapped to the cell
/// holding it. `alpha = 0` puts every robot in the centre cell. Sites start at the
/// first `n` samples; a site that attracts no sample stays where it is.
pub fn start_cells(ws: &Lake, n: usize, alpha: f64, rng: &mut Xoshiro256PlusPlus) -> Vec<Cell> {
    let (w, h) = (ws.width_m, ws.height_m);
    let (cx, cy) = (w / 2.0, h / 2.0);
    let (rw, rh) = (alpha * w, alpha * h);
    let samples: Vec<(f64, f64)> = (0..LLOYD_SAMPLES_PER_ROBOT * n.max(1))
        .map(|_| {
            (
                cx + (uniform_f64(rng) - 0.5) * rw,
                cy + (uniform_f64(rng) - 0.5) * rh,
            )
        })
        .collect();
    let mut sites: Vec<(f64, f64)> = samples.iter().take(n).copied().collect();
    for _ in 0..LLOYD_ITERATIONS {
        let mut sum = vec![(0.0, 0.0, 0usize); n];
        for &(x, y) in &samples {
            let k = nearest(&sites, x, y);
            sum[k].0 += x;
            sum[k].1 += y;
            sum[k].2 += 1;
        }
        for (s, &(sx, sy, c)) in sites.iter_mut().zip(&sum) {
            if c > 0 {
                *s = (sx / c as f64, sy / c as f64);
            }
        }
    }
    let centre = ws.cell_at(cx, cy).unwrap_or_default();
    sites
        .iter()
        .map(|&(x, y)| ws.cell_at(x, y).unwrap_or(centre))
        .collect()
}

/// Index of the site nearest `(x, y)`; ties go to the lower index.
fn nearest(sites: &[(f64, f64)], x: f64, y: f64) -> usize {
    let mut best = (f64::INFINITY, 0);
    for (k, &(sx, sy)) in sites.iter().enumerate() {
        let d = (sx - x).powi(2) + (sy - y).powi(2);
        if d < best.0 {
            best = (d, k);
        }
    }
    best.1
}

/// How a total budget is split (`--budget-type`; the study's `budget_type` column and
/// RUN.json spell it the same). The values have no help of their own in `--help` (the
/// flag's lists them), here and in the other settings enums.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum BudgetType {
    /// Each robot gets the whole budget `B_T`.
    #[value(help = None)]
    Complete,
    /// The robots share `B_T`: `B_T / N` each, the remainder one step each to the first
    /// `B_T mod N` robots.
    #[value(help = None)]
    Shared,
}

impl BudgetType {
    /// Name as in flags and CSV.
    pub fn name(self) -> &'static str {
        match self {
            BudgetType::Complete => "complete",
            BudgetType::Shared => "shared",
        }
    }

    /// Every budget type.
    pub const ALL: [BudgetType; 2] = [BudgetType::Complete, BudgetType::Shared];

    /// The budget type of `name` (as [`BudgetType::name`] writes it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|b| b.name() == name)
    }
}

/// Each robot's budget.
pub fn budgets(total: u16, n: usize, kind: BudgetType) -> Vec<u16> {
    match kind {
        BudgetType::Complete => vec![total; n],
        BudgetType::Shared => {
            let n16 = n.max(1) as u16;
            (0..n as u16)
                .map(|k| total / n16 + u16::from(k < total % n16))
                .collect()
        }
    }
}

/// The Voronoi regions of the start cells: each cell goes to the start nearest its
/// centre (Euclidean, metres; ties to the lower robot index). A robot always owns its
/// own start cell (two robots on one start cell: the lower index owns it, and the other
/// robot owns only that cell too, so it stays).
pub fn partitions(ws: &Lake, starts: &[Cell]) -> (Vec<Cells>, Vec<u8>) {
    let sites: Vec<(f64, f64)> = starts.iter().map(|&c| ws.cell_centre_m(c)).collect();
    let mut sets = vec![Cells::none(ws); starts.len()];
    let mut owner = vec![0u8; ws.cells()];
    for (k, own) in owner.iter_mut().enumerate() {
        let Some(cell) = ws.cell_of_index(k) else {
            continue;
        };
        let (x, y) = ws.cell_centre_m(cell);
        let r = nearest(&sites, x, y);
        *own = r as u8;
        sets[r].set(cell, true);
    }
    for (set, &s) in sets.iter_mut().zip(starts) {
        set.set(s, true);
    }
    (sets, owner)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    #[test]
    fn names_are_the_flags_and_the_files() {
        use clap::ValueEnum;
        assert_eq!(BudgetType::value_variants(), BudgetType::ALL);
        for b in BudgetType::value_variants() {
            let flag = b.to_possible_value().unwrap();
            assert_eq!(flag.get_name(), b.name());
            assert_eq!(serde_json::to_value(b).unwrap(), b.name());
            assert_eq!(BudgetType::from_name(b.name()), Some(*b));
        }
    }

    #[test]
    fn shared_budget_remainder() {
        assert_eq!(budgets(15, 4, BudgetType::Shared), vec![4, 4, 4, 3]);
        assert_eq!(
            budgets(15, 8, BudgetType::Shared),
            vec![2, 2, 2, 2, 2, 2, 2, 1]
        );
        assert_eq!(budgets(15, 1, BudgetType::Shared), vec![15]);
        assert_eq!(budgets(10, 2, BudgetType::Complete), vec![10, 10]);
    }

    #[test]
    fn alpha_zero_is_the_centre() {
        let ws = Lake::of_workspace(&qipp_core::geometry::Workspace::paper());
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let s = start_cells(&ws, 4, 0.0, &mut rng);
        assert!(s.iter().all(|&c| c == Cell::new(12, 12)));
    }

    #[test]
    fn alpha_one_spreads_over_the_workspace() {
        let ws = Lake::of_workspace(&qipp_core::geometry::Workspace::paper());
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let s = start_cells(&ws, 4, 1.0, &mut rng);
        // Four sites of a square-ish rectangle sit near its quarter points.
        let mut cols: Vec<u8> = s.iter().map(|c| c.col).collect();
        cols.sort();
        assert!(cols[0] <= 9 && cols[3] >= 15, "{s:?}");
        let (sets, owner) = partitions(&ws, &s);
        for (k, set) in sets.iter().enumerate() {
            assert!(set.contains(s[k]));
        }
        assert_eq!(owner.len(), 625);
    }
}
