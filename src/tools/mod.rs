//! Tools that run the library as a whole against itself: [`evaluate`] (simulator and
//! pipeline against ground truth), [`bench`] (the service under load, as a user runs
//! it) and [`fuzz`] (entry points for hostile bytes).

pub mod bench;
pub mod evaluate;
#[doc(hidden)]
pub mod fuzz;
