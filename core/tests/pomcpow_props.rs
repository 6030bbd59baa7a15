//! Properties of the bounded POMCPOW solver: progressive-widening bounds, the tree's
//! bookkeeping, behaviour at capacity, determinism by seed, errors, and memory size.

mod pomcpow_problems;

use pomcpow_problems::*;
use proptest::prelude::*;
use qipp_core::config::MAX_DEPTH;
use qipp_core::pomcpow::{
    BadSetting, DefaultTree, FinalCriterion, Plan, Pomcpow, PomcpowSettings, Problem, SearchError,
    Tree, DEFAULT_ACTION_NODES, DEFAULT_OBS_NODES, DEFAULT_PARTICLES,
};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Checks every invariant of a finished search's tree:
/// - action widening: an observation node with `N` visits has at most
///   `floor(k_a (N - 1)^alpha_a) + 1` children (none if `N = 0`): a child is only added
///   while `#children <= k_a N'^alpha_a` at some earlier visit count `N' <= N - 1`. For
///   `alpha > 0` this implies the looser `ceil(k_a N^alpha_a)`, checked as well;
/// - observation widening likewise on action nodes;
/// - visit counts add up (`N(h) = sum N(ha)`), generation counts add up, and every node
///   and particle in use is reachable exactly once from the root.
fn check_tree<
    S: Copy,
    A: Copy + std::fmt::Debug,
    O: Copy + std::fmt::Debug,
    const NA: usize,
    const NO: usize,
    const NP: usize,
>(
    tree: &Tree<S, A, O, NA, NO, NP>,
    s: &PomcpowSettings,
) {
    let tight = |k: f64, alpha: f64, n: u32| -> f64 {
        if n == 0 {
            0.0
        } else {
            (k * ((n - 1) as f64).powf(alpha)).floor() + 1.0
        }
    };
    let loose = |k: f64, alpha: f64, n: u32| (k * (n as f64).powf(alpha)).ceil();
    let mut action_children = 0;
    let mut obs_children = 0;
    let mut particles = 0;
    for h in 0..tree.obs_nodes_used() {
        let node = tree.obs_node(h).unwrap();
        let kids: Vec<usize> = tree.action_children(h).collect();
        assert_eq!(kids.len() as u32, node.children);
        let n = node.children as f64;
        assert!(
            n <= tight(s.k_action, s.alpha_action, node.visits),
            "obs node {h}: {node:?}"
        );
        if s.alpha_action > 0.0 {
            assert!(
                n <= loose(s.k_action, s.alpha_action, node.visits),
                "obs node {h}"
            );
        }
        let visits: u32 = kids
            .iter()
            .map(|&a| tree.action_node(a).unwrap().visits)
            .sum();
        assert_eq!(visits, node.visits, "obs node {h}: N(h) = sum N(ha)");
        let ps: Vec<_> = tree.particles(h).collect();
        assert_eq!(ps.len() as u32, node.particles);
        let w: f64 = ps.iter().map(|p| p.2).sum();
        assert!((w - node.weight_sum).abs() <= 1e-9 * node.weight_sum.max(1.0));
        assert!(ps.iter().all(|p| p.2 >= 0.0));
        if h == 0 {
            assert_eq!(node.particles, 0, "the root belief is the caller's");
            assert!(node.obs.is_none());
        } else {
            assert!(node.particles >= 1 && node.generated >= 1);
            assert!(node.obs.is_some());
        }
        action_children += kids.len();
        particles += ps.len();
    }
    for a in 0..tree.action_nodes_used() {
        let node = tree.action_node(a).unwrap();
        let kids: Vec<usize> = tree.obs_children(a).collect();
        assert_eq!(kids.len() as u32, node.children);
        let n = node.children as f64;
        assert!(
            n <= tight(s.k_observation, s.alpha_observation, node.visits),
            "action node {a}: {node:?}"
        );
        if s.alpha_observation > 0.0 {
            assert!(
                n <= loose(s.k_observation, s.alpha_observation, node.visits),
                "action node {a}"
            );
        }
        let m: u32 = kids
            .iter()
            .map(|&o| tree.obs_node(o).unwrap().generated)
            .sum();
        assert_eq!(m, node.generated, "action node {a}: generation counts");
        assert!(node.q.is_finite());
        obs_children += kids.len();
    }
    assert_eq!(action_children, tree.action_nodes_used());
    assert_eq!(obs_children + 1, tree.obs_nodes_used());
    assert_eq!(particles, tree.particles_used());
}

