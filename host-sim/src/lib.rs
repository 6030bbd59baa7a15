//! # qipp-sim
//!
//! The host side of qipp: datasets, the exact reference models, the multi-drone team
//! simulation, the study runner, its statistics, figures and report, and the `qipp` CLI.
#![forbid(unsafe_code)]

pub mod dataset;
pub mod figures;
pub mod reference;
pub mod stats;
