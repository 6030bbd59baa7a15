//! An unbounded POMCPOW (Sunberg & Kochenderfer, 2018): the reference for the core's
//! bounded solver ([`qipp_core::pomcpow::Pomcpow`]), written from POMCPOW.jl's
//! `solver2.jl` over `Vec`s that grow without limit.
//!
//! It is generic over the same [`Problem`] trait and reads the same
//! [`PomcpowSettings`]: action progressive widening (a new action child while
//! `#children(h) <= k_a N(h)^alpha_a`), UCB1 `Q + c sqrt(ln N(h) / N(ha))` with Q
//! optionally divided by the range of rewards seen, observation progressive widening
//! (`#children(ha) <= k_o N(ha)^alpha_o`, with `check_repeat_obs`), a new observation
//! child valued by [`Problem::estimate_value`], otherwise a child drawn by count whose
//! belief takes the fresh particle with weight [`Problem::obs_weight`] and from which a
//! particle is drawn by weight, and the final criterion (MaxQ or MaxVisits).
//!
//! Where POMCPOW.jl leaves a choice open (random tie-breaks, a random next action) this
//! solver makes the core's deterministic choice, and it consumes the caller's RNG in
//! the same order: actions are tried in the problem's order, ties go to the child made
//! first, observation children are drawn by count walking from the newest, particles
//! by cumulative weight from the oldest. So on a problem where the bounded tree never
//! fills, the two solvers return the same plan bit for bit (a test checks it), and any
//! difference between the bounded core and the reference configuration comes from the
//! problem, not the search.
//!
//! The only randomness is the caller's `Xoshiro256PlusPlus`.

use qipp_core::pomcpow::{
    BadSetting, FinalCriterion, Plan, PomcpowSettings, Problem, SearchError, MAX_ACTIONS,
};
use qipp_core::rng::{uniform_f64, uniform_index};
use rand_xoshiro::Xoshiro256PlusPlus;

/// An action node `ha`.
#[derive(Debug, Clone)]
pub struct ActionNode<A> {
    /// The action.
    pub action: A,
    /// Visits `N(ha)`.
    pub n: u32,
    /// Mean discounted return of the simulations through it.
    pub q: f64,
    /// Observation children, in creation order.
    pub children: Vec<usize>,
    /// Observations generated here (`sum M(hao)`), repeats included.
    pub generated: u32,
}

/// An observation node `hao` (or the root).
#[derive(Debug, Clone)]
pub struct ObsNode<S, O> {
    /// The observation labelling it (`None` at the root).
    pub obs: Option<O>,
    /// Visits `N(h)`.
    pub n: u32,
    /// `M(hao)`: how often this observation was generated.
    pub m: u32,
    /// Action children, in creation order.
    pub children: Vec<usize>,
    /// Every action of the problem is a child already.
    pub exhausted: bool,
    /// Belief particles `(state, reward of the step into it)`, in creation order.
    pub particles: Vec<(S, f64)>,
    /// Running sums of the particles' weights (`cum[i] = w_0 + ... + w_i`).
    pub cum: Vec<f64>,
}

/// The search tree: two growing arenas. Kept between searches only to reuse their
/// allocations and for inspection.
#[derive(Debug, Clone)]
pub struct RefTree<S, A, O> {
    /// Action nodes.
    pub actions: Vec<ActionNode<A>>,
    /// Observation nodes; index 0 is the root.
    pub obs: Vec<ObsNode<S, O>>,
}

impl<S, A, O> Default for RefTree<S, A, O> {
    fn default() -> Self {
        Self {
            actions: Vec::new(),
            obs: Vec::new(),
        }
    }
}

impl<S, A, O> RefTree<S, A, O> {
    fn reset(&mut self) {
        self.actions.clear();
        self.obs.clear();
        self.obs.push(ObsNode {
            obs: None,
            n: 0,
            m: 0,
            children: Vec::new(),
            exhausted: false,
            particles: Vec::new(),
            cum: Vec::new(),
        });
    }

    /// Particles held over all observation nodes.
    pub fn particles(&self) -> usize {
        self.obs.iter().map(|o| o.particles.len()).sum()
    }
}

/// The unbounded planner: settings plus the tree of the last search.
#[derive(Debug, Clone)]
pub struct RefPomcpow<S, A, O> {
    settings: PomcpowSettings,
    tree: RefTree<S, A, O>,
}

