//! One-step lookahead, the baseline every informative-path-planning paper reports: the
//! action whose next imagined image scores best by the planning problem's own reward.
//!
//! A budget of `queries` generative steps is split evenly over the root's actions
//! (`queries / actions` each, at least one): [`Problem::step`], so the same imagined
//! images and the same reward POMCPOW's simulations see, one step deep; the action with the highest mean reward wins, ties to the first in
//! [`Problem::actions`] order. It knows nothing but [`Problem`], like the POMCPOW
//! solver beside it, and needs no tree: its scratch is one `[Action; MAX_ACTIONS]`
//! buffer on the stack. Deterministic for a given RNG state.

use crate::pomcpow::{Plan, Problem, SearchError, MAX_ACTIONS};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The greedy choice from `root`, with `queries / actions` imagined images per action
/// (at least one). [`Plan::q`] is the winner's mean reward and [`Plan::visits`] its draws;
/// [`Plan::queries_run`] counts every generative step. [`SearchError::NoActions`] when
/// the root is terminal or offers no action.
pub fn plan_greedy<P: Problem>(
    problem: &mut P,
    root: &P::State,
    queries: u32,
    rng: &mut Xoshiro256PlusPlus,
) -> Result<Plan<P::Action>, SearchError> {
    if problem.is_terminal(root) {
        return Err(SearchError::NoActions);
    }
    let mut actions = [P::Action::default(); MAX_ACTIONS];
    let n = problem.actions(root, &mut actions).min(MAX_ACTIONS);
    let draws = (queries / (n.max(1) as u32)).max(1);
    let mut best: Option<(P::Action, f64)> = None;
    let mut steps = 0u32;
    for &a in actions.get(..n).unwrap_or(&[]) {
        let mut sum = 0.0;
        for _ in 0..draws {
            let (_, _, r) = problem.step(root, a, rng);
            sum += if r.is_nan() { f64::NEG_INFINITY } else { r };
            steps = steps.saturating_add(1);
        }
        let mean = sum / draws as f64;
        match best {
            Some((_, b)) if mean <= b => {}
            _ => best = Some((a, mean)),
        }
    }
    let (action, q) = best.ok_or(SearchError::NoActions)?;
    Ok(Plan {
        action,
        q,
        visits: draws,
        tree_full: false,
        action_nodes: 0,
        obs_nodes: 0,
        particles: 0,
        queries_run: steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    /// Actions 0..4; action `a` pays `a % 3` plus noise in [0, 0.5): action 2 is best
    /// in mean; 3 is terminal-free but pays 0.
    struct Bandit {
        terminal: bool,
        steps: u32,
    }

    impl Problem for Bandit {
        type State = u8;
        type Action = u8;
        type Obs = u8;
        fn discount(&self) -> f64 {
            0.9
        }
        fn is_terminal(&self, _s: &u8) -> bool {
            self.terminal
        }
        fn actions(&self, _s: &u8, out: &mut [u8]) -> usize {
            for (k, o) in out.iter_mut().take(4).enumerate() {
                *o = k as u8;
            }
            4.min(out.len())
        }
        fn step(&mut self, s: &u8, a: u8, rng: &mut Xoshiro256PlusPlus) -> (u8, u8, f64) {
            self.steps += 1;
            let noise = crate::rng::uniform_f64(rng) * 0.5;
            (*s, a, (a % 3) as f64 + noise)
        }
        fn obs_weight(&self, _s: &u8, _a: u8, _sp: &u8, _o: &u8) -> f64 {
            1.0
        }
        fn estimate_value(&mut self, _s: &u8, _d: usize, _r: &mut Xoshiro256PlusPlus) -> f64 {
            0.0
        }
    }

    /// A fresh bandit and the test's RNG.
    fn bandit(terminal: bool) -> (Bandit, Xoshiro256PlusPlus) {
        let p = Bandit { terminal, steps: 0 };
        (p, Xoshiro256PlusPlus::seed_from_u64(3))
    }

    #[test]
    fn picks_the_best_mean_and_counts_its_steps() {
        let (mut p, mut rng) = bandit(false);
        let plan = plan_greedy(&mut p, &0, 100, &mut rng).unwrap();
        assert_eq!(plan.action, 2);
        assert!(plan.q >= 2.0 && plan.q < 2.5);
        assert_eq!((plan.visits, plan.queries_run, p.steps), (25, 100, 100));
        // Deterministic: the same RNG state, the same plan.
        let (_, mut again) = bandit(false);
        assert_eq!(plan_greedy(&mut p, &0, 100, &mut again), Ok(plan));
        // Fewer queries than actions: one draw each.
        assert_eq!(
            plan_greedy(&mut p, &0, 3, &mut rng).map(|p| p.visits),
            Ok(1)
        );
    }

    #[test]
    fn a_terminal_root_has_no_plan() {
        let (mut p, mut rng) = bandit(true);
        assert_eq!(
            plan_greedy(&mut p, &0, 5, &mut rng),
            Err(SearchError::NoActions)
        );
        assert_eq!(p.steps, 0);
    }
}
