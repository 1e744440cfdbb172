//! Parallel shard execution for the trainer.
//!
//! [`Threads`] runs the shards of a batch on `threads` threads, the calling thread taking the first
//! shard. Its helper threads are started once (spawning a scoped thread per step costs 30–80 µs, up to
//! a fifth of a step) and hand jobs over through a sequence number each side *spins* on for a short
//! while before it blocks: on a virtual machine an idle vCPU halts, and waking it (a futex wake-up, an
//! inter-processor interrupt through the hypervisor) cost ≈ 44 µs per step of ≈ 175 µs on two threads
//! when both sides blocked on channels (BENCHMARKS.md, "DeLaN training"). A helper spins for
//! [`HELPER_SPIN`] after its last job — ten times the serial part between two steps — and then
//! sleeps on a condition variable; the caller spins while its helpers finish and parks after
//! [`CALLER_SPIN`] (the helper unparks it), so that its CPU goes idle and the scheduler may move a
//! helper that another process keeps waiting there. A helper found late stops spinning until it has
//! been on time for a while ([`Threads`]), and where the threads outnumber the CPUs this process may
//! use (`available_parallelism`: affinity masks and cgroup quotas) nobody spins — a spinning thread
//! would hold the CPU its partner needs (two threads on one CPU took 4 ms a step instead of 0.24).
//!
//! Each job borrows the step's data; [`Executor::execute`] does not return — not even by unwinding —
//! before every helper has finished its job and dropped it, which is what makes handing those borrows
//! to the helpers sound.

use lab_core::delan::grad::{shard_gradient, ShardInput, ShardOutput};
use lab_core::delan::train::Executor;
use lab_core::delan::Real;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::{JoinHandle, Thread};
use std::time::{Duration, Instant};

type Job = Box<dyn FnOnce() + Send + 'static>;

/// How long a helper polls for its next job before it sleeps.
pub const HELPER_SPIN: Duration = Duration::from_micros(100);

/// How long the caller polls for its helpers' results before it parks (a helper normally finishes
/// within a few µs of the caller; waiting longer means it is not running).
pub const CALLER_SPIN: Duration = Duration::from_micros(50);

/// What the caller and one helper share.
#[derive(Default)]
struct Mailbox {
    /// The job for the helper and the thread to unpark when it is done (taken under the lock).
    job: Mutex<Option<(Job, Thread)>>,
    /// Wakes a sleeping helper.
    wake: Condvar,
    /// Jobs posted so far.
    posted: AtomicU64,
    /// Jobs finished (and dropped) so far.
    finished: AtomicU64,
    /// A job panicked (reported by the next [`Executor::execute`] that waits for it).
    failed: AtomicBool,
    /// The helper is to exit.
    shutdown: AtomicBool,
    /// How long the helper polls before it sleeps, in ns: [`HELPER_SPIN`], or zero where the CPUs
    /// are too few to spin or the caller found the helper late (see [`Threads`]).
    spin_ns: AtomicU64,
}

impl Mailbox {
    /// The helper's loop: wait for a job, run it, publish that it is done.
    fn serve(&self) {
        let mut seen = 0;
        loop {
            let start = Instant::now();
            let spin = Duration::from_nanos(self.spin_ns.load(Ordering::Relaxed));
            let mut polls = 0u32;
            while self.posted.load(Ordering::Acquire) == seen && !self.shutdown.load(Ordering::Acquire) {
                std::hint::spin_loop();
                polls = polls.wrapping_add(1);
                if polls % 64 == 0 && start.elapsed() >= spin {
                    break;
                }
            }
            let job = {
                let mut slot = self.job.lock().unwrap_or_else(|e| e.into_inner());
                while slot.is_none() && !self.shutdown.load(Ordering::Acquire) {
                    slot = self.wake.wait(slot).unwrap_or_else(|e| e.into_inner());
                }
                slot.take()
            };
            let Some((job, caller)) = job else { return };
            seen += 1;
            if std::panic::catch_unwind(std::panic::AssertUnwindSafe(job)).is_err() {
                self.failed.store(true, Ordering::Release);
            }
            // The job (and its borrows) is gone before this is published.
            self.finished.store(seen, Ordering::Release);
            // A no-op unless the caller has stopped polling and parked.
            caller.unpark();
        }
    }
}

