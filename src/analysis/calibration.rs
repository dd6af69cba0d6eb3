//! Which sensor-to-segment calibration an analysis uses, found before it runs.
//!
//! A recording known in whole need not start with its N-pose: the first still N-pose
//! anywhere in it ([`survey`]) calibrates every frame, those before it included.
//! A trial cut from a longer recording may have none: another session of the same suit
//! as worn lends its N-pose (`analyze --calibration OTHER`), or the recording's own
//! system states the N-pose it calibrated with ([`StatedNPose`], written by the MVNX
//! import; [`stated`]).

use std::io::Read;

use ergostream_proto::{SensorSite, N_SENSORS};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion};

use crate::ergo::format::{Record, SessionError, SessionReader, StatedNPose};
use crate::model::layout::SensorLayout;
use crate::model::Model;
use crate::pipeline::calibrate::{neutral_orientations, Calibration, LayoutSource};
use crate::pipeline::recording_run::FrameScreen;
use crate::pipeline::{calibration_stage, PipelineConfig};

/// A calibration an analysis is given, and what the outputs call it.
#[derive(Debug, Clone)]
pub struct GivenCalibration {
    pub calibration: Calibration,
    /// `the still N-pose of S ending at 12.40 s`, `MVN's own: ...`.
    pub described: String,
}

/// Why a stated N-pose cannot calibrate a layout.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatedNPoseError {
    #[error("the stated N-pose ({by}) has no orientation of the layout's sensor `{sensor}`")]
    MissingSensor { by: String, sensor: &'static str },
    #[error("the stated N-pose ({by}) names `{name}`, which is no sensor")]
    UnknownSensor { by: String, name: String },
    #[error("the stated N-pose ({by}): `{sensor}`'s quaternion has norm {norm}, not 1")]
    NotUnit { by: String, sensor: String, norm: f64 },
}

/// What a session holds to calibrate from, read before it is analysed.
#[derive(Debug)]
pub struct Survey {
    /// Its first still N-pose (through the frame checks of live ingest, as the pipeline
    /// calibrates).
    pub n_pose: Option<Calibration>,
    /// The N-pose its recording's system states (written before its first frame).
    pub stated: Option<StatedNPose>,
    /// The damage that stopped reading before either was found.
    pub damage: Option<SessionError>,
}

/// Reads the session `reader` reads up to its first still N-pose (its end without
/// one), calibrating the sensors of `layout` as the pipeline of `config` would.
pub fn survey<R: Read>(
    model: &Model,
    reader: &mut SessionReader<R>,
    layout: SensorLayout,
    mut config: PipelineConfig,
) -> Survey {
    config.layout = LayoutSource::Declared(layout);
    let mut calibrator = calibration_stage(model, &config);
    let mut screen = FrameScreen::default();
    let mut found = Survey {
        n_pose: None,
        stated: None,
        damage: None,
    };
    while let Some(record) = reader.next_record() {
        match record {
            Ok(Record::Imu(f)) => {
                if screen.check(&f).is_ok() {
                    found.n_pose = calibrator.observe(&f);
                    if found.n_pose.is_some() {
                        break;
                    }
                }
            }
            Ok(Record::NPose(n)) => found.stated = Some(n),
            Ok(_) => {}
            Err(e) => {
                found.damage = Some(e);
                break;
            }
        }
    }
    found
}

/// `c` for the sensors of `layout` only (each of them calibrated in `c`; `None`
/// names one that is not), without gyroscope biases: they change at every power-on,
/// so another recording's are not this one's.
pub fn for_layout(c: &Calibration, layout: SensorLayout) -> Result<Calibration, SensorSite> {
    if let Some(s) = layout.sites().find(|s| !c.layout.contains(*s)) {
        return Err(s);
    }
    let mut out = c.clone();
    out.layout = layout;
    for (i, site) in SensorSite::ALL.iter().enumerate() {
        out.gyro_bias[i] = nalgebra::Vector3::zeros();
        if !layout.contains(*site) {
            out.mount[i] = Matrix3::identity();
        }
    }
    Ok(out)
}

/// The calibration of a stated N-pose for the sensors of `layout` (every one of them
/// stated), as a still window in that pose gives it (no gyroscope biases: the
/// recording's system has taken them off).
pub fn stated(model: &Model, n: &StatedNPose, layout: SensorLayout) -> Result<Calibration, StatedNPoseError> {
    let mut world_from_sensor = [Matrix3::identity(); N_SENSORS];
    let mut seen = 0u32;
    for (name, wxyz) in &n.sensors {
        let Some(site) = SensorSite::ALL.iter().find(|s| s.name() == name) else {
            return Err(StatedNPoseError::UnknownSensor {
                by: n.source.clone(),
                name: crate::support::files::excerpt(name).into_owned(),
            });
        };
        let norm = wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !norm.is_finite() || (norm - 1.0).abs() > f64::from(ergostream_proto::plausible::UNIT_TOLERANCE) {
            return Err(StatedNPoseError::NotUnit {
                by: n.source.clone(),
                sensor: name.clone(),
                norm,
            });
        }
        let q = UnitQuaternion::from_quaternion(Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]));
        world_from_sensor[*site as usize] = *q.to_rotation_matrix().matrix();
        seen |= 1 << *site as u32;
    }
    if let Some(s) = layout.sites().find(|s| seen & (1 << *s as u32) == 0) {
        return Err(StatedNPoseError::MissingSensor {
            by: n.source.clone(),
            sensor: s.name(),
        });
    }
    Ok(Calibration::of_n_pose(
        &neutral_orientations(model),
        &world_from_sensor,
        layout,
        n.timestamp_ns,
    ))
}
