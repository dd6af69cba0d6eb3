//! ergostream: live IMU streaming and whole-body inverse dynamics for wearable-sensor
//! ergonomics.
//!
//! Data flow: [`model`] (the body, built once) → [`sim`] (synthetic movements) →
//! [`dynamics`] (kinematics and Newton–Euler per frame) → [`batch`] (recorded joint
//! states in, joint loads out) and [`demo`].

pub mod batch;
pub mod cli;
pub mod demo;
pub mod dynamics;
pub mod model;
pub mod sim;
