//! A bounded POMCPOW solver (Sunberg & Kochenderfer, 2018) behind a small generative
//! problem interface. It knows nothing of lakes: [`crate::ipp`] puts the lake problem on
//! the [`Problem`] trait.
//!
//! The algorithm is POMCPOW.jl's (`solver2.jl`, `planner2.jl`): each of
//! `tree_queries` simulations draws a root particle and descends. At an observation
//! node `h` a new action child is added while `#children <= k_a N(h)^alpha_a` (the
//! first action of [`Problem::actions`] not tried yet), and an action child is picked by
//! UCB1 (unvisited children first). At the action node `ha` the generative model
//! gives `(s', o, r)`; while `#children <= k_o N(ha)^alpha_o` the observation `o`
//! becomes a new child (or, with `check_repeat_obs`, adds to the count of an equal one).
//! Unless a new child was made, an existing child `hao` is then drawn with probability
//! proportional to its count, `s'` joins its belief with weight
//! [`Problem::obs_weight`]`(o_hao | s, a, s')`, a particle of that belief is drawn by
//! weight and the simulation recurses from it. A new child is valued by
//! [`Problem::estimate_value`] instead. The root action is the child with the highest Q.
//!
//! As in POMCPOW.jl (and unlike a literal reading of the paper's Algorithm 2), a repeated
//! observation does not send the simulation into its own child: the child is drawn by
//! count, independently of `s'`. Descending into the matching child would weight `s'`
//! by `Z` twice (once by generating `o` from it, once by `obs_weight`); on Tiger that
//! makes the belief after one listen 97 % sure instead of 85 %, and the value estimate
//! six units too high.
//!
//! Differences from POMCPOW.jl, all for a hard memory bound or determinism:
//! - The tree is a caller-owned [`Tree`] of three fixed arenas (action nodes,
//!   observation nodes, particles). When one is full the tree stops growing there (no
//!   new node or particle; existing children are still selected, and
//!   [`Problem::estimate_value`] values the frontier), [`Plan::tree_full`] says so, and
//!   the best action found is still returned.
//! - UCB and final-criterion ties go to the lower node id (the child created first)
//!   instead of a random tie-break; actions are tried in the problem's order.
//! - UCB can normalise Q by the range of rewards seen ([`PomcpowSettings::normalise_ucb`],
//!   as the authors' Python did).
//! - Rewards can be deferred ([`PomcpowSettings::defer_rewards`], the default, for a
//!   problem that splits its step: [`Problem::step_deferred`] and
//!   [`Problem::complete`]): a particle joining a belief gets its reward only when a
//!   simulation draws it. Half of such particles are never drawn (after `n` joins a
//!   belief of one node holds `n + 1`, and the `k`-th joiner is drawn, at its own join
//!   or a later one, with probability `1 - k / (n + 1)`); on the lake problem at the
//!   paper's settings
//!   it skips about 10 % of the imagined images. The normalisation above then sees only
//!   the rewards computed.
//!
//! Cost per simulation: at each of at most `max_depth` levels, a walk over one node's
//! action children (UCB: at most `k_a N^alpha_a` of them, and no more than the problem
//! offers), one node's observation children (widening, repeat check, draw by count: at
//! most `k_o N^alpha_o`) and an O(log n) draw from one node's `n` particles (cumulative
//! weights with skew-binary jump pointers); never a walk over the whole tree. Resetting
//! the tree for a new search is O(1).
//!
//! # Memory
//!
//! [`Tree::BYTES`] is the tree's `core::mem::size_of`; the formula is on [`Tree`]. At
//! the default capacities ([`DefaultTree`]: 1024 action nodes, 512 observation nodes,
//! 1024 particles) with one-byte actions and observations and states of up to 3 bytes
//! the tree is 86,032 bytes; with 16-byte states, 110,608 bytes. The planner itself is
//! a settings struct and a reference; a search uses a stack of at most `MAX_DEPTH`
//! frames plus one `[Action; MAX_ACTIONS]` buffer at a time.
//!
//! A full arena degrades gracefully: no node or particle is added, existing children
//! are still selected, a history without children is valued by
//! [`Problem::estimate_value`], and a fresh particle that finds no room still takes part
//! in its belief's draw (with its weight against the stored total), so beliefs frozen
//! at capacity keep seeing new samples.
//!
//! # Example
//!
//! A corridor of cells 0..=6: reaching cell 6 pays 10 and ends the episode, every
//! other step costs 1. From cell 3 the planner walks right.
//!
//! ```
//! use qipp_core::pomcpow::{random_rollout, Pomcpow, PomcpowSettings, Problem, Tree};
//! use rand_core::SeedableRng;
//! use rand_xoshiro::Xoshiro256PlusPlus;
//!
//! #[derive(Clone, Copy, PartialEq, Default, Debug)]
//! enum Step { #[default] Left, Right }
//!
//! struct Corridor;
//!
//! impl Problem for Corridor {
//!     type State = i8;
//!     type Action = Step;
//!     type Obs = ();
//!     fn discount(&self) -> f64 { 0.95 }
//!     fn is_terminal(&self, s: &i8) -> bool { *s >= 6 }
//!     fn actions(&self, _: &i8, out: &mut [Step]) -> usize {
//!         let all = [Step::Left, Step::Right];
//!         for (o, a) in out.iter_mut().zip(all) { *o = a; }
//!         all.len().min(out.len())
//!     }
//!     fn step(&mut self, s: &i8, a: Step, _: &mut Xoshiro256PlusPlus) -> (i8, (), f64) {
//!         let sp = match a { Step::Left => (*s - 1).max(0), Step::Right => *s + 1 };
//!         (sp, (), if sp >= 6 { 10.0 } else { -1.0 })
//!     }
//!     fn obs_weight(&self, _: &i8, _: Step, _: &i8, _: &()) -> f64 { 1.0 }
//!     // An MDP: every observation is the same, so each action node keeps one child.
//!     fn obs_equal(&self, _: &(), _: &()) -> bool { true }
//!     fn estimate_value(&mut self, s: &i8, depth: usize, rng: &mut Xoshiro256PlusPlus) -> f64 {
//!         random_rollout(self, s, depth, rng)
//!     }
//! }
//!
//! let mut tree: Tree<i8, Step, (), 256, 256, 1024> = Tree::new();
//! let settings = PomcpowSettings { tree_queries: 200, ..PomcpowSettings::DEFAULT };
//! let mut planner = Pomcpow::new(settings, &mut tree).unwrap();
//! let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
//! let plan = planner.plan(&mut Corridor, &[3], &mut rng).unwrap();
//! assert_eq!(plan.action, Step::Right);
//! assert!(!plan.tree_full);
//! ```

mod criteria;
mod problem;
mod search;
mod settings;
mod tree;

pub use criteria::FinalCriterion;
pub use problem::{random_rollout, Problem, MAX_ACTIONS};
pub use search::{Plan, Pomcpow, SearchError, SearchTree};
pub use settings::{BadSetting, PomcpowSettings};
pub use tree::{
    ActionChildren, ActionNodeInfo, DefaultTree, ObsChildren, ObsNodeInfo, Particles, Tree,
    DEFAULT_ACTION_NODES, DEFAULT_OBS_NODES, DEFAULT_PARTICLES,
};
