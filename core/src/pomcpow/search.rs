//! The planner: `plan` runs `tree_queries` simulations from root particles (POMCPOW.jl
//! `planner2.jl`), each `simulate` following Algorithm 2 of Sunberg & Kochenderfer
//! (2018) and `solver2.jl`, on the caller's bounded [`Tree`].

use core::fmt;

use rand_xoshiro::Xoshiro256PlusPlus;

use super::criteria::{select_final, select_ucb};
use super::problem::{Problem, MAX_ACTIONS};
use super::settings::{BadSetting, PomcpowSettings};
use super::tree::Tree;
use crate::rng::{uniform_f64, uniform_index};

/// The outcome of one search.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Plan<A> {
    /// The root action chosen by the final criterion.
    pub action: A,
    /// Its Q: the mean discounted return of the simulations through it.
    pub q: f64,
    /// Its visit count `N(ha)`.
    pub visits: u32,
    /// The tree ran out of room for a node or particle at least once; the search went
    /// on without growing it there.
    pub tree_full: bool,
    /// Action nodes used.
    pub action_nodes: usize,
    /// Observation nodes used (root included).
    pub obs_nodes: usize,
    /// Particles used.
    pub particles: usize,
    /// Simulations run: `tree_queries` less the draws of terminal root particles.
    pub queries_run: u32,
}

/// Why a search could not run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SearchError {
    /// The root state has no actions.
    NoActions,
    /// No root particles were given.
    EmptyBelief,
    /// Every root particle is terminal: there is nothing to plan.
    AllTerminal,
    /// A setting, the problem's discount or a tree capacity is out of range.
    BadSettings(BadSetting),
}

impl fmt::Display for SearchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SearchError::NoActions => f.write_str("the root state has no actions"),
            SearchError::EmptyBelief => f.write_str("no root particles"),
            SearchError::AllTerminal => f.write_str("every root particle is terminal"),
            SearchError::BadSettings(b) => write!(f, "setting out of range: {b:?}"),
        }
    }
}

impl core::error::Error for SearchError {}

/// A POMCPOW planner over a caller-owned tree.
///
/// The tree keeps the last search for inspection ([`Pomcpow::tree`]) until the next
/// [`plan`](Pomcpow::plan), which starts a fresh one.
pub struct Pomcpow<
    't,
    S,
    A,
    O,
    const ACTION_NODES: usize,
    const OBS_NODES: usize,
    const PARTICLES: usize,
> {
    settings: PomcpowSettings,
    tree: &'t mut Tree<S, A, O, ACTION_NODES, OBS_NODES, PARTICLES>,
}

impl<'t, S, A, O, const NA: usize, const NO: usize, const NP: usize>
    Pomcpow<'t, S, A, O, NA, NO, NP>
