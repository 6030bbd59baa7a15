//! Keeps the limits table in `core/README.md` true: every row names a constant or a
//! size and its value, and this test checks each against the code.

use qipp_core::config::*;

fn table() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let start = text.find("<!-- limits -->").expect("limits marker");
    text[start..]
        .lines()
        .skip(3)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            (
                cells[1].trim_matches('`').to_string(),
                cells[2].replace([',', '`'], ""),
            )
        })
        .collect()
}

#[test]
fn readme_limits_match_the_code() {
    let sizes: Vec<(&str, usize)> = vec![
        ("MAX_GRID_SIDE", MAX_GRID_SIDE),
        ("MAX_CAMERA_SIDE", MAX_CAMERA_SIDE),
        ("MAX_IMAGE_PIXELS", MAX_IMAGE_PIXELS),
        ("MAX_RASTER_SIDE", MAX_RASTER_SIDE),
        ("MAX_FEATURES_X", MAX_FEATURES_X),
        ("MAX_FEATURES_Y", MAX_FEATURES_Y),
        ("MAX_FEATURES", MAX_FEATURES),
        ("MAX_QUANTILES", MAX_QUANTILES),
        ("MAX_OBJECTIVE_POINTS", MAX_OBJECTIVE_POINTS),
        ("MJ_WINDOW", MJ_WINDOW),
        ("MAX_DRONES", MAX_DRONES),
        ("MAX_PLAN_CELLS", MAX_PLAN_CELLS),
        ("MAX_DEPTH", MAX_DEPTH),
        ("MAX_PENDING", qipp_core::drone::MAX_PENDING),
        ("MAX_FRAME_LEN", qipp_core::wire::MAX_FRAME_LEN),
        (
            "PAPER_SIGNED_FRAME_LEN",
            qipp_core::wire::PAPER_SIGNED_FRAME_LEN,
        ),
        (
            "size_of::<SparseGp>()",
            core::mem::size_of::<qipp_core::gp::SparseGp>(),
        ),
        (
            "size_of::<Objective>()",
            core::mem::size_of::<qipp_core::objective::Objective>(),
        ),
        (
            "size_of::<IppProblem>()",
            core::mem::size_of::<qipp_core::ipp::IppProblem>(),
        ),
        (
            "size_of::<PlanTree>()",
            core::mem::size_of::<qipp_core::drone::PlanTree>(),
        ),
        (
            "size_of::<Drone>()",
            core::mem::size_of::<qipp_core::drone::Drone>(),
        ),
    ];
    let rows = table();
    for (name, value) in &sizes {
        let row = rows
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("README has no row for {name}"));
        assert_eq!(
            row.1,
            value.to_string(),
            "README says {name} = {}, code says {value}",
            row.1
        );
    }
    assert_eq!(
        rows.len(),
        sizes.len(),
        "README rows without a check: {rows:?}"
    );
}
