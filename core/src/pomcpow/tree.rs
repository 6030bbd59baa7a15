//! The bounded search tree: three fixed-capacity arenas (action nodes, observation
//! nodes, belief particles) indexed by `u32` node ids, children and particles as
//! intrusive singly linked lists (`first` / `next`), so no node owns a `Vec`.
//!
//! The caller owns the tree (smoltcp style): [`Tree::new`] is a `const fn`, so firmware
//! can put one in a `static`, and the host can put one in a `Box`. A search resets it in
//! O(1) (only the fill counters) and leaves it readable afterwards through the
//! inspection accessors below.
//!
//! New children and particles are pushed at the front of their list, so every list runs
//! from the newest to the oldest entry; node ids grow with creation time.

use core::iter::FusedIterator;

/// "No node": the end of a linked list.
pub(crate) const NIL: u32 = u32::MAX;

/// Default action-node capacity.
pub const DEFAULT_ACTION_NODES: usize = 1024;
/// Default observation-node capacity (the root is observation node 0).
pub const DEFAULT_OBS_NODES: usize = 512;
/// Default particle capacity (the root belief is not stored here: it is the caller's
/// slice).
pub const DEFAULT_PARTICLES: usize = 1024;

/// A tree with the default capacities.
pub type DefaultTree<S, A, O> =
    Tree<S, A, O, DEFAULT_ACTION_NODES, DEFAULT_OBS_NODES, DEFAULT_PARTICLES>;

/// An action node `ha`: statistics of taking `a` after history `h`.
#[derive(Clone, Copy)]
pub(crate) struct ActionNode<A> {
    /// Running mean of the returns through this node.
    pub(crate) q: f64,
    /// Visits `N(ha)`.
    pub(crate) n: u32,
    /// Newest observation child, or `NIL`.
    pub(crate) first_obs: u32,
    /// Next (older) action child of the same parent, or `NIL`.
    pub(crate) next: u32,
    /// Number of observation children.
    pub(crate) n_obs: u32,
    /// Sum of the children's generation counts `M(hao)`.
    pub(crate) m_total: u32,
    /// The action (`None` only in unused slots).
    pub(crate) action: Option<A>,
}

impl<A> ActionNode<A> {
    /// An arena slot not yet taken: all zero bytes, so that a `static` tree goes to
    /// `.bss`. Never read: taking a slot writes [`Self::EMPTY`] (links `NIL`) first.
    const UNUSED: Self = Self {
        first_obs: 0,
        next: 0,
        ..Self::EMPTY
    };
    const EMPTY: Self = Self {
        q: 0.0,
        n: 0,
        first_obs: NIL,
        next: NIL,
        n_obs: 0,
        m_total: 0,
        action: None,
    };
}

/// An observation node `hao` (a history): its belief particles and action children.
#[derive(Clone, Copy)]
pub(crate) struct ObsNode<O> {
    /// Sum of the particle weights.
    pub(crate) weight_sum: f64,
    /// Visits `N(h)` (simulations that went on from here to an action child).
    pub(crate) n: u32,
    /// Newest action child, or `NIL`.
    pub(crate) first_action: u32,
    /// Next (older) observation child of the same parent action node, or `NIL`.
    pub(crate) next: u32,
    /// Number of action children.
    pub(crate) n_actions: u32,
    /// Generation count `M(hao)`: how often widening produced this observation.
    pub(crate) m: u32,
    /// Newest particle, or `NIL`.
    pub(crate) first_particle: u32,
    /// Number of particles.
    pub(crate) n_particles: u32,
    /// Every action `actions()` offered here is already a child: stop asking.
    pub(crate) exhausted: bool,
    /// The observation (`None` for the root and unused slots).
    pub(crate) obs: Option<O>,
}

