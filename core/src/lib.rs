//! # qipp-core
//!
//! The onboard part of qipp: what a drone's companion computer runs to decide where to
//! fly next so that its team learns the *quantiles* of a lake field (algae concentration)
//! as well as possible.
//!
//! `#![no_std]`, no `alloc`, no `unsafe` (but the call of the FPU's square root on a Cortex-M), no panics on any input: every fallible call
//! returns a typed error. All storage is fixed at compile time and owned by the caller,
//! so the firmware can put every structure in a `static` and the host can put it in a
//! `Box`: a drone's storage is sized by its capacity profile ([`capacity`]), the fixed
//! limits of frames, geometry and solver are in [`config`].
//!
//! | module | concept |
//! | --- | --- |
//! | [`capacity`] | capacity profiles: a drone's storage sizes as a type (`Paper`, `Host`, your own) |
//! | [`config`] | the fixed limits of frames, geometry and the solver |
//! | [`geometry`] | workspace (metres), planning grid, moves, camera footprint, pixel raster, no-data mask |
//! | [`gp`] | squared-exponential kernel and the sparse, separable, fixed-size GP belief |
//! | [`quantile`] | numpy-linear quantiles and Maritz-Jarrett standard errors |
//! | [`real`] | the scalar of the hot loops: `f64` (host profile) or `f32` (paper profile) |
//! | [`rng`] | seeded streams, uniforms, indices and normals: one copy for planner, simulator and firmware |
//! | [`estimate`] | the team's estimate of the quantiles: pooled, declustered, bootstrap intervals over images; posterior draws of the belief |
//! | [`objective`] | the paper's quantile standard-error objective |
//! | [`pomcpow`] | a bounded POMCPOW solver behind a small generative problem interface |
//! | [`greedy`] | the one-step-lookahead solver on the same interface (a baseline) |
//! | [`probe`] | phases of a planning step, for a profiler (`Drone::plan_with`) |
//! | [`ipp`] | informative path planning: the lake problem on the solver's interface |
//! | [`observation_log`] | a power-fail-safe, fixed-capacity log of records on NOR flash (`embedded-storage`) |
//! | [`wire`] | observation frames exchanged between drones (postcard + CRC + MAC) |
//! | [`journal`] | a drone's calls written to an observation log as they happen, replayed after a reboot |
//! | [`drone`] | the onboard agent: belief, budget, plan, ingest, estimate |
#![no_std]
// One `unsafe` block in all of core, on bare-metal hard-float ARM only, allowed where it
// stands and justified there: the call of the FPU's square root (`real::sqrt_f32`).
// Everywhere else `unsafe` is forbidden.
#![cfg_attr(
    all(target_arch = "arm", target_abi = "eabihf", target_os = "none"),
    deny(unsafe_code)
)]
#![cfg_attr(
    not(all(target_arch = "arm", target_abi = "eabihf", target_os = "none")),
    forbid(unsafe_code)
)]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod capacity;
pub mod config;
pub mod drone;
pub mod estimate;
pub mod geometry;
pub mod gp;
pub mod greedy;
pub mod ipp;
pub mod journal;
pub mod objective;
pub mod observation_log;
pub mod pomcpow;
pub mod probe;
pub mod quantile;
pub mod real;
pub mod rng;
pub mod wire;
