//! Deterministic parallel helpers.
//!
//! Per-particle loops are gather loops (each particle writes its own slot), which are
//! bitwise reproducible under any thread count by construction. Reductions are the
//! exception: a floating-point sum depends on the order of its terms, so they are cut
//! into fixed-size chunks whose partial sums are then added in chunk order.

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

/// Runs `work` in `pool` while the pool's other workers poll for jobs instead of
/// going to sleep between parallel loops.
///
/// A step is some thirty parallel loops with serial stretches between them (the
/// schedule, the gather, the recorder). An idle rayon worker sleeps after a few
/// microseconds, and waking it for the next loop cost 20–30 µs on this project's
/// 2-core machine: a loop of 80 µs of work took 70 µs with two threads instead of 45,
/// and the weir cases, whose loops are short, ran no faster with two threads than
/// with one. The polling workers keep their cores busy while the run lasts; results
/// do not depend on it (the loops split their work the same way).
pub fn install_polling<T: Send>(pool: &rayon::ThreadPool, work: impl FnOnce() -> T + Send) -> T {
    if pool.current_num_threads() < 2 {
        return pool.install(work);
    }
    let done = AtomicBool::new(false);
    pool.install(|| {
        let caller = rayon::current_thread_index();
        rayon::scope(|scope| {
            scope.spawn_broadcast(|_, worker| {
                // The caller runs `work`; its share of the broadcast returns at once.
                if Some(worker.index()) == caller {
                    return;
                }
                while !done.load(Ordering::Relaxed) {
                    if rayon::yield_now() != Some(rayon::Yield::Executed) {
                        std::hint::spin_loop();
                    }
                }
            });
            let result = work();
            done.store(true, Ordering::Relaxed);
            result
        })
    })
}

/// Minimum number of particles per rayon task: small enough to balance two cores,
/// large enough that task overhead stays small against a neighbour loop (64 pair
/// loops are some 5 µs). A pass often has work in some slots only (the water's in a
/// weir case is a third of them, in runs of cells): in weir Case 2 (4 700 slots)
/// tasks of 512 left one core idle for a third of the viscosity pass.
pub const MIN_PARTICLES_PER_TASK: usize = 64;

/// Minimum number of particles per task of a pass with no neighbour loop: the
/// whole-state tests ([`any_particle`], [`arg_max`]) and the per-slot updates (the
/// gather's roles, the predictor, the corrector, gravity, the equation of state, the
/// grains' update). A slot is then a few
/// instructions, so that a task must be long to pay for itself: in tasks of
/// [`MIN_PARTICLES_PER_TASK`] the predictor of weir Case 2 ran no faster with two
/// threads than with one, and the dam break's took 27–31 µs per step in the flow
/// (20 k, 2 threads) against 23–24 in tasks of 512.
pub const SCAN_CHUNK: usize = 512;

/// Chunk length of deterministic reductions; fixed, never derived from the thread count.
pub const REDUCTION_CHUNK: usize = 4096;

/// Sum of `term(i)` for `i in 0..n`, bitwise identical for every thread count.
pub fn deterministic_sum(n: usize, term: impl Fn(usize) -> f64 + Sync) -> f64 {
    let chunks = n.div_ceil(REDUCTION_CHUNK);
    let partial: Vec<f64> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let end = ((c + 1) * REDUCTION_CHUNK).min(n);
            (c * REDUCTION_CHUNK..end).map(&term).sum::<f64>()
        })
        .collect();
    partial.iter().sum()
}

/// Whether `holds(i)` for some `i in 0..n`, in parallel over fixed chunks. Within a
/// chunk every particle is tested (no early exit), so that a branch-free `holds`
/// (`&`, not `&&`) vectorises: the state checks run every step and find nothing, and
/// an exit test per particle cost more than the test itself.
pub fn any_particle(n: usize, holds: impl Fn(usize) -> bool + Sync) -> bool {
    (0..n.div_ceil(SCAN_CHUNK)).into_par_iter().any(|chunk| {
        let first = chunk * SCAN_CHUNK;
        (first..(first + SCAN_CHUNK).min(n)).fold(false, |found, i| found | holds(i))
    })
}

