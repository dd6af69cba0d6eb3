//! ergostream: live IMU streaming and whole-body inverse dynamics for wearable-sensor
//! ergonomics.
//!
//! Data flow: [`model`] (the body, built once) → [`sim`] (synthetic movements) →
//! [`dynamics`] (kinematics and Newton–Euler per frame) → [`batch`] (recorded joint
//! states in, joint loads out) and [`demo`].

pub mod batch;
pub mod cli;
pub mod clock;
pub mod demo;
pub mod dynamics;
pub mod evaluate;
pub mod ingest;
pub mod ipc;
pub mod lift;
pub mod model;
pub mod pipeline;
pub mod send;
pub mod service;
pub mod sim;
pub mod simulate;
pub mod subscribe;
