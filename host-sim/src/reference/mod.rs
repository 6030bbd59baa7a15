//! Reference models: the exact dense GP and the unbounded POMCPOW tree.
pub mod exact_gp;
pub mod mission;
