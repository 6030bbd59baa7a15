//! POMCPOW on the Tiger POMDP and on a corridor MDP, against exact finite-horizon
//! values computed here by value iteration.

mod pomcpow_problems;

use std::sync::Mutex;

use pomcpow_problems::*;
use qipp_core::config::MAX_DEPTH;
use qipp_core::pomcpow::{Plan, Pomcpow, PomcpowSettings, Tree};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Big enough that no Tiger search here fills it (20,000 queries of depth 4 use about
/// 2,000 action nodes, 3,000 observation nodes and 60,000 particles).
type TigerTree = Tree<TigerState, TigerAction, TigerObs, 16384, 16384, 131072>;

/// 5.2 MB: in a static rather than on a test thread's stack. Tests take turns.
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
    let plan = planner.plan(tiger, particles, &mut rng).unwrap();
    assert!(!plan.tree_full, "the Tiger tree is sized not to fill");
    plan
}

/// `n_left` particles with the tiger left, `n_right` with it right.
fn belief(n_left: usize, n_right: usize) -> Vec<TigerState> {
    let mut v = vec![TigerState::Left; n_left];
    v.extend(std::iter::repeat_n(TigerState::Right, n_right));
    v
}

#[test]
fn exact_value_iteration_matches_known_values() {
    let t = Tiger::new();
    // One step: listening (-1) beats a blind door (0.5 * 10 - 0.5 * 100 = -45).
    assert_eq!(tiger_exact(&t, 0, 1).0, -1.0);
    // Two steps: listen twice.
    assert!((tiger_exact(&t, 0, 2).0 - (-1.95)).abs() < 1e-12);
    // Infinite horizon (discount 0.95): the literature's 19.4 (e.g. SARSOP, PBVI).
    let (v, q) = tiger_exact(&t, 0, 1000);
    assert!((v - 19.37).abs() < 0.01, "V = {v}");
    assert_eq!(v, q[0], "listen first");
    // ... and after two consistent listens the door opens.
    let (v2, q2) = tiger_exact(&t, 2, 1000);
    assert_eq!(v2, q2[2]);
}

/// From the uniform belief, listening is the only sensible first action at every
/// horizon (a door costs 45 in expectation). Default settings, random rollouts, the
/// deepest horizon the crate allows.
#[test]
fn uniform_belief_listens_first() {
    let t = Tiger::new();
    let (v, q) = tiger_exact(&t, 0, MAX_DEPTH);
    assert_eq!(v, q[0]);
    let settings = PomcpowSettings {
        tree_queries: 5000,
        max_depth: MAX_DEPTH,
        ..PomcpowSettings::DEFAULT
    };
    for seed in 0..4 {
        let plan = tiger_plan(&mut Tiger::new(), &belief(50, 50), settings, seed);
        assert_eq!(plan.action, TigerAction::Listen, "seed {seed}: {plan:?}");
        assert_eq!(plan.queries_run, 5000);
    }
}

/// After two consistent growls from the left (97 of 100 particles tiger-left, the
/// exact posterior being 0.9698) the right door is worth 0.97 * 10 - 0.03 * 100 = 6.7
/// now against -1 for listening. With one step left this is the exact optimum, and the
/// root value is a plain sample mean of that reward: its standard deviation is
/// 110 sqrt(0.03 * 0.97) = 18.8, so over the ~4,000 visits the right door gets the
/// standard error is 0.3; we allow 4 standard errors (1.2).
#[test]
fn concentrated_belief_opens_right_door() {
    let t = Tiger::new();
    let (v, q) = tiger_exact(&t, 2, 1);
    assert_eq!(v, q[2]);
    let settings = PomcpowSettings {
        tree_queries: 5000,
        max_depth: 1,
        ..PomcpowSettings::DEFAULT
    };
    for seed in 0..4 {
        let plan = tiger_plan(&mut Tiger::new(), &belief(97, 3), settings, seed);
        assert_eq!(plan.action, TigerAction::OpenRight, "seed {seed}: {plan:?}");
        assert!(plan.visits > 3500, "seed {seed}: {plan:?}");
        assert!((plan.q - 6.7).abs() < 1.2, "seed {seed}: {plan:?}");
    }
}

/// The root value against the exact finite-horizon value from the uniform belief.
///
/// POMCPOW's Q is the mean return of every simulation through the root action, and
/// deeper down UCB keeps trying worse actions (UCB1 tries an action with gap `D` about
/// `8 c'^2 ln N / D^2` times in `N`, with `c' = c (r_max - r_min) = 0.5 * 110 = 55`
/// here), so the estimate sits *below* the optimum by the exploration cost, and above it
/// only by sampling noise (standard error about 0.1 at 20,000 visits) or by an
/// overconfident particle belief. The bound: at most 0.5 above `V*`, at most 1.5 below
/// at depth 3 and 2.0 below at depth 4 (the exploration cost grows with the depth).
/// Measured over 8 seeds: 1.6..2.3 against 2.31 (depth 3), 0.8..1.3 against 1.80
/// (depth 4). A smaller `c` explores less but can lock onto a bad root action; the
/// default `c = sqrt(2)` explores so much that the estimate is far lower at these
/// budgets (-0.4..0.3 at depth 3).
#[test]
fn root_value_matches_exact_value() {
    let t = Tiger::new();
    for (depth, below) in [(3usize, 1.5), (4, 2.0)] {
        let (v, q) = tiger_exact(&t, 0, depth);
        assert_eq!(v, q[0]);
        let settings = PomcpowSettings {
            tree_queries: 20_000,
            max_depth: depth,
            ucb_c: 0.5,
            ..PomcpowSettings::DEFAULT
        };
        for seed in 0..4 {
            let mut tiger = Tiger {
                leaf: TigerLeaf::Listen,
                ..Tiger::new()
            };
            let plan = tiger_plan(&mut tiger, &belief(50, 50), settings, seed);
            println!(
                "depth {depth} seed {seed}: Q = {:.3}, exact V = {v:.3}",
                plan.q
            );
            assert_eq!(plan.action, TigerAction::Listen);
            assert!(
                plan.q <= v + 0.5 && plan.q >= v - below,
                "depth {depth} seed {seed}: Q = {} vs V* = {v}",
                plan.q
            );
        }
    }
}

/// A known-answer MDP: a corridor with 10 % slip, goal 6 cells right, every other step
/// -1. Walking right is optimal from every cell; the value is checked against value
/// iteration with the same tolerance reasoning as for Tiger (rewards range 11, so
/// exploration costs less).
#[test]
fn corridor_walks_right() {
    let mut corridor = Corridor { goal: 6, slip: 0.1 };
    let depth = MAX_DEPTH;
    let start = 1;
    let v = corridor_exact(&corridor, start, depth);
    let settings = PomcpowSettings {
        tree_queries: 2000,
        max_depth: depth,
        ..PomcpowSettings::DEFAULT
    };
    let mut tree: Box<Tree<i32, Walk, (), 4096, 4096, 16384>> = Box::new(Tree::new());
    for seed in 0..4 {
        let mut planner = Pomcpow::new(settings, &mut tree).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let plan = planner.plan(&mut corridor, &[start], &mut rng).unwrap();
        println!("corridor seed {seed}: {plan:?}, exact V = {v:.3}");
        assert_eq!(plan.action, Walk::Right, "seed {seed}: {plan:?}");
        assert!(!plan.tree_full);
        assert!(
            plan.q <= v + 0.5 && plan.q >= v - 2.0,
            "seed {seed}: Q = {} vs {v}",
            plan.q
        );
    }
}
