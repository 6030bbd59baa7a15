//! The solver's parameters (POMCPOW.jl's `POMCPOWSolver` fields), each with its default.

use super::criteria::FinalCriterion;
use crate::config::MAX_DEPTH;

/// The solver's parameters. Defaults ([`PomcpowSettings::DEFAULT`]) are the authors'
/// Python POMCPOW's for the lake study; the discount comes from the problem.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PomcpowSettings {
    /// Simulations from the root per [`plan`](super::Pomcpow::plan). Default 100.
    /// Must be at least 1.
    pub tree_queries: u32,
    /// Steps of look-ahead (tree plus leaf estimate), `1..=MAX_DEPTH`. Default 4.
    pub max_depth: usize,
    /// UCB exploration constant `c` of `Q + c sqrt(ln N(h) / N(ha))`. Default
    /// `sqrt(2)`. Finite, `>= 0`.
    pub ucb_c: f64,
    /// Apply `c` to Q values min-max normalised over the rewards seen so far in this
    /// search (the authors' Python did), i.e. use `Q / (r_max - r_min)` in the UCB
    /// score (the shift by `r_min` is common to all children, so it is dropped). When
    /// no two different rewards have been seen yet, Q is used as is. Default `true`.
    pub normalise_ucb: bool,
    /// Action progressive widening: a new action child of history `h` is added while
    /// `#children(h) <= k_action N(h)^alpha_action`. Default 10. Finite, `> 0`.
    pub k_action: f64,
    /// See [`k_action`](Self::k_action). Default 0.1. Finite, `>= 0`.
    pub alpha_action: f64,
    /// Observation progressive widening: a new observation child of `ha` is generated
    /// while `#children(ha) <= k_observation N(ha)^alpha_observation`. Default 5.
    /// Finite, `> 0`.
    pub k_observation: f64,
    /// See [`k_observation`](Self::k_observation). Default 1/15. Finite, `>= 0`.
    pub alpha_observation: f64,
    /// How the root action is chosen after the search. Default
    /// [`FinalCriterion::MaxQ`].
    pub final_criterion: FinalCriterion,
    /// When a generated observation equals (by [`Problem::obs_equal`](super::Problem::obs_equal))
    /// an existing child's, count it for that child instead of opening a new one
    /// (POMCPOW.jl's `check_repeat_obs`). Default `true`; it has no effect while the
    /// problem keeps the default `obs_equal` (never equal).
    pub check_repeat_obs: bool,
    /// Compute a generated particle's reward only when a simulation uses it, for
    /// problems that split their step ([`Problem::step_deferred`](super::Problem::step_deferred)).
    /// POMCPOW.jl computes every reward when it generates the particle; about half of
    /// the particles added to a node whose observations are no longer widened are never
    /// drawn, and their rewards are never used. The rewards used are the same; the UCB
    /// normalisation ([`normalise_ucb`](Self::normalise_ucb)) then sees only those, so
    /// searches differ from eager ones. Default `true`; `false` is POMCPOW.jl's order.
    pub defer_rewards: bool,
}

impl PomcpowSettings {
    /// The defaults listed on each field.
    pub const DEFAULT: Self = Self {
        tree_queries: 100,
        max_depth: 4,
        ucb_c: core::f64::consts::SQRT_2,
        normalise_ucb: true,
        k_action: 10.0,
        alpha_action: 0.1,
        k_observation: 5.0,
        alpha_observation: 1.0 / 15.0,
        final_criterion: FinalCriterion::MaxQ,
        check_repeat_obs: true,
        defer_rewards: true,
    };

    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), BadSetting> {
        if self.tree_queries == 0 {
            return Err(BadSetting::TreeQueries);
        }
        if self.max_depth == 0 || self.max_depth > MAX_DEPTH {
            return Err(BadSetting::MaxDepth);
        }
        if !(self.ucb_c.is_finite() && self.ucb_c >= 0.0) {
            return Err(BadSetting::UcbC);
        }
        if !(self.k_action.is_finite() && self.k_action > 0.0) {
            return Err(BadSetting::KAction);
        }
        if !(self.alpha_action.is_finite() && self.alpha_action >= 0.0) {
            return Err(BadSetting::AlphaAction);
        }
        if !(self.k_observation.is_finite() && self.k_observation > 0.0) {
            return Err(BadSetting::KObservation);
        }
        if !(self.alpha_observation.is_finite() && self.alpha_observation >= 0.0) {
            return Err(BadSetting::AlphaObservation);
        }
        Ok(())
    }

    /// All zero: the placeholder in [`crate::drone::Drone::EMPTY`] (zero bytes keep a
    /// `static` drone out of flash). Not a usable setting: `tree_queries` is 0.
    pub const ZERO: Self = Self {
        tree_queries: 0,
        max_depth: 0,
        ucb_c: 0.0,
        normalise_ucb: false,
        k_action: 0.0,
        alpha_action: 0.0,
        k_observation: 0.0,
        alpha_observation: 0.0,
        final_criterion: FinalCriterion::MaxQ,
        check_repeat_obs: false,
        defer_rewards: false,
    };
}

impl Default for PomcpowSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Which setting (or problem parameter, or capacity) is out of range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BadSetting {
    /// `tree_queries` is 0.
    TreeQueries,
    /// `max_depth` is 0 or above [`MAX_DEPTH`].
    MaxDepth,
    /// `ucb_c` is negative or not finite.
    UcbC,
    /// `k_action` is not finite and positive.
    KAction,
    /// `alpha_action` is negative or not finite.
    AlphaAction,
    /// `k_observation` is not finite and positive.
    KObservation,
    /// `alpha_observation` is negative or not finite.
    AlphaObservation,
    /// The problem's discount is outside `[0, 1]` or NaN.
    Discount,
    /// A tree capacity is 0 or does not fit the arena's `u32` node ids.
    Capacity,
}
