//! # qipp-sim
//!
//! The host side of qipp: datasets, the exact reference models, the multi-drone team
//! simulation, the study runner, its statistics, figures and report, and the `qipp` CLI.
//!
//! The CLI ([`cli`]) is on top: it turns flags into the other modules' typed settings
//! and their typed errors into one-line messages; no other module depends on it, and
//! it alone knows clap (beyond the `ValueEnum` of the settings enums).
// RUN.json's settings, one `serde_json::json!` object, nest deeper than the default 128.
#![recursion_limit = "256"]
#![forbid(unsafe_code)]

pub mod analysis;
pub mod axis_report;
pub mod bench;
pub mod cells;
pub mod cli;
pub mod core_words;
pub mod cpu_clock;
pub mod dataset;
pub mod estimates;
pub mod figures;
pub mod fixture;
pub mod flash;
pub mod fly;
pub mod folder_lock;
pub mod journal;
pub mod mission;
pub mod mission_key;
pub mod output;
pub mod posterior_check;
pub mod quantile_set;
pub mod read_capped;
pub mod reference;
pub mod scale;
pub mod spec;
pub mod stats;
pub mod study;
pub mod team;
