//! URDF export: the tree, its names and inertias (its dynamics against Pinocchio:
//! python_urdf.rs).

mod common;

use common::paper;
use ergostream::model::urdf::to_urdf;

#[test]
fn urdf_names_links_after_dh_frames_and_joints_after_variables() {
    let model = paper();
    let urdf = to_urdf(&model);
    for i in 0..model.n_frames() {
        assert!(
            urdf.contains(&format!("<link name=\"frame_{i}\">")),
            "link frame_{i}"
        );
    }
    for &f in &model.variable_frames {
        assert!(
            urdf.contains(&format!("<joint name=\"q_{f}\" type=\"revolute\">")),
            "joint q_{f}"
        );
    }
    assert_eq!(urdf.matches("type=\"revolute\"").count(), 38);
    assert_eq!(urdf.matches("type=\"fixed\"").count(), 10);
    assert_eq!(urdf.matches("<inertial>").count(), 14);
}
