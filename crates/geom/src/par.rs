//! Two jobs at once on scoped standard-library threads, for the callers that split their work
//! in two by hand (the rest use `pipeslice::par::map_ordered`).

/// `(a(), b())`: `a` on a thread of its own beside `b` when `parallel`, else both on this
/// thread (`b` first). A panic in either is propagated to the caller.
pub fn join<A, B, RA, RB>(parallel: bool, a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB,
    RA: Send,
{
    if !parallel {
        let rb = b();
        return (a(), rb);
    }
    std::thread::scope(|s| {
        let h = s.spawn(a);
        let rb = b();
        (
            h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)),
            rb,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_answers_in_order_either_way() {
        for parallel in [false, true] {
            let (x, y) = join(parallel, || 6 * 7, || "here");
            assert_eq!((x, y), (42, "here"));
        }
    }

    #[test]
    #[should_panic(expected = "from the other thread")]
    fn a_panic_on_the_other_thread_reaches_the_caller() {
        join(true, || panic!("from the other thread"), || ());
    }
}
