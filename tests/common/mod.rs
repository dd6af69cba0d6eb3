//! Shared helpers for the integration tests.
#![allow(dead_code)]

pub mod alloc;
pub mod browser;
pub mod dashboard;
pub mod procs;
pub mod python;
pub mod scenario;
pub mod zenoh;

use std::path::PathBuf;

use ergostream::dynamics::{forward_kinematics, Data, Pose, State};
use ergostream::model::Model;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn paper() -> Model {
    Model::preset("paper").expect("the paper preset loads")
}

pub fn test_model_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/models")
        .join(name)
}

pub fn test_model(name: &str) -> Model {
    Model::from_path(&test_model_path(name)).expect("test model loads")
}

pub fn random_vector(rng: &mut ChaCha8Rng, scale: f64) -> Vector3<f64> {
    Vector3::new(
        rng.gen_range(-scale..scale),
        rng.gen_range(-scale..scale),
        rng.gen_range(-scale..scale),
    )
}

/// World poses of all frames for `q`, frame 0 at the world origin.
pub fn fk(model: &Model, q: &[f64]) -> Data {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, q, &Pose::identity());
    data
}

/// Skew-symmetric part as a vector: `w` such that `m ~ [w]x`.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5
}

/// A point mass or rigid body in world coordinates, for closed-form checks.
pub struct WorldBody {
    pub frame: usize,
    pub mass: f64,
    pub com: Vector3<f64>,
    pub inertia: Matrix3<f64>,
}

/// Every massive body (segments and the hand load's point masses) in world
/// coordinates after FK.
pub fn world_bodies(model: &Model, data: &Data, state: &State) -> Vec<WorldBody> {
    let mut out: Vec<WorldBody> = model
        .segments
        .iter()
        .map(|s| {
            let pose = &data.world_from_frame[s.frame];
            WorldBody {
                frame: s.frame,
                mass: s.mass,
                com: pose.transform_point(&s.com),
                inertia: pose.rotation * s.inertia_com * pose.rotation.transpose(),
            }
        })
        .collect();
    if state.hand_load_kg > 0.0 {
        for &f in &model.load_frames {
            out.push(WorldBody {
                frame: f,
                mass: state.hand_load_kg / model.load_frames.len() as f64,
                com: data.world_from_frame[f].translation,
                inertia: Matrix3::zeros(),
            });
        }
    }
    out
}

/// Writes `session`'s IMU frames alone (no hand loads, truth or annotations) to `path`:
/// the motion as a recording of a suit gives it.
pub fn write_motion_only(session: &ergostream::ergo::reader::Session, path: &std::path::Path) {
    use ergostream::ergo::format::{Record, SessionWriter};
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = SessionWriter::new(&mut out, &session.header).unwrap();
    for f in &session.frames {
        w.write(&Record::Imu(Box::new(*f))).unwrap();
    }
    w.flush().unwrap();
}

/// An orientation CSV's text without the columns whose header `drop` picks (`#`
/// comment lines kept first).
pub fn without_columns(text: &str, drop: impl Fn(&str) -> bool) -> String {
    let (comments, cells): (Vec<&str>, Vec<&str>) = text.lines().partition(|l| l.starts_with('#'));
    let rows: Vec<Vec<&str>> = cells.iter().map(|l| l.split(',').collect()).collect();
    let keep: Vec<usize> = (0..rows[0].len()).filter(|&k| !drop(rows[0][k])).collect();
    let kept = rows
        .iter()
        .map(|r| keep.iter().map(|&k| r[k]).collect::<Vec<_>>().join(","));
    comments
        .iter()
        .map(|c| c.to_string())
        .chain(kept)
        .collect::<Vec<_>>()
        .join("\n")
}
