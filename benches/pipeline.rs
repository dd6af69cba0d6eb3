//! Per-frame cost of the live pipeline for one subject: calibrated orientations →
//! joint angles and gyroscope rates → filters → Newton–Euler → compression → monitor,
//! plus the copy into the wire frames, from the right foot (`pipeline_frame_<filter>`)
//! and from the pelvis (`pipeline_frame_<filter>_pelvis`). Frames come from the
//! simulator with typical noise (stoop-asymmetric-close), replayed with increasing
//! sequence numbers. Then the stages alone, the loads stage from each root among them,
//! and the ergonomics stage with and without a scored sample. Last, `pipeline_subjects/N`
//! and `pipeline_subjects_cold/N`: one frame for each of N calibrated subjects'
//! pipelines in turn (the working set of a service worker with N subjects), with warm
//! and with flushed caches, reported per subject-frame.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ergostream::dynamics::Data;
use ergostream::model::layout::SensorLayout;
use ergostream::model::spec::BodySpec;
use ergostream::pipeline::angles::{AnglePlan, AngleSolver};
use ergostream::pipeline::calibrate::LayoutSource;
use ergostream::pipeline::ergonomics::{Ergonomics, ErgonomicsConfig};
use ergostream::pipeline::filter::{ChannelFilter, FilterKind};
use ergostream::pipeline::heading::HeadingMode;
use ergostream::pipeline::loads::LoadsStage;
use ergostream::pipeline::monitor::Limits;
use ergostream::pipeline::{filter_choice, Outcome, PipelineConfig, Root, SubjectPipeline};
use ergostream::service::fill_outputs;
use ergostream::sim::publish::{SimConfig, Simulation};
use ergostream::sim::suit::Noise;
use ergostream_proto::{ImuFrame, JointFrame, LoadFrame};

fn frames() -> (ergostream::model::Model, Vec<ImuFrame>) {
    let args = SimConfig::offline("stoop-asymmetric-close", Noise::Typical, 1, BodySpec::default());
    let mut session = Simulation::new(&args).unwrap();
    let model = session.model.clone();
    let frames = (0..650u64)
        .filter_map(|k| session.step(0, k, k * 10_000_000).unwrap().0)
        .collect();
    (model, frames)
}

fn bench(c: &mut Criterion) {
    let (model, frames) = frames();
    // The full suit with each filter, from each root and with the headings as reported,
    // and the lower-body suit (8 sensors) with the default filter.
    let lower = SensorLayout::named("lower-body").unwrap();
    for (name, layout, root, headings, bench) in [
        (
            "sg-gyro",
            SensorLayout::FULL,
            Root::RightFoot,
            HeadingMode::Motion,
            "pipeline_frame_sg-gyro",
        ),
        (
            "sg-gyro",
            SensorLayout::FULL,
            Root::RightFoot,
            HeadingMode::Shared,
            "pipeline_frame_sg-gyro_shared-headings",
        ),
        (
            "paper",
            SensorLayout::FULL,
            Root::RightFoot,
            HeadingMode::Motion,
            "pipeline_frame_paper",
        ),
        (
            "sg-gyro",
            SensorLayout::FULL,
            Root::Pelvis,
            HeadingMode::Motion,
            "pipeline_frame_sg-gyro_pelvis",
        ),
        (
            "sg-gyro",
            lower,
            Root::RightFoot,
            HeadingMode::Motion,
            "pipeline_frame_sg-gyro_lower-body",
        ),
    ] {
        let config = PipelineConfig {
            filter: filter_choice(name).unwrap(),
            layout: LayoutSource::Declared(layout),
            root,
            headings,
            ..PipelineConfig::default()
        };
        let mut p = SubjectPipeline::new(&model, config).unwrap();
        let mut data = ergostream::dynamics::Data::new(&model);
        // Calibrate on the lead-in.
        for f in &frames[..150] {
            let mut f = *f;
            f.valid_mask &= layout.mask();
            p.process(&model, &f, &mut data).unwrap();
        }
        let (mut jf, mut lf) = (JointFrame::default(), LoadFrame::default());
        let mut n: u64 = 1000;
        c.bench_function(bench, |b| {
            b.iter(|| {
                let mut f = frames[150 + (n as usize % (frames.len() - 150))];
                f.valid_mask &= layout.mask();
                f.sequence = n;
                f.timestamp_ns = n * 10_000_000;
                n += 1;
                let o = p.process(&model, black_box(&f), &mut data).unwrap();
                if o == Outcome::Output {
                    fill_outputs(&model, &p, &data, &f, &mut jf, &mut lf);
                }
                black_box(lf.l5s1_compression_n)
            })
        });
    }
    // The stages alone.
    let measured: Vec<usize> = ergostream::model::sensors::frame_sensors(&model)
        .into_iter()
        .map(|(f, _)| f)
        .collect();
    let mut solver = AngleSolver::new(&model, AnglePlan::new(&model, &measured).unwrap());
    let mut data = ergostream::dynamics::Data::new(&model);
    let q0: Vec<f64> = (0..model.nv()).map(|k| 0.3 * (k as f64).sin()).collect();
    ergostream::dynamics::forward_kinematics(&model, &mut data, &q0, &ergostream::dynamics::Pose::identity());
    let world_r: Vec<_> = data.world_from_frame.iter().map(|p| p.rotation).collect();
    let mask = vec![true; model.n_frames()];
    let mut q = q0.clone();
    c.bench_function("joint_angles_closed_form", |b| {
        b.iter(|| {
            solver.solve(black_box(&world_r), &mask, &mut q);
            black_box(q[0])
        })
    });
    let mut state = ergostream::dynamics::State::new(&model);
    for k in 0..model.nv() {
        let x = k as f64;
        (state.q[k], state.qd[k], state.qdd[k]) = (
            0.4 * (0.7 * x).sin(),
            1.1 * (1.3 * x).cos(),
            3.0 * (0.9 * x).sin(),
        );
    }
    state.hand_load_kg = 10.0;
    for root in Root::ALL {
        let loads = LoadsStage::new(&model, root).unwrap();
        c.bench_function(&format!("loads_stage_{}", root.name()), |b| {
            b.iter(|| black_box(loads.process(&model, black_box(&state), &mut data).unwrap()))
        });
    }
    let mut f = ChannelFilter::new(FilterKind::SavitzkyGolay { half_window_s: 0.04 }, 38, 100.0).unwrap();
    let (mut v, mut r, mut a) = (vec![0.0; 38], vec![0.0; 38], vec![0.0; 38]);
    c.bench_function("savitzky_golay_38_channels", |b| {
        b.iter(|| {
            f.process(black_box(&q0), &mut v, &mut r, &mut a);
            black_box(a[0])
        })
    });
    let mut f = ChannelFilter::new(
        FilterKind::Butterworth {
            order: 6,
            cutoff_hz: 2.5,
        },
        38,
        100.0,
    )
    .unwrap();
    c.bench_function("butterworth6_38_channels", |b| {
        b.iter(|| {
            f.process(black_box(&q0), &mut v, &mut r, &mut a);
            black_box(a[0])
        })
    });
    // The ergonomics stage: a sample scored (forward kinematics, RULA, REBA; the live
    // pipeline does this once per `score_period_s`, 10 Hz) and one passed through.
    let up = nalgebra::Vector3::new(0.0, 9.81, 0.0);
    for (name, period_s) in [
        ("ergonomics_sample_scored", 0.01),
        ("ergonomics_sample_passed", 60.0),
    ] {
        let config = ErgonomicsConfig {
            score_period_s: period_s,
            ..ErgonomicsConfig::default()
        };
        let mut e = Ergonomics::new(&model, Root::RightFoot, config, Limits::default()).unwrap();
        let mut n: u64 = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                n += 1;
                e.process(&model, n * 10_000_000, n, black_box(&q0), &up, 0.0);
                black_box(e.sample.is_some())
            })
        });
    }
}

