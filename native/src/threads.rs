//! Parallel shard execution for the trainer.
//!
//! [`Threads`] runs the shards of a batch on `threads` threads, the calling thread taking the first
//! shard. Its helper threads are started once (spawning a scoped thread per step costs 30–80 µs, up to
//! a fifth of a step) and hand jobs over through a sequence number each side *spins* on for a short
//! while before it blocks: on a virtual machine an idle vCPU halts, and waking it (a futex wake-up, an
//! inter-processor interrupt through the hypervisor) cost ≈ 44 µs per step of ≈ 175 µs on two threads
//! when both sides blocked on channels (BENCHMARKS.md, "DeLaN training"). A helper spins for
//! [`HELPER_SPIN`] after its last job — longer than the serial part between two steps — and then
//! sleeps on a condition variable; the caller spins while its helpers finish and yields the CPU after
//! [`CALLER_SPIN`], so that an over-subscribed machine still makes progress.
//!
//! Each job borrows the step's data; [`Executor::execute`] does not return — not even by unwinding —
//! before every helper has finished its job and dropped it, which is what makes handing those borrows
//! to the helpers sound.

use lab_core::delan::grad::{shard_gradient, ShardInput, ShardOutput};
use lab_core::delan::train::Executor;
use lab_core::delan::Real;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

type Job = Box<dyn FnOnce() + Send + 'static>;

/// How long a helper polls for its next job before it sleeps.
pub const HELPER_SPIN: Duration = Duration::from_millis(2);

/// How long the caller polls for its helpers' results before it yields between polls.
pub const CALLER_SPIN: Duration = Duration::from_millis(2);

/// What the caller and one helper share.
#[derive(Default)]
struct Mailbox {
    /// The job for the helper (taken by it under the lock).
    job: Mutex<Option<Job>>,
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
}

impl Mailbox {
    /// The helper's loop: wait for a job, run it, publish that it is done.
    fn serve(&self) {
        let mut seen = 0;
        loop {
            let start = Instant::now();
            let mut polls = 0u32;
            while self.posted.load(Ordering::Acquire) == seen && !self.shutdown.load(Ordering::Acquire) {
                std::hint::spin_loop();
                polls = polls.wrapping_add(1);
                if polls % 64 == 0 && start.elapsed() > HELPER_SPIN {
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
            let Some(job) = job else { return };
            seen += 1;
            if std::panic::catch_unwind(std::panic::AssertUnwindSafe(job)).is_err() {
                self.failed.store(true, Ordering::Release);
            }
            // The job (and its borrows) is gone before this is published.
            self.finished.store(seen, Ordering::Release);
        }
    }
}

struct Helper {
    mailbox: Arc<Mailbox>,
    handle: Option<JoinHandle<()>>,
}

/// Runs the shards of a batch on `threads` threads (1 = serially on the caller).
pub struct Threads {
    threads: usize,
    helpers: Vec<Helper>,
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
        let helpers = (1..threads)
            .map(|i| {
                let mailbox = Arc::new(Mailbox::default());
                let served = Arc::clone(&mailbox);
                let handle = std::thread::Builder::new()
                    .name(format!("delan-shard-{i}"))
                    .spawn(move || served.serve())
                    .expect("cannot start a training thread");
                Helper { mailbox, handle: Some(handle) }
            })
            .collect();
        Self { threads, helpers }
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
}

impl WaitForHelpers<'_> {
    fn wait(&self) {
        let start = Instant::now();
        for h in self.helpers {
            let m = &h.mailbox;
            let mut polls = 0u32;
            while m.finished.load(Ordering::Acquire) != m.posted.load(Ordering::Relaxed) {
                if h.handle.as_ref().is_none_or(|j| j.is_finished()) {
                    // The helper is gone (it cannot have exited holding a job: `serve` returns only
                    // when it finds no job).
                    break;
                }
                polls = polls.wrapping_add(1);
                if polls % 64 == 0 && start.elapsed() > CALLER_SPIN {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
        }
    }
}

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
        let wait = WaitForHelpers { helpers: &self.helpers[..posted.len()] };
        for (h, (inp, out)) in wait.helpers.iter().zip(posted.iter_mut()) {
            let job: Box<dyn FnOnce() + Send + '_> = Box::new(move || shard_gradient(inp, out));
            // SAFETY: the job borrows data that lives until this call returns; `wait` blocks (also
            // during unwinding) until the helper has run and dropped the job.
            let job: Job = unsafe { std::mem::transmute::<Box<dyn FnOnce() + Send + '_>, Job>(job) };
            let m = &h.mailbox;
            *m.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(job);
            m.posted.fetch_add(1, Ordering::Release);
            m.wake.notify_one();
        }
        shard_gradient(inp0, out0);
        for (inp, out) in local.iter_mut() {
            shard_gradient(inp, out);
        }
        wait.wait();
        drop(wait);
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
