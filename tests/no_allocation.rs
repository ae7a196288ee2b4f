//! A steady-state control step allocates nothing: counted by a global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hsarnn::{Artifact, Engine, Image, Mode, Model};

struct Counting;

thread_local! {
    // Per thread, so the test harness's own threads do not count; `const` needs no lazy (allocating) init.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    ALLOCATIONS.with(|n| n.set(n.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

mod common;

#[test]
fn steady_state_steps_allocate_nothing() {
    for (core, head) in [("lstm", "linear"), ("hierarchical", "softmax")] {
        let bytes = common::random_artifact(core, head, 16, 7);
        let model = Model::<f32>::from_artifact(Artifact::from_bytes(&bytes, "memory").unwrap()).unwrap();
        let before_new = ALLOCATIONS.with(Cell::get);
        let mut engine = Engine::new(model);
        assert!(ALLOCATIONS.with(Cell::get) > before_new, "the counter sees the engine's buffers being allocated");
        let frame = vec![128u8; 16 * 16 * 3];
        let joints = vec![0.5f32; 8];
        for mode in [Mode::Full, Mode::Control] {
            engine.step(Image::U8Hwc(&frame), &joints, mode).unwrap(); // warm-up: faer may size its caches once
            let before = ALLOCATIONS.with(Cell::get);
            for _ in 0..10 {
                let out = engine.step(Image::U8Hwc(&frame), &joints, mode).unwrap();
                assert!(out.joints.iter().all(|v| v.is_finite()));
            }
            engine.reset();
            let allocated = ALLOCATIONS.with(Cell::get) - before;
            assert_eq!(allocated, 0, "{core}/{head} {mode:?}: {allocated} allocations in 10 steps");
        }
    }
}
