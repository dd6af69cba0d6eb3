//! The `.ergo` session file: ergostream's own recording format, and what reads and
//! writes it.
//!
//! - [`format`](mod@format): the file layout; a writer and a record-by-record reader.
//! - [`reader`]: a whole session in memory ([`replay`], [`crate::interchange::export()`]);
//!   [`inspect`] and [`crate::analysis::analyze`] read record by record, in bounded memory.
//! - [`record`]: live streams into a file; [`replay`]: a file onto the live streams.
//! - [`inspect`]: a session's time span, gaps, dropouts and what the frame checks of
//!   live ingest reject.

pub mod format;
pub mod inspect;
pub mod reader;
pub mod record;
pub mod replay;