impl<O> ObsNode<O> {
    /// A slot not yet taken (see [`ActionNode::UNUSED`]).
    const UNUSED: Self = Self {
        first_action: 0,
        next: 0,
        first_particle: 0,
        ..Self::EMPTY
    };
    const EMPTY: Self = Self {
        weight_sum: 0.0,
        n: 0,
        first_action: NIL,
        next: NIL,
        n_actions: 0,
        m: 0,
        first_particle: NIL,
        n_particles: 0,
        exhausted: false,
        obs: None,
    };
}

/// A weighted belief particle: a next state `s'` and the reward `r` that led to it.
///
/// A node's particles form a list from the newest to the oldest. Each particle keeps the
/// cumulative weight of itself and every older particle of its node (`cum`, so the
/// newest holds the node's total) and a skew-binary jump pointer (Myers 1983): `jump`
/// skips back along the list so that the particle holding a given cumulative weight is
/// found in O(log n) steps instead of a walk over the whole list.
#[derive(Clone, Copy)]
pub(crate) struct Particle<S> {
    /// `r`, or [`PENDING`]'s bits while the problem has not computed it (deferred
    /// rewards: [`super::PomcpowSettings::defer_rewards`]).
    pub(crate) reward: f64,
    /// Weight of this particle plus every older one of the same node.
    pub(crate) cum: f64,
    /// Next (older) particle of the same node, or `NIL` for the oldest.
    pub(crate) next: u32,
    /// A particle further back on the same list (the oldest points at itself).
    pub(crate) jump: u32,
    /// Position in the list: 0 for the oldest, +1 for each newer one.
    pub(crate) depth: u32,
    /// The state (`None` only in unused slots).
    pub(crate) state: Option<S>,
}

impl<S> Particle<S> {
    /// A slot not yet taken (see [`ActionNode::UNUSED`]).
    const UNUSED: Self = Self {
        next: 0,
        jump: 0,
        ..Self::EMPTY
    };
    const EMPTY: Self = Self {
        reward: 0.0,
        cum: 0.0,
        next: NIL,
        jump: NIL,
        depth: 0,
        state: None,
    };
}

/// The reward of a particle whose reward is deferred: a NaN of its own bits, never a
/// reward (a NaN reward from the problem is stored as [`f64::NAN`]). Not a field of
/// its own, so that a particle costs the same with deferred rewards as without.
const PENDING: u64 = 0x7ff4_0000_0000_0001;

/// `r` as a particle stores it (`None`: deferred).
fn stored_reward(r: Option<f64>) -> f64 {
    match r {
        None => f64::from_bits(PENDING),
        Some(r) if r.is_nan() => f64::NAN,
        Some(r) => r,
    }
}

/// A particle's stored reward as `Some(r)`, or `None` while deferred.
fn reward_of(stored: f64) -> Option<f64> {
    (stored.to_bits() != PENDING).then_some(stored)
}

/// The POMCPOW tree over states `S`, actions `A` and observations `O`, with room for
/// `ACTION_NODES` action nodes, `OBS_NODES` observation nodes (root included) and
/// `PARTICLES` belief particles.
///
/// Its size is exactly
/// `ACTION_NODES * a + OBS_NODES * o + PARTICLES * p + 16` bytes (on 32- and 64-bit
/// targets), with `a = round8(28 + size_of::<Option<A>>())`,
/// `o = round8(37 + size_of::<Option<O>>())` and
/// `p = round8(28 + size_of::<Option<S>>())` (padding to 8 for the `f64` fields), which
/// [`Tree::BYTES`] gives and `tests/pomcpow_props.rs` checks. For one-byte actions and
/// observations and states of up to 3 bytes (a = 32, o = 40, p = 32) the default
/// capacities take **86,032 bytes**; with 16-byte states (p = 56, e.g. two `f64`s) they
/// take 110,608 bytes.
pub struct Tree<S, A, O, const ACTION_NODES: usize, const OBS_NODES: usize, const PARTICLES: usize>
{
    pub(crate) actions: [ActionNode<A>; ACTION_NODES],
    pub(crate) obs: [ObsNode<O>; OBS_NODES],
    pub(crate) particles: [Particle<S>; PARTICLES],
    pub(crate) actions_used: u32,
    pub(crate) obs_used: u32,
    pub(crate) particles_used: u32,
    pub(crate) full: bool,
}

