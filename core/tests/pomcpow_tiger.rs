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

fn tiger_plan(
    tiger: &mut Tiger,
    particles: &[TigerState],
    settings: PomcpowSettings,
    seed: u64,
) -> Plan<TigerAction> {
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
    for depth in [3usize, 4, 6] {
        let (v, _) = tiger_exact(&t, 0.5, depth);
        for c in [0.1, 0.25, 0.5] {
            for leaf in [
                TigerLeaf::Zero,
                TigerLeaf::Listen,
                TigerLeaf::Heuristic,
                TigerLeaf::RandomRollout,
            ] {
                let mut qs = vec![];
                for seed in 0..8u64 {
                    let mut tiger = Tiger {
                        leaf,
                        ..Tiger::new()
                    };
                    let s = PomcpowSettings {
                        tree_queries: 20000,
                        max_depth: depth,
                        ucb_c: c,
                        ..PomcpowSettings::DEFAULT
                    };
                    let p = tiger_plan(&mut tiger, &belief(50, 50), s, seed);
                    qs.push(format!("{:?}:{:.2}", p.action, p.q));
                }
                println!("H={depth} V*={v:.2} c={c} {leaf:?} {}", qs.join(" "));
            }
        }
    }
}
