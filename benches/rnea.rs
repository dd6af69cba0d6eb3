//! RNEA on the paper's 38-DOF model, per call.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ergostream::dynamics::{forward_kinematics, rnea, Data, Pose, State};
use ergostream::model::Model;

fn bench(c: &mut Criterion) {
    let model = Model::preset("paper").unwrap();
    let mut data = Data::new(&model);
    let mut state = State::new(&model);
    // A fixed, non-trivial state (every trigonometric and cross term in play).
    for k in 0..model.nv() {
        let x = k as f64;
        state.q[k] = 0.4 * (0.7 * x).sin();
        state.qd[k] = 1.1 * (1.3 * x).cos();
        state.qdd[k] = 3.0 * (0.9 * x).sin();
    }
    state.hand_load_kg = 10.0;
    c.bench_function("rnea_paper_38dof", |b| {
        b.iter(|| {
            rnea(&model, &mut data, black_box(&state)).unwrap();
            black_box(data.named[0])
        })
    });
    c.bench_function("forward_kinematics_paper_38dof", |b| {
        b.iter(|| {
            forward_kinematics(&model, &mut data, black_box(&state.q), &Pose::identity());
            black_box(data.world_from_frame[48].translation.x)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