impl<S, A, O, const NA: usize, const NO: usize, const NP: usize> Default
    for Tree<S, A, O, NA, NO, NP>
where
    S: Copy,
    A: Copy,
    O: Copy,
{
    fn default() -> Self {
        Self::new()
    }
}

impl<S, A, O, const NA: usize, const NO: usize, const NP: usize> Tree<S, A, O, NA, NO, NP>
where
    S: Copy,
    A: Copy,
    O: Copy,
{
    /// `core::mem::size_of` of this tree, in bytes.
    pub const BYTES: usize = core::mem::size_of::<Self>();

    /// An empty tree (no root yet; a search creates it). `const`, so it can initialise
    /// a `static`; its bytes are all zero, so that static costs no flash.
    pub const fn new() -> Self {
        Self {
            actions: [ActionNode::UNUSED; NA],
            obs: [ObsNode::UNUSED; NO],
            particles: [Particle::UNUSED; NP],
            actions_used: 0,
            obs_used: 0,
            particles_used: 0,
            full: false,
        }
    }

    /// Whether every capacity is at least 1 and below `u32::MAX` (ids are `u32`, with
    /// `u32::MAX` reserved for "none").
    pub(crate) const fn capacities_ok() -> bool {
        let max = NIL as usize;
        NA >= 1 && NO >= 1 && NP >= 1 && NA < max && NO < max && NP < max
    }

    /// Empties the tree and creates the root (observation node 0). False only when the
    /// observation arena has no room for it.
    pub(crate) fn reset(&mut self) -> bool {
        self.actions_used = 0;
        self.obs_used = 0;
        self.particles_used = 0;
        self.full = false;
        match self.obs.get_mut(0) {
            Some(root) => {
                *root = ObsNode::EMPTY;
                self.obs_used = 1;
                true
            }
            None => false,
        }
    }

    // Counters below (`*_used`, `n_actions`, `n_obs`, `n_particles`, `depth`) only grow
    // when a slot is taken, so they stay below their capacity, which `capacities_ok`
    // (checked by `Pomcpow::new`) keeps below `u32::MAX`: the `+= 1`s cannot overflow.

    pub(crate) fn anode(&self, id: u32) -> Option<&ActionNode<A>> {
        self.actions.get(id as usize)
    }

    pub(crate) fn anode_mut(&mut self, id: u32) -> Option<&mut ActionNode<A>> {
        self.actions.get_mut(id as usize)
    }

    pub(crate) fn onode(&self, id: u32) -> Option<&ObsNode<O>> {
        self.obs.get(id as usize)
    }

    pub(crate) fn onode_mut(&mut self, id: u32) -> Option<&mut ObsNode<O>> {
        self.obs.get_mut(id as usize)
    }

    /// Adds action child `a` to observation node `h`. `None` (and the full flag) when
    /// the action arena is full.
    pub(crate) fn add_action(&mut self, h: u32, a: A) -> Option<u32> {
        let id = self.actions_used;
        let old_first = self.onode(h)?.first_action;
        let Some(slot) = self.actions.get_mut(id as usize) else {
            self.full = true;
            return None;
        };
        *slot = ActionNode {
            action: Some(a),
            next: old_first,
            ..ActionNode::EMPTY
        };
        self.actions_used += 1;
        if let Some(parent) = self.onode_mut(h) {
            parent.first_action = id;
            parent.n_actions += 1;
        }
        Some(id)
    }

    /// Adds observation child `o` of action node `ha`, with count `M = 1` and its first
    /// particle. `None` (and the full flag) when either arena is full; then nothing is
    /// added.
    pub(crate) fn add_obs(&mut self, ha: u32, o: O, s: S, r: f64, w: f64) -> Option<u32> {
        let r = Some(r);
        let id = self.obs_used;
        let pid = self.particles_used;
        let old_first = self.anode(ha)?.first_obs;
        if id as usize >= NO || pid as usize >= NP {
            self.full = true;
            return None;
        }
        let slot = self.obs.get_mut(id as usize)?;
        *slot = ObsNode {
            next: old_first,
            m: 1,
            obs: Some(o),
            ..ObsNode::EMPTY
        };
        self.obs_used += 1;
        self.push_particle(id, s, r, w);
        if let Some(parent) = self.anode_mut(ha) {
            parent.first_obs = id;
            parent.n_obs += 1;
            parent.m_total = parent.m_total.saturating_add(1);
        }
        Some(id)
    }

    /// Appends particle `(s, r)` with weight `w` to observation node `h` (`r` `None`:
    /// deferred, see [`Tree::complete_particle`]). False (and the full flag) when the
    /// particle arena is full. O(1).
    pub(crate) fn push_particle(&mut self, h: u32, s: S, r: Option<f64>, w: f64) -> bool {
        let id = self.particles_used;
        if id as usize >= NP {
            self.full = true;
            return false;
        }
        let Some(node) = self.obs.get(h as usize) else {
            return false;
        };
        let prev = node.first_particle;
        // Skew-binary jump pointer: if `prev`'s jump and its jump's jump cover equal
        // spans, jump over both; else jump to `prev`. The oldest particle jumps to itself.
        let (jump, depth, cum_prev) = match self.particles.get(prev as usize) {
            None => (id, 0, 0.0),
            Some(p) => {
                let j1 = self.particles.get(p.jump as usize);
                let j2 = j1.and_then(|j| self.particles.get(j.jump as usize));
                let jump = match (j1, j2) {
                    (Some(j1), Some(j2))
                        if p.depth.wrapping_sub(j1.depth) == j1.depth.wrapping_sub(j2.depth) =>
                    {
                        j1.jump
                    }
                    _ => prev,
                };
                (jump, p.depth + 1, p.cum)
            }
        };
        let cum = cum_prev + w;
        let Some(slot) = self.particles.get_mut(id as usize) else {
            self.full = true;
            return false;
        };
        *slot = Particle {
            reward: stored_reward(r),
            cum,
            next: prev,
            jump,
            depth,
            state: Some(s),
        };
        self.particles_used += 1;
        if let Some(node) = self.obs.get_mut(h as usize) {
            node.first_particle = id;
            node.n_particles += 1;
            node.weight_sum = cum;
        }
        true
    }

    /// Draws a particle of `h` with probability proportional to its weight, given `u`
    /// uniform in `[0, 1)`: the particle `p` with `cum(next(p)) <= u * total < cum(p)`,
    /// found along the jump pointers in O(log particles of `h`). `None` when `h` has no
    /// particle or its weights do not sum to a positive finite number. Gives the
    /// particle's id, state and reward (`None` while deferred).
    pub(crate) fn sample_particle(&self, h: u32, u: f64) -> Option<(u32, S, Option<f64>)> {
        let node = self.onode(h)?;
        let total = node.weight_sum;
        if !(total.is_finite() && total > 0.0) {
            return None;
        }
        let target = u * total;
        let above = |id: u32| {
            self.particles
                .get(id as usize)
                .is_some_and(|p| p.cum > target)
        };
        let mut id = node.first_particle;
        // `cum` never grows from a particle to an older one, so `above` holds on a
        // prefix of the list: move to the last particle of that prefix. Each step goes
        // strictly back (`jump` and `next` both point to older particles; the oldest's
        // jump is itself and its `next` is NIL), so `NP` steps bound the loop even on a
        // corrupt list; on a sound one it takes O(log n).
        for _ in 0..NP {
            let p = self.particles.get(id as usize)?;
            if p.jump != id && above(p.jump) {
                id = p.jump;
            } else if above(p.next) {
                id = p.next;
            } else {
                break;
            }
        }
        let p = self.particles.get(id as usize)?;
        Some((id, p.state?, reward_of(p.reward)))
    }

    /// Sets the state and reward of particle `id` whose reward was deferred (the
    /// problem has now computed both). False if `id` is not a used particle.
    pub(crate) fn complete_particle(&mut self, id: u32, s: S, r: f64) -> bool {
        if id >= self.particles_used {
            return false;
        }
        let Some(p) = self.particles.get_mut(id as usize) else {
            return false;
        };
        p.state = Some(s);
        p.reward = stored_reward(Some(r));
        true
    }

    fn particle_list(&self, first: u32) -> ParticleLinks<'_, S> {
        ParticleLinks {
            particles: &self.particles,
            next: first,
            budget: NP,
        }
    }

    // ---- read-only inspection -------------------------------------------------------

    /// Id of the root observation node (always 0).
    pub const ROOT: usize = 0;

    /// Action nodes in use.
    pub fn action_nodes_used(&self) -> usize {
        self.actions_used as usize
    }

    /// Observation nodes in use (the root included).
    pub fn obs_nodes_used(&self) -> usize {
        self.obs_used as usize
    }

    /// Particles in use.
    pub fn particles_used(&self) -> usize {
        self.particles_used as usize
    }

    /// Whether the last search wanted a node or particle it had no room for.
    pub fn is_full(&self) -> bool {
        self.full
    }

    /// Action node `id`, if in use.
    pub fn action_node(&self, id: usize) -> Option<ActionNodeInfo<A>> {
        if id >= self.action_nodes_used() {
            return None;
        }
        let n = self.actions.get(id)?;
        Some(ActionNodeInfo {
            action: n.action?,
            visits: n.n,
            q: n.q,
            children: n.n_obs,
            generated: n.m_total,
        })
    }

    /// Observation node `id`, if in use (`id` 0 is the root).
    pub fn obs_node(&self, id: usize) -> Option<ObsNodeInfo<O>> {
        if id >= self.obs_nodes_used() {
            return None;
        }
        let n = self.obs.get(id)?;
        Some(ObsNodeInfo {
            obs: n.obs,
            visits: n.n,
            children: n.n_actions,
            generated: n.m,
            particles: n.n_particles,
            weight_sum: n.weight_sum,
        })
    }

    /// Ids of the action children of observation node `id`, newest first (empty if `id`
    /// is not in use).
    pub fn action_children(&self, id: usize) -> ActionChildren<'_, A> {
        let first = match self.obs_node(id) {
            Some(_) => self.obs.get(id).map_or(NIL, |n| n.first_action),
            None => NIL,
        };
        ActionChildren {
            nodes: &self.actions,
            next: first,
            budget: NA,
        }
    }

    /// Ids of the observation children of action node `id`, newest first.
    pub fn obs_children(&self, id: usize) -> ObsChildren<'_, O> {
        let first = match self.action_node(id) {
            Some(_) => self.actions.get(id).map_or(NIL, |n| n.first_obs),
            None => NIL,
        };
        ObsChildren {
            nodes: &self.obs,
            next: first,
            budget: NO,
        }
    }

    /// The particles `(state, reward, weight)` of observation node `id`, newest first;
    /// the reward is NaN for a particle whose reward was deferred and never needed
    /// (its state is then as the problem's `step_deferred` left it). The weight is
    /// recovered as the difference of cumulative sums, so it may differ
    /// from the stored weight in the last bits.
    pub fn particles(&self, id: usize) -> Particles<'_, S> {
        let first = match self.obs_node(id) {
            Some(_) => self.obs.get(id).map_or(NIL, |n| n.first_particle),
            None => NIL,
        };
        Particles {
            links: self.particle_list(first),
        }
    }
}

