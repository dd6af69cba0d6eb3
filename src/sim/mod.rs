//! Synthetic movements: key postures joined by minimum-jerk segments, with exact
//! rates and accelerations, for the demo and for tests.

pub mod publish;
pub mod suit;
pub mod tasks;

use crate::dynamics::State;
use crate::model::Model;

/// A posture held at `time_s`: joint angles by frame, rad (others zero).
#[derive(Debug, Clone)]
pub struct Keyframe {
    pub time_s: f64,
    pub q: Vec<(usize, f64)>,
}

/// A movement: keyframes in time order and a load carried between two instants.
#[derive(Debug, Clone)]
pub struct Movement {
    pub name: &'static str,
    pub keyframes: Vec<Keyframe>,
    /// Loads carried: (lift-off s, set-down s, kg), in time order.
    pub loads: Vec<(f64, f64, f64)>,
}

impl Movement {
    pub fn duration_s(&self) -> f64 {
        self.keyframes.last().map_or(0.0, |k| k.time_s)
    }

    /// Fills `state.q`, `qd`, `qdd` and `hand_load_kg` at time `t` (s). Between two
    /// keyframes every angle follows `q0 + (q1 - q0)(10u^3 - 15u^4 + 6u^5)`.
    pub fn sample(&self, model: &Model, t: f64, state: &mut State) {
        state.q.iter_mut().for_each(|v| *v = 0.0);
        state.qd.iter_mut().for_each(|v| *v = 0.0);
        state.qdd.iter_mut().for_each(|v| *v = 0.0);
        let k = &self.keyframes;
        let seg = k
            .windows(2)
            .position(|w| t < w[1].time_s)
            .unwrap_or(k.len().saturating_sub(2));
        let (a, b) = (&k[seg], &k[(seg + 1).min(k.len() - 1)]);
        let span = (b.time_s - a.time_s).max(1e-9);
        let u = ((t - a.time_s) / span).clamp(0.0, 1.0);
        let moving = t > a.time_s && t < b.time_s;
        let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        let ds = if moving {
            30.0 * u * u * (1.0 - u) * (1.0 - u) / span
        } else {
            0.0
        };
        let dds = if moving {
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (span * span)
        } else {
            0.0
        };
        let angle = |kf: &Keyframe, frame: usize| kf.q.iter().find(|(f, _)| *f == frame).map_or(0.0, |p| p.1);
        for (idx, &frame) in model.variable_frames.iter().enumerate() {
            let (q0, q1) = (angle(a, frame), angle(b, frame));
            state.q[idx] = q0 + (q1 - q0) * s;
            state.qd[idx] = (q1 - q0) * ds;
            state.qdd[idx] = (q1 - q0) * dds;
        }
        state.hand_load_kg = self.load_at(t);
    }

    /// Mass carried at time `t` (s), kg.
    pub fn load_at(&self, t: f64) -> f64 {
        self.loads
            .iter()
            .find(|(on, off, _)| t >= *on && t < *off)
            .map_or(0.0, |l| l.2)
    }
}