struct Helper {
    mailbox: Arc<Mailbox>,
    handle: Option<JoinHandle<()>>,
    /// Steps in a row the caller found this helper done within [`CALLER_SPIN`].
    on_time: u32,
    /// Whether the helper spins between jobs now.
    spinning: bool,
}

/// Steps in a row a helper must finish on time before it spins again after it was late.
const ON_TIME_TO_SPIN: u32 = 64;

/// Runs the shards of a batch on `threads` threads (1 = serially on the caller).
///
/// A helper that another process keeps off its CPU makes the caller wait past [`CALLER_SPIN`]; it
/// then stops spinning between jobs (spinning would spend its share of that CPU) until it has been on
/// time for [`ON_TIME_TO_SPIN`] steps in a row. With a busy loop pinned to one of two CPUs that gave
/// 2.04 M samples/s (one thread's speed) instead of 1.45 M with a spinning helper.
pub struct Threads {
    threads: usize,
    helpers: Vec<Helper>,
    /// Whether the threads may spin at all (no more threads than CPUs).
    can_spin: bool,
}

impl std::fmt::Debug for Threads {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Threads").field("threads", &self.threads).finish()
    }
}

impl Threads {
    /// An executor on `threads` threads (at least one), starting `threads − 1` helpers.
    pub fn new(threads: usize) -> Self {
        let threads = threads.max(1);
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let can_spin = cpus >= threads;
        let helpers = (1..threads)
            .map(|i| {
                let spin = if can_spin { HELPER_SPIN } else { Duration::ZERO };
                let mailbox = Arc::new(Mailbox::default());
                mailbox.spin_ns.store(spin.as_nanos() as u64, Ordering::Relaxed);
                let served = Arc::clone(&mailbox);
                let handle = std::thread::Builder::new()
                    .name(format!("delan-shard-{i}"))
                    .spawn(move || served.serve())
                    .expect("cannot start a training thread");
                Helper { mailbox, handle: Some(handle), on_time: 0, spinning: can_spin }
            })
            .collect();
        Self { threads, helpers, can_spin }
    }
}

impl Drop for Threads {
    fn drop(&mut self) {
        for h in &mut self.helpers {
            h.mailbox.shutdown.store(true, Ordering::Release);
            // Under the lock, so that a helper between its check and its wait cannot miss this.
            drop(h.mailbox.job.lock().unwrap_or_else(|e| e.into_inner()));
            h.mailbox.wake.notify_one();
            if let Some(j) = h.handle.take() {
                let _ = j.join();
            }
        }
    }
}

/// Waits, when dropped, until every helper has finished the jobs posted to it: the borrows handed to
/// helpers end before `execute` returns or unwinds.
struct WaitForHelpers<'a> {
    helpers: &'a [Helper],
    spin: Duration,
}

impl WaitForHelpers<'_> {
    /// Wait for every helper; returns, per helper, whether it was done within the spin.
    fn wait(&self) -> [bool; MAX_REPORTED] {
        let start = Instant::now();
        let mut on_time = [true; MAX_REPORTED];
        for (i, h) in self.helpers.iter().enumerate() {
            let m = &h.mailbox;
            let mut polls = 0u32;
            while m.finished.load(Ordering::Acquire) != m.posted.load(Ordering::Relaxed) {
                if h.handle.as_ref().is_none_or(|j| j.is_finished()) {
                    // The helper is gone (it cannot have exited holding a job: `serve` returns only
                    // when it finds no job).
                    break;
                }
                polls = polls.wrapping_add(1);
                if polls % 64 == 0 && start.elapsed() >= self.spin {
                    // Unparked when the helper finishes (the timeout only bounds a lost race with
                    // a helper that stopped).
                    if let Some(t) = on_time.get_mut(i) {
                        *t = false;
                    }
                    std::thread::park_timeout(Duration::from_millis(10));
                } else {
                    std::hint::spin_loop();
                }
            }
        }
        on_time
    }
}

