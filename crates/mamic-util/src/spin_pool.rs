//! A small pool of persistent threads for work that comes in short, frequent bursts:
//! one vectorised env step is a few hundred microseconds of work, thousands of times a
//! second.
//!
//! Why not rayon (used here before): between two steps rayon's idle workers go to sleep,
//! and on this project's virtual machines waking a sleeping thread (and its idle
//! virtual CPU) costs tens of microseconds per step, and the woken core starts cold.
//! Measured on push with 4 envs per thread (a throwaway probe; `bench sim` shows the same
//! as 1.46x against 1.76x of one thread): rayon 335 us per step of 8 envs, this pool
//! 264 us, one thread 469 us. So here idle workers spin for a short while
//! ([`SPIN_BEFORE_PARKING`]) before they park, and the calling thread does a share of
//! the work itself instead of sleeping until the workers are done.
//!
//! Tasks are handed out from a shared counter: whichever thread is free takes the next
//! one (a worker that wakes late finds its share already done by the caller). Which
//! thread ran a task never changes what it computes.
use std::cell::UnsafeCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker keeps spinning for the next job before it parks. Long enough
/// to bridge the gap between two steps of a rollout (the policy's forward pass), short
/// enough that a finished rollout hands its cores back to the learner right away.
const SPIN_BEFORE_PARKING: Duration = Duration::from_micros(200);

/// The job being run: `tasks` calls of `run(task)`, task indices handed out by `next`.
struct Job {
    /// Lifetime erased: [`SpinPool::run`] does not return before every worker has
    /// finished with it, so the closure it points to outlives every use.
    run: *const (dyn Fn(usize) + Sync),
    tasks: usize,
}

struct Shared {
    job: UnsafeCell<Job>,
    next_task: AtomicUsize,
    /// Bumped once per job (and once at shutdown); workers wait for it to move.
    epoch: AtomicU64,
    /// Workers done with the current job.
    finished: AtomicUsize,
    /// Workers parked on `wake`; the publisher only takes the lock when this is > 0.
    parked: AtomicUsize,
    lock: Mutex<()>,
    wake: Condvar,
    shutdown: AtomicBool,
    worker_panicked: AtomicBool,
}

// SAFETY: `job` is written only by the thread inside `SpinPool::run`, while no worker
// reads it (before the epoch is bumped with Release, after every worker has reported
// `finished`); workers read it only after an Acquire load of the new epoch.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

impl Shared {
    /// Takes tasks from the current job until none is left; false if one panicked.
    fn work_on_current_job(&self) -> bool {
        // SAFETY: see `unsafe impl Sync for Shared`.
        let job = unsafe { &*self.job.get() };
        let run = unsafe { &*job.run };
        catch_unwind(AssertUnwindSafe(|| loop {
            let task = self.next_task.fetch_add(1, Ordering::Relaxed);
            if task >= job.tasks {
                break;
            }
            run(task);
        }))
        .is_ok()
    }

    /// Waits until the epoch moves past `seen`: spins first, then parks.
    fn wait_for_epoch_after(&self, seen: u64) -> u64 {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            let epoch = self.epoch.load(Ordering::Acquire);
            if epoch != seen {
                return epoch;
            }
            spins = spins.wrapping_add(1);
            if spins % 64 == 0 && start.elapsed() > SPIN_BEFORE_PARKING {
                break;
            }
            std::hint::spin_loop();
        }
        let mut guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        // SeqCst on both sides (here and in `publish`): either this load sees the new
        // epoch, or the publisher sees `parked > 0` and notifies under the lock.
        self.parked.fetch_add(1, Ordering::SeqCst);
        while self.epoch.load(Ordering::SeqCst) == seen {
            guard = self.wake.wait(guard).unwrap_or_else(|e| e.into_inner());
        }
        self.parked.fetch_sub(1, Ordering::SeqCst);
        self.epoch.load(Ordering::Acquire)
    }

    /// Starts a new epoch and wakes parked workers.
    fn publish(&self) {
        self.epoch.fetch_add(1, Ordering::SeqCst);
        if self.parked.load(Ordering::SeqCst) > 0 {
            let _guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
            self.wake.notify_all();
        }
    }
}

/// `threads - 1` worker threads; the thread calling [`SpinPool::run`] is the last one.
pub struct SpinPool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
}