/// N calibrated pipelines (sharing their constants, as a service worker's), each fed
/// the frames of the calibration first.
fn calibrated(model: &ergostream::model::Model, frames: &[ImuFrame], n: usize) -> Vec<SubjectPipeline> {
    let mut pipelines = SubjectPipeline::many(model, PipelineConfig::default(), n).unwrap();
    let mut data = Data::new(model);
    for p in &mut pipelines {
        for f in &frames[..CALIBRATION_FRAMES] {
            p.process(model, f, &mut data).unwrap();
        }
    }
    pipelines
}

/// Frames each pipeline takes before the measured ones (its still N-pose among them).
const CALIBRATION_FRAMES: usize = 150;

/// One round: frame `k` for each pipeline, subject j's taken at another point of the
/// moving frames (as `replay --fan-out` sends them), all on one `Data` and one pair of
/// output frames (a service worker's).
fn round(
    model: &ergostream::model::Model,
    frames: &[ImuFrame],
    pipelines: &mut [SubjectPipeline],
    k: u64,
    out: &mut (JointFrame, LoadFrame, Data),
) -> f64 {
    let (n, moving) = (pipelines.len(), frames.len() - CALIBRATION_FRAMES);
    for (j, p) in pipelines.iter_mut().enumerate() {
        let mut f = frames[CALIBRATION_FRAMES + (k as usize + j * moving / n) % moving];
        f.sequence = k;
        f.timestamp_ns = k * 10_000_000;
        if p.process(model, black_box(&f), &mut out.2).unwrap() == Outcome::Output {
            fill_outputs(model, p, &out.2, &f, &mut out.0, &mut out.1);
        }
    }
    out.1.l5s1_compression_n
}

/// One frame for each of N subjects in turn, per subject-frame through
/// [`Throughput::Elements`]: `pipeline_subjects/N` back to back (the state of few
/// subjects stays in the caches); `pipeline_subjects_cold/N` with the caches flushed
/// before each round (as in a service, whose workers visit a subject once per 10 ms
/// frame period with other work in between; only the round is timed).
fn subjects(c: &mut Criterion) {
    let (model, frames) = frames();
    // Larger than the last-level cache (32 MB on the machine of the README's figures).
    let mut flush = vec![0u64; 64 << 17];
    for (name, cold) in [("pipeline_subjects", false), ("pipeline_subjects_cold", true)] {
        let mut group = c.benchmark_group(name);
        group.sample_size(20);
        // Cold, the flush (about 10 ms) outweighs the round of fewer subjects.
        let counts: &[usize] = if cold { &[100, 1000] } else { &[1, 10, 100, 1000] };
        if cold {
            group.measurement_time(std::time::Duration::from_secs(3));
        }
        for &n in counts {
            let mut pipelines = calibrated(&model, &frames, n);
            let mut out = (JointFrame::default(), LoadFrame::default(), Data::new(&model));
            let mut k: u64 = 1000;
            group.throughput(Throughput::Elements(n as u64));
            group.bench_function(BenchmarkId::from_parameter(n), |b| {
                b.iter_custom(|rounds| {
                    let mut total = std::time::Duration::ZERO;
                    for _ in 0..rounds {
                        if cold {
                            for x in flush.iter_mut() {
                                *x = x.wrapping_add(1);
                            }
                            black_box(&flush);
                        }
                        let start = std::time::Instant::now();
                        black_box(round(&model, &frames, &mut pipelines, k, &mut out));
                        total += start.elapsed();
                        k += 1;
                    }
                    total
                })
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench, subjects);
criterion_main!(benches);