/// What [`Tree::action_node`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionNodeInfo<A> {
    /// The action.
    pub action: A,
    /// Visits `N(ha)`.
    pub visits: u32,
    /// Mean return `Q(ha)`.
    pub q: f64,
    /// Observation children.
    pub children: u32,
    /// Sum of the children's generation counts.
    pub generated: u32,
}

/// What [`Tree::obs_node`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsNodeInfo<O> {
    /// The observation (`None` for the root).
    pub obs: Option<O>,
    /// Visits `N(h)`.
    pub visits: u32,
    /// Action children.
    pub children: u32,
    /// Generation count `M(hao)` (0 for the root).
    pub generated: u32,
    /// Belief particles stored.
    pub particles: u32,
    /// Sum of their weights.
    pub weight_sum: f64,
}

/// Iterator over the action children of an observation node ([`Tree::action_children`]).
pub struct ActionChildren<'a, A> {
    nodes: &'a [ActionNode<A>],
    next: u32,
    budget: usize,
}

impl<A> Iterator for ActionChildren<'_, A> {
    type Item = usize;
    fn next(&mut self) -> Option<usize> {
        // `budget` bounds the walk by the arena size even if a list were corrupt.
        self.budget = self.budget.checked_sub(1)?;
        let id = self.next;
        let node = self.nodes.get(id as usize)?;
        self.next = node.next;
        Some(id as usize)
    }
}

