//! One output frame of an assembly run over a recording: what analysis writes as a
//! table row.

use ergostream_proto::{N_JOINT_VARIABLES, N_NAMED_OUTPUTS};

/// One output frame.
#[derive(Debug, Clone)]
pub struct Row {
    pub sequence: u64,
    /// Sequence number of the frame whose instant the values describe (the filter's
    /// delay back from `sequence`).
    pub described: u64,
    /// Sensor time the values describe, ns.
    pub time_ns: u64,
    /// `ergostream_proto::flags` of the output (live filtering; zero-phase rows carry
    /// `ASSUMED_JOINTS` only).
    pub flags: u32,
    /// Joint angles, rad.
    pub q: [f64; N_JOINT_VARIABLES],
    pub hand_load_kg: f64,
    /// The base's acceleration minus gravity, in the base frame (frame 0, or the pelvis
    /// frame with the pelvis as the root), m/s^2.
    pub base_acc_in_base: [f64; 3],
    /// The model's named outputs, N m.
    pub named: [f64; N_NAMED_OUTPUTS],
    pub compression_n: f64,
}

/// A model slice as a wire-sized array (the assemblies checked the model's sizes
/// against the wire format's).
pub(crate) fn to_array<const N: usize>(v: &[f64]) -> [f64; N] {
    std::array::from_fn(|i| v[i])
}
