//! CPU time on a shared machine: the calling thread's on-CPU time from Linux's
//! schedstat counters, and wall + CPU stamps and spans for the benches.

use std::time::Instant;

/// A point in on-CPU time, from Linux's schedstat counters, for timing on a shared
/// machine, where wall time also counts the waits for a core.
///
/// The calling thread's CPU time is its wall time less its run-queue waits (the second
/// field of `/proc/thread-self/schedstat`), exact to the nanosecond provided it does
/// not sleep; its run-time field (the first) is only brought up to date at scheduler
/// ticks and switches. [`CpuStamp::process`] also counts the other threads: when any of
/// them ran in the span (multi-threaded code such as the exact GP's `predict_many`,
/// during which the caller sleeps), the span is the run-time fields summed over all
/// threads (`/proc/self/task/*/schedstat`), exact to a tick.
#[derive(Debug, Clone, Copy)]
pub struct CpuStamp {
    wall: Instant,
    delay_ns: u64,
    /// `(this thread's, the other threads') run-time fields`, for `process`.
    run_ns: Option<(u64, u64)>,
}

/// `(run ns, run-queue wait ns)` of a schedstat file.
fn schedstat(path: impl AsRef<std::path::Path>) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut f = text.split_whitespace().map(|t| t.parse::<u64>().ok());
    Some((f.next()??, f.next()??))
}

/// Run-time fields of the calling thread and of the process's other threads, ns.
fn run_ns() -> Option<(u64, u64)> {
    let own = schedstat("/proc/thread-self/schedstat")?.0;
    Some((own, others_run_ns()?))
}

/// Run time of the process's threads other than the caller, ns.
fn others_run_ns() -> Option<u64> {
    let me = std::fs::read_link("/proc/thread-self").ok()?;
    let me = me.file_name()?.to_owned();
    let mut total = 0;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let task = task.ok()?;
        if task.file_name() != me {
            total += schedstat(task.path().join("schedstat"))?.0;
        }
    }
    Some(total)
}

/// This thread's run-queue wait so far, ns.
fn run_delay_ns() -> Option<u64> {
    Some(schedstat("/proc/thread-self/schedstat")?.1)
}

/// A consistent `(wall, run-queue wait)` pair: no wait was accounted between the two
/// reads around the clock (a wait is accounted when the thread gets a core back).
fn wall_and_delay() -> Option<(Instant, u64)> {
    let mut last = None;
    for _ in 0..4 {
        let before = run_delay_ns()?;
        let wall = Instant::now();
        let after = run_delay_ns()?;
        if before == after {
            return Some((wall, before));
        }
        last = Some((wall, after));
    }
    last
}

impl CpuStamp {
    /// This thread's CPU time from now; `None` where the counters cannot be read.
    pub fn thread() -> Option<Self> {
        let (wall, delay_ns) = wall_and_delay()?;
        Some(Self {
            wall,
            delay_ns,
            run_ns: None,
        })
    }

    /// The whole process's CPU time from now; `None` where the counters cannot be read.
    pub fn process() -> Option<Self> {
        let run_ns = Some(run_ns()?);
        let (wall, delay_ns) = wall_and_delay()?;
        Some(Self {
            wall,
            delay_ns,
            run_ns,
        })
    }

    /// CPU seconds since the stamp (from the thread that took it; wall seconds if the
    /// counters cannot be read any more).
    pub fn elapsed(&self) -> f64 {
        let Some((wall, delay)) = wall_and_delay() else {
            return self.wall.elapsed().as_secs_f64();
        };
        let wall = wall.duration_since(self.wall).as_nanos() as u64;
        let mut ns = wall.saturating_sub(delay.saturating_sub(self.delay_ns));
        if let (Some(before), Some(now)) = (self.run_ns, self.run_ns.and_then(|_| run_ns())) {
            let others = now.1.saturating_sub(before.1);
            if others > 0 {
                ns = now.0.saturating_sub(before.0) + others;
            }
        }
        ns as f64 * 1e-9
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