impl<A> FusedIterator for ActionChildren<'_, A> {}

/// Iterator over the observation children of an action node ([`Tree::obs_children`]).
pub struct ObsChildren<'a, O> {
    nodes: &'a [ObsNode<O>],
    next: u32,
    budget: usize,
}

impl<O> Iterator for ObsChildren<'_, O> {
    type Item = usize;
    fn next(&mut self) -> Option<usize> {
        self.budget = self.budget.checked_sub(1)?;
        let id = self.next;
        let node = self.nodes.get(id as usize)?;
        self.next = node.next;
        Some(id as usize)
    }
}

impl<O> FusedIterator for ObsChildren<'_, O> {}

/// Walks a particle list.
pub(crate) struct ParticleLinks<'a, S> {
    particles: &'a [Particle<S>],
    next: u32,
    budget: usize,
}

impl<'a, S> Iterator for ParticleLinks<'a, S> {
    type Item = &'a Particle<S>;
    fn next(&mut self) -> Option<&'a Particle<S>> {
        self.budget = self.budget.checked_sub(1)?;
        let p = self.particles.get(self.next as usize)?;
        self.next = p.next;
        Some(p)
    }
}

/// Iterator over the particles `(state, reward, weight)` of an observation node
/// ([`Tree::particles`]).
pub struct Particles<'a, S> {
    links: ParticleLinks<'a, S>,
}

