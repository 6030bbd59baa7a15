//! Test problems for the POMCPOW solver: Tiger, a corridor MDP, and a wide random
//! problem that exercises progressive widening.
#![allow(dead_code)]

use qipp_core::pomcpow::{random_rollout, Problem, MAX_ACTIONS};
use qipp_core::rng::{uniform_f64, uniform_index};
use rand_xoshiro::Xoshiro256PlusPlus;

// ---- Tiger (Kaelbling, Littman & Cassandra 1998) -------------------------------------

/// Where the tiger is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TigerState {
    /// Behind the left door.
    Left,
    /// Behind the right door.
    Right,
}

/// Tiger actions, in the order the solver tries them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TigerAction {
    /// Listen (-1, 85 % accurate).
    #[default]
    Listen,
    /// Open the left door.
    OpenLeft,
    /// Open the right door.
    OpenRight,
}

/// What the agent hears.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TigerObs {
    /// A growl from the left.
    HearLeft,
    /// A growl from the right.
    HearRight,
}

/// How the Tiger problem values a new leaf.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TigerLeaf {
    /// Uniform random actions to the horizon.
    RandomRollout,
    /// Zero.
    Zero,
    /// Listen to the horizon: `-(1 - gamma^d) / (1 - gamma)` (a lower bound).
    Listen,
    /// The observation-based heuristic policy: listen until the growls disagree twice
    /// more one way than the other, then open the other door.
    Heuristic,
    /// Knowing the tiger, open the other door every step: `10 (1 - gamma^d) / (1 - gamma)`
    /// (an upper bound).
    Clairvoyant,
}

/// The classic Tiger POMDP: listen -1 (accuracy 0.85), the tiger's door -100, the other
/// +10; opening a door resets the tiger uniformly and yields an uninformative growl.
pub struct Tiger {
    /// Listening accuracy.
    pub accuracy: f64,
    /// Discount.
    pub gamma: f64,
    /// Leaf estimate.
    pub leaf: TigerLeaf,
}

impl Tiger {
    /// Discount 0.95, accuracy 0.85, random rollouts.
    pub fn new() -> Self {
        Self {
            accuracy: 0.85,
            gamma: 0.95,
            leaf: TigerLeaf::RandomRollout,
        }
    }
}

fn uniform_tiger(rng: &mut Xoshiro256PlusPlus) -> TigerState {
    if uniform_index(rng, 2) == 0 {
        TigerState::Left
    } else {
        TigerState::Right
    }
}

impl Problem for Tiger {
    type State = TigerState;
    type Action = TigerAction;
    type Obs = TigerObs;

    fn discount(&self) -> f64 {
        self.gamma
    }

    fn is_terminal(&self, _: &TigerState) -> bool {
        false
    }

    fn actions(&self, _: &TigerState, out: &mut [TigerAction]) -> usize {
        let all = [
            TigerAction::Listen,
            TigerAction::OpenLeft,
            TigerAction::OpenRight,
        ];
        for (o, a) in out.iter_mut().zip(all) {
            *o = a;
        }
        all.len().min(out.len())
    }