where
    S: Copy,
    A: Copy + PartialEq + Default,
    O: Copy,
{
    /// A planner with `settings` searching in `tree`. Fails with
    /// [`SearchError::BadSettings`] if a setting or a capacity is out of range.
    pub fn new(
        settings: PomcpowSettings,
        tree: &'t mut Tree<S, A, O, NA, NO, NP>,
    ) -> Result<Self, SearchError> {
        settings.validate().map_err(SearchError::BadSettings)?;
        if !Tree::<S, A, O, NA, NO, NP>::capacities_ok() {
            return Err(SearchError::BadSettings(BadSetting::Capacity));
        }
        Ok(Self { settings, tree })
    }

    /// The settings.
    pub fn settings(&self) -> &PomcpowSettings {
        &self.settings
    }

    /// The tree of the last search (read-only).
    pub fn tree(&self) -> &Tree<S, A, O, NA, NO, NP> {
        self.tree
    }

    /// Searches from the belief given by equally weighted `root_particles` (one particle
    /// for a belief MDP) and returns the chosen root action.
    ///
    /// All randomness comes from `rng`: the same seed, problem and particles give the
    /// same plan, bit for bit. Never allocates; a full arena stops the tree growing
    /// (reported in [`Plan::tree_full`]) but not the search.
    pub fn plan<P>(
        &mut self,
        problem: &mut P,
        root_particles: &[S],
        rng: &mut Xoshiro256PlusPlus,
    ) -> Result<Plan<A>, SearchError>
    where
        P: Problem<State = S, Action = A, Obs = O>,
    {
        let gamma = problem.discount();
        if !(0.0..=1.0).contains(&gamma) {
            return Err(SearchError::BadSettings(BadSetting::Discount));
        }
        if root_particles.is_empty() {
            return Err(SearchError::EmptyBelief);
        }
        let Some(first_live) = root_particles.iter().find(|s| !problem.is_terminal(s)) else {
            return Err(SearchError::AllTerminal);
        };
        let mut buf = [A::default(); MAX_ACTIONS];
        if problem.actions(first_live, &mut buf) == 0 {
            return Err(SearchError::NoActions);
        }
        if !self.tree.reset() {
            return Err(SearchError::BadSettings(BadSetting::Capacity));
        }

        let mut search = Search {
            settings: &self.settings,
            tree: self.tree,
            problem,
            rng,
            gamma,
            r_min: f64::INFINITY,
            r_max: f64::NEG_INFINITY,
            limits: WideningLimits::EMPTY,
        };
        let root = Tree::<S, A, O, NA, NO, NP>::ROOT as u32;
        let mut queries_run = 0u32;
        for _ in 0..search.settings.tree_queries {
            let i = match root_particles.len() {
                1 => 0,
                n => uniform_index(search.rng, n),
            };
            let Some(s) = root_particles.get(i) else {
                continue;
            };
            if search.problem.is_terminal(s) {
                continue;
            }
            search.simulate(root, *s, search.settings.max_depth);
            queries_run += 1;
        }

        let tree = &*self.tree;
        let best =
            select_final(tree, self.settings.final_criterion).ok_or(SearchError::NoActions)?;
        let node = tree.anode(best).ok_or(SearchError::NoActions)?;
        let action = node.action.ok_or(SearchError::NoActions)?;
        Ok(Plan {
            action,
            q: node.q,
            visits: node.n,
            tree_full: tree.is_full(),
            action_nodes: tree.action_nodes_used(),
            obs_nodes: tree.obs_nodes_used(),
            particles: tree.particles_used(),
            queries_run,
        })
    }
}

/// A [`Tree`] of any capacity, as a trait: lets a type that chooses its capacities
/// elsewhere (a drone's capacity profile) hold its tree as an associated type and plan
/// in it.
pub trait SearchTree<S, A, O>: Sized {
    /// An empty tree ([`Tree::new`]).
    const EMPTY: Self;
    /// Capacities: action nodes, observation nodes, particles.
    const CAPACITY: (usize, usize, usize);
    /// [`Pomcpow::new`] with `settings` in this tree, then [`Pomcpow::plan`].
    fn plan<P>(
        &mut self,
        settings: PomcpowSettings,
        problem: &mut P,
        root_particles: &[S],
        rng: &mut Xoshiro256PlusPlus,
    ) -> Result<Plan<A>, SearchError>
    where
        P: Problem<State = S, Action = A, Obs = O>;
}

impl<S, A, O, const NA: usize, const NO: usize, const NP: usize> SearchTree<S, A, O>
    for Tree<S, A, O, NA, NO, NP>
where
    S: Copy,
    A: Copy + PartialEq + Default,
    O: Copy,
{
    const EMPTY: Self = Tree::new();
    const CAPACITY: (usize, usize, usize) = (NA, NO, NP);

    fn plan<P>(
        &mut self,
        settings: PomcpowSettings,
        problem: &mut P,
        root_particles: &[S],
        rng: &mut Xoshiro256PlusPlus,
    ) -> Result<Plan<A>, SearchError>
    where
        P: Problem<State = S, Action = A, Obs = O>,
    {
        Pomcpow::new(settings, self)?.plan(problem, root_particles, rng)
    }
}

/// One search in progress: the borrowed tree, problem and RNG, and the reward range
/// seen so far (for the normalised UCB).
struct Search<'a, P: Problem, const NA: usize, const NO: usize, const NP: usize> {
    settings: &'a PomcpowSettings,
    tree: &'a mut Tree<P::State, P::Action, P::Obs, NA, NO, NP>,
    problem: &'a mut P,
    rng: &'a mut Xoshiro256PlusPlus,
    gamma: f64,
    r_min: f64,
    r_max: f64,
    limits: WideningLimits,
}

/// Visit counts below which [`WideningLimits`] remembers a limit: the counts of a
/// search of up to 111 queries (the paper's has 100), so that each limit of a search
/// costs one `pow`, not one per visit.
const LIMIT_MEMO: usize = 112;