impl<S: Copy> Iterator for Particles<'_, S> {
    type Item = (S, f64, f64);
    fn next(&mut self) -> Option<(S, f64, f64)> {
        let p = self.links.next()?;
        let older = self
            .links
            .particles
            .get(p.next as usize)
            .map_or(0.0, |q| q.cum);
        Some((
            p.state?,
            reward_of(p.reward).unwrap_or(f64::NAN),
            p.cum - older,
        ))
    }
}

/// Internal child walks used by the search (same bounds as the public iterators).
impl<S, A, O, const NA: usize, const NO: usize, const NP: usize> Tree<S, A, O, NA, NO, NP>
where
    S: Copy,
    A: Copy,
    O: Copy,
{
    pub(crate) fn action_links(&self, h: u32) -> ActionChildren<'_, A> {
        ActionChildren {
            nodes: &self.actions,
            next: self.onode(h).map_or(NIL, |n| n.first_action),
            budget: NA,
        }
    }

    pub(crate) fn obs_links(&self, ha: u32) -> ObsChildren<'_, O> {
        ObsChildren {
            nodes: &self.obs,
            next: self.anode(ha).map_or(NIL, |n| n.first_obs),
            budget: NO,
        }
    }
}

#[cfg(test)]
mod tests {

    /// A deferred reward is told apart from every reward the problem can give, NaN
    /// included (stored as `f64::NAN`, even one with the marker's own bits).
    #[test]
    fn deferred_reward_marker_is_no_reward() {
        assert_eq!(reward_of(stored_reward(None)), None);
        for r in [0.0, -1.5, f64::INFINITY, f64::NAN, f64::from_bits(PENDING)] {
            let back = reward_of(stored_reward(Some(r)));
            assert!(
                back.is_some_and(|b| b == r || (b.is_nan() && r.is_nan())),
                "{r}"
            );
        }
    }

