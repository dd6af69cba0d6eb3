//! Recorded sessions: the `.ergo` file format and the commands that write, replay and
//! inspect it.

pub mod format;