impl<S: Copy, A: Copy + PartialEq + Default, O: Copy> RefPomcpow<S, A, O> {
    /// A planner with `settings` (checked as the core checks them; `max_depth` is
    /// capped by the core's `MAX_DEPTH` for the same reason: the same settings must be
    /// valid for both).
    pub fn new(settings: PomcpowSettings) -> Result<Self, SearchError> {
        settings.validate().map_err(SearchError::BadSettings)?;
        Ok(Self {
            settings,
            tree: RefTree::default(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &PomcpowSettings {
        &self.settings
    }

    /// The tree of the last search.
    pub fn tree(&self) -> &RefTree<S, A, O> {
        &self.tree
    }

    /// Searches from equally weighted `root_particles` and returns the chosen root
    /// action. `tree_full` is always false; the node counts are those of the grown tree.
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
        self.tree.reset();
        let mut search = Search {
            settings: self.settings,
            tree: &mut self.tree,
            problem,
            rng,
            gamma,
            r_min: f64::INFINITY,
            r_max: f64::NEG_INFINITY,
        };
        let mut queries_run = 0u32;
        for _ in 0..self.settings.tree_queries {
            let i = match root_particles.len() {
                1 => 0,
                n => uniform_index(search.rng, n),
            };
            let s = root_particles[i];
            if search.problem.is_terminal(&s) {
                continue;
            }
            search.simulate(0, s, self.settings.max_depth);
            queries_run += 1;
        }
        let tree = &self.tree;
        let root = &tree.obs[0];
        let any_visited = root.children.iter().any(|&c| tree.actions[c].n > 0);
        let mut best: Option<(usize, f64)> = None;
        for &c in &root.children {
            let node = &tree.actions[c];
            if any_visited && node.n == 0 {
                continue;
            }
            let v = match self.settings.final_criterion {
                FinalCriterion::MaxQ => node.q,
                FinalCriterion::MaxVisits => node.n as f64,
            };
            let v = if v.is_nan() { f64::NEG_INFINITY } else { v };
            // Strictly greater: ties go to the child made first.
            if best.is_none_or(|(_, bv)| v > bv) {
                best = Some((c, v));
            }
        }
        let (best, _) = best.ok_or(SearchError::NoActions)?;
        let node = &tree.actions[best];
        Ok(Plan {
            action: node.action,
            q: node.q,
            visits: node.n,
            tree_full: false,
            action_nodes: tree.actions.len(),
            obs_nodes: tree.obs.len(),
            particles: tree.particles(),
            queries_run,
        })
    }
}

struct Search<'a, P: Problem> {
    settings: PomcpowSettings,
    tree: &'a mut RefTree<P::State, P::Action, P::Obs>,
    problem: &'a mut P,
    rng: &'a mut Xoshiro256PlusPlus,
    gamma: f64,
    r_min: f64,
    r_max: f64,
}

impl<P: Problem> Search<'_, P> {
    fn leaf_value(&mut self, s: &P::State, d: usize) -> f64 {
        if d == 0 || self.problem.is_terminal(s) {
            0.0
        } else {
            self.problem.estimate_value(s, d, self.rng)
        }
    }

    /// Action progressive widening; false when `s` has no actions (a dead end).
    fn widen_actions(&mut self, h: usize, s: &P::State) -> bool {
        let node = &self.tree.obs[h];
        if node.exhausted {
            return true;
        }
        let limit = self.settings.k_action * (node.n as f64).powf(self.settings.alpha_action);
        if node.children.len() as f64 > limit {
            return true;
        }
        let mut buf = [P::Action::default(); MAX_ACTIONS];
        let n = self.problem.actions(s, &mut buf).min(MAX_ACTIONS);
        if n == 0 {
            return false;
        }
        let tree = &*self.tree;
        let is_child = |a: &P::Action| node.children.iter().any(|&c| tree.actions[c].action == *a);
        // The action at index `#children` when it is untried (the usual case: the same
        // list every visit), else the first untried one.
        let offered = &buf[..n];
        let next = match offered.get(node.children.len()) {
            Some(a) if !is_child(a) => Some(*a),
            _ => offered.iter().find(|a| !is_child(a)).copied(),
        };
        match next {
            Some(a) => {
                let id = self.tree.actions.len();
                self.tree.actions.push(ActionNode {
                    action: a,
                    n: 0,
                    q: 0.0,
                    children: Vec::new(),
                    generated: 0,
                });
                self.tree.obs[h].children.push(id);
            }
            None => self.tree.obs[h].exhausted = true,
        }
        true
    }

    /// UCB1 over the action children of `h`; unvisited children first, ties to the
    /// child made first.
    fn select_ucb(&self, h: usize) -> Option<usize> {
        let node = &self.tree.obs[h];
        let range = self.r_max - self.r_min;
        let scale = if self.settings.normalise_ucb && range.is_finite() && range > 0.0 {
            1.0 / range
        } else {
            1.0
        };
        let ln_n = (node.n as f64).ln();
        let mut best: Option<(usize, f64)> = None;
        for &c in &node.children {
            let a = &self.tree.actions[c];
            let v = if a.n == 0 {
                f64::INFINITY
            } else {
                a.q * scale + self.settings.ucb_c * (ln_n / a.n as f64).sqrt()
            };
            let v = if v.is_nan() { f64::NEG_INFINITY } else { v };
            if best.is_none_or(|(_, bv)| v > bv) {
                best = Some((c, v));
            }
        }
        best.map(|(c, _)| c)
    }

    fn simulate(&mut self, h: usize, s: P::State, d: usize) -> f64 {
        if d == 0 || self.problem.is_terminal(&s) {
            return 0.0;
        }
        if !self.widen_actions(h, &s) {
            return 0.0;
        }
        let Some(ha) = self.select_ucb(h) else {
            return self.leaf_value(&s, d);
        };
        let a = self.tree.actions[ha].action;
        let (sp, o, r) = self.problem.step(&s, a, self.rng);
        if r.is_finite() {
            self.r_min = self.r_min.min(r);
            self.r_max = self.r_max.max(r);
        }

        // Observation progressive widening.
        let mut new_child = false;
        let node = &self.tree.actions[ha];
        let limit =
            self.settings.k_observation * (node.n as f64).powf(self.settings.alpha_observation);
        if node.children.len() as f64 <= limit {
            let repeat = if self.settings.check_repeat_obs {
                node.children.iter().copied().find(|&c| {
                    self.tree.obs[c]
                        .obs
                        .as_ref()
                        .is_some_and(|label| self.problem.obs_equal(label, &o))
                })
            } else {
                None
            };
            match repeat {
                Some(c) => {
                    // Only the count grows; the child to descend is drawn by count below.
                    self.tree.obs[c].m += 1;
                    self.tree.actions[ha].generated += 1;
                }
                None => {
                    let w = clean_weight(self.problem.obs_weight(&s, a, &sp, &o));
                    let id = self.tree.obs.len();
                    // The first particle is kept even at weight 0 (it is then never
                    // drawn), as in the core.
                    self.tree.obs.push(ObsNode {
                        obs: Some(o),
                        n: 0,
                        m: 1,
                        children: Vec::new(),
                        exhausted: false,
                        particles: vec![(sp, r)],
                        cum: vec![w],
                    });
                    let parent = &mut self.tree.actions[ha];
                    parent.children.push(id);
                    parent.generated += 1;
                    new_child = true;
                }
            }
        }

        let ret = if new_child {
            r + self.gamma * self.leaf_value(&sp, d - 1)
        } else {
            match self.sample_obs_child(ha) {
                None => r + self.gamma * self.leaf_value(&sp, d - 1),
                Some(hao) => {
                    let (sp2, r2) = self.add_and_draw(hao, &s, a, sp, r);
                    r2 + self.gamma * self.simulate(hao, sp2, d - 1)
                }
            }
        };

        let node = &mut self.tree.actions[ha];
        node.n = node.n.saturating_add(1);
        node.q += (ret - node.q) / node.n as f64;
        let parent = &mut self.tree.obs[h];
        parent.n = parent.n.saturating_add(1);
        ret
    }

    /// An observation child of `ha` drawn with probability `M(hao) / sum M`.
    fn sample_obs_child(&mut self, ha: usize) -> Option<usize> {
        let node = &self.tree.actions[ha];
        if node.generated == 0 {
            return None;
        }
        let mut k = uniform_index(self.rng, node.generated as usize) as u64;
        let mut last = None;
        // Newest first, as the core's linked lists run.
        for &c in node.children.iter().rev() {
            let m = self.tree.obs[c].m as u64;
            last = Some(c);
            if k < m {
                return last;
            }
            k -= m;
        }
        last
    }

    /// Adds `(sp, r)` to the belief of `hao` with weight `Z(o_hao | s, a, sp)` and draws
    /// a particle by weight (the fresh sample when no weight is usable).
    fn add_and_draw(
        &mut self,
        hao: usize,
        s: &P::State,
        a: P::Action,
        sp: P::State,
        r: f64,
    ) -> (P::State, f64) {
        let w = match self.tree.obs[hao].obs.as_ref() {
            Some(label) => clean_weight(self.problem.obs_weight(s, a, &sp, label)),
            None => 0.0,
        };
        let node = &mut self.tree.obs[hao];
        if w > 0.0 {
            let total = node.cum.last().copied().unwrap_or(0.0);
            node.particles.push((sp, r));
            node.cum.push(total + w);
        }
        let u = uniform_f64(self.rng);
        let total = node.cum.last().copied().unwrap_or(0.0);
        if !(total.is_finite() && total > 0.0) {
            return (sp, r);
        }
        let target = u * total;
        // The oldest particle whose running sum exceeds the target.
        let i = node.cum.partition_point(|&c| c <= target);
        node.particles
            .get(i)
            .or(node.particles.last())
            .copied()
            .unwrap_or((sp, r))
    }
}

/// Negative, NaN and infinite weights become 0.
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
    use qipp_core::pomcpow::{random_rollout, Pomcpow, Tree};
    use rand_core::SeedableRng;