/// The progressive-widening limits `floor(k N^alpha)` of this search, by visit count
/// `N`, computed when first asked (a `pow` is a software routine on a chip without a
/// double-precision FPU). A count `m` is within `k N^alpha` exactly when it is within
/// its floor, so the tests are the same as on the real-valued limit. Kept as `u16`
/// (`2 * 2 * LIMIT_MEMO` bytes of the search's stack): `u16::MAX` marks a limit not
/// computed yet, and a limit of `u16::MAX - 1` or more is not kept but computed each
/// time.
struct WideningLimits {
    action: [u16; LIMIT_MEMO],
    observation: [u16; LIMIT_MEMO],
}

impl WideningLimits {
    const UNKNOWN: u16 = u16::MAX;
    const LARGE: u16 = u16::MAX - 1;
    const EMPTY: Self = Self {
        action: [Self::UNKNOWN; LIMIT_MEMO],
        observation: [Self::UNKNOWN; LIMIT_MEMO],
    };

    /// `floor(k_action n^alpha_action)`.
    fn action(&mut self, s: &PomcpowSettings, n: u32) -> u32 {
        Self::memo(&mut self.action, s.k_action, s.alpha_action, n)
    }

    /// `floor(k_observation n^alpha_observation)`.
    fn observation(&mut self, s: &PomcpowSettings, n: u32) -> u32 {
        Self::memo(
            &mut self.observation,
            s.k_observation,
            s.alpha_observation,
            n,
        )
    }

    fn memo(table: &mut [u16; LIMIT_MEMO], k: f64, alpha: f64, n: u32) -> u32 {
        let slot = table.get_mut(n as usize);
        if let Some(&t) = slot.as_deref() {
            if t < Self::LARGE {
                return u32::from(t);
            }
        }
        let limit = Self::floor_limit(k * libm::pow(n as f64, alpha));
        if let Some(t) = slot {
            *t = u16::try_from(limit).map_or(Self::LARGE, |l| l.min(Self::LARGE));
        }
        limit
    }

    /// The floor of a limit (finite and >= 0 for valid settings; `inf` saturates, NaN
    /// would read 0), as a count.
    fn floor_limit(limit: f64) -> u32 {
        (limit as u32).min(u32::MAX - 1)
    }
}