fn run<P: Problem, const NA: usize, const NO: usize, const NP: usize>(
    problem: &mut P,
    tree: &mut Tree<P::State, P::Action, P::Obs, NA, NO, NP>,
    settings: PomcpowSettings,
    root: &[P::State],
    seed: u64,
) -> Result<Plan<P::Action>, SearchError> {
    let mut planner = Pomcpow::new(settings, tree)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    planner.plan(problem, root, &mut rng)
}

/// Runs `f` on a thread with a 64 MiB stack: `Box::new(Tree::new())` builds the tree
/// on the stack first in debug builds, and the larger test trees are several MB.
fn big_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(f)
        .unwrap()
        .join()
        .unwrap();
}

fn wide() -> Wide {
    Wide {
        n_actions: 20,
        horizon: 100,
    }
}

#[test]
fn widening_bounds_hold_on_a_wide_problem() {
    big_stack(|| {
        let settings = PomcpowSettings {
            tree_queries: 3000,
            max_depth: MAX_DEPTH,
            ..PomcpowSettings::DEFAULT
        };
        let mut tree: Box<Tree<u32, u8, u64, 8192, 4096, 16384>> = Box::new(Tree::new());
        let plan = run(&mut wide(), &mut tree, settings, &[0], 7).unwrap();
        assert!(!plan.tree_full, "{plan:?}");
        check_tree(&tree, &settings);
        // The bound binds: the root has seen N = 3000 visits, so at most
        // floor(10 * 2999^0.1) + 1 = 23 children of the 20 actions, but the deeper nodes
        // fewer than all 20.
        let root = tree.obs_node(0).unwrap();
        assert_eq!(root.visits, 3000);
        assert_eq!(root.children, 20);
        assert!((1..tree.obs_nodes_used()).any(|h| tree
            .obs_node(h)
            .unwrap()
            .children
            .clamp(1, 19)
            == tree.obs_node(h).unwrap().children));
        // Observations never repeat, so each action node has about k_o N^alpha_o children.
        let a0 = tree.action_children(0).last().unwrap();
        let n = tree.action_node(a0).unwrap();
        assert!(
            n.children as f64 >= (5.0 * ((n.visits - 1) as f64).powf(1.0 / 15.0)).floor(),
            "{n:?}"
        );
    });
}

#[test]
fn widening_bounds_hold_on_tiger() {
    big_stack(|| {
        let settings = PomcpowSettings {
            tree_queries: 2000,
            max_depth: MAX_DEPTH,
            ..PomcpowSettings::DEFAULT
        };
        let mut tree: Box<Tree<TigerState, TigerAction, TigerObs, 8192, 8192, 16384>> =
            Box::new(Tree::new());
        let root = [TigerState::Left, TigerState::Right];
        run(&mut Tiger::new(), &mut tree, settings, &root, 3).unwrap();
        check_tree(&tree, &settings);
        // Two possible growls and `check_repeat_obs`: at most two children per action.
        for a in 0..tree.action_nodes_used() {
            assert!(tree.action_node(a).unwrap().children <= 2);
        }
        // The belief after listening and hearing a growl on the left is 85 % tiger-left
        // (particles weighted by the observation density).
        let listen = tree
            .action_children(0)
            .find(|&a| tree.action_node(a).unwrap().action == TigerAction::Listen)
            .unwrap();
        let hear_left = tree
            .obs_children(listen)
            .find(|&o| tree.obs_node(o).unwrap().obs == Some(TigerObs::HearLeft))
            .unwrap();
        let node = tree.obs_node(hear_left).unwrap();
        let left: f64 = tree
            .particles(hear_left)
            .filter(|p| p.0 == TigerState::Left)
            .map(|p| p.2)
            .sum();
        let b = left / node.weight_sum;
        assert!(node.particles > 500, "{node:?}");
        assert!((b - 0.85).abs() < 0.04, "P(left | hear left) = {b}");
    });
}

