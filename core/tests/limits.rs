//! Keeps the two tables in `core/README.md` true: the fixed limits (every row a constant
//! of `config` or `wire` and its value) and the capacity profiles (every row a capacity
//! or a `size_of` per profile). A row without a check, or a check without a row, fails.

use qipp_core::capacity::{Capacity, Host, Paper, PaperLake};
use qipp_core::config::*;
use qipp_core::drone::{Drone, PlanTree};
use qipp_core::gp::{SparseGp, SummaryPoint, WindowedGp};
use qipp_core::ipp::IppProblem;
use qipp_core::objective::Objective;
use std::mem::size_of;

/// The rows of the table after `marker`: first cell (backticks trimmed), then the other
/// cells with thousands separators and backticks removed.
fn table(marker: &str) -> Vec<(String, Vec<String>)> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let start = text.find(marker).expect("table marker");
    text[start..]
        .lines()
        .skip(3)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let rest = cells[2..cells.len() - 1]
                .iter()
                .map(|c| c.replace([',', '`'], ""))
                .collect();
            (cells[1].trim_matches('`').to_string(), rest)
        })
        .collect()
}

fn check(marker: &str, want: &[(&str, Vec<usize>)]) {
    let rows = table(marker);
    for (name, values) in want {
        let row = rows
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("README has no row for {name}"));
        for (k, v) in values.iter().enumerate() {
            assert_eq!(
                row.1[k],
                v.to_string(),
                "README says {name} = {}, code says {v}",
                row.1[k]
            );
        }
    }
    assert_eq!(
        rows.len(),
        want.len(),
        "README rows without a check: {rows:?}"
    );
}

#[test]
fn readme_limits_match_the_code() {
    check(
        "<!-- limits -->",
        &[
            ("MAX_GRID_SIDE", vec![MAX_GRID_SIDE]),
            ("MAX_CAMERA_SIDE", vec![MAX_CAMERA_SIDE]),
            ("MAX_IMAGE_PIXELS", vec![MAX_IMAGE_PIXELS]),
            ("MAX_RASTER_SIDE", vec![MAX_RASTER_SIDE]),
            ("MAX_LAKE_SIDE", vec![MAX_LAKE_SIDE]),
            ("MAX_AXIS", vec![qipp_core::gp::MAX_AXIS]),
            ("MAX_QUANTILES", vec![MAX_QUANTILES]),
            ("MAX_DRONES", vec![MAX_DRONES]),
            ("MAX_DEPTH", vec![MAX_DEPTH]),
            ("MAX_FRAME_LEN", vec![qipp_core::wire::MAX_FRAME_LEN]),
            (
                "PAPER_SIGNED_FRAME_LEN",
                vec![qipp_core::wire::PAPER_SIGNED_FRAME_LEN],
            ),
        ],
    );
}

/// One row of the profile table: the value for each profile, in the table's order.
macro_rules! per_profile {
    ($name:expr, $f:ident) => {
        ($name, vec![$f::<Paper>(), $f::<PaperLake>(), $f::<Host>()])
    };
}

#[test]
fn readme_profiles_match_the_code() {
    fn fx<C: Capacity>() -> usize {
        C::FEATURES_X
    }
    fn fy<C: Capacity>() -> usize {
        C::FEATURES_Y
    }
    fn q<C: Capacity>() -> usize {
        C::QUANTILES
    }
    fn points<C: Capacity>() -> usize {
        C::OBJECTIVE_POINTS
    }
    fn side<C: Capacity>() -> usize {
        C::OBJECTIVE_SIDE
    }
    fn mj<C: Capacity>() -> usize {
        C::MJ_WINDOW
    }
    fn grid<C: Capacity>() -> usize {
        C::GRID_SIDE
    }
    fn cells<C: Capacity>() -> usize {
        C::PLAN_CELLS
    }
    fn depth<C: Capacity>() -> usize {
        C::DEPTH
    }
    fn na<C: Capacity>() -> usize {
        C::ACTION_NODES
    }
    fn no<C: Capacity>() -> usize {
        C::OBS_NODES
    }
    fn np<C: Capacity>() -> usize {
        C::PARTICLES
    }
    fn pending<C: Capacity>() -> usize {
        C::PENDING
    }
    fn summary<C: Capacity>() -> usize {
        C::SUMMARY_POINTS
    }
    fn lake<C: Capacity>() -> usize {
        C::LAKE_SIDE
    }
    fn real_bits<C: Capacity>() -> usize {
        8 * size_of::<C::Real>()
    }
    fn gp<C: Capacity>() -> usize {
        size_of::<SparseGp<C>>()
    }
    fn windowed<C: Capacity>() -> usize {
        size_of::<WindowedGp<C>>()
    }
    fn objective<C: Capacity>() -> usize {
        size_of::<Objective<C>>()
    }
    fn problem<C: Capacity>() -> usize {
        size_of::<IppProblem<C>>()
    }
    fn tree<C: Capacity>() -> usize {
        size_of::<PlanTree<C>>()
    }
    fn drone<C: Capacity>() -> usize {
        size_of::<Drone<C>>()
    }
    check(
        "<!-- profiles -->",
        &[
            per_profile!("FEATURES_X", fx),
            per_profile!("FEATURES_Y", fy),
            per_profile!("QUANTILES", q),
            per_profile!("OBJECTIVE_POINTS", points),
            per_profile!("OBJECTIVE_SIDE", side),
            per_profile!("MJ_WINDOW", mj),
            per_profile!("GRID_SIDE", grid),
            per_profile!("PLAN_CELLS", cells),
            per_profile!("DEPTH", depth),
            per_profile!("ACTION_NODES", na),
            per_profile!("OBS_NODES", no),
            per_profile!("PARTICLES", np),
            per_profile!("PENDING", pending),
            per_profile!("SUMMARY_POINTS", summary),
            per_profile!("LAKE_SIDE", lake),
            per_profile!("Real", real_bits),
            per_profile!("size_of::<SparseGp<C>>()", gp),
            per_profile!("size_of::<WindowedGp<C>>()", windowed),
            per_profile!("size_of::<Objective<C>>()", objective),
            per_profile!("size_of::<IppProblem<C>>()", problem),
            per_profile!("size_of::<PlanTree<C>>()", tree),
            per_profile!("size_of::<Drone<C>>()", drone),
        ],
    );
}