    fn step(
        &mut self,
        s: &TigerState,
        a: TigerAction,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (TigerState, TigerObs, f64) {
        match a {
            TigerAction::Listen => {
                let correct = uniform_f64(rng) < self.accuracy;
                let o = match (s, correct) {
                    (TigerState::Left, true) | (TigerState::Right, false) => TigerObs::HearLeft,
                    _ => TigerObs::HearRight,
                };
                (*s, o, -1.0)
            }
            TigerAction::OpenLeft | TigerAction::OpenRight => {
                let eaten = matches!(
                    (a, s),
                    (TigerAction::OpenLeft, TigerState::Left)
                        | (TigerAction::OpenRight, TigerState::Right)
                );
                let r = if eaten { -100.0 } else { 10.0 };
                let sp = uniform_tiger(rng);
                let o = if uniform_index(rng, 2) == 0 {
                    TigerObs::HearLeft
                } else {
                    TigerObs::HearRight
                };
                (sp, o, r)
            }
        }
    }

    fn obs_weight(&self, _: &TigerState, a: TigerAction, sp: &TigerState, o: &TigerObs) -> f64 {
        match a {
            TigerAction::Listen => {
                let hears_true = matches!(
                    (sp, o),
                    (TigerState::Left, TigerObs::HearLeft)
                        | (TigerState::Right, TigerObs::HearRight)
                );
                if hears_true {
                    self.accuracy
                } else {
                    1.0 - self.accuracy
                }
            }
            _ => 0.5,
        }
    }

    fn estimate_value(
        &mut self,
        s: &TigerState,
        depth: usize,
        rng: &mut Xoshiro256PlusPlus,
    ) -> f64 {
        match self.leaf {
            TigerLeaf::RandomRollout => random_rollout(self, s, depth, rng),
            TigerLeaf::Zero => 0.0,
            TigerLeaf::Listen => -geometric(self.gamma, depth),
            TigerLeaf::Heuristic => {
                let mut state = *s;
                let (mut net, mut total, mut w) = (0i32, 0.0, 1.0);
                for _ in 0..depth {
                    let a = match net {
                        n if n >= 2 => TigerAction::OpenRight,
                        n if n <= -2 => TigerAction::OpenLeft,
                        _ => TigerAction::Listen,
                    };
                    let (sp, o, r) = self.step(&state, a, rng);
                    net = match (a, o) {
                        (TigerAction::Listen, TigerObs::HearLeft) => net + 1,
                        (TigerAction::Listen, TigerObs::HearRight) => net - 1,
                        _ => 0,
                    };
                    total += w * r;
                    w *= self.gamma;
                    state = sp;
                }
                total
            }
            TigerLeaf::Clairvoyant => 10.0 * geometric(self.gamma, depth),
        }
    }

    fn obs_equal(&self, a: &TigerObs, b: &TigerObs) -> bool {
        a == b
    }
}

/// `1 + g + ... + g^(d-1)`.
pub fn geometric(g: f64, d: usize) -> f64 {
    (0..d).map(|i| g.powi(i as i32)).sum()
}

/// P(tiger left) after a net `k` more left growls than right ones since the last reset
/// (the belief depends on nothing else).
pub fn tiger_belief(t: &Tiger, k: i32) -> f64 {
    1.0 / (1.0 + ((1.0 - t.accuracy) / t.accuracy).powi(k))
}

/// Exact finite-horizon Tiger values by value iteration over the reachable beliefs.
/// Every reachable belief is `tiger_belief(k)` for a net growl count `k`, so the
/// belief-space value iteration is exact on the finite set `k in -h-k0..=h+k0`.
/// Returns `V_h(b_k0)` and the action values `Q_h(b_k0, a)` in the order Listen,
/// OpenLeft, OpenRight.
pub fn tiger_exact(t: &Tiger, k0: i32, h: usize) -> (f64, [f64; 3]) {
    let g = t.gamma;
    let p = t.accuracy;
    let span = h as i32 + k0.abs() + 1;
    let idx = |k: i32| (k + span) as usize;
    let width = (2 * span + 1) as usize;
    let q_of = |v: &[f64], k: i32| -> [f64; 3] {
        let b = tiger_belief(t, k);
        let p_hl = p * b + (1.0 - p) * (1.0 - b);
        let listen = -1.0 + g * (p_hl * v[idx(k + 1)] + (1.0 - p_hl) * v[idx(k - 1)]);
        let reset = g * v[idx(0)];
        [
            listen,
            b * -100.0 + (1.0 - b) * 10.0 + reset,
            b * 10.0 + (1.0 - b) * -100.0 + reset,
        ]
    };
    // v[k] = V_{n}(b_k); k +- 1 stays inside the table for every n < h that matters.
    let mut v = vec![0.0f64; width];
    for _ in 1..h {
        let mut nv = vec![0.0f64; width];
        for k in (-span + 1)..span {
            let q = q_of(&v, k);
            nv[idx(k)] = q[0].max(q[1]).max(q[2]);
        }
        v = nv;
    }
    if h == 0 {
        return (0.0, [0.0; 3]);
    }
    let q = q_of(&v, k0);
    (q[0].max(q[1]).max(q[2]), q)
}

// ---- Corridor MDP ----------------------------------------------------------------------

/// Corridor moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Walk {
    /// One cell left (stays at 0).
    #[default]
    Left,
    /// Stay.
    Stay,
    /// One cell right.
    Right,
}

