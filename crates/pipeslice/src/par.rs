//! Deterministic data parallelism on scoped standard-library threads.
//!
//! [`map_ordered`] maps a pure function over a slice on worker threads and returns the results
//! in input order, so the output is the same whatever the thread count; only the wall time
//! changes. The thread count is the caller's, or [`default_threads`] when it passes 0.

use std::sync::atomic::{AtomicUsize, Ordering};

/// Two jobs at once (the geometry kernel's, re-exported for the stages that split in two).
pub use pipeslice_geom::par::join;

/// The thread count used when a caller asks for 0: `PIPESLICE_THREADS` when it holds a positive
/// integer (tests compare 1 and N threads this way), else one per available core. Decided at
/// the first call and kept for the process: `available_parallelism` reads the cgroup's CPU
/// quota from three files at every call, and a 50k-triangle job asked about 120 times (5 ms).
pub fn default_threads() -> usize {
    static THREADS: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *THREADS.get_or_init(|| {
        std::env::var("PIPESLICE_THREADS")
            .ok()
            .and_then(|v| v.trim().parse::<usize>().ok())
            .filter(|&n| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    })
}

/// `items.iter().map(f).collect()`, computed on up to `threads` threads (0: [`default_threads`]).
/// Items are handed out one at a time (uneven costs balance) and the results put back in input
/// order. With one thread or fewer than two items no thread is spawned. A panic in `f` is
/// propagated to the caller.
pub fn map_ordered<T, R, F>(items: &[T], threads: usize, f: F) -> Vec<R>
where
    T: Sync,
    R: Send,
    F: Fn(&T) -> R + Sync,
{
    let threads = if threads == 0 {
        default_threads()
    } else {
        threads
    }
    .min(items.len());
    if threads <= 1 {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let take = || {
        let i = next.fetch_add(1, Ordering::Relaxed);
        items.get(i).map(|item| (i, item))
    };
    on_workers(threads, items.len(), take, f)
}

/// Runs `f` on every task `take` hands out (tagged with its index, `0..count`), on `threads`
/// scoped threads that each take the next task when done, and returns the results in index
/// order. A panic in `f` is propagated to the caller.
fn on_workers<Q, R>(
    threads: usize,
    count: usize,
    take: impl Fn() -> Option<(usize, Q)> + Sync,
    f: impl Fn(Q) -> R + Sync,
) -> Vec<R>
where
    R: Send,
{
    let mut parts: Vec<Vec<(usize, R)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    while let Some((i, task)) = take() {
                        done.push((i, f(task)));
                    }
                    done
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    let mut out: Vec<Option<R>> = (0..count).map(|_| None).collect();
    for (i, r) in parts.iter_mut().flat_map(std::mem::take) {
        out[i] = Some(r);
    }
    out.into_iter().flatten().collect()
}

/// [`map_ordered`] over the chunks of `items` of `chunk` items each (the last may be shorter),
/// each task also writing its chunk's answers into the same chunk of `out` (`out` as long as
/// `items`), so a large answer is written in place instead of collected per task and copied
/// together: `f(first index, its items, its slots of out)`, the tasks' own results returned in
/// order. Chunks are handed out one at a time; each writes only its own slots, so `out` is the
/// same whatever the thread count.
pub fn map_chunks_into<T, O, R, F>(
    items: &[T],
    out: &mut [O],
    chunk: usize,
    threads: usize,
    f: F,
) -> Vec<R>
where
    T: Sync,
    O: Send,
    R: Send,
    F: Fn(usize, &[T], &mut [O]) -> R + Sync,
{
    let chunk = chunk.max(1);
    let tasks = items
        .chunks(chunk)
        .zip(out.chunks_mut(chunk))
        .enumerate()
        .map(|(k, (t, o))| (k, (k * chunk, t, o)));
    let count = items.len().div_ceil(chunk);
    let threads = if threads == 0 {
        default_threads()
    } else {
        threads
    }
    .min(count);
    if threads <= 1 {
        return tasks.map(|(_, (first, t, o))| f(first, t, o)).collect();
    }
    let queue = std::sync::Mutex::new(tasks);
    // a worker that panicked poisons the queue; the scope re-raises its panic
    let take = || queue.lock().ok()?.next();
    on_workers(threads, count, take, |(first, t, o)| f(first, t, o))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_written_in_place_whatever_the_thread_count() {
        let items: Vec<u64> = (0..1003).collect();
        let f = |x: &u64| x.wrapping_mul(2_654_435_761) % 977;
        let want: Vec<u64> = items.iter().map(f).collect();
        let sums: Vec<u64> = items.chunks(10).map(|c| c.iter().map(f).sum()).collect();
        for threads in [1, 2, 3, 7, 2000] {
            let mut out = vec![0u64; items.len()];
            let got = map_chunks_into(&items, &mut out, 10, threads, |first, t, o| {
                assert_eq!(t[0], first as u64);
                for (slot, x) in o.iter_mut().zip(t) {
                    *slot = f(x);
                }
                o.iter().sum::<u64>()
            });
            assert_eq!(out, want);
            assert_eq!(got, sums);
        }
        let mut none: Vec<u64> = Vec::new();
        assert!(map_chunks_into(&[] as &[u64], &mut none, 4, 2, |_, _, _| 0).is_empty());
    }

    #[test]
    fn same_results_in_order_whatever_the_thread_count() {
        let items: Vec<u64> = (0..1000).collect();
        let f = |x: &u64| x.wrapping_mul(2_654_435_761) % 977;
        let want: Vec<u64> = items.iter().map(f).collect();
        for threads in [1, 2, 3, 7, 2000] {
            assert_eq!(map_ordered(&items, threads, f), want);
        }
        assert!(map_ordered(&[] as &[u64], 4, f).is_empty());
    }
}
