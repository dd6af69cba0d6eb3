//! Analysis: the pipeline run after the fact over a recording, and what it writes.
//!
//! - [`analyze`]: the pipeline over a session, record by record, either assembly.
//! - [`calibration`]: the calibration it uses, found before it runs.
//! - [`outputs`]: an analysis written into a folder (tables, OpenSim files, [`plot`],
//!   [`report`]).
//! - [`joint_states`]: inverse dynamics alone, over a CSV of joint states (`dynamics`).

pub mod analyze;
pub mod calibration;
mod cells;
pub mod joint_states;
pub mod outputs;
pub mod plot;
pub mod report;
