//! The per-frame path allocates nothing: counted with a global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use ergostream::dynamics::{forward_kinematics, rnea, Data, ExternalWrench, Pose, State};
use ergostream::model::Model;
use nalgebra::Vector3;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn rnea_and_forward_kinematics_do_not_allocate() {
    let model = Model::preset("paper").unwrap();
    let mut data = Data::new(&model);
    let mut state = State::new(&model);
    state.hand_load_kg = 10.0;
    state.external.push(ExternalWrench {
        frame: 34,
        force_in_frame: Vector3::x(),
        moment_in_frame: Vector3::y(),
    });
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for i in 0..1000 {
        let t = i as f64 * 0.01;
        for k in 0..model.nv() {
            state.q[k] = (t + k as f64).sin();
            state.qd[k] = (t + k as f64).cos();
        }
        rnea(&model, &mut data, &state).unwrap();
        forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
    }
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst) - before, 0);
}
