//! Deterministic data parallelism on scoped standard-library threads.
//!
//! [`map_ordered`] maps a pure function over a slice on worker threads and returns the results
//! in input order, so the output is the same whatever the thread count; only the wall time
//! changes. The thread count is the caller's, or [`default_threads`] when it passes 0.

use std::sync::atomic::{AtomicUsize, Ordering};

/// Two jobs at once (the geometry kernel's, re-exported for the stages that split in two).
pub use pipeslice_geom::par::join;

/// The thread count used when a caller asks for 0: `PIPESLICE_THREADS` when it holds a positive
/// integer (tests compare 1 and N threads this way), else one per available core.
pub fn default_threads() -> usize {
    std::env::var("PIPESLICE_THREADS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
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
    let mut parts: Vec<Vec<(usize, R)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = items.get(i) else { break };
                        done.push((i, f(item)));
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
    let mut out: Vec<Option<R>> = (0..items.len()).map(|_| None).collect();
    for (i, r) in parts.iter_mut().flat_map(std::mem::take) {
        out[i] = Some(r);
    }
    out.into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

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