impl<P: Problem, const NA: usize, const NO: usize, const NP: usize> Search<'_, P, NA, NO, NP> {
    /// Value of a leaf state with `d` steps left: 0 if none are left or `s` is
    /// terminal, else the problem's estimate.
    fn leaf_value(&mut self, s: &P::State, d: usize) -> f64 {
        if d == 0 || self.problem.is_terminal(s) {
            0.0
        } else {
            self.problem.estimate_value(s, d, self.rng)
        }
    }

    /// The UCB scale: `1 / (r_max - r_min)` when normalising and two different
    /// rewards have been seen, else 1.
    fn ucb_scale(&self) -> f64 {
        let range = self.r_max - self.r_min;
        if self.settings.normalise_ucb && range.is_finite() && range > 0.0 {
            1.0 / range
        } else {
            1.0
        }
    }

    fn see_reward(&mut self, r: f64) {
        if r.is_finite() {
            self.r_min = self.r_min.min(r);
            self.r_max = self.r_max.max(r);
        }
    }

    /// Action progressive widening at `h` for particle `s`: adds the first action of
    /// `actions(s)` that is not a child yet, if `#children <= k_a N(h)^alpha_a`.
    /// Returns false if `s` offers no action and `h` has no action child (a dead end).
    /// Once every offered action is a child, `h` stops asking (the action set of a
    /// history is taken to be the same for all its particles).
    fn widen_actions(&mut self, h: u32, s: &P::State) -> bool {
        let Some(node) = self.tree.onode(h) else {
            return false;
        };
        if node.exhausted {
            return true;
        }
        let limit = self.limits.action(self.settings, node.n);
        if node.n_actions > limit {
            return true;
        }
        let tried = node.n_actions as usize;
        let mut buf = [P::Action::default(); MAX_ACTIONS];
        let n = self.problem.actions(s, &mut buf).min(MAX_ACTIONS);
        let Some(offered) = buf.get(..n) else {
            return false;
        };
        if offered.is_empty() {
            // A dead end only if no other particle of `h` offered an action before.
            return tried > 0;
        }
        let is_child = |tree: &Tree<P::State, P::Action, P::Obs, NA, NO, NP>, a: &P::Action| {
            tree.action_links(h).any(|id| {
                tree.anode(id as u32)
                    .and_then(|c| c.action)
                    .is_some_and(|b| b == *a)
            })
        };
        // The usual case: the same action list every visit, so the next untried action
        // is the one at index `tried`.
        let next = match offered.get(tried) {
            Some(a) if !is_child(self.tree, a) => Some(*a),
            _ => offered.iter().find(|a| !is_child(self.tree, a)).copied(),
        };
        match next {
            Some(a) => {
                // A full arena sets the tree's full flag; the search goes on with the
                // existing children.
                let _ = self.tree.add_action(h, a);
            }
            None => {
                if let Some(node) = self.tree.onode_mut(h) {
                    node.exhausted = true;
                }
            }
        }
        true
    }

    /// Picks an observation child of `ha` with probability proportional to its count
    /// `M(hao)`. `None` when `ha` has no children.
    fn sample_obs_child(&mut self, ha: u32) -> Option<u32> {
        let total = self.tree.anode(ha)?.m_total;
        if total == 0 {
            return None;
        }
        let mut k = uniform_index(self.rng, total as usize) as u64;
        let mut last = None;
        for id in self.tree.obs_links(ha) {
            let m = self.tree.onode(id as u32).map_or(0, |n| n.m) as u64;
            last = Some(id as u32);
            if k < m {
                return last;
            }
            k -= m;
        }
        last
    }

    /// The reward of a generated `sp` (`r`, or `None` if deferred): a deferred one is
    /// computed now, finishing `sp`.
    fn reward_now(&mut self, sp: &mut P::State, r: Option<f64>) -> f64 {
        r.unwrap_or_else(|| {
            let r = self.problem.complete(sp);
            self.see_reward(r);
            r
        })
    }

    /// Adds the fresh particle `(sp, r)` of `s --a-->` to the belief of `hao` with
    /// weight `Z(o_hao | s, a, sp)`, then draws a particle of that belief by weight and
    /// returns it with its reward (computed now if it was deferred, and kept).
    ///
    /// If the particle arena is full the fresh particle still takes part in the draw,
    /// with its weight against the stored total, so a belief frozen at capacity keeps
    /// seeing new samples. If no weight is usable (all zero), the fresh sample is used.
    fn add_and_draw(
        &mut self,
        hao: u32,
        s: &P::State,
        a: P::Action,
        mut sp: P::State,
        r: Option<f64>,
    ) -> (P::State, f64) {
        let w = match self.tree.onode(hao).and_then(|n| n.obs) {
            Some(label) => clean_weight(self.problem.obs_weight(s, a, &sp, &label)),
            None => 0.0,
        };
        let stored = w > 0.0 && self.tree.push_particle(hao, sp, r, w);
        let u = uniform_f64(self.rng);
        let drawn = if !stored && w > 0.0 {
            let total = self.tree.onode(hao).map_or(0.0, |n| n.weight_sum);
            let x = u * (total + w);
            if x >= total || x.is_nan() {
                None
            } else {
                // `x / total` is uniform in [0, 1) given `x < total`.
                self.tree.sample_particle(hao, x / total)
            }
        } else {
            self.tree.sample_particle(hao, u)
        };
        match drawn {
            Some((_, sd, Some(rd))) => (sd, rd),
            Some((id, mut sd, None)) => {
                let rd = self.reward_now(&mut sd, None);
                self.tree.complete_particle(id, sd, rd);
                (sd, rd)
            }
            None => {
                let r = self.reward_now(&mut sp, r);
                (sp, r)
            }
        }
    }

    /// The existing observation child of `ha` equal to `o`, if any.
    fn find_obs_child(&self, ha: u32, o: &P::Obs) -> Option<u32> {
        self.tree.obs_links(ha).find_map(|id| {
            let node = self.tree.onode(id as u32)?;
            let label = node.obs.as_ref()?;
            self.problem.obs_equal(label, o).then_some(id as u32)
        })
    }

    /// One POMCPOW simulation from observation node `h` in state `s` with `d` steps
    /// left; returns the discounted return. Recursion depth is at most `max_depth`
    /// (<= `MAX_DEPTH`).
    fn simulate(&mut self, h: u32, s: P::State, d: usize) -> f64 {
        if d == 0 || self.problem.is_terminal(&s) {
            return 0.0;
        }
        if !self.widen_actions(h, &s) {
            return 0.0;
        }
        let scale = self.ucb_scale();
        let Some(ha) = select_ucb(self.tree, h, self.settings.ucb_c, scale) else {
            // No action child and no room for one: a frontier.
            return self.leaf_value(&s, d);
        };
        let Some((a, n_ha, n_obs)) = self
            .tree
            .anode(ha)
            .and_then(|n| Some((n.action?, n.n, n.n_obs)))
        else {
            return self.leaf_value(&s, d);
        };

        let deferred = if self.settings.defer_rewards {
            self.problem.step_deferred(&s, a, self.rng)
        } else {
            None
        };
        let (mut sp, o, mut r) = match deferred {
            Some((sp, o)) => (sp, o, None),
            None => {
                let (sp, o, r) = self.problem.step(&s, a, self.rng);
                self.see_reward(r);
                (sp, o, Some(r))
            }
        };

        // Observation progressive widening.
        let mut new_child = None;
        let limit = self.limits.observation(self.settings, n_ha);
        if n_obs <= limit {
            let repeat = if self.settings.check_repeat_obs {
                self.find_obs_child(ha, &o)
            } else {
                None
            };
            match repeat {
                Some(c) => {
                    // Only the count grows. The child to descend is then drawn by count
                    // below, independently of `sp` (as POMCPOW.jl does): descending into
                    // `c` itself would weight `sp` by Z twice (once by generating `o`
                    // from it, once by `obs_weight`) and make the belief overconfident.
                    if let Some(node) = self.tree.onode_mut(c) {
                        node.m = node.m.saturating_add(1);
                    }
                    if let Some(node) = self.tree.anode_mut(ha) {
                        node.m_total = node.m_total.saturating_add(1);
                    }
                }
                None => {
                    // A new child's particle is simulated from at once: its reward now.
                    let rv = self.reward_now(&mut sp, r);
                    r = Some(rv);
                    let w = clean_weight(self.problem.obs_weight(&s, a, &sp, &o));
                    // `None` when full: fall back to an existing child below.
                    new_child = self.tree.add_obs(ha, o, sp, rv, w).map(|_| rv);
                }
            }
        }

        let ret = if let Some(r) = new_child {
            r + self.gamma * self.leaf_value(&sp, d - 1)
        } else {
            match self.sample_obs_child(ha) {
                None => {
                    // First visit of `ha` with a full tree: a frontier.
                    let r = self.reward_now(&mut sp, r);
                    r + self.gamma * self.leaf_value(&sp, d - 1)
                }
                Some(hao) => {
                    let (sp2, r2) = self.add_and_draw(hao, &s, a, sp, r);
                    r2 + self.gamma * self.simulate(hao, sp2, d - 1)
                }
            }
        };

        if let Some(node) = self.tree.anode_mut(ha) {
            node.n = node.n.saturating_add(1);
            node.q += (ret - node.q) / node.n as f64;
        }
        if let Some(node) = self.tree.onode_mut(h) {
            node.n = node.n.saturating_add(1);
        }
        ret
    }
}