#[test]
fn tiny_tree_fills_and_still_plans() {
    let settings = PomcpowSettings {
        tree_queries: 500,
        ..PomcpowSettings::DEFAULT
    };
    // Room for the root and one more observation node, three actions, two particles.
    let mut tree: Tree<u32, u8, u64, 3, 2, 2> = Tree::new();
    let plan = run(&mut wide(), &mut tree, settings, &[0], 1).unwrap();
    assert!(plan.tree_full);
    assert!(tree.is_full());
    assert!(plan.action < 20);
    assert_eq!(plan.queries_run, 500);
    assert!(plan.action_nodes <= 3 && plan.obs_nodes <= 2 && plan.particles <= 2);
    assert!(plan.q.is_finite());
    check_tree(&tree, &settings);

    // The smallest tree: the root and nothing else can grow but one action.
    let mut tree: Tree<u32, u8, u64, 1, 1, 1> = Tree::new();
    let plan = run(&mut wide(), &mut tree, settings, &[0], 1).unwrap();
    assert!(plan.tree_full);
    assert_eq!(plan.action, 0);
    assert_eq!(plan.visits, 500);
    assert_eq!(
        (plan.action_nodes, plan.obs_nodes, plan.particles),
        (1, 1, 0)
    );
    check_tree(&tree, &settings);

    // Tiger in a starved tree (its 16 particles fill within a few queries) still
    // listens from the uniform belief: the fresh samples keep taking part in the belief
    // draws at capacity.
    let mut tree: Tree<TigerState, TigerAction, TigerObs, 16, 8, 16> = Tree::new();
    let root = [TigerState::Left, TigerState::Right];
    let plan = run(
        &mut Tiger::new(),
        &mut tree,
        PomcpowSettings {
            tree_queries: 1000,
            ..settings
        },
        &root,
        2,
    )
    .unwrap();
    assert!(plan.tree_full);
    assert_eq!(plan.action, TigerAction::Listen);
    check_tree(&tree, &settings);
}

/// Everything a search leaves behind, for comparing two searches.
fn snapshot<
    S: Copy + std::fmt::Debug,
    A: Copy + std::fmt::Debug,
    O: Copy + std::fmt::Debug,
    const NA: usize,
    const NO: usize,
    const NP: usize,
>(
    tree: &Tree<S, A, O, NA, NO, NP>,
) -> String {
    let mut out = String::new();
    for h in 0..tree.obs_nodes_used() {
        let n = tree.obs_node(h).unwrap();
        out += &format!(
            "o{h} {:?} {} {} {} {:x}|",
            n.obs,
            n.visits,
            n.children,
            n.generated,
            n.weight_sum.to_bits()
        );
        for p in tree.particles(h) {
            out += &format!("{:?} {:x} {:x};", p.0, p.1.to_bits(), p.2.to_bits());
        }
        out += &format!("{:?}\n", tree.action_children(h).collect::<Vec<_>>());
    }
    for a in 0..tree.action_nodes_used() {
        let n = tree.action_node(a).unwrap();
        out += &format!(
            "a{a} {:?} {} {:x} {:?}\n",
            n.action,
            n.visits,
            n.q.to_bits(),
            tree.obs_children(a).collect::<Vec<_>>()
        );
    }
    out
}

#[test]
fn same_seed_same_plan_bit_for_bit() {
    big_stack(|| {
        let settings = PomcpowSettings {
            tree_queries: 1500,
            max_depth: 5,
            ..PomcpowSettings::DEFAULT
        };
        let root = [TigerState::Left, TigerState::Right, TigerState::Left];
        let mut tree: Box<Tree<TigerState, TigerAction, TigerObs, 4096, 4096, 8192>> =
            Box::new(Tree::new());
        let mut plans = Vec::new();
        let mut trees = Vec::new();
        for seed in [11, 11, 12, 13, 14] {
            let plan = run(&mut Tiger::new(), &mut tree, settings, &root, seed).unwrap();
            plans.push(plan);
            trees.push(snapshot(&tree));
        }
        assert_eq!(plans[0], plans[1]);
        assert_eq!(plans[0].q.to_bits(), plans[1].q.to_bits());
        assert_eq!(trees[0], trees[1]);
        // Other seeds search differently.
        assert!(plans[2..]
            .iter()
            .any(|p| p.q.to_bits() != plans[0].q.to_bits()));
        assert!(trees[2..].iter().any(|t| *t != trees[0]));

        // Also on the wide problem, at capacity.
        let mut small: Tree<u32, u8, u64, 64, 32, 64> = Tree::new();
        let a = run(&mut wide(), &mut small, settings, &[0], 5).unwrap();
        let ta = snapshot(&small);
        let b = run(&mut wide(), &mut small, settings, &[0], 5).unwrap();
        assert!(a.tree_full);
        assert_eq!(a, b);
        assert_eq!(ta, snapshot(&small));
    });
}