/// Cells `0..=goal`; reaching `goal` pays `+10` and ends the episode, every other step
/// costs 1; a move succeeds with probability `1 - slip` (else the agent stays). The
/// optimal first action from any cell is `Right`.
pub struct Corridor {
    /// The goal cell.
    pub goal: i32,
    /// Probability that a move fails.
    pub slip: f64,
}

impl Problem for Corridor {
    type State = i32;
    type Action = Walk;
    type Obs = ();

    fn discount(&self) -> f64 {
        0.95
    }
    fn is_terminal(&self, s: &i32) -> bool {
        *s >= self.goal
    }
    fn actions(&self, _: &i32, out: &mut [Walk]) -> usize {
        let all = [Walk::Left, Walk::Stay, Walk::Right];
        for (o, a) in out.iter_mut().zip(all) {
            *o = a;
        }
        all.len().min(out.len())
    }
    fn step(&mut self, s: &i32, a: Walk, rng: &mut Xoshiro256PlusPlus) -> (i32, (), f64) {
        let moved = uniform_f64(rng) >= self.slip;
        let sp = match (a, moved) {
            (Walk::Left, true) => (*s - 1).max(0),
            (Walk::Right, true) => *s + 1,
            _ => *s,
        };
        (sp, (), if sp >= self.goal { 10.0 } else { -1.0 })
    }
    fn obs_weight(&self, _: &i32, _: Walk, _: &i32, _: &()) -> f64 {
        1.0
    }
    fn estimate_value(&mut self, s: &i32, depth: usize, rng: &mut Xoshiro256PlusPlus) -> f64 {
        random_rollout(self, s, depth, rng)
    }
    fn obs_equal(&self, _: &(), _: &()) -> bool {
        true
    }
}

/// Exact optimal value of the corridor from cell `s` with `h` steps left (always-right
/// is optimal), by finite-horizon value iteration over cells.
pub fn corridor_exact(c: &Corridor, s: i32, h: usize) -> f64 {
    // V[h][cell]
    let n = (c.goal + 1) as usize;
    let mut v = vec![0.0f64; n];
    for _ in 0..h {
        let mut nv = vec![0.0f64; n];
        for cell in 0..c.goal {
            let value = |sp: i32, v: &[f64]| {
                if sp >= c.goal {
                    10.0
                } else {
                    -1.0 + 0.95 * v[sp as usize]
                }
            };
            let stay = value(cell, &v);
            let left = (1.0 - c.slip) * value((cell - 1).max(0), &v) + c.slip * stay;
            let right = (1.0 - c.slip) * value(cell + 1, &v) + c.slip * stay;
            nv[cell as usize] = left.max(stay).max(right);
        }
        v = nv;
    }
    v[s as usize]
}

// ---- Wide: many actions, continuous observations --------------------------------------

/// A problem with `n_actions` actions and (almost) never-repeating observations, so both
/// widening bounds bind: the state is a counter, rewards and observations are random.
pub struct Wide {
    /// Actions offered in every state (at most `MAX_ACTIONS`).
    pub n_actions: usize,
    /// Episode length (states at or past it are terminal).
    pub horizon: u32,
}

impl Problem for Wide {
    type State = u32;
    type Action = u8;
    type Obs = u64;

    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, s: &u32) -> bool {
        *s >= self.horizon
    }
    fn actions(&self, _: &u32, out: &mut [u8]) -> usize {
        let n = self.n_actions.min(out.len()).min(MAX_ACTIONS);
        for (i, o) in out.iter_mut().take(n).enumerate() {
            *o = i as u8;
        }
        n
    }
    fn step(&mut self, s: &u32, a: u8, rng: &mut Xoshiro256PlusPlus) -> (u32, u64, f64) {
        let o = rand_core::RngCore::next_u64(rng);
        let r = uniform_f64(rng) + a as f64 * 0.01;
        (*s + 1, o, r)
    }
    fn obs_weight(&self, _: &u32, _: u8, _: &u32, o: &u64) -> f64 {
        // Some variety in the weights, some zero.
        (o % 4) as f64 * 0.5
    }
    fn estimate_value(&mut self, s: &u32, depth: usize, rng: &mut Xoshiro256PlusPlus) -> f64 {
        random_rollout(self, s, depth, rng)
    }
    fn obs_equal(&self, a: &u64, b: &u64) -> bool {
        a == b
    }
}

