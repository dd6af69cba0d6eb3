//! One reader (and, where we write it, one writer) per outside format: OpenSim
//! OpenSense tables ([`opensim`]), orientation CSV ([`orientation_csv`]), Xsens MVNX
//! ([`mvnx`]) and the per-sensor exports ([`per_sensor`], its vendors [`xsens_mt`] and
//! [`movella_dot`] as data).

pub mod movella_dot;
pub mod mvnx;
pub mod opensim;
pub mod orientation_csv;
pub mod per_sensor;
pub mod xsens_mt;