/// Helpers whose punctuality [`WaitForHelpers::wait`] reports (the others always spin as set).
const MAX_REPORTED: usize = 8;

impl Drop for WaitForHelpers<'_> {
    fn drop(&mut self) {
        self.wait();
    }
}

impl Executor for Threads {
    fn shards(&self) -> usize {
        self.threads
    }

    fn execute<R: Real, const N: usize>(&mut self, jobs: &mut [(ShardInput<'_, R, N>, &mut ShardOutput<R>)]) {
        let Some(((inp0, out0), rest)) = jobs.split_first_mut() else { return };
        let (posted, local) = rest.split_at_mut(rest.len().min(self.helpers.len()));
        let spin = if self.can_spin { CALLER_SPIN } else { Duration::ZERO };
        let wait = WaitForHelpers { helpers: &self.helpers[..posted.len()], spin };
        for (h, (inp, out)) in wait.helpers.iter().zip(posted.iter_mut()) {
            let job: Box<dyn FnOnce() + Send + '_> = Box::new(move || shard_gradient(inp, out));
            // SAFETY: the job borrows data that lives until this call returns; `wait` blocks (also
            // during unwinding) until the helper has run and dropped the job.
            let job: Job = unsafe { std::mem::transmute::<Box<dyn FnOnce() + Send + '_>, Job>(job) };
            let m = &h.mailbox;
            *m.job.lock().unwrap_or_else(|e| e.into_inner()) = Some((job, std::thread::current()));
            m.posted.fetch_add(1, Ordering::Release);
            m.wake.notify_one();
        }
        shard_gradient(inp0, out0);
        for (inp, out) in local.iter_mut() {
            shard_gradient(inp, out);
        }
        let on_time = wait.wait();
        let n_posted = wait.helpers.len();
        drop(wait);
        if self.can_spin {
            for (h, ok) in self.helpers[..n_posted].iter_mut().zip(on_time) {
                h.on_time = if ok { h.on_time.saturating_add(1) } else { 0 };
                let spin = h.spinning && ok || h.on_time >= ON_TIME_TO_SPIN;
                if spin != h.spinning {
                    h.spinning = spin;
                    let ns = if spin { HELPER_SPIN.as_nanos() as u64 } else { 0 };
                    h.mailbox.spin_ns.store(ns, Ordering::Relaxed);
                }
            }
        }
        let stopped = self.helpers.iter().any(|h| {
            let m = &h.mailbox;
            m.finished.load(Ordering::Acquire) != m.posted.load(Ordering::Relaxed)
        });
        assert!(!stopped, "a training thread has stopped");
        let failed = self.helpers.iter().any(|h| h.mailbox.failed.swap(false, Ordering::AcqRel));
        assert!(!failed, "a training thread panicked");
    }
}

#[cfg(test)]
mod tests {
    use super::Threads;
    use lab_core::delan::bench::TrainBench;
    use lab_core::delan::train::Serial;

    #[test]
    fn threads_give_the_bits_of_the_serial_executor_with_as_many_shards() {
        // Two and three threads (more than this machine may have cores: the caller then yields) against
        // the same shards one after the other, over steps with sleeps between them (the helpers go
        // from spinning to sleeping and are woken).
        for threads in [2, 3] {
            let mut serial = TrainBench::new(5);
            let mut parallel = TrainBench::new(5);
            let mut exec = Threads::new(threads);
            for round in 0..3 {
                let a = serial.run_with(4, &mut Serial { shards: threads });
                let b = parallel.run_with(4, &mut exec);
                assert_eq!(a.to_bits(), b.to_bits(), "{threads} threads, round {round}: loss {a} vs {b}");
                std::thread::sleep(super::HELPER_SPIN * 2);
            }
        }
    }

    #[test]
    fn threads_stop_when_dropped_idle_or_after_work() {
        drop(Threads::new(2));
        let mut exec = Threads::new(2);
        TrainBench::new(1).run_with(1, &mut exec);
        drop(exec);
    }
}
