//! Recorded sessions: the `.ergo` file format and the commands that write, replay and
//! inspect it.

pub mod analyze;
pub mod format;
pub mod inspect;
pub mod opensim;
pub mod plot;
pub mod record;
pub mod replay;
pub mod table;
