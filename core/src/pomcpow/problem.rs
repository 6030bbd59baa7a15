//! The generative problem interface the solver reaches the problem through, and the
//! random-number helpers (uniform index, uniform `[0, 1)`) it and problems share.

use crate::rng::uniform_index;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Most actions [`Problem::actions`] can report for one state: the length of the
/// scratch buffer the solver (and [`random_rollout`]) hands it. Actions past this many are
/// never seen. The lake problem has at most 4 (one per [`crate::geometry::Move`]).
pub const MAX_ACTIONS: usize = 32;

/// A POMDP (or belief MDP) seen only through a generative model, as POMCPOW.jl's
/// `solver2.jl` sees it: `step(s, a, rng) -> (s', o, r)`, the actions of a state, the
/// discount, and the observation density used to weight belief particles.
///
/// The solver never looks inside states, actions or observations: it copies them into
/// its arena, compares actions with `PartialEq` and observations with
/// [`obs_equal`](Problem::obs_equal).
///
/// Methods take `&mut self` where a problem may want scratch space (a GP update, a
/// rollout buffer); the solver calls them in a fixed order, so a deterministic problem
/// gives a deterministic search.
pub trait Problem {
    /// A (sampled) state of the world; the solver stores one per belief particle.
    type State: Copy;
    /// An action. `Default` only fills the scratch buffer handed to
    /// [`actions`](Problem::actions); its value is never used as an action.
    type Action: Copy + PartialEq + Default;
    /// An observation; the solver stores one per observation node.
    type Obs: Copy;

    /// The discount factor, in `[0, 1]` (checked by the solver).
    fn discount(&self) -> f64;

    /// Whether `s` ends the episode (its value is 0 and no action is taken from it).
    fn is_terminal(&self, s: &Self::State) -> bool;

    /// Actions available in `s`, written into `out` in the order the solver should try
    /// them; returns how many (at most `out.len()`, which is [`MAX_ACTIONS`]). The solver
    /// asks while widening a history; a non-terminal state that offers no action at a
    /// history with no action child yet is a dead end of value 0.
    fn actions(&self, s: &Self::State, out: &mut [Self::Action]) -> usize;

    /// Generative step from `s` under `a`: next state, observation, reward.
    fn step(
        &mut self,
        s: &Self::State,
        a: Self::Action,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (Self::State, Self::Obs, f64);

    /// The observation half of [`step`](Problem::step), for deferred rewards
    /// ([`PomcpowSettings::defer_rewards`](super::PomcpowSettings::defer_rewards)):
    /// `(s', o)` as `step` gives them, drawing from `rng` exactly what `step` draws, with
    /// the reward (and whatever of `s'` only the reward needs) left to
    /// [`complete`](Problem::complete). The solver then computes rewards only where a
    /// simulation uses them: about half the particles POMCPOW adds to a closed
    /// observation node are never drawn. `None` (the default): no such half; the solver
    /// calls `step`.
    fn step_deferred(
        &mut self,
        s: &Self::State,
        a: Self::Action,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Option<(Self::State, Self::Obs)> {
        let _ = (s, a, rng);
        None
    }

    /// The reward of `sp`, a state from [`step_deferred`](Problem::step_deferred),
    /// finishing `sp` as `step` would have left it: then `(sp, r)` is exactly `step`'s
    /// `(s', r)`. The solver calls it at most once per state, before it steps from `sp`
    /// or reads its reward; it sees `sp` alone, so `step_deferred` must leave in `sp`
    /// all the reward needs. [`obs_weight`](Problem::obs_weight) may see an
    /// unfinished `sp`. The default (for problems without `step_deferred`) is 0.
    fn complete(&mut self, sp: &mut Self::State) -> f64 {
        let _ = sp;
        0.0
    }

    /// Observation density (or probability) `Z(o | s, a, s')`, the weight a particle
    /// `s'` gets in the belief of the observation node labelled `o`. Return 1.0 when the
    /// observation is deterministic given `s'` (a belief MDP) or to use unweighted
    /// particles. Negative or NaN weights count as 0; zero-weight particles are not
    /// stored.
    fn obs_weight(&self, s: &Self::State, a: Self::Action, sp: &Self::State, o: &Self::Obs) -> f64;

    /// Value estimate of `s` with `depth` steps left (POMCPOW's `estimate_value`), e.g.
    /// [`random_rollout`]. Called with `depth >= 1` on non-terminal states only.
    fn estimate_value(
        &mut self,
        s: &Self::State,
        depth: usize,
        rng: &mut Xoshiro256PlusPlus,
    ) -> f64;

    /// Whether two observations are the same, for
    /// [`check_repeat_obs`](super::PomcpowSettings::check_repeat_obs): a repeated
    /// observation joins the existing child instead of opening a new one. The default
    /// says never (right for continuous observations).
    fn obs_equal(&self, a: &Self::Obs, b: &Self::Obs) -> bool {
        let _ = (a, b);
        false
    }
}

/// Uniform random actions for `depth` steps (or until a terminal or action-less state),
/// returning the discounted sum of rewards. Problems can call it from
/// [`Problem::estimate_value`]; it uses `step`, so a problem must not call it from
/// inside its own `step`.
pub fn random_rollout<P: Problem>(
    problem: &mut P,
    s: &P::State,
    depth: usize,
    rng: &mut Xoshiro256PlusPlus,
) -> f64 {
    let gamma = problem.discount();
    let mut state = *s;
    let mut total = 0.0;
    let mut weight = 1.0;
    let mut buf = [P::Action::default(); MAX_ACTIONS];
    for _ in 0..depth {
        if problem.is_terminal(&state) {
            break;
        }
        let n = problem.actions(&state, &mut buf).min(MAX_ACTIONS);
        if n == 0 {
            break;
        }
        let Some(&a) = buf.get(uniform_index(rng, n)) else {
            break;
        };
        let (sp, _, r) = problem.step(&state, a, rng);
        total += weight * r;
        weight *= gamma;
        state = sp;
    }
    total
}