    extern crate std;
    use super::*;
    use std::vec::Vec;

    /// The particle found along the jump pointers is the one a linear walk finds, for
    /// lists of every length up to 300 and many targets, including zero-weight runs.
    #[test]
    fn jump_pointer_draw_matches_a_linear_walk() {
        let mut tree: Tree<u32, u8, u8, 1, 2, 300> = Tree::new();
        assert!(tree.reset());
        // A second observation node so that two lists interleave in the arena.
        tree.obs_used = 2;
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for i in 0..300u32 {
            let h = (next() % 2) as u32;
            let w = match next() % 4 {
                0 => 0.0,
                k => k as f64 * 0.25,
            };
            assert!(tree.push_particle(h, i, Some(0.0), w));
            for node in 0..2u32 {
                let total = tree.onode(node).map_or(0.0, |n| n.weight_sum);
                for _ in 0..20 {
                    let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
                    let got = tree.sample_particle(node, u).map(|p| p.1);
                    // Linear reference: oldest first, the first whose running sum
                    // exceeds the target.
                    let mut list: Vec<_> = tree
                        .particle_list(tree.onode(node).map_or(NIL, |n| n.first_particle))
                        .map(|p| (p.state, p.cum))
                        .collect();
                    list.reverse();
                    let want = if total > 0.0 {
                        list.iter()
                            .find(|p| p.1 > u * total)
                            .map(|p| p.0.unwrap_or(0))
                    } else {
                        None
                    };
                    assert_eq!(got, want, "node {node}, {} particles, u {u}", list.len());
                }
            }
        }
        // A full arena refuses the next particle and says so.
        assert!(!tree.push_particle(0, 0, Some(0.0), 1.0));
        assert!(tree.is_full());
    }

    /// Jumps halve the distance: a draw from a 4,000-particle list takes few steps.
    #[test]
    fn jump_pointers_are_logarithmic() {
        let mut tree: Tree<u32, u8, u8, 1, 1, 4000> = Tree::new();
        assert!(tree.reset());
        for i in 0..4000 {
            assert!(tree.push_particle(0, i, Some(0.0), 1.0));
        }
        // Count steps of the search for the oldest particle (the longest path).
        let target = 0.5;
        let mut id = tree.obs[0].first_particle;
        let mut steps = 0;
        loop {
            let p = tree.particles[id as usize];
            let above = |j: u32| {
                tree.particles
                    .get(j as usize)
                    .is_some_and(|q| q.cum > target)
            };
            if p.jump != id && above(p.jump) {
                id = p.jump;
            } else if above(p.next) {
                id = p.next;
            } else {
                break;
            }
            steps += 1;
        }
        assert_eq!(tree.particles[id as usize].state, Some(0));
        assert!(steps <= 3 * 12, "{steps} steps for 4,000 particles");
        assert_eq!(tree.sample_particle(0, 0.0).map(|p| p.1), Some(0));
        assert_eq!(tree.sample_particle(0, 0.99999).map(|p| p.1), Some(3999));
    }
}
