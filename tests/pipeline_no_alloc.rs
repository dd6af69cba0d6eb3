//! The per-frame path allocates nothing: counted with a global allocator.

mod common;

use ergostream::dynamics::{
    forward_kinematics, rnea, rnea_top_down, Data, ExternalWrench, Pose, State, TopDown,
};
use ergostream::model::Model;
use nalgebra::Vector3;

#[global_allocator]
static GLOBAL: common::alloc::Counting = common::alloc::Counting;

#[test]
fn rnea_and_forward_kinematics_do_not_allocate() {
    let model = Model::preset("paper").unwrap();
    let top_down = TopDown::new(&model, 21).unwrap();
    let mut data = Data::new(&model);
    let mut state = State::new(&model);
    state.hand_load_kg = 10.0;
    state.external.push(ExternalWrench {
        frame: 34,
        force_in_frame: Vector3::x(),
        moment_in_frame: Vector3::y(),
    });
    let before = common::alloc::allocations();
    for i in 0..1000 {
        let t = i as f64 * 0.01;
        for k in 0..model.nv() {
            state.q[k] = (t + k as f64).sin();
            state.qd[k] = (t + k as f64).cos();
        }
        rnea(&model, &mut data, &state).unwrap();
        rnea_top_down(&model, &mut data, &state, &top_down).unwrap();
        forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
    }
    assert_eq!(common::alloc::allocations() - before, 0);
}

/// The live per-frame path: ingest checks, calibration, angles, filters, Newton–Euler
/// (from either root), compression, monitor (with alerts) and the wire frames, over a
/// session with gaps and missing sensors.
#[test]
fn the_pipeline_per_frame_does_not_allocate() {
    use ergostream::ingest::FrameCheck;
    use ergostream::model::spec::BodySpec;
    use ergostream::pipeline::{Outcome, PipelineConfig, Root, SubjectPipeline};
    use ergostream::service::fill_outputs;
    use ergostream::sim::publish::{SimConfig, Simulation};
    use ergostream::sim::suit::Noise;
    use ergostream_proto::{JointFrame, LoadFrame};

    let args = SimConfig::offline("stoop-asymmetric-close", Noise::Typical, 1, BodySpec::default());
    let mut session = Simulation::new(&args).unwrap();
    let model = session.model.clone();
    let mut frames = Vec::new();
    let mut loads = Vec::new();
    for k in 0..900u64 {
        let t = 1_000_000_000 + k * 10_000_000;
        let (f, truth) = session.step(0, k, t).unwrap();
        loads.push(truth.hand_load_kg);
        if let Some(mut f) = f {
            if (400..405).contains(&k) {
                f.valid_mask &= !(1 << 12);
            }
            if !(500..503).contains(&k) {
                frames.push(f);
            }
        }
    }
    for root in Root::ALL {
        let config = PipelineConfig {
            root,
            ..PipelineConfig::default()
        };
        let mut p = SubjectPipeline::new(&model, config).unwrap();
        let mut data = ergostream::dynamics::Data::new(&model);
        let mut check = FrameCheck::default();
        let (mut jf, mut lf) = (JointFrame::default(), LoadFrame::default());
        let (mut outputs, mut alerts) = (0, 0);
        let before = common::alloc::allocations();
        for f in &frames {
            let k = f.sequence as usize;
            if k > 0 && loads[k] != loads[k - 1] {
                p.set_hand_load(f.timestamp_ns, loads[k]);
            }
            if check.check(f).is_err() {
                continue;
            }
            if let Outcome::Output = p.process(&model, f, &mut data).unwrap() {
                fill_outputs(&model, &p, &data, f, &mut jf, &mut lf);
                outputs += 1;
                alerts += p.alerts().count();
            }
        }
        assert_eq!(common::alloc::allocations() - before, 0, "root {}", root.name());
        assert!(
            outputs > 600 && alerts > 0,
            "root {}: {outputs} outputs, {alerts} alerts",
            root.name()
        );
    }
}