    /// A noisy corridor POMDP with a discrete observation: cells 0..=8, goal 8 pays 10,
    /// each step costs 1, a move slips with probability 0.2, and the observation is
    /// whether the drone is in the right half (correct with probability 0.8).
    struct Slippery;

    impl Problem for Slippery {
        type State = i8;
        type Action = i8;
        type Obs = bool;
        fn discount(&self) -> f64 {
            0.95
        }
        fn is_terminal(&self, s: &i8) -> bool {
            *s >= 8
        }
        fn actions(&self, _: &i8, out: &mut [i8]) -> usize {
            out[0] = 1;
            out[1] = -1;
            2
        }
        fn step(&mut self, s: &i8, a: i8, rng: &mut Xoshiro256PlusPlus) -> (i8, bool, f64) {
            let slip = uniform_f64(rng) < 0.2;
            let sp = (*s + if slip { -a } else { a }).clamp(0, 8);
            let right = sp >= 4;
            let o = if uniform_f64(rng) < 0.8 {
                right
            } else {
                !right
            };
            (sp, o, if sp >= 8 { 10.0 } else { -1.0 })
        }
        fn obs_weight(&self, _: &i8, _: i8, sp: &i8, o: &bool) -> f64 {
            if (*sp >= 4) == *o {
                0.8
            } else {
                0.2
            }
        }
        fn obs_equal(&self, a: &bool, b: &bool) -> bool {
            a == b
        }
        fn estimate_value(&mut self, s: &i8, depth: usize, rng: &mut Xoshiro256PlusPlus) -> f64 {
            random_rollout(self, s, depth, rng)
        }
    }

