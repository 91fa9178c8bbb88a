//! The process allocator of the `pipeslice` binary and of its benchmarks (issue 12): the
//! system's allocator, except that on Linux, when transparent huge pages can be had, every
//! block of [`MIN_BYTES`] or more is a private mapping of its own, 2 MiB-aligned, advised as
//! huge pages (`madvise(MADV_HUGEPAGE)`), grown and shrunk with `mremap` (the pages move, the
//! bytes are not copied). A freed mapping is kept for the next large block (up to 16 of them and
//! 64 MiB, as glibc's heap keeps freed memory), else unmapped.
//!
//! Why: a 50k-triangle job touches about 150 MB, and a 1M job 700 MB, through vectors that grow
//! and die stage by stage. Under glibc's malloc those pages were faulted in 4 KiB at a time,
//! 43k minor faults for the 50k job (0.15–0.2 s of kernel time, 10–15 % of the job's CPU) and
//! 290k for the 1M one; a third of them in the copies of growing vectors. With this allocator
//! they are 10k and 9k. Fresh huge pages must still be zeroed by the kernel (and on a VM may be
//! backed by the host on first touch): reusing freed mappings took another 7 % off the 50k job.
//! In all, the 50k jobs' wall time falls by 8–10 % (the measurements are in the commits and in
//! issue 12's closing note of session 17).
//!
//! What decides it, once, at the first large block: `/sys/kernel/mm/transparent_hugepage/enabled`
//! reads `[always]` or `[madvise]`, and the environment does not set `PIPESLICE_HUGE_PAGES=0`.
//! Otherwise (THP `never`, another OS, the variable set) every block is the system allocator's,
//! whose own reuse of freed memory is then the better choice. The choice never changes during
//! a run, so a block is always freed by the path that allocated it.
//!
//! Nothing the program computes depends on addresses, so its output is the same either way.

#![deny(unsafe_op_in_unsafe_fn)]

use std::alloc::{GlobalAlloc, Layout, System};

/// Blocks of at least this many bytes get mappings of their own (when enabled).
pub const MIN_BYTES: usize = 1 << 20;

/// A transparent huge page on x86-64 and aarch64 with 4 KiB pages: mappings are aligned to it
/// and their lengths are multiples of it.
pub const HUGE_BYTES: usize = 2 << 20;

/// The allocator (see the crate docs): `#[global_allocator] static A: HugePageAlloc = HugePageAlloc;`.
pub struct HugePageAlloc;

#[cfg(target_os = "linux")]
mod linux {
    use super::HUGE_BYTES;
    use std::sync::atomic::{AtomicU8, Ordering};
    use std::sync::Mutex;

    /// At most this many freed mappings are kept for reuse ([`Cache`]).
    const CACHE_SLOTS: usize = 16;

    /// At most this many bytes of freed mappings are kept for reuse.
    pub(super) const CACHE_MAX_BYTES: usize = 64 << 20;

    /// Freed mappings kept for the next large blocks, as glibc's heap keeps freed memory: a
    /// block taken from here is already faulted in, where a fresh mapping costs a page fault
    /// and the kernel's zeroing of every 2 MiB page it touches (on the 50k job the stages map
    /// 250 MB over a run, for a peak of 150 MB). Slots hold (address, mapping length); address 0
    /// is an empty slot.
    struct Cache {
        slots: [(usize, usize); CACHE_SLOTS],
        bytes: usize,
    }

    static CACHE: Mutex<Cache> = Mutex::new(Cache {
        slots: [(0, 0); CACHE_SLOTS],
        bytes: 0,
    });

    fn cache() -> std::sync::MutexGuard<'static, Cache> {
        // nothing panics while the lock is held
        CACHE.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A cached mapping of at least `len` bytes (the smallest), cut down to `len`, if any: its
    /// bytes are whatever the last block left there.
    pub(super) fn take(len: usize) -> Option<*mut u8> {
        let (p, had) = {
            let mut c = cache();
            let k = (0..CACHE_SLOTS)
                .filter(|&k| c.slots[k].0 != 0 && c.slots[k].1 >= len)
                .min_by_key(|&k| c.slots[k].1)?;
            let slot = std::mem::take(&mut c.slots[k]);
            c.bytes -= slot.1;
            slot
        };
        if had > len {
            // SAFETY: shrinking our own mapping in place; should the kernel refuse (the split
            // exceeding the process's mapping count), the whole mapping is dropped instead and
            // the caller maps a fresh one, so a block's mapping is always its recorded length
            unsafe {
                let p = p as *mut libc::c_void;
                if libc::mremap(p, had, len, 0) == libc::MAP_FAILED {
                    libc::munmap(p, had);
                    return None;
                }
            }
        }
        Some(p as *mut u8)
    }

