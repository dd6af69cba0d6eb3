//! The one plausibility rule of every entry: live ingest, the MVN and Zenoh bridges,
//! `send`, the dashboard and the importers hold what they take in to these bounds, so a
//! value no body or sensor can produce (a corrupt datagram, a typo, a hostile peer) is
//! refused with its reason wherever it comes in, never turned into a load or an alert.
//!
//! The bounds are far beyond what a person wearing a suit does (body-worn IMUs saturate
//! near 35 rad/s and 160 m/s²) and far below where the arithmetic of the loads breaks
//! down, so no real measurement is refused.

use core::fmt;

use crate::{ImuFrame, ImuSample, N_SENSORS};

/// Largest angular rate, rad/s, on any axis.
pub const MAX_RATE_RAD_S: f64 = 100.0;
/// Largest free acceleration, m/s², on any axis.
pub const MAX_FREE_ACC_M_S2: f64 = 2000.0;
/// Largest hand load, kg: beyond any mass a person holds (the heaviest lifts on record
/// are near 500 kg); more is corrupt data or a typo, not a measurement.
pub const MAX_HAND_LOAD_KG: f64 = 500.0;
/// A quaternion whose norm is further than this from 1 is not a rotation.
pub const UNIT_TOLERANCE: f32 = 1e-3;

/// What is implausible about a value, and where.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Implausible {
    /// Bits for sensors that do not exist.
    UnknownSensors {
        mask: u32,
    },
    NonFinite {
        sensor: usize,
        field: &'static str,
    },
    NotUnit {
        sensor: usize,
        norm: f32,
    },
    /// A component beyond its bound (`max`, in the field's unit).
    OutOfRange {
        sensor: usize,
        field: &'static str,
        value: f32,
        max: f64,
    },
}

impl std::error::Error for Implausible {}

/// A hand load that is not a mass from 0 to [`MAX_HAND_LOAD_KG`], kg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImplausibleHandLoad {
    pub kg: f64,
}

impl fmt::Display for ImplausibleHandLoad {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "hand load {:e} kg is not a mass from 0 to {MAX_HAND_LOAD_KG} kg",
            self.kg
        )
    }
}

impl fmt::Display for Implausible {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let site = |s: usize| crate::SensorSite::ALL.get(s).map_or("?", |s| s.name());
        match *self {
            Implausible::UnknownSensors { mask } => {
                write!(f, "sensor mask {mask:#x} names sensors that do not exist")
            }
            Implausible::NonFinite { sensor, field } => write!(f, "{} {field}: not finite", site(sensor)),
            Implausible::NotUnit { sensor, norm } => {
                write!(
                    f,
                    "{} orientation: norm {norm}, not 1 within {UNIT_TOLERANCE}",
                    site(sensor)
                )
            }
            Implausible::OutOfRange {
                sensor,
                field,
                value,
                max,
            } => write!(f, "{} {field}: {value:e} is beyond ±{max}", site(sensor)),
        }
    }
}

impl std::error::Error for ImplausibleHandLoad {}

/// Checks one sensor's sample (`sensor`: its index, for the error).
pub fn check_sample(sensor: usize, s: &ImuSample) -> Result<(), Implausible> {
    for (field, values) in [
        ("orientation_wxyz", &s.orientation_wxyz[..]),
        ("free_acc_world", &s.free_acc_world[..]),
        ("gyro_sensor", &s.gyro_sensor[..]),
    ] {
        if values.iter().any(|v| !v.is_finite()) {
            return Err(Implausible::NonFinite { sensor, field });
        }
    }
    let norm = s.orientation_wxyz.iter().map(|v| v * v).sum::<f32>().sqrt();
    if (norm - 1.0).abs() > UNIT_TOLERANCE {
        return Err(Implausible::NotUnit { sensor, norm });
    }
    for (field, values, max) in [
        ("free_acc_world", &s.free_acc_world, MAX_FREE_ACC_M_S2),
        ("gyro_sensor", &s.gyro_sensor, MAX_RATE_RAD_S),
    ] {
        if let Some(&value) = values.iter().find(|v| f64::from(v.abs()) > max) {
            return Err(Implausible::OutOfRange {
                sensor,
                field,
                value,
                max,
            });
        }
    }
    Ok(())
}

/// Checks every present sample of a frame and its sensor mask.
pub fn check_frame(frame: &ImuFrame) -> Result<(), Implausible> {
    if frame.valid_mask >> N_SENSORS != 0 {
        return Err(Implausible::UnknownSensors {
            mask: frame.valid_mask,
        });
    }
    for (i, s) in frame.samples.iter().enumerate() {
        if frame.valid_mask & (1 << i) != 0 {
            check_sample(i, s)?;
        }
    }
    Ok(())
}

/// Checks a hand load, kg.
pub fn check_hand_load(kg: f64) -> Result<(), ImplausibleHandLoad> {
    if kg.is_finite() && (0.0..=MAX_HAND_LOAD_KG).contains(&kg) {
        Ok(())
    } else {
        Err(ImplausibleHandLoad { kg })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ImuSample {
        ImuSample {
            orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        }
    }

    #[test]
    fn each_bound_refuses_just_beyond_it_and_takes_just_within() {
        let mut s = sample();
        assert_eq!(check_sample(0, &s), Ok(()));
        s.free_acc_world[2] = 2000.0;
        assert_eq!(check_sample(0, &s), Ok(()));
        s.free_acc_world[2] = -2000.5;
        assert!(matches!(
            check_sample(3, &s),
            Err(Implausible::OutOfRange {
                sensor: 3,
                field: "free_acc_world",
                ..
            })
        ));
        let mut s = sample();
        s.gyro_sensor[0] = 3e38;
        let e = check_sample(6, &s).unwrap_err();
        assert!(e.to_string().contains("3e38"), "{e}");
        let mut s = sample();
        s.orientation_wxyz = [1.01, 0.0, 0.0, 0.0];
        assert!(matches!(check_sample(0, &s), Err(Implausible::NotUnit { .. })));
        s.orientation_wxyz[1] = f32::NAN;
        assert!(matches!(check_sample(0, &s), Err(Implausible::NonFinite { .. })));
        assert_eq!(check_hand_load(500.0), Ok(()));
        assert_eq!(check_hand_load(0.0), Ok(()));
        for kg in [1e30, -0.1, f64::NAN, f64::INFINITY] {
            assert!(check_hand_load(kg).is_err(), "{kg}");
        }
        assert!(check_hand_load(1e30).unwrap_err().to_string().contains("1e30"));
    }

    #[test]
    fn a_frame_is_checked_on_its_present_samples_only() {
        let mut f = ImuFrame {
            valid_mask: 1 << 2,
            ..Default::default()
        };
        f.samples[2] = sample();
        f.samples[5].free_acc_world = [3e38, 0.0, 0.0];
        assert_eq!(check_frame(&f), Ok(()));
        f.valid_mask |= 1 << 5;
        assert!(check_frame(&f).is_err());
        f.valid_mask = 1 << N_SENSORS;
        assert_eq!(
            check_frame(&f),
            Err(Implausible::UnknownSensors { mask: 1 << N_SENSORS })
        );
    }
}
