//! CPU time on a shared machine: the calling thread's (or the process's) CPU clock
//! from `clock_gettime`, and wall + CPU stamps and spans for the benches.

use std::time::Instant;

/// A point in on-CPU time, for timing on a shared machine, where wall time also counts
/// the waits for a core.
///
/// [`CpuStamp::thread`] reads the calling thread's CPU clock
/// (`CLOCK_THREAD_CPUTIME_ID`); [`CpuStamp::process`] reads the process's
/// (`CLOCK_PROCESS_CPUTIME_ID`), which also counts the other threads (multi-threaded
/// code such as the exact GP's `predict_many`, during which the caller sleeps).
#[derive(Debug, Clone, Copy)]
pub struct CpuStamp {
    clock: Clock,
    ns: u64,
}

/// Which CPU clock a stamp reads.
#[derive(Debug, Clone, Copy)]
enum Clock {
    Thread,
    Process,
}

/// The CPU clock now, ns; `None` where it cannot be read.
#[cfg(unix)]
fn cpu_ns(clock: Clock) -> Option<u64> {
    use rustix::time::{clock_gettime_dynamic, ClockId, DynamicClockId};
    let id = match clock {
        Clock::Thread => ClockId::ThreadCPUTime,
        Clock::Process => ClockId::ProcessCPUTime,
    };
    let t = clock_gettime_dynamic(DynamicClockId::Known(id)).ok()?;
    Some(u64::try_from(t.tv_sec).ok()? * 1_000_000_000 + u64::try_from(t.tv_nsec).ok()?)
}

/// The CPU clock now, ns; `None` where it cannot be read.
#[cfg(not(unix))]
fn cpu_ns(_: Clock) -> Option<u64> {
    None
}

impl CpuStamp {
    fn now(clock: Clock) -> Option<Self> {
        Some(Self {
            clock,
            ns: cpu_ns(clock)?,
        })
    }

    /// This thread's CPU time from now; `None` where the clock cannot be read.
    pub fn thread() -> Option<Self> {
        Self::now(Clock::Thread)
    }

    /// The whole process's CPU time from now; `None` where the clock cannot be read.
    pub fn process() -> Option<Self> {
        Self::now(Clock::Process)
    }

    /// CPU seconds since the stamp (from the thread that took it, for a thread stamp).
    pub fn elapsed(&self) -> f64 {
        let now = cpu_ns(self.clock).unwrap_or(self.ns);
        now.saturating_sub(self.ns) as f64 * 1e-9
    }
}

/// A point in wall and this thread's CPU time.
#[derive(Debug, Clone, Copy)]
pub struct Stamp {
    /// Wall clock.
    pub wall: Instant,
    /// This thread's CPU clock, where it can be read.
    pub cpu: Option<CpuStamp>,
}

/// A span of wall and CPU time, seconds (CPU = wall where CPU time cannot be read).
#[derive(Debug, Clone, Copy, Default)]
pub struct Span {
    /// Wall seconds.
    pub wall: f64,
    /// CPU seconds.
    pub cpu: f64,
}

impl Stamp {
    /// Now.
    pub fn now() -> Self {
        Self {
            cpu: CpuStamp::thread(),
            wall: Instant::now(),
        }
    }

    /// Wall and CPU time since this stamp.
    pub fn elapsed(&self) -> Span {
        let wall = self.wall.elapsed().as_secs_f64();
        let cpu = self.cpu.map_or(wall, |c| c.elapsed());
        Span { wall, cpu }
    }
}
