//! Reference models: the exact dense GP, the unbounded POMCPOW tree, the exact lake
//! problem on the solver's interface, and missions flown with them (`--model exact`).
pub mod exact_gp;
pub mod ipp;
pub mod mission;
pub mod pomcpow;