/// A particle weight as stored: negative, NaN and infinite weights become 0.
fn clean_weight(w: f64) -> f64 {
    if w.is_finite() && w > 0.0 {
        w
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The memo answers every widening test as the real-valued limit does: counts
    /// around the limit, visit counts inside and past the memo, asked twice (computed,
    /// then remembered), and limits too large to keep.
    #[test]
    fn widening_limits_decide_as_the_real_valued_limit() {
        let settings = [
            (10.0, 0.1),
            (5.0, 1.0 / 15.0),
            (1.0, 0.5),
            (2.5, 1.0),
            (3.0, 0.0),
            (1e9, 0.5),
            (1e300, 2.0),
        ];
        for (k, alpha) in settings {
            let s = PomcpowSettings {
                k_action: k,
                alpha_action: alpha,
                k_observation: k,
                alpha_observation: alpha,
                ..PomcpowSettings::DEFAULT
            };
            let mut memo = WideningLimits::EMPTY;
            for _ in 0..2 {
                for n in (0..130u32).chain([1_000, 70_000, u32::MAX]) {
                    let limit = k * libm::pow(n as f64, alpha);
                    let (a, o) = (memo.action(&s, n), memo.observation(&s, n));
                    let near = libm::floor(limit.min(4e9)) as u32;
                    for m in [0, 1, 2, 3, 4, 7, 10, 100, 65_533, 65_534, 65_535]
                        .into_iter()
                        .chain([near.saturating_sub(1), near, near.saturating_add(1)])
                    {
                        assert_eq!(m > a, m as f64 > limit, "k {k} alpha {alpha} n {n} m {m}");
                        assert_eq!(m <= o, m as f64 <= limit, "k {k} alpha {alpha} n {n} m {m}");
                    }
                }
            }
        }
    }
}
