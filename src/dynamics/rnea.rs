//! The recursive (iterative) Newton–Euler algorithm of the primary paper, equations
//! (4)-(7) and (11)-(16), on a tree with `parent[i] < i`.
//!
//! The outward pass runs frames 1..N in index order, which is the paper's order
//! (0-10 to the pelvis, 11-20 left leg, 21-24 trunk, 25-34 right arm, 35-44 left arm,
//! 45-48 head). The inward pass runs N..1, each frame adding its load to its parent:
//! 47-45 (head), 43-35 (left arm) and 33-25 (right arm) all land in frame 24, which is
//! the paper's combination (15)-(16), then 23-21 gives L5/S1, then the left leg into
//! the pelvis and the right leg down to the foot.

use nalgebra::Vector3;

use super::{Data, State};
use crate::model::Model;

/// Why [`rnea`] refused a state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RneaError {
    #[error("state has {got} values in `{field}`, the model has {expected} joint variables")]
    Dimension {
        field: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("external wrench on frame {frame}: the model has frames 0..{n_frames}")]
    NoSuchFrame { frame: usize, n_frames: usize },
}

/// Net joint forces and moments for `state`; results in `data` (no allocation).
pub fn rnea(model: &Model, data: &mut Data, state: &State) -> Result<(), RneaError> {
    let nv = model.nv();
    for (field, v) in [("q", &state.q), ("qd", &state.qd), ("qdd", &state.qdd)] {
        if v.len() != nv {
            return Err(RneaError::Dimension {
                field,
                got: v.len(),
                expected: nv,
            });
        }
    }
    let n = model.n_frames();
    if let Some(w) = state.external.iter().find(|w| w.frame >= n) {
        return Err(RneaError::NoSuchFrame {
            frame: w.frame,
            n_frames: n,
        });
    }

    // Outward: velocities and accelerations, then the inertial force and moment of each
    // link about its frame origin (equations 4-7, 11, 12).
    data.update_angles(model, &state.q);
    data.omega[0] = state.base.angular_vel_in_frame0;
    data.omega_dot[0] = state.base.angular_acc_in_frame0;
    data.acc[0] = state.base.linear_acc_in_frame0;
    body_wrench(model, data, 0);
    // The previous frame's kinematics, kept in registers: it is most frames' parent.
    let mut last = (data.omega[0], data.omega_dot[0], data.acc[0]);
    for i in 1..n {
        let link = &model.links[i];
        let p = link.parent;
        let cs = data.cos_sin(i);
        let (w_p, wd_p, mut acc_p) = if p + 1 == i {
            last
        } else {
            (data.omega[p], data.omega_dot[p], data.acc[p])
        };
        if !link.at_parent_origin {
            let pos = &link.parent_translation;
            acc_p += wd_p.cross(pos) + w_p.cross(&w_p.cross(pos));
        }
        let w_p_in_i = link.to_child(cs, &w_p);
        let mut w = w_p_in_i;
        let mut wd = link.to_child(cs, &wd_p);
        if let Some(k) = link.q_index {
            let (qd, qdd) = (state.qd[k], state.qdd[k]);
            w.z += qd;
            wd += Vector3::new(w_p_in_i.y * qd, -w_p_in_i.x * qd, qdd);
        }
        let acc = link.to_child(cs, &acc_p);
        data.acc[i] = acc;
        data.omega[i] = w;
        data.omega_dot[i] = wd;
        last = (w, wd, acc);
        body_wrench(model, data, i);
    }
    if state.hand_load_kg != 0.0 && !model.load_frames.is_empty() {
        let m = state.hand_load_kg / model.load_frames.len() as f64;
        for &f in &model.load_frames {
            data.force[f] += data.acc[f] * m;
        }
    }
    for w in &state.external {
        data.force[w.frame] -= w.force_in_frame;
        data.moment[w.frame] -= w.moment_in_frame;
    }

    // Inward (equations 13-16): each link hands what it needs to its parent. Most
    // parents are the previous frame; their share stays in registers (`carry`).
    let mut carry = (usize::MAX, Vector3::zeros(), Vector3::zeros());
    for i in (1..n).rev() {
        let link = &model.links[i];
        let (mut f, mut m) = (data.force[i], data.moment[i]);
        if carry.0 == i {
            f += carry.1;
            m += carry.2;
            data.force[i] = f;
            data.moment[i] = m;
        }
        let cs = data.cos_sin(i);
        let f_in_parent = link.to_parent(cs, &f);
        let mut n_in_parent = link.to_parent(cs, &m);
        if !link.at_parent_origin {
            n_in_parent += link.parent_translation.cross(&f_in_parent);
        }
        if link.parent + 1 == i {
            carry = (link.parent, f_in_parent, n_in_parent);
        } else {
            data.force[link.parent] += f_in_parent;
            data.moment[link.parent] += n_in_parent;
            carry.0 = usize::MAX;
        }
    }
    if carry.0 == 0 {
        data.force[0] += carry.1;
        data.moment[0] += carry.2;
    }

    for (k, &f) in model.variable_frames.iter().enumerate() {
        data.tau[k] = data.moment[f].z;
    }
    for (value, o) in data.named.iter_mut().zip(&model.outputs) {
        *value = o.sign * data.moment[o.frame][o.axis];
    }
    Ok(())
}

/// Inertial force `m a_c` and moment `I w' + w x I w + c x m a_c` of link `i` about its
/// frame origin, from the kinematics already in `data`.
#[inline]
fn body_wrench(model: &Model, data: &mut Data, i: usize) {
    let link = &model.links[i];
    if link.mass == 0.0 {
        data.force[i] = Vector3::zeros();
        data.moment[i] = Vector3::zeros();
        return;
    }
    let w = &data.omega[i];
    let wd = &data.omega_dot[i];
    let c = &link.com;
    let acc_com = wd.cross(c) + w.cross(&w.cross(c)) + data.acc[i];
    let f = acc_com * link.mass;
    data.force[i] = f;
    data.moment[i] = link.inertia_com * wd + w.cross(&(link.inertia_com * w)) + c.cross(&f);
}
