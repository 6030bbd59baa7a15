//! A profiler's view into a planning step: [`Drone::plan_with`](crate::drone::Drone::plan_with)
//! tells a [`Probe`] when each phase starts and ends, so that a host bench times the
//! real planning step, not a replica of it. [`NoProbe`], what
//! [`Drone::plan`](crate::drone::Drone::plan) uses, compiles to nothing.

/// A phase of a planning step. `Imagine` nests in `Search`; `CellSolve` and `Objective`
/// nest in `Imagine`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// Absorbing the teammates' queued frames (before the search).
    Frames,
    /// Evaluating, sorting and scoring the real belief's mean (`Objective::set_base`).
    SetBase,
    /// The tree search, all of it.
    Search,
    /// One generative step: an imagined image and its reward.
    Imagine,
    /// Filling one cell-cache slot: `A^-1 a` and its covariances.
    CellSolve,
    /// The objective of one imagined image (`Objective::se_with_delta`).
    Objective,
}

impl Phase {
    /// Every phase, in the order above.
    pub const ALL: [Phase; 6] = [
        Phase::Frames,
        Phase::SetBase,
        Phase::Search,
        Phase::Imagine,
        Phase::CellSolve,
        Phase::Objective,
    ];

    /// Index in [`Phase::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Told when each phase of a planning step starts and ends (phases nest, see [`Phase`]).
pub trait Probe {
    /// `phase` starts.
    fn enter(&mut self, phase: Phase);
    /// `phase` ends.
    fn exit(&mut self, phase: Phase);
}

/// The probe that does nothing (inlined away).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoProbe;

impl Probe for NoProbe {
    #[inline(always)]
    fn enter(&mut self, _: Phase) {}
    #[inline(always)]
    fn exit(&mut self, _: Phase) {}
}

impl<P: Probe + ?Sized> Probe for &mut P {
    #[inline(always)]
    fn enter(&mut self, phase: Phase) {
        (**self).enter(phase);
    }
    #[inline(always)]
    fn exit(&mut self, phase: Phase) {
        (**self).exit(phase);
    }
}

/// Runs `f` as `phase` of `probe`.
#[inline(always)]
pub fn within<P: Probe, T>(probe: &mut P, phase: Phase, f: impl FnOnce() -> T) -> T {
    probe.enter(phase);
    let out = f();
    probe.exit(phase);
    out
}