    /// Keeps the freed mapping at `p` (mapping length `len`) for reuse, or unmaps it when the
    /// cache is full.
    ///
    /// # Safety
    /// `p` and `len` are a live block's; it is not used again.
    pub(super) unsafe fn release(p: *mut u8, len: usize) {
        {
            let mut c = cache();
            if c.bytes + len <= CACHE_MAX_BYTES {
                if let Some(k) = (0..CACHE_SLOTS).find(|&k| c.slots[k].0 == 0) {
                    c.slots[k] = (p as usize, len);
                    c.bytes += len;
                    return;
                }
            }
        }
        // SAFETY: by the contract
        unsafe { unmap(p, len) }
    }

    /// 0: not decided yet, 1: system allocator only, 2: own mappings for large blocks.
    static MODE: AtomicU8 = AtomicU8::new(0);

    /// Whether large blocks get their own huge-page mappings (decided once; see the crate
    /// docs). Two threads deciding at once read the same file and decide the same.
    pub(super) fn enabled() -> bool {
        match MODE.load(Ordering::Acquire) {
            1 => false,
            2 => true,
            _ => {
                let on = decide();
                MODE.store(if on { 2 } else { 1 }, Ordering::Release);
                on
            }
        }
    }

    /// Reads the THP setting and the environment without allocating (this runs inside the
    /// allocator).
    fn decide() -> bool {
        // SAFETY: getenv with a NUL-terminated name; the value is only read, at once
        let off = unsafe {
            let v = libc::getenv(c"PIPESLICE_HUGE_PAGES".as_ptr());
            !v.is_null() && *v == b'0' as libc::c_char
        };
        if off {
            return false;
        }
        let mut buf = [0u8; 128];
        // SAFETY: open/read/close on a NUL-terminated path into a stack buffer of its length
        let n = unsafe {
            let fd = libc::open(
                c"/sys/kernel/mm/transparent_hugepage/enabled".as_ptr(),
                libc::O_RDONLY | libc::O_CLOEXEC,
            );
            if fd < 0 {
                return false;
            }
            let n = libc::read(fd, buf.as_mut_ptr().cast(), buf.len());
            libc::close(fd);
            n
        };
        let Ok(n) = usize::try_from(n) else {
            return false;
        };
        thp_usable(&buf[..n.min(buf.len())])
    }

    /// Whether the `enabled` file's text (`always [madvise] never`) selects `always` or
    /// `madvise`.
    pub(super) fn thp_usable(text: &[u8]) -> bool {
        let find = |pat: &[u8]| text.windows(pat.len()).any(|w| w == pat);
        find(b"[always]") || find(b"[madvise]")
    }

    /// `size` rounded up to whole huge pages: the length of a block's mapping.
    pub(super) fn mapped_len(size: usize) -> Option<usize> {
        size.checked_next_multiple_of(HUGE_BYTES)
    }

    /// A fresh zeroed mapping of `len` bytes (a multiple of [`HUGE_BYTES`]) at a
    /// [`HUGE_BYTES`]-aligned address, advised as huge pages; null when the system has no
    /// room.
    pub(super) fn map(len: usize) -> *mut u8 {
        let Some(over) = len.checked_add(HUGE_BYTES) else {
            return std::ptr::null_mut();
        };
        // SAFETY: a new private anonymous mapping; the parts trimmed off are ours and unused
        unsafe {
            let p = libc::mmap(
                std::ptr::null_mut(),
                over,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            );
            if p == libc::MAP_FAILED {
                return std::ptr::null_mut();
            }
            let a = p as usize;
            let start = a.next_multiple_of(HUGE_BYTES);
            if start > a {
                libc::munmap(p, start - a);
            }
            let tail = a + over - (start + len);
            if tail > 0 {
                libc::munmap((start + len) as *mut libc::c_void, tail);
            }
            // a hint: without it the block is still good memory
            libc::madvise(start as *mut libc::c_void, len, libc::MADV_HUGEPAGE);
            start as *mut u8
        }
    }

