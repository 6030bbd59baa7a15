//! Reference models: the exact dense GP, the exact lake problem on the core solver's
//! interface (searched by the core's POMCPOW in an arena that never fills), missions
//! flown with them (`--model exact`), and the comparison of the bounded core against
//! them (`qipp compare-reference`).
pub mod compare;
pub mod exact_gp;
pub mod ipp;
pub mod mission;
