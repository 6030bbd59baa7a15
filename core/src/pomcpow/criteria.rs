//! Action-selection criteria (POMCPOW.jl's `criteria.jl`): UCB during the search and a
//! final criterion for the root action.
//!
//! Both scan the children of one node (at most `k_action N^alpha_action` of them), never
//! the tree. Lists run newest first, so "ties go to the lower id" means a later child in
//! the walk wins a tie (`>=`).

use super::tree::Tree;

/// How the root action is chosen once the search is done.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FinalCriterion {
    /// The visited root child with the highest Q (ties: the lower node id, i.e. the
    /// action tried first). POMCPOW.jl's `MaxQ`; the authors' Python did the same.
    #[default]
    MaxQ,
    /// The root child visited most (ties: the lower node id). POMCPOW.jl's `MaxTries`.
    MaxVisits,
}

/// UCB1 score of a child: `+inf` if unvisited, else `q * scale + c sqrt(ln_n / n)`.
/// NaN scores count as `-inf`.
pub(crate) fn ucb_score(q: f64, n: u32, ln_parent: f64, c: f64, scale: f64) -> f64 {
    if n == 0 {
        return f64::INFINITY;
    }
    let v = q * scale + c * libm::sqrt(ln_parent / n as f64);
    if v.is_nan() {
        f64::NEG_INFINITY
    } else {
        v
    }
}

/// The action child of `h` with the highest UCB score (ties: lower id). `None` when
/// `h` has no children.
pub(crate) fn select_ucb<S, A, O, const NA: usize, const NO: usize, const NP: usize>(
    tree: &Tree<S, A, O, NA, NO, NP>,
    h: u32,
    c: f64,
    scale: f64,
) -> Option<u32>
where
    S: Copy,
    A: Copy,
    O: Copy,
{
    let total = tree.onode(h).map_or(0, |n| n.n);
    // ln(0) = -inf only when no child has been visited, and then every score is +inf.
    let ln_parent = libm::log(total as f64);
    let mut best: Option<(u32, f64)> = None;
    for id in tree.action_links(h) {
        let Some(node) = tree.anode(id as u32) else {
            continue;
        };
        let v = ucb_score(node.q, node.n, ln_parent, c, scale);
        match best {
            Some((_, bv)) if v < bv => {}
            _ => best = Some((id as u32, v)),
        }
    }
    best.map(|(id, _)| id)
}

/// The root child chosen by `criterion`, among visited children (all children if none
/// was visited). `None` when the root has no children.
pub(crate) fn select_final<S, A, O, const NA: usize, const NO: usize, const NP: usize>(
    tree: &Tree<S, A, O, NA, NO, NP>,
    criterion: FinalCriterion,
) -> Option<u32>
where
    S: Copy,
    A: Copy,
    O: Copy,
{
    let root = Tree::<S, A, O, NA, NO, NP>::ROOT as u32;
    let any_visited = tree
        .action_links(root)
        .any(|id| tree.anode(id as u32).is_some_and(|n| n.n > 0));
    let mut best: Option<(u32, f64)> = None;
    for id in tree.action_links(root) {
        let Some(node) = tree.anode(id as u32) else {
            continue;
        };
        if any_visited && node.n == 0 {
            continue;
        }
        let v = match criterion {
            FinalCriterion::MaxQ => node.q,
            FinalCriterion::MaxVisits => node.n as f64,
        };
        let v = if v.is_nan() { f64::NEG_INFINITY } else { v };
        match best {
            Some((_, bv)) if v < bv => {}
            _ => best = Some((id as u32, v)),
        }
    }
    best.map(|(id, _)| id)
}
