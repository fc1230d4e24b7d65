//! The process's allocator: the system's, with every block of 4 KiB or more
//! aligned to 128 bytes (a pair of cache lines, which the prefetchers move
//! together).
//!
//! Why: the per-disk arrays (positions, velocities, forces, …) are split
//! between the pass's threads at grain bounds that are multiples of 16
//! (`sim::kernel::BUDGET_BLOCK`). With the system's 16-byte alignment the
//! line at each bound would hold grains of both chunks, so every step a
//! handful of lines would go back and forth between the cores, and a 32-byte
//! pair would straddle two lines every other pair. Aligned, every bound falls
//! on a line boundary in every array (docs/performance.md has the speed-up it
//! buys). Results do not depend on it; the binary and the benchmarks install
//! it with `#[global_allocator]`, a library user may or may not.

#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};

/// Blocks from this size on are aligned to [`ALIGN`].
const BIG: usize = 4096;
/// Alignment of big blocks.
pub const ALIGN: usize = 128;

/// [`System`], with blocks of [`BIG`] bytes or more aligned to [`ALIGN`].
#[derive(Clone, Copy, Debug, Default)]
pub struct LineAligned;

/// The layout a block of layout `l` is given: a pure function of `l`, so
/// that freeing a block asks for the layout it was made with.
fn widen(l: Layout) -> Layout {
    if l.size() >= BIG && l.align() < ALIGN {
        Layout::from_size_align(l.size(), ALIGN).unwrap_or(l)
    } else {
        l
    }
}

// SAFETY: every call goes to `System` with the layout `widen` gives, which
// has the caller's size and at least its alignment; a block is freed or
// resized with the widened layout it was made with, since `widen` depends
// on the layout alone. Where old and new blocks would differ in alignment,
// `realloc` moves the block itself (as `System` does for over-aligned
// blocks).
unsafe impl GlobalAlloc for LineAligned {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        // SAFETY: `widen(l)` has l's non-zero size.
        unsafe { System.alloc(widen(l)) }
    }

    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        // SAFETY: as `alloc`.
        unsafe { System.alloc_zeroed(widen(l)) }
    }

    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` was allocated here with layout `l`, so by `System`
        // with `widen(l)`.
        unsafe { System.dealloc(p, widen(l)) }
    }

    unsafe fn realloc(&self, p: *mut u8, l: Layout, new_size: usize) -> *mut u8 {
        let old = widen(l);
        let Ok(asked) = Layout::from_size_align(new_size, l.align()) else {
            return std::ptr::null_mut();
        };
        let new = widen(asked);
        if new.align() == old.align() {
            // SAFETY: `p` is System's block of layout `old`, whose alignment
            // the new block keeps.
            return unsafe { System.realloc(p, old, new_size) };
        }
        // SAFETY: `new` has a non-zero size; the two blocks are distinct and
        // the copy stays within both; `p` is System's block of layout `old`.
        unsafe {
            let q = System.alloc(new);
            if !q.is_null() {
                std::ptr::copy_nonoverlapping(p, q, l.size().min(new_size));
                System.dealloc(p, old);
            }
            q
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn big_blocks_are_aligned_and_keep_their_bytes_when_resized_across_the_threshold() {
        let a = LineAligned;
        let sizes = [
            (16, 100),
            (100, 5000),
            (5000, 60_000),
            (60_000, 200),
            (8192, 4096),
        ];
        for (&(from, to), align) in sizes.iter().flat_map(|s| [(s, 8), (s, 256)]) {
            let l = Layout::from_size_align(from, align).expect("layout");
            // SAFETY: non-zero sizes; each block is written within its size,
            // resized with the layout it has and freed with it.
            unsafe {
                let p = a.alloc(l);
                assert!(!p.is_null() && (p as usize).is_multiple_of(align));
                if from >= BIG {
                    assert!((p as usize).is_multiple_of(ALIGN), "{from} bytes");
                }
                for k in 0..from {
                    *p.add(k) = (k % 251) as u8;
                }
                let q = a.realloc(p, l, to);
                assert!(!q.is_null() && (q as usize).is_multiple_of(align));
                if to >= BIG {
                    assert!((q as usize).is_multiple_of(ALIGN), "{from} → {to} bytes");
                }
                for k in 0..from.min(to) {
                    assert_eq!(*q.add(k), (k % 251) as u8, "byte {k}, {from} → {to}");
                }
                a.dealloc(q, Layout::from_size_align(to, align).expect("layout"));
            }
        }
        // SAFETY: as above; zeroed blocks read back as zero.
        unsafe {
            let l = Layout::from_size_align(10_000, 16).expect("layout");
            let p = a.alloc_zeroed(l);
            assert!(!p.is_null() && (p as usize).is_multiple_of(ALIGN));
            assert!((0..10_000).all(|k| *p.add(k) == 0));
            let q = a.realloc(p, l, 20_000);
            assert!(!q.is_null() && (q as usize).is_multiple_of(ALIGN));
            assert!((0..10_000).all(|k| *q.add(k) == 0));
            a.dealloc(q, Layout::from_size_align(20_000, 16).expect("layout"));
        }
    }
}
