//! ergostream: live IMU streaming and whole-body inverse dynamics for wearable-sensor
//! ergonomics.
//!
//! Data flow: [`model`] (the body, built once) and [`sim`] (synthetic movements, the
//! suit, IMU frames over [`ipc`]) → [`ingest`] (frame checks) → [`pipeline`] (stages:
//! calibration, joint angles, filters, [`dynamics`], L5/S1 loads, monitor, [`scores`])
//! → [`service`] (topics out). [`ergo`] records, replays and inspects `.ergo` sessions;
//! [`interchange`] reads and writes other systems' recordings; [`analysis`] runs the
//! same pipeline over a recording after the fact; [`dashboard`] shows the service's
//! topics live in a browser; [`bridge`] brings vendor live streams (Xsens MVN) onto the
//! services and our topics between hosts (Zenoh); [`tools`] runs the library against
//! itself (evaluate, bench, fuzz); [`support`] is what every layer uses (the clock, the
//! file rules). The layers, and which may import which: `ARCHITECTURE.md`. The command
//! line is a client of this library, in the binary.
//!
//! # Names of frames and rotations
//!
//! - A rotation or pose is named `a_from_b`: it maps coordinates in frame `b` to frame
//!   `a` (`world_from_segment * v_in_segment = v_in_world`), Craig's `{}^a R_b`.
//! - A vector names its frame last: `<quantity>_in_<frame>` (`acc_in_frame0`,
//!   `omega_in_world`); a point also names its origin (`sensor_in_frame0`: the
//!   sensor's position from the frame-0 origin, in frame 0).
//! - Frames: `world` (the suit's, z up), `frame0` ... `frame48` (the model's DH
//!   frames, frame 0 at the right toe, y up), `segment` (the DH frame a segment's mass
//!   is attached to), `sensor` (an IMU's own axes).
//! - Units are SI (m, s, kg, rad, N, N m) unless a name says otherwise (`_ns`, `_deg`,
//!   `_ms`, `_kg`).
//!
//! The wire types of `ergostream_proto` keep their published names and layout.

pub mod analysis;
pub mod bridge;
pub mod dashboard;
pub mod dynamics;
pub mod ergo;
pub mod ingest;
pub mod interchange;
pub mod ipc;
pub mod model;
pub mod pipeline;
pub mod scores;
pub mod service;
pub mod sim;
pub mod support;
pub mod tools;