// ---- Deferred: a problem that splits its step -----------------------------------------

/// A state of [`Deferred`]: a step counter, the step's draw and action, and whether
/// [`Problem::complete`] has run on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeferredState {
    /// Steps taken.
    pub t: u32,
    /// The draw of the step that made the state (its observation).
    pub draw: u64,
    /// The action of that step.
    pub action: u8,
    /// `complete` has run (or the state came from `step`, or is a root).
    pub done: bool,
}

/// [`Wide`]-like, with a step split in two: the reward is a function of the draw and the
/// action, computed by `complete`. Counts the calls and every misuse the solver could
/// make of an unfinished state.
pub struct Deferred {
    /// Actions offered in every state.
    pub n_actions: usize,
    /// Episode length.
    pub horizon: u32,
    /// Whether to offer `step_deferred` at all.
    pub split: bool,
    /// Calls of `step` and `complete`.
    pub steps: u32,
    /// See [`Deferred::steps`].
    pub completes: u32,
    /// Calls of `step_deferred` that gave a state.
    pub deferred: u32,
    /// Unfinished states stepped from or estimated, and finished ones completed again.
    pub misuse: u32,
}

impl Deferred {
    /// The problem with nothing counted.
    pub fn new(n_actions: usize, horizon: u32, split: bool) -> Self {
        Self {
            n_actions,
            horizon,
            split,
            steps: 0,
            completes: 0,
            deferred: 0,
            misuse: 0,
        }
    }

    fn draw(s: &DeferredState, a: u8, rng: &mut Xoshiro256PlusPlus) -> DeferredState {
        DeferredState {
            t: s.t + 1,
            draw: rand_core::RngCore::next_u64(rng),
            action: a,
            done: false,
        }
    }

    fn reward(sp: &DeferredState) -> f64 {
        (sp.draw % 1000) as f64 / 1000.0 + sp.action as f64 * 0.01
    }
}

impl Problem for Deferred {
    type State = DeferredState;
    type Action = u8;
    type Obs = u64;

    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, s: &DeferredState) -> bool {
        s.t >= self.horizon
    }
    fn actions(&self, s: &DeferredState, out: &mut [u8]) -> usize {
        let wide = Wide {
            n_actions: self.n_actions,
            horizon: self.horizon,
        };
        wide.actions(&s.t, out)
    }
    fn step(
        &mut self,
        s: &DeferredState,
        a: u8,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (DeferredState, u64, f64) {
        self.steps += 1;
        self.misuse += u32::from(!s.done);
        let sp = DeferredState {
            done: true,
            ..Self::draw(s, a, rng)
        };
        (sp, sp.draw, Self::reward(&sp))
    }
    fn step_deferred(
        &mut self,
        s: &DeferredState,
        a: u8,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Option<(DeferredState, u64)> {
        if !self.split {
            return None;
        }
        self.misuse += u32::from(!s.done);
        self.deferred += 1;
        let sp = Self::draw(s, a, rng);
        Some((sp, sp.draw))
    }
    fn complete(&mut self, sp: &mut DeferredState) -> f64 {
        self.completes += 1;
        self.misuse += u32::from(sp.done);
        sp.done = true;
        Self::reward(sp)
    }
    fn obs_weight(&self, _: &DeferredState, _: u8, _: &DeferredState, _: &u64) -> f64 {
        1.0
    }
    fn estimate_value(
        &mut self,
        s: &DeferredState,
        depth: usize,
        rng: &mut Xoshiro256PlusPlus,
    ) -> f64 {
        self.misuse += u32::from(!s.done);
        random_rollout(self, s, depth, rng)
    }
}
