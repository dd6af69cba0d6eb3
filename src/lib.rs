//! ergostream: live IMU streaming and whole-body inverse dynamics for wearable-sensor
//! ergonomics.
//!
//! Data flow: [`model`] (the body, built once) and [`sim`] (synthetic movements and
//! the suit) → [`simulate`] (IMU frames over [`ipc`]) → [`ingest`] (frame checks) →
//! [`pipeline`] (calibration, joint angles, filters, [`dynamics`], L5/S1 loads and
//! monitor) → [`service`] (topics out). [`demo`], [`evaluate`], [`send`],
//! [`subscribe`], [`batch`] and [`lift`] are the other commands; [`cli`] parses them.

pub mod batch;
pub mod cli;
pub mod clock;
pub mod describe;
pub mod dynamics;
pub mod evaluate;
pub mod ingest;
pub mod ipc;
pub mod model;
pub mod pipeline;
pub mod service;
pub mod session;
pub mod sim;
pub mod simulate;
