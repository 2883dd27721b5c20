//! A communication step allocates nothing: `doStep` on the instance, counted by a global
//! allocator (this test binary only). Only the test's own thread is counted: the harness's
//! threads (its "running for over 60 seconds" notice on a loaded machine) allocate too.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use atsim_fmu::description::vr;
use atsim_fmu::instance::Instance;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted (set by the test on its own thread).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.try_with(Cell::get).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steps_with_changing_inputs_allocate_nothing() {
    COUNTED.with(|c| c.set(true));
    for preset in ["seed", "sldemo", "compact"] {
        let mut i = Instance::new(atsim::preset::by_name(preset).unwrap()).unwrap();
        i.enter_initialization(0.0, None).unwrap();
        i.exit_initialization().unwrap();
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for k in 0..3000 {
            let t = k as f64 * 0.01;
            i.set_f64(vr::THROTTLE, if t < 15.0 { 60.0 - t } else { 100.0 })
                .unwrap();
            i.do_step(t, 0.01).unwrap();
            let _ = i.get_f64(vr::VEHICLE_SPEED).unwrap();
        }
        let n = ALLOCATIONS.load(Ordering::Relaxed) - before;
        assert_eq!(n, 0, "{preset}: {n} allocations in 3000 steps");
        assert!(i.get_i32(vr::SHIFT_COUNT).unwrap() >= 3, "{preset}");
    }
}