#[test]
fn print_profile_sizes() {
    // `cargo test -p qipp-core --test limits -- --nocapture` prints the rows.
    for (name, sizes) in [
        (
            "SparseGp",
            [
                size_of::<SparseGp<Paper>>(),
                size_of::<SparseGp<PaperLake>>(),
                size_of::<SparseGp<Host>>(),
            ],
        ),
        (
            "WindowedGp",
            [
                size_of::<WindowedGp<Paper>>(),
                size_of::<WindowedGp<PaperLake>>(),
                size_of::<WindowedGp<Host>>(),
            ],
        ),
        (
            "Objective",
            [
                size_of::<Objective<Paper>>(),
                size_of::<Objective<PaperLake>>(),
                size_of::<Objective<Host>>(),
            ],
        ),
        (
            "IppProblem",
            [
                size_of::<IppProblem<Paper>>(),
                size_of::<IppProblem<PaperLake>>(),
                size_of::<IppProblem<Host>>(),
            ],
        ),
        (
            "PlanTree",
            [
                size_of::<PlanTree<Paper>>(),
                size_of::<PlanTree<PaperLake>>(),
                size_of::<PlanTree<Host>>(),
            ],
        ),
        (
            "Drone",
            [
                size_of::<Drone<Paper>>(),
                size_of::<Drone<PaperLake>>(),
                size_of::<Drone<Host>>(),
            ],
        ),
    ] {
        eprintln!(
            "{name}: Paper {} PaperLake {} Host {}",
            sizes[0], sizes[1], sizes[2]
        );
    }
}

/// The windowed belief's memory is the window's sparse GP plus `72 K + 136` bytes for a
/// summary of `K` points (on a 64-bit host), as `core/README.md` and the `gp` module
/// docs say: nothing in it depends on the lake.
#[test]
fn windowed_belief_size_is_the_formula() {
    fn extra<C: Capacity, const K: usize>() -> usize {
        size_of::<WindowedGp<C, [SummaryPoint; K]>>() - size_of::<SparseGp<C>>()
    }
    if size_of::<usize>() != 8 {
        return;
    }
    assert_eq!(extra::<Paper, 0>(), 136);
    assert_eq!(extra::<Paper, 16>(), 72 * 16 + 136);
    assert_eq!(extra::<Paper, 256>(), 72 * 256 + 136);
    assert_eq!(extra::<Host, 1000>(), 72 * 1000 + 136);
}

/// The drone's memory does not depend on the lake it flies (its type fixes it), and a
/// profile made for larger lakes costs exactly its summary and its cell mask:
/// `72 x SUMMARY_POINTS + 4 ceil(LAKE_SIDE^2 / 32)` bytes more, as `core/README.md` says
/// (`PaperLake` against `Paper`: 9,240 B, 4,920 of it the 200 x 200-cell mask).
#[test]
fn a_drone_for_larger_lakes_costs_its_summary_and_its_mask() {
    let words = |side: usize| (side * side).div_ceil(32);
    let extra = 72 * (PaperLake::SUMMARY_POINTS - Paper::SUMMARY_POINTS)
        + 4 * (words(PaperLake::LAKE_SIDE) - words(Paper::LAKE_SIDE));
    assert_eq!(
        size_of::<Drone<PaperLake>>() - size_of::<Drone<Paper>>(),
        extra
    );
    assert_eq!(extra, 9_240);
    // Within 10 % of the paper's drone, the mask aside.
    let mask = 4 * (words(PaperLake::LAKE_SIDE) - words(Paper::LAKE_SIDE));
    assert!(10 * (extra - mask) < size_of::<Drone<Paper>>());
}
