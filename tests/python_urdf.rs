//! URDF export against Pinocchio in the tests' Python: the exported file loads as the
//! same tree, and its inverse dynamics equal ours.

mod common;

use common::*;
use ergostream::dynamics::{rnea, Data, State};
use ergostream::model::urdf::to_urdf;
use rand::Rng;
use serde_json::{json, Map, Value};

#[test]
fn pinocchio_loads_the_urdf_as_the_same_tree_with_the_same_dynamics() {
    let model = paper();
    let dir = tempfile::tempdir().unwrap();
    let urdf_path = dir.path().join("paper.urdf");
    std::fs::write(&urdf_path, to_urdf(&model)).unwrap();

    let mut rng = rng(21);
    let mut data = Data::new(&model);
    let mut cases = Vec::new();
    for _ in 0..50 {
        let mut s = State::new(&model);
        for k in 0..model.nv() {
            s.q[k] = rng.gen_range(-2.0..2.0);
            s.qd[k] = rng.gen_range(-3.0..3.0);
            s.qdd[k] = rng.gen_range(-20.0..20.0);
        }
        rnea(&model, &mut data, &s).unwrap();
        let per_frame = |f: &dyn Fn(usize, usize) -> Value| -> Value {
            let mut m = Map::new();
            for (k, &frame) in model.variable_frames.iter().enumerate() {
                m.insert(frame.to_string(), f(k, frame));
            }
            Value::Object(m)
        };
        cases.push(json!({
            "q": per_frame(&|k, _| json!(s.q[k])),
            "qd": per_frame(&|k, _| json!(s.qd[k])),
            "qdd": per_frame(&|k, _| json!(s.qdd[k])),
            "tau": per_frame(&|k, _| json!(data.tau[k])),
            "force": per_frame(&|_, f| json!(data.force[f].as_slice())),
            "moment": per_frame(&|_, f| json!(data.moment[f].as_slice())),
        }));
    }
    let cases_path = dir.path().join("cases.json");
    let spec = json!({ "gravity": [0.0, -9.81, 0.0], "cases": cases });
    std::fs::write(&cases_path, spec.to_string()).unwrap();

    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/pinocchio_rnea.py");
    let out = common::python::python()
        .arg(&script)
        .arg(&urdf_path)
        .arg(&cases_path)
        .output()
        .expect("the test Python runs (tests/setup-python)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "Pinocchio disagrees or failed:\n{stdout}\n{stderr}"
    );
    let report: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["njoints"], 38);
}
