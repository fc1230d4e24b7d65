//! The step loop does not allocate once its buffers have grown to size
//! (serial and parallel kernels, neighbour rebuilds included).

// A counting global allocator cannot be written without unsafe; test only.
#![allow(unsafe_code)]

mod common;

use granrheo::protocol::shear::start_shear;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_a_sheared_packing_does_not_allocate() {
    for threads in [1, 2] {
        let mut w = common::small_packing().world.clone();
        start_shear(&mut w, 0.5, 1e-3).unwrap();
        w.parallel_min_pairs = 0;
        let (allocs, rebuilds) = common::on_threads(threads, || {
            w.run(5000).unwrap();
            let r0 = w.neighbors().rebuilds;
            let a0 = ALLOCATIONS.load(Ordering::Relaxed);
            w.run(5000).unwrap();
            (
                ALLOCATIONS.load(Ordering::Relaxed) - a0,
                w.neighbors().rebuilds - r0,
            )
        });
        assert!(
            rebuilds > 5,
            "the window should include neighbour rebuilds ({rebuilds})"
        );
        assert_eq!(
            allocs, 0,
            "{threads} thread(s): {allocs} allocations in 5000 steps"
        );
    }
}
