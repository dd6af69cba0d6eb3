//! URDF export: link `frame_<i>` coincides with DH frame i, revolute joint `q_<i>`
//! turns frame i about its z axis, fixed frames hang on fixed joints `fixed_<i>`.

use std::fmt::Write;

use nalgebra::Matrix3;

use super::Model;

/// URDF roll, pitch, yaw (`R = Rz(yaw) Ry(pitch) Rx(roll)`), exact at gimbal lock.
pub fn rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).atan2((r[(0, 0)].powi(2) + r[(1, 0)].powi(2)).sqrt());
    if pitch.cos() > 1e-9 {
        [r[(2, 1)].atan2(r[(2, 2)]), pitch, r[(1, 0)].atan2(r[(0, 0)])]
    } else {
        // cos(pitch) = 0: only roll - yaw (or roll + yaw) is defined; take yaw = 0.
        [(-r[(1, 2)]).atan2(r[(1, 1)]), pitch, 0.0]
    }
}

fn f(v: f64) -> String {
    // Shortest text that parses back to the same f64.
    let s = format!("{v:?}");
    if s == "-0.0" {
        "0".into()
    } else {
        s
    }
}

/// The model as a URDF document.
pub fn to_urdf(model: &Model) -> String {
    let mut out = String::new();
    let _ = writeln!(out, r#"<?xml version="1.0"?>"#);
    let _ = writeln!(
        out,
        "<!-- {}: exported by ergostream. Link frame_<i> is DH frame i; lengths m, masses kg, inertias kg m^2. -->",
        model.name
    );
    let _ = writeln!(out, r#"<robot name="{}">"#, model.name);
    for (i, link) in model.links.iter().enumerate() {
        let _ = writeln!(out, r#"  <link name="frame_{i}">"#);
        if link.mass > 0.0 {
            let c = link.com;
            let m = link.inertia_com;
            let _ = writeln!(out, "    <inertial>");
            let _ = writeln!(
                out,
                r#"      <origin xyz="{} {} {}" rpy="0 0 0"/>"#,
                f(c.x),
                f(c.y),
                f(c.z)
            );
            let _ = writeln!(out, r#"      <mass value="{}"/>"#, f(link.mass));
            let _ = writeln!(
                out,
                r#"      <inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/>"#,
                f(m[(0, 0)]),
                f(m[(0, 1)]),
                f(m[(0, 2)]),
                f(m[(1, 1)]),
                f(m[(1, 2)]),
                f(m[(2, 2)])
            );
            let _ = writeln!(out, "    </inertial>");
        }
        let _ = writeln!(out, "  </link>");
    }
    for (i, link) in model.links.iter().enumerate().skip(1) {
        let p = link.parent_translation;
        let [r, pi, y] = rpy(&link.parent_rotation_fixed);
        let (name, kind) = match link.q_index {
            Some(_) => (format!("q_{i}"), "revolute"),
            None => (format!("fixed_{i}"), "fixed"),
        };
        let _ = writeln!(out, r#"  <joint name="{name}" type="{kind}">"#);
        let _ = writeln!(out, r#"    <parent link="frame_{}"/>"#, link.parent);
        let _ = writeln!(out, r#"    <child link="frame_{i}"/>"#);
        let _ = writeln!(
            out,
            r#"    <origin xyz="{} {} {}" rpy="{} {} {}"/>"#,
            f(p.x),
            f(p.y),
            f(p.z),
            f(r),
            f(pi),
            f(y)
        );
        if link.q_index.is_some() {
            let _ = writeln!(out, r#"    <axis xyz="0 0 1"/>"#);
            let _ = writeln!(
                out,
                r#"    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="10000" velocity="100"/>"#
            );
        }
        let _ = writeln!(out, "  </joint>");
    }
    let _ = writeln!(out, "</robot>");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn rpy_reconstructs_every_dh_rotation() {
        let q = std::f64::consts::FRAC_PI_2;
        for alpha in [0.0, q, -q, 2.0 * q] {
            for theta in [0.0, q, -q, 2.0 * q, 0.3] {
                let r = *(Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), alpha)
                    * Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), theta))
                .matrix();
                let [ro, pi, ya] = rpy(&r);
                let back = Rotation3::from_euler_angles(ro, pi, ya);
                assert!((back.matrix() - r).norm() < 1e-12, "alpha {alpha} theta {theta}");
            }
        }
    }
}