#[test]
fn bad_settings_are_rejected() {
    let mut tree: Tree<u32, u8, u64, 8, 8, 8> = Tree::new();
    let base = PomcpowSettings::DEFAULT;
    let cases = [
        (
            PomcpowSettings {
                tree_queries: 0,
                ..base
            },
            BadSetting::TreeQueries,
        ),
        (
            PomcpowSettings {
                max_depth: 0,
                ..base
            },
            BadSetting::MaxDepth,
        ),
        (
            PomcpowSettings {
                max_depth: MAX_DEPTH + 1,
                ..base
            },
            BadSetting::MaxDepth,
        ),
        (
            PomcpowSettings {
                ucb_c: f64::NAN,
                ..base
            },
            BadSetting::UcbC,
        ),
        (
            PomcpowSettings {
                ucb_c: -1.0,
                ..base
            },
            BadSetting::UcbC,
        ),
        (
            PomcpowSettings {
                ucb_c: f64::INFINITY,
                ..base
            },
            BadSetting::UcbC,
        ),
        (
            PomcpowSettings {
                k_action: 0.0,
                ..base
            },
            BadSetting::KAction,
        ),
        (
            PomcpowSettings {
                k_action: f64::NAN,
                ..base
            },
            BadSetting::KAction,
        ),
        (
            PomcpowSettings {
                alpha_action: -0.1,
                ..base
            },
            BadSetting::AlphaAction,
        ),
        (
            PomcpowSettings {
                alpha_action: f64::NAN,
                ..base
            },
            BadSetting::AlphaAction,
        ),
        (
            PomcpowSettings {
                k_observation: -5.0,
                ..base
            },
            BadSetting::KObservation,
        ),
        (
            PomcpowSettings {
                k_observation: f64::INFINITY,
                ..base
            },
            BadSetting::KObservation,
        ),
        (
            PomcpowSettings {
                alpha_observation: f64::INFINITY,
                ..base
            },
            BadSetting::AlphaObservation,
        ),
        (
            PomcpowSettings {
                alpha_observation: f64::NAN,
                ..base
            },
            BadSetting::AlphaObservation,
        ),
    ];
    for (s, want) in cases {
        assert_eq!(s.validate(), Err(want));
        assert_eq!(
            Pomcpow::new(s, &mut tree).err(),
            Some(SearchError::BadSettings(want))
        );
    }
    assert_eq!(base.validate(), Ok(()));
    assert_eq!(PomcpowSettings::default(), base);
    assert_eq!(base.final_criterion, FinalCriterion::MaxQ);

    // A discount outside [0, 1] comes from the problem, so `plan` catches it.
    for gamma in [1.5, -0.1, f64::NAN] {
        let mut tiger = Tiger {
            gamma,
            ..Tiger::new()
        };
        let mut t: Tree<TigerState, TigerAction, TigerObs, 8, 8, 8> = Tree::new();
        assert_eq!(
            run(&mut tiger, &mut t, base, &[TigerState::Left], 0),
            Err(SearchError::BadSettings(BadSetting::Discount))
        );
    }

    // Zero capacities.
    let mut t0: Tree<u32, u8, u64, 0, 8, 8> = Tree::new();
    assert_eq!(
        Pomcpow::new(base, &mut t0).err(),
        Some(SearchError::BadSettings(BadSetting::Capacity))
    );
    let mut t1: Tree<u32, u8, u64, 8, 0, 8> = Tree::new();
    assert_eq!(
        Pomcpow::new(base, &mut t1).err(),
        Some(SearchError::BadSettings(BadSetting::Capacity))
    );
    let mut t2: Tree<u32, u8, u64, 8, 8, 0> = Tree::new();
    assert_eq!(
        Pomcpow::new(base, &mut t2).err(),
        Some(SearchError::BadSettings(BadSetting::Capacity))
    );
}

