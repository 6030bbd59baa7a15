//! Reference models: the exact dense GP, the unbounded POMCPOW tree, the exact lake
//! problem on the solver's interface, missions flown with them (`--model exact`), and
//! the comparison of the bounded core against them (`qipp compare-reference`).
pub mod compare;
pub mod exact_gp;
pub mod ipp;
pub mod mission;
pub mod pomcpow;