    /// Unmaps a block [`map`] or [`remap`] made, of mapping length `len`.
    ///
    /// # Safety
    /// `p` and `len` are a live block's; it is not used again.
    pub(super) unsafe fn unmap(p: *mut u8, len: usize) {
        // SAFETY: by the contract, the whole range is the block's own mapping
        unsafe {
            libc::munmap(p.cast(), len);
        }
    }

    /// The block at `p` (mapping length `old`) resized to mapping length `new`, its bytes kept
    /// up to the smaller length; null (the block left as it was) when there is no room.
    /// Shrinks in place; grows in place when the addresses after it are free, else maps a new
    /// aligned, advised region and moves the block's pages to its start (no copy).
    ///
    /// # Safety
    /// `p` and `old` are a live block's; on success it is only used through the result.
    pub(super) unsafe fn remap(p: *mut u8, old: usize, new: usize) -> *mut u8 {
        // SAFETY: the ranges are the block's own mapping and, when moving, a fresh one
        unsafe {
            // in place, the mapping keeps its advice (one mapping, shrunk or extended)
            if libc::mremap(p.cast(), old, new, 0) != libc::MAP_FAILED {
                return p;
            }
            let fresh = take(new).unwrap_or_else(|| map(new));
            if fresh.is_null() {
                return fresh;
            }
            let moved = libc::mremap(
                p.cast(),
                old,
                old,
                libc::MREMAP_MAYMOVE | libc::MREMAP_FIXED,
                fresh.cast::<libc::c_void>(),
            );
            if moved == libc::MAP_FAILED {
                release(fresh, new);
                return std::ptr::null_mut();
            }
            fresh
        }
    }
}

impl HugePageAlloc {
    /// Whether a block of this layout is (or would be) one of our own mappings.
    #[inline]
    fn own(size: usize, align: usize) -> bool {
        #[cfg(target_os = "linux")]
        {
            // a mapping is page-aligned wherever `mremap` moves it: larger alignments stay
            // with the system allocator
            size >= MIN_BYTES && align <= 4096 && linux::enabled()
        }
        #[cfg(not(target_os = "linux"))]
        {
            let _ = (size, align);
            false
        }
    }
}