impl SpinPool {
    /// A pool for `threads` threads in all (the caller included), or None if the OS
    /// refuses to start them.
    pub fn new(threads: usize) -> Option<SpinPool> {
        let noop: &'static (dyn Fn(usize) + Sync) = &|_| {};
        let shared = Arc::new(Shared {
            job: UnsafeCell::new(Job {
                run: noop,
                tasks: 0,
            }),
            next_task: AtomicUsize::new(0),
            epoch: AtomicU64::new(0),
            finished: AtomicUsize::new(0),
            parked: AtomicUsize::new(0),
            lock: Mutex::new(()),
            wake: Condvar::new(),
            shutdown: AtomicBool::new(false),
            worker_panicked: AtomicBool::new(false),
        });
        let mut pool = SpinPool {
            shared,
            workers: Vec::new(),
        };
        for i in 1..threads.max(1) {
            let shared = pool.shared.clone();
            let worker = std::thread::Builder::new()
                .name(format!("mamic-env-{i}"))
                .spawn(move || {
                    let mut seen = 0;
                    loop {
                        seen = shared.wait_for_epoch_after(seen);
                        if shared.shutdown.load(Ordering::Acquire) {
                            return;
                        }
                        if !shared.work_on_current_job() {
                            shared.worker_panicked.store(true, Ordering::Relaxed);
                        }
                        shared.finished.fetch_add(1, Ordering::Release);
                    }
                });
            // Dropping `pool` on the way out stops the workers already started.
            pool.workers.push(worker.ok()?);
        }
        Some(pool)
    }

    /// Threads in all, the caller included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Calls `task(i)` once for every i in 0..tasks, spread over the pool's threads and
    /// the caller's; returns when all are done. A panic in a task is re-raised here.
    pub fn run(&self, tasks: usize, task: &(dyn Fn(usize) + Sync)) {
        let shared = &*self.shared;
        // SAFETY: no worker is reading the job (the previous `run` waited for all of
        // them), and the erased lifetime is sound because this function does not
        // return, nor unwind, before every worker has finished with the job.
        unsafe {
            let run: *const (dyn Fn(usize) + Sync + '_) = task;
            *shared.job.get() = Job {
                run: std::mem::transmute::<_, *const (dyn Fn(usize) + Sync + 'static)>(run),
                tasks,
            };
        }
        shared.next_task.store(0, Ordering::Relaxed);
        shared.finished.store(0, Ordering::Relaxed);
        shared.publish();
        let caller_ok = shared.work_on_current_job();
        let start = Instant::now();
        while shared.finished.load(Ordering::Acquire) < self.workers.len() {
            if start.elapsed() > SPIN_BEFORE_PARKING {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        let workers_ok = !shared.worker_panicked.swap(false, Ordering::Relaxed);
        assert!(
            caller_ok && workers_ok,
            "a task of the env thread pool panicked"
        );
    }
}

impl Drop for SpinPool {
    fn drop(&mut self) {
        self.shared.shutdown.store(true, Ordering::Release);
        self.shared.publish();
        for worker in self.workers.drain(..) {
            let _ = worker.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU32;

    #[test]
    fn every_task_runs_once_per_job_across_many_jobs() {
        let pool = SpinPool::new(3).unwrap();
        assert_eq!(pool.threads(), 3);
        let counts: Vec<AtomicU32> = (0..17).map(|_| AtomicU32::new(0)).collect();
        for _ in 0..1000 {
            pool.run(counts.len(), &|i| {
                counts[i].fetch_add(1, Ordering::Relaxed);
            });
        }
        assert!(counts.iter().all(|c| c.load(Ordering::Relaxed) == 1000));
    }

    #[test]
    fn workers_that_parked_wake_for_the_next_job() {
        let pool = SpinPool::new(2).unwrap();
        let sum = AtomicU32::new(0);
        for _ in 0..3 {
            std::thread::sleep(SPIN_BEFORE_PARKING * 5);
            pool.run(4, &|i| {
                sum.fetch_add(i as u32, Ordering::Relaxed);
            });
        }
        assert_eq!(sum.load(Ordering::Relaxed), 3 * 6);
    }

    #[test]
    fn a_panicking_task_is_reported_and_the_pool_still_works() {
        let pool = SpinPool::new(2).unwrap();
        let result = catch_unwind(AssertUnwindSafe(|| {
            pool.run(8, &|i| assert!(i != 5, "task 5 fails"))
        }));
        assert!(result.is_err());
        let ran = AtomicU32::new(0);
        pool.run(8, &|_| {
            ran.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(ran.load(Ordering::Relaxed), 8);
    }
}
