//! What every layer uses and nothing of ours: the monotonic clock ([`clock`]), the rules
//! by which commands read inputs and write outputs ([`files`]), fast numeric tables
//! ([`table`]) and numbers and error chains as messages show them ([`text`]).

pub mod clock;
pub mod files;
pub mod table;
pub mod text;