#[test]
fn belief_and_action_errors() {
    let mut tree: Tree<u32, u8, u64, 8, 8, 8> = Tree::new();
    let s = PomcpowSettings::DEFAULT;
    assert_eq!(
        run(&mut wide(), &mut tree, s, &[], 0),
        Err(SearchError::EmptyBelief)
    );
    let mut none = Wide {
        n_actions: 0,
        horizon: 10,
    };
    assert_eq!(
        run(&mut none, &mut tree, s, &[0], 0),
        Err(SearchError::NoActions)
    );
    // Terminal root particles are skipped; if all are, there is nothing to plan.
    assert_eq!(
        run(&mut wide(), &mut tree, s, &[100, 200], 0),
        Err(SearchError::AllTerminal)
    );
    let plan = run(&mut wide(), &mut tree, s, &[100, 0], 0).unwrap();
    assert!(plan.queries_run > 20 && plan.queries_run < 80, "{plan:?}");
    // Errors print.
    assert!(!format!("{}", SearchError::BadSettings(BadSetting::MaxDepth)).is_empty());
}

#[test]
fn final_criterion_max_visits() {
    big_stack(|| {
        let settings = PomcpowSettings {
            tree_queries: 2000,
            final_criterion: FinalCriterion::MaxVisits,
            ..PomcpowSettings::DEFAULT
        };
        let mut tree: Box<Tree<TigerState, TigerAction, TigerObs, 4096, 4096, 8192>> =
            Box::new(Tree::new());
        let root = [TigerState::Left, TigerState::Right];
        let plan = run(&mut Tiger::new(), &mut tree, settings, &root, 0).unwrap();
        let most = tree
            .action_children(0)
            .map(|a| tree.action_node(a).unwrap().visits)
            .max()
            .unwrap();
        assert_eq!(plan.visits, most);
        assert_eq!(plan.action, TigerAction::Listen);
    });
}