// SAFETY: small blocks (and every block when disabled) are the system allocator's, with its
// guarantees. A large block is a fresh private mapping at least `size` long and page-aligned
// (alignment ≤ 4096), zeroed by the kernel, resized by `mremap` (which keeps the bytes) and
// unmapped once on `dealloc`; `own` gives the same answer for a block's allocation and its
// release (its size and alignment are the same, and the mode never changes once decided).
unsafe impl GlobalAlloc for HugePageAlloc {
    #[inline]
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        #[cfg(target_os = "linux")]
        if Self::own(l.size(), l.align()) {
            return linux::mapped_len(l.size()).map_or(std::ptr::null_mut(), |len| {
                linux::take(len).unwrap_or_else(|| linux::map(len))
            });
        }
        // SAFETY: forwarded with the caller's guarantees
        unsafe { System.alloc(l) }
    }

    #[inline]
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        #[cfg(target_os = "linux")]
        if Self::own(l.size(), l.align()) {
            // a fresh anonymous mapping is zeroed
            return linux::mapped_len(l.size()).map_or(std::ptr::null_mut(), linux::map);
        }
        // SAFETY: forwarded with the caller's guarantees
        unsafe { System.alloc_zeroed(l) }
    }

    #[inline]
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        #[cfg(target_os = "linux")]
        if Self::own(l.size(), l.align()) {
            if let Some(len) = linux::mapped_len(l.size()) {
                // SAFETY: the block is ours (same predicate as at allocation) and dies here
                unsafe { linux::release(p, len) };
            }
            return;
        }
        // SAFETY: forwarded with the caller's guarantees
        unsafe { System.dealloc(p, l) }
    }

    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        let (was_own, is_own) = (Self::own(l.size(), l.align()), Self::own(new, l.align()));
        #[cfg(target_os = "linux")]
        if was_own && is_own {
            let (Some(old_len), Some(new_len)) =
                (linux::mapped_len(l.size()), linux::mapped_len(new))
            else {
                return std::ptr::null_mut();
            };
            if old_len == new_len {
                return p;
            }
            // SAFETY: the block is ours and, on success, used only through the result
            return unsafe { linux::remap(p, old_len, new_len) };
        }
        if !was_own && !is_own {
            // SAFETY: forwarded with the caller's guarantees
            return unsafe { System.realloc(p, l, new) };
        }
        // across the threshold: a new block, the bytes copied, the old one freed
        let Ok(nl) = Layout::from_size_align(new, l.align()) else {
            return std::ptr::null_mut();
        };
        // SAFETY: `nl` has a non-zero size (the caller's contract); both blocks are live and
        // distinct while copying, then the old one is released with its own layout
        unsafe {
            let q = self.alloc(nl);
            if !q.is_null() {
                std::ptr::copy_nonoverlapping(p, q, l.size().min(new));
                self.dealloc(p, l);
            }
            q
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The bytes [`fill`] writes and [`holds`] reads: every 509th of a block (a prime stride,
    /// so every 4 KiB page has several, at different offsets) and its last one.
    fn marked(n: usize) -> impl Iterator<Item = usize> {
        (0..n).step_by(509).chain(n.checked_sub(1))
    }

    fn mark(i: usize, seed: u8) -> u8 {
        ((i >> 3) as u8).wrapping_mul(31).wrapping_add(seed)
    }

    /// Writes a pattern of `seed` into the block of `n` bytes at `p`.
    fn fill(p: *mut u8, n: usize, seed: u8) {
        for i in marked(n) {
            // SAFETY: within the block
            unsafe { *p.add(i) = mark(i, seed) };
        }
    }

    /// Whether the first `upto` bytes at `p` still hold what [`fill`] wrote into `filled`
    /// bytes with `seed`.
    fn kept(p: *const u8, filled: usize, upto: usize, seed: u8) -> bool {
        // SAFETY: within the block
        marked(filled)
            .filter(|&i| i < upto)
            .all(|i| unsafe { *p.add(i) } == mark(i, seed))
    }

    /// Whether the block of `n` bytes at `p` holds [`fill`]'s pattern of `seed`.
    fn holds(p: *const u8, n: usize, seed: u8) -> bool {
        kept(p, n, n, seed)
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn the_thp_setting_is_read_from_its_bracketed_word() {
        assert!(linux::thp_usable(b"always [madvise] never\n"));
        assert!(linux::thp_usable(b"[always] madvise never\n"));
        assert!(!linux::thp_usable(b"always madvise [never]\n"));
        assert!(!linux::thp_usable(b""));
        assert_eq!(linux::mapped_len(1), Some(HUGE_BYTES));
        assert_eq!(linux::mapped_len(HUGE_BYTES), Some(HUGE_BYTES));
        assert_eq!(linux::mapped_len(HUGE_BYTES + 1), Some(2 * HUGE_BYTES));
        assert_eq!(linux::mapped_len(usize::MAX), None);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_large_block_is_an_aligned_zeroed_mapping_when_enabled() {
        let a = HugePageAlloc;
        let l = Layout::from_size_align(3 * MIN_BYTES + 17, 8).expect("layout");
        // SAFETY: a valid layout; the block is freed with it
        unsafe {
            let p = a.alloc_zeroed(l);
            assert!(!p.is_null());
            if linux::enabled() {
                assert_eq!(p as usize % HUGE_BYTES, 0);
            }
            assert!((0..l.size()).all(|i| *p.add(i) == 0));
            fill(p, l.size(), 7);
            assert!(holds(p, l.size(), 7));
            a.dealloc(p, l);
        }
    }

    /// A freed block's mapping is reused for the next large block, but never for a zeroed
    /// one: that is always a fresh mapping.
    #[test]
    fn a_reused_mapping_is_never_handed_out_as_zeroed() {
        let a = HugePageAlloc;
        let l = Layout::from_size_align(3 * MIN_BYTES, 8).expect("layout");
        // SAFETY: valid layouts; every block is freed once with its own
        unsafe {
            for _ in 0..4 {
                let p = a.alloc(l);
                assert!(!p.is_null());
                for i in 0..l.size() {
                    *p.add(i) = 0xA5;
                }
                a.dealloc(p, l);
                let z = a.alloc_zeroed(l);
                assert!(!z.is_null());
                assert!((0..l.size()).all(|i| *z.add(i) == 0));
                a.dealloc(z, l);
            }
        }
    }

    /// Grows a block step by step from small to large and back, as a vector does, checking
    /// its bytes survive every step (in place, moved, and across the threshold both ways).
    #[test]
    fn resizing_keeps_the_bytes() {
        let a = HugePageAlloc;
        let align = 16;
        let mut size = 1000;
        let mut l = Layout::from_size_align(size, align).expect("layout");
        // SAFETY: every call gets the block's current layout; the block is freed at the end
        unsafe {
            let mut p = a.alloc(l);
            assert!(!p.is_null());
            fill(p, size, 3);
            let sizes = [
                5000,
                MIN_BYTES - 1,
                MIN_BYTES,
                MIN_BYTES + 1,
                3 * HUGE_BYTES,
                3 * HUGE_BYTES + 5,
                40 * HUGE_BYTES,
                7 * HUGE_BYTES - 3,
                MIN_BYTES + 9,
                MIN_BYTES - 9,
                2000,
                9 * HUGE_BYTES,
            ];
            for new in sizes {
                let q = a.realloc(p, l, new);
                assert!(!q.is_null(), "realloc {size} → {new}");
                assert_eq!(q as usize % align, 0);
                assert!(kept(q, size, new, 3), "realloc {size} → {new}");
                fill(q, new, 3);
                p = q;
                size = new;
                l = Layout::from_size_align(size, align).expect("layout");
            }
            a.dealloc(p, l);
        }
    }

    /// Blocks the system allocator must keep (larger alignments) are still aligned.
    #[test]
    fn large_alignments_stay_aligned() {
        let a = HugePageAlloc;
        for align in [8192, 1 << 16] {
            let l = Layout::from_size_align(2 * MIN_BYTES, align).expect("layout");
            // SAFETY: a valid layout, freed with it
            unsafe {
                let p = a.alloc(l);
                assert!(!p.is_null());
                assert_eq!(p as usize % align, 0);
                let q = a.realloc(p, l, 5 * MIN_BYTES);
                assert!(!q.is_null());
                assert_eq!(q as usize % align, 0);
                a.dealloc(
                    q,
                    Layout::from_size_align(5 * MIN_BYTES, align).expect("layout"),
                );
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(17),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        /// Random programs of allocations, resizes and frees on four threads at once: every
        /// live block keeps its own bytes, whatever its neighbours do.
        #[test]
        fn live_blocks_keep_their_bytes(ops in proptest::collection::vec((0..4usize, 1usize..6 * MIN_BYTES, 0..3u8), 1..40)) {
            std::thread::scope(|s| {
                for t in 0..4 {
                    let ops = &ops;
                    s.spawn(move || {
                        let a = HugePageAlloc;
                        let mut live: Vec<(*mut u8, usize, u8)> = Vec::new();
                        for (k, &(who, size, what)) in ops.iter().enumerate() {
                            if who != t && what != 0 {
                                continue;
                            }
                            let seed = (k as u8).wrapping_add(t as u8);
                            // SAFETY: each block is used with its own current layout and
                            // freed once
                            unsafe {
                                match (what, live.pop()) {
                                    (1, Some((p, n, s))) => {
                                        assert!(holds(p, n, s));
                                        let l = Layout::from_size_align(n, 8).expect("layout");
                                        let q = a.realloc(p, l, size);
                                        assert!(!q.is_null());
                                        assert!(kept(q, n, size, s));
                                        fill(q, size, seed);
                                        live.push((q, size, seed));
                                    }
                                    (2, Some((p, n, s))) => {
                                        assert!(holds(p, n, s));
                                        a.dealloc(p, Layout::from_size_align(n, 8).expect("layout"));
                                    }
                                    (_, back) => {
                                        live.extend(back);
                                        let l = Layout::from_size_align(size, 8).expect("layout");
                                        let p = a.alloc(l);
                                        assert!(!p.is_null());
                                        fill(p, size, seed);
                                        live.push((p, size, seed));
                                    }
                                }
                            }
                        }
                        for (p, n, s) in live {
                            assert!(holds(p, n, s));
                            // SAFETY: the block's own layout, freed once
                            unsafe { a.dealloc(p, Layout::from_size_align(n, 8).expect("layout")) };
                        }
                    });
                }
            });
        }
    }
}