/// Whether `holds(x)` for some element of `values`: [`any_particle`] over one buffer,
/// whose chunks carry no index to check, so that the test of a byte or a number
/// vectorises. The pair passes ask it of whole buffers at every step (is any grain
/// released, is any presence below 1), and one element at a time, on one core, the
/// four such tests of the dam break's step took 58 µs of its 2.8 ms (20 k, 2 threads).
pub fn any_of<T: Sync>(values: &[T], holds: impl Fn(&T) -> bool + Sync) -> bool {
    values
        .par_chunks(SCAN_CHUNK)
        .any(|chunk| chunk.iter().fold(false, |found, x| found | holds(x)))
}

/// Largest `value(i)` for `i in 0..n` with its index (lowest index on ties), or `None`
/// when `n == 0`. Order-independent, hence deterministic.
pub fn arg_max(n: usize, value: impl Fn(usize) -> f64 + Sync) -> Option<(usize, f64)> {
    let later_if_larger = |a: (usize, f64), b: (usize, f64)| {
        if b.1 > a.1 || (b.1 == a.1 && b.0 < a.0) {
            b
        } else {
            a
        }
    };
    // Serial within fixed chunks (a compare per particle, not a task's bookkeeping),
    // then the chunks' maxima.
    (0..n.div_ceil(SCAN_CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let first = chunk * SCAN_CHUNK;
            (first + 1..(first + SCAN_CHUNK).min(n))
                .map(|i| (i, value(i)))
                .fold((first, value(first)), later_if_larger)
        })
        .reduce_with(later_if_larger)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sum_is_identical_with_one_and_two_threads() {
        let term = |i: usize| ((i as f64) * 0.37).sin() * 1e-3 + 1.0 / (1.0 + i as f64);
        let n = 100_003;
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let a = one.install(|| deterministic_sum(n, term));
        let b = two.install(|| deterministic_sum(n, term));
        assert_eq!(a.to_bits(), b.to_bits());
    }

    #[test]
    fn any_particle_finds_a_single_match_anywhere() {
        let n = 3 * SCAN_CHUNK + 7;
        for hit in [0, SCAN_CHUNK - 1, SCAN_CHUNK, n - 1] {
            assert!(any_particle(n, |i| i == hit));
        }
        assert!(!any_particle(n, |i| i >= n));
        assert!(!any_particle(0, |_| true));
    }

    #[test]
    fn any_of_finds_a_single_element_anywhere() {
        let n = 3 * SCAN_CHUNK + 7;
        for hit in [0, SCAN_CHUNK - 1, SCAN_CHUNK, n - 1] {
            let mut presence = vec![1.0; n];
            presence[hit] = 0.5;
            assert!(any_of(&presence, |&w| w != 1.0));
            presence[hit] = f64::NAN;
            assert!(any_of(&presence, |&w| w != 1.0));
        }
        assert!(!any_of(&vec![1.0; n], |&w| w != 1.0));
        assert!(!any_of(&[] as &[f64], |_| true));
    }

    #[test]
    fn polling_workers_run_the_loops_and_stop_with_the_work() {
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let sums = install_polling(&pool, || {
                (0..50)
                    .map(|k| deterministic_sum(20_000 + k, |i| (i as f64).sqrt()))
                    .collect::<Vec<_>>()
            });
            let expected: Vec<f64> = (0..50)
                .map(|k| deterministic_sum(20_000 + k, |i| (i as f64).sqrt()))
                .collect();
            assert_eq!(sums, expected, "{threads} threads");
            // The workers are free again: the pool takes new work.
            assert_eq!(pool.install(|| 1 + 1), 2);
        }
    }

    #[test]
    fn arg_max_prefers_the_lowest_index_on_ties() {
        let v = [1.0, 3.0, 2.0, 3.0];
        assert_eq!(arg_max(4, |i| v[i]), Some((1, 3.0)));
        assert_eq!(arg_max(0, |_| 0.0), None);
    }
}
