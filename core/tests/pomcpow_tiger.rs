//! POMCPOW on the Tiger POMDP and a corridor MDP, against exact finite-horizon values.

mod pomcpow_problems;

use std::sync::Mutex;

use pomcpow_problems::*;
use qipp_core::pomcpow::{Plan, Pomcpow, PomcpowSettings, Tree};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

type TigerTree = Tree<TigerState, TigerAction, TigerObs, 32768, 32768, 262144>;

/// One tree for the whole file (1.9 MB: in a static, not on a test thread's stack).
static TREE: Mutex<TigerTree> = Mutex::new(Tree::new());

fn tiger_plan(tiger: &mut Tiger, particles: &[TigerState], settings: PomcpowSettings, seed: u64) -> Plan<TigerAction> {
    let mut tree = TREE.lock().unwrap_or_else(|e| e.into_inner());
    let mut planner = Pomcpow::new(settings, &mut tree).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    planner.plan(tiger, particles, &mut rng).unwrap()
}

fn belief(n_left: usize, n_right: usize) -> Vec<TigerState> {
    let mut v = vec![TigerState::Left; n_left];
    v.extend(std::iter::repeat_n(TigerState::Right, n_right));
    v
}

#[test]
fn explore() {
    let t = Tiger::new();
    for h in 1..=7 {
        let (v, q) = tiger_exact(&t, 0.5, h);
        println!("h={h} V={v:.4} Q={q:?}");
    }
    let b2 = 0.85f64.powi(2) / (0.85f64.powi(2) + 0.15f64.powi(2));
    for depth in [4usize, 6] {
    let (v, qx) = tiger_exact(&t, b2, depth);
    let (v0, _) = tiger_exact(&t, 0.5, depth);
    println!("H={depth} V*={v:.3} {qx:?} V0={v0:.3}");
    for c in [0.25, 0.5, 1.0, 1.414] {
    for leaf in [TigerLeaf::RandomRollout, TigerLeaf::Zero] {
        for q in [20000u32, 50000] {
            let mut right = 0; let mut q2 = vec![]; let mut full = false;
            let t0 = std::time::Instant::now();
            for seed in 0..8 {
                let mut tiger = Tiger { leaf, ..Tiger::new() };
                let s = PomcpowSettings { tree_queries: q, max_depth: depth, ucb_c: c, ..PomcpowSettings::DEFAULT };
                let p = tiger_plan(&mut tiger, &belief(97, 3), s, seed);
                if p.action == TigerAction::OpenRight { right += 1; }
                full |= p.tree_full;
                q2.push(format!("{:.1}", p.q));
            }
            println!("H={depth} c={c} {leaf:?} q={q} right={right}/8 full={full} {:?} q2={}", t0.elapsed() / 8, q2.join(" "));
        }
    }
    }
    }
}
