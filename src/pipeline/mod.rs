//! The per-subject pipeline: IMU frame → calibrated segment orientations → joint
//! angles → filtered angles, rates and accelerations → Newton–Euler loads → L5/S1
//! compression → threshold monitor.

pub mod angles;
pub mod calibrate;
pub mod filter;
