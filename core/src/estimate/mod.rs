//! The quantile estimates a drone or a team reports, each with an interval.

pub mod posterior;