    #[test]
    fn matches_the_bounded_solver_bit_for_bit_when_the_tree_has_room() {
        for (seed, queries) in [(1u64, 50u32), (2, 200), (3, 400)] {
            let settings = PomcpowSettings {
                tree_queries: queries,
                max_depth: 6,
                ..PomcpowSettings::DEFAULT
            };
            let particles = [1i8, 2, 3];
            let mut tree: Box<Tree<i8, i8, bool, 2048, 2048, 2048>> = Box::default();
            let mut bounded = Pomcpow::new(settings, &mut tree).unwrap();
            let a = bounded
                .plan(
                    &mut Slippery,
                    &particles,
                    &mut Xoshiro256PlusPlus::seed_from_u64(seed),
                )
                .unwrap();
            assert!(!a.tree_full);
            let mut reference = RefPomcpow::new(settings).unwrap();
            let b = reference
                .plan(
                    &mut Slippery,
                    &particles,
                    &mut Xoshiro256PlusPlus::seed_from_u64(seed),
                )
                .unwrap();
            assert_eq!(a.action, b.action);
            assert_eq!(a.q.to_bits(), b.q.to_bits(), "seed {seed}");
            assert_eq!(
                (
                    a.visits,
                    a.action_nodes,
                    a.obs_nodes,
                    a.particles,
                    a.queries_run
                ),
                (
                    b.visits,
                    b.action_nodes,
                    b.obs_nodes,
                    b.particles,
                    b.queries_run
                )
            );
        }
    }

    #[test]
    fn keeps_growing_where_the_bounded_tree_is_full() {
        let settings = PomcpowSettings {
            tree_queries: 3000,
            max_depth: 6,
            ..PomcpowSettings::DEFAULT
        };
        let mut reference = RefPomcpow::new(settings).unwrap();
        let plan = reference
            .plan(
                &mut Slippery,
                &[3],
                &mut Xoshiro256PlusPlus::seed_from_u64(9),
            )
            .unwrap();
        assert_eq!(plan.action, 1);
        assert!(plan.particles > 1024, "{plan:?}");
        assert_eq!(plan.queries_run, 3000);
    }

    #[test]
    fn rejects_what_the_core_rejects() {
        let bad = PomcpowSettings {
            tree_queries: 0,
            ..PomcpowSettings::DEFAULT
        };
        assert!(RefPomcpow::<i8, i8, bool>::new(bad).is_err());
        let mut p = RefPomcpow::new(PomcpowSettings::DEFAULT).unwrap();
        let e = p.plan(
            &mut Slippery,
            &[8],
            &mut Xoshiro256PlusPlus::seed_from_u64(1),
        );
        assert_eq!(e.unwrap_err(), SearchError::AllTerminal);
    }
}