/// The tree's size follows the formula documented on `Tree`, and the default
/// capacities give the byte counts quoted there and in the module docs.
#[test]
fn tree_sizes_match_the_docs() {
    fn round8(x: usize) -> usize {
        x.div_ceil(8) * 8
    }
    fn formula<S, A, O>(na: usize, no: usize, np: usize) -> usize {
        use std::mem::size_of;
        na * round8(28 + size_of::<Option<A>>())
            + no * round8(37 + size_of::<Option<O>>())
            + np * round8(28 + size_of::<Option<S>>())
            + 16
    }
    let (na, no, np) = (DEFAULT_ACTION_NODES, DEFAULT_OBS_NODES, DEFAULT_PARTICLES);
    assert_eq!((na, no, np), (1024, 512, 1024));

    // Small types: one-byte actions and observations, states of up to 3 bytes.
    type Small = DefaultTree<[u8; 3], u8, u8>;
    println!("DefaultTree<[u8; 3], u8, u8>: {} bytes", Small::BYTES);
    assert_eq!(Small::BYTES, std::mem::size_of::<Small>());
    assert_eq!(Small::BYTES, formula::<[u8; 3], u8, u8>(na, no, np));
    assert_eq!(Small::BYTES, 86_032);
    assert_eq!(
        DefaultTree::<TigerState, TigerAction, TigerObs>::BYTES,
        86_032
    );

    // 16-byte states (two f64).
    type Wide16 = DefaultTree<[f64; 2], u8, u8>;
    println!("DefaultTree<[f64; 2], u8, u8>: {} bytes", Wide16::BYTES);
    assert_eq!(Wide16::BYTES, formula::<[f64; 2], u8, u8>(na, no, np));
    assert_eq!(Wide16::BYTES, 110_608);

    // The formula holds for other shapes too.
    assert_eq!(
        Tree::<u64, u16, f32, 10, 20, 30>::BYTES,
        formula::<u64, u16, f32>(10, 20, 30)
    );
    assert_eq!(
        Tree::<(), (), (), 1, 1, 1>::BYTES,
        formula::<(), (), ()>(1, 1, 1)
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any seed and widening parameters: no panic, every invariant holds, the action is
    /// one of the problem's, and at capacity the search still completes.
    #[test]
    fn random_searches_keep_invariants(
        seed in any::<u64>(),
        queries in 1u32..300,
        depth in 1usize..=MAX_DEPTH,
        k_a in 0.5f64..12.0,
        alpha_a in 0.0f64..1.0,
        k_o in 0.5f64..8.0,
        alpha_o in 0.0f64..1.0,
        c in 0.0f64..3.0,
        normalise in any::<bool>(),
        repeat in any::<bool>(),
        n_actions in 1usize..25,
    ) {
        let settings = PomcpowSettings {
            tree_queries: queries,
            max_depth: depth,
            ucb_c: c,
            normalise_ucb: normalise,
            k_action: k_a,
            alpha_action: alpha_a,
            k_observation: k_o,
            alpha_observation: alpha_o,
            check_repeat_obs: repeat,
            ..PomcpowSettings::DEFAULT
        };
        let mut problem = Wide { n_actions, horizon: 5 };
        let mut tree: Tree<u32, u8, u64, 48, 32, 96> = Tree::new();
        let plan = run(&mut problem, &mut tree, settings, &[0, 1, 2], seed).unwrap();
        prop_assert!((plan.action as usize) < n_actions);
        prop_assert_eq!(plan.queries_run, queries);
        check_tree(&tree, &settings);

        let mut tiger_tree: Tree<TigerState, TigerAction, TigerObs, 48, 32, 96> = Tree::new();
        let root = [TigerState::Left, TigerState::Right];
        let plan = run(&mut Tiger::new(), &mut tiger_tree, settings, &root, seed).unwrap();
        prop_assert!(plan.q.is_finite());
        check_tree(&tiger_tree, &settings);
    }
}

/// Deferred rewards: an unfinished state is never stepped from, estimated or completed
/// twice; every particle holds a reward exactly when its state is finished; fewer
/// rewards are computed than steps generated; and without deferral (the setting off, or
/// a problem that does not split its step) the search is the same as eager. Also with
/// arenas that fill (fresh particles drawn without being stored).
#[test]
fn deferred_rewards_are_computed_once_and_only_when_used() {
    fn check<const NA: usize, const NO: usize, const NP: usize>(seed: u64, roomy: bool) {
        let root = [DeferredState {
            t: 0,
            draw: 0,
            action: 0,
            done: true,
        }];
        let deferred = PomcpowSettings {
            tree_queries: 300,
            max_depth: 4,
            ..PomcpowSettings::DEFAULT
        };
        let eager = PomcpowSettings {
            defer_rewards: false,
            ..deferred
        };
        let mut lazy = Deferred::new(3, 50, true);
        let mut tree: Box<Tree<DeferredState, u8, u64, NA, NO, NP>> = Box::new(Tree::new());
        let plan = run(&mut lazy, &mut tree, deferred, &root, seed).unwrap();
        check_tree(&tree, &deferred);
        assert_eq!(lazy.misuse, 0, "{plan:?}");
        // Rollout steps are eager; each tree step defers its state's reward.
        let mut pending = 0;
        for h in 0..tree.obs_nodes_used() {
            for (s, r, _) in tree.particles(h) {
                assert_eq!(r.is_nan(), !s.done, "node {h}: {s:?} {r}");
                pending += u32::from(r.is_nan());
            }
        }
        // Each deferred state is completed once or, stored, never drawn; with room every
        // one is stored (a full arena drops some undrawn) and some are never drawn.
        assert!(lazy.completes + pending <= lazy.deferred, "{plan:?}");
        if roomy {
            assert_eq!(lazy.completes + pending, lazy.deferred, "{plan:?}");
            assert!(pending > 0, "{plan:?}");
        }

        let mut split_off = Deferred::new(3, 50, true);
        let mut no_split = Deferred::new(3, 50, false);
        let mut t1: Box<Tree<DeferredState, u8, u64, NA, NO, NP>> = Box::new(Tree::new());
        let mut t2: Box<Tree<DeferredState, u8, u64, NA, NO, NP>> = Box::new(Tree::new());
        let p1 = run(&mut split_off, &mut t1, eager, &root, seed).unwrap();
        let p2 = run(&mut no_split, &mut t2, deferred, &root, seed).unwrap();
        assert_eq!(p1, p2);
        assert_eq!((split_off.completes, no_split.completes), (0, 0));
        assert_eq!(split_off.steps, no_split.steps);
        assert_eq!(split_off.misuse + no_split.misuse, 0);
    }
    for seed in 0..5 {
        check::<1024, 512, 1024>(seed, true);
        check::<40, 24, 30>(seed, false);
    }
}
