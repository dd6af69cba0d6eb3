//! Live bridges: vendor real-time streams published as our IMU frames, so the
//! service (and any subscriber) takes a real suit the way it takes the simulator.
//!
//! - [`mvn`]: the Xsens MVN real-time network stream (UDP).
//! - [`zenoh`]: our own topics between hosts over Zenoh (gateways and a central host).

pub mod mvn;
pub mod zenoh;
