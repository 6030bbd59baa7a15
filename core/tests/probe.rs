//! `Drone::plan_with` tells its probe of every phase, properly nested, as often as the
//! plan's own counts say, and plans exactly as `Drone::plan`.

use qipp_core::drone::{Drone, DroneSettings, PlanTree};
use qipp_core::geometry::{Cell, Mask, Workspace};
use qipp_core::ipp::CellSet;
use qipp_core::pomcpow::SearchTree;
use qipp_core::probe::{Phase, Probe};

/// Records the open phases and counts every completed one.
#[derive(Default)]
struct Recorder {
    open: Vec<Phase>,
    calls: [u32; Phase::ALL.len()],
    bad_nesting: Vec<String>,
}

impl Probe for Recorder {
    fn enter(&mut self, phase: Phase) {
        let parent = self.open.last().copied();
        let ok = match phase {
            Phase::Frames | Phase::SetBase | Phase::Search => parent.is_none(),
            Phase::Imagine => parent == Some(Phase::Search),
            Phase::CellSolve | Phase::Objective => parent == Some(Phase::Imagine),
        };
        if !ok {
            self.bad_nesting.push(format!("{phase:?} in {parent:?}"));
        }
        self.open.push(phase);
    }
    fn exit(&mut self, phase: Phase) {
        if self.open.pop() != Some(phase) {
            self.bad_nesting
                .push(format!("exit {phase:?} not innermost"));
        }
        self.calls[phase.index()] += 1;
    }
}

fn drone() -> Box<Drone> {
    let ws = Workspace::paper();
    let mut d = Box::new(<Drone>::EMPTY);
    let settings = DroneSettings {
        budget: 10,
        ..DroneSettings::default()
    };
    d.reset(
        &settings,
        &ws,
        &Mask::all_data(ws.raster.len()),
        &CellSet::ALL,
        Cell::new(12, 12),
        3,
    )
    .unwrap();
    let image: Vec<f64> = ws
        .footprint(d.cell())
        .map(|(i, j)| 0.3 + 0.01 * (i + j) as f64)
        .collect();
    d.observe(&image).unwrap();
    d
}

#[test]
fn phases_nest_and_count_what_the_plan_did() {
    let (mut plain, mut probed) = (drone(), drone());
    let mut tree: Box<PlanTree> = Box::new(SearchTree::EMPTY);
    let want = plain.plan(&mut tree).unwrap();
    let mut rec = Recorder::default();
    let got = probed.plan_with(&mut tree, &mut rec).unwrap();
    assert_eq!((got.next, got.q.to_bits()), (want.next, want.q.to_bits()));
    assert!(rec.bad_nesting.is_empty(), "{:?}", rec.bad_nesting);
    assert!(rec.open.is_empty());
    let calls = |p: Phase| rec.calls[p.index()];
    assert_eq!(calls(Phase::Search), 1);
    assert_eq!(calls(Phase::SetBase), 1, "the image made the base stale");
    assert_eq!(calls(Phase::Frames), 0, "no frames were queued");
    assert_eq!(calls(Phase::Imagine), got.steps);
    assert_eq!(calls(Phase::CellSolve), got.cells);
    // Every imagined image inside the cache is scored.
    assert_eq!(calls(Phase::Objective), got.steps);
}
