//! Recorded sessions: the `.ergo` file format and the commands that write, replay and
//! inspect it.

pub mod analyze;
pub mod format;
pub mod inspect;
pub mod interchange;
pub mod opensim;
pub mod orientation_csv;
pub mod plot;
pub mod record;
pub mod replay;
pub mod table;
