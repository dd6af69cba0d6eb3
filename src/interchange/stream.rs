//! Recordings read frame by frame (vendor files of any length) into a session file,
//! in bounded memory.

use std::path::Path;

use ergostream_proto::{status, ImuFrame};

use super::sensors_not_in;
use super::{derive_rates, ImportError, ImportNotice, ImportReport};
use crate::ergo::format::{Header, Record, SessionWriter, StatedNPose};
use crate::model::layout::SensorLayout;
use crate::support::files::{Output, WriteError};

/// What a [`FrameStream`] knows before its first frame.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamFacts {
    /// Nominal frame rate, Hz.
    pub rate_hz: f64,
    /// Sensors the recording declares (bit i: `SensorSite` index i).
    pub declared: u32,
}

/// A recording read frame by frame.
pub trait FrameStream {
    fn facts(&self) -> &StreamFacts;
    /// The next frame, numbered (`sequence`: gaps are missing frames; `timestamp_ns`;
    /// `subject_id`), its samples marked [`status::GYRO_DERIVED`] where the angular
    /// rates are still to be derived and [`status::NO_FREE_ACC`] where the free
    /// acceleration is unknown. `Ok(None)` at the end.
    fn next_frame(&mut self) -> Result<Option<ImuFrame>, ImportError>;
    /// What was skipped, replaced or derived on the way, one sentence each (naming the
    /// file), for the user; asked once the stream has ended.
    fn notices(&self) -> Vec<String>;
    /// The N-pose the recording's own system calibrated with, when it states one (MVNX);
    /// asked once the stream is open, before its first frame.
    fn stated_n_pose(&self) -> Option<StatedNPose> {
        None
    }
}

/// Frames per block of rate derivation: the memory a stream import holds.
const BLOCK_FRAMES: usize = 512;

/// [`derive_rates`] over a stream: frames go in, and come out in order once their
/// next neighbour is known, each with its derived rates.
struct RateWindow {
    rate_hz: f64,
    frames: Vec<ImuFrame>,
    /// Frames at the front of `frames` that went out already (context for the next).
    sent: usize,
}

impl RateWindow {
    fn new(rate_hz: f64) -> Self {
        RateWindow {
            rate_hz,
            frames: Vec::with_capacity(BLOCK_FRAMES),
            sent: 0,
        }
    }

    fn push<E>(&mut self, f: ImuFrame, mut out: impl FnMut(&ImuFrame) -> Result<(), E>) -> Result<(), E> {
        self.frames.push(f);
        if self.frames.len() < BLOCK_FRAMES {
            return Ok(());
        }
        derive_rates(&mut self.frames, self.rate_hz);
        let last = self.frames.len() - 1;
        for f in &self.frames[self.sent..last] {
            out(f)?;
        }
        // The last two stay: one as the next block's context, one still to go out.
        self.frames.drain(..last - 1);
        self.sent = 1;
        Ok(())
    }

    fn finish<E>(mut self, mut out: impl FnMut(&ImuFrame) -> Result<(), E>) -> Result<(), E> {
        derive_rates(&mut self.frames, self.rate_hz);
        for f in &self.frames[self.sent..] {
            out(f)?;
        }
        Ok(())
    }
}

impl ImportReport {
    fn count(&mut self, f: &ImuFrame) {
        self.frames += 1;
        for (i, s) in f.samples.iter().enumerate() {
            if f.valid_mask & (1 << i) != 0 {
                self.samples += 1;
                self.derived_rates += usize::from(s.status & status::GYRO_DERIVED != 0);
                self.no_free_acc += usize::from(s.status & status::NO_FREE_ACC != 0);
            }
        }
    }
}

/// Writes the stream `open` opens as a session at `out` (rates derived where it has
/// none; header: `subject`, `source`, the declared sensors). A declared sensor without
/// a single sample is left out of the layout: the stream is opened and written a second
/// time. The file appears only once complete.
pub fn import_stream(
    mut open: impl FnMut() -> Result<Box<dyn FrameStream>, ImportError>,
    out: &Path,
    file: &str,
    subject: u32,
    source: &str,
    mut notice: impl FnMut(ImportNotice<'_>),
) -> Result<ImportReport, ImportError> {
    let mut stream = open()?;
    let mut layout = stream.facts().declared;
    loop {
        let (report, seen) = write_stream(stream.as_mut(), out, subject, source, layout)?;
        if seen == 0 {
            return Err(ImportError::NoSamples { file: file.into() });
        }
        if seen == layout {
            for n in stream.notices() {
                notice(ImportNotice::Reader { file, message: &n });
            }
            return Ok(report);
        }
        let absent = sensors_not_in(seen);
        let absent: Vec<&'static str> = absent
            .into_iter()
            .filter(|name| SensorLayout::from_mask(layout).names().contains(name))
            .collect();
        notice(ImportNotice::AbsentSensors {
            file,
            sensors: &absent,
        });
        layout = seen;
        stream = open()?;
    }
}

/// One pass: the session with `layout` in its header; the report and the sensors seen.
fn write_stream(
    stream: &mut dyn FrameStream,
    path: &Path,
    subject: u32,
    source: &str,
    layout: u32,
) -> Result<(ImportReport, u32), ImportError> {
    let rate_hz = stream.facts().rate_hz;
    let header = Header::new(subject, "paper", source, rate_hz).with_layout(SensorLayout::from_mask(layout));
    let mut out = Output::create(path)?;
    let write_error = |source: std::io::Error| -> ImportError {
        WriteError::Write {
            file: path.display().to_string(),
            source,
        }
        .into()
    };
    let mut report = ImportReport {
        frames: 0,
        rate_hz,
        samples: 0,
        derived_rates: 0,
        no_free_acc: 0,
    };
    let mut seen = 0;
    {
        let mut w = SessionWriter::new(&mut out, &header).map_err(write_error)?;
        if let Some(n) = stream.stated_n_pose() {
            w.write(&Record::NPose(n)).map_err(write_error)?;
        }
        let mut window = RateWindow::new(rate_hz);
        let mut put = |f: &ImuFrame| -> Result<(), ImportError> {
            report.count(f);
            w.write(&Record::Imu(Box::new(*f))).map_err(write_error)
        };
        while let Some(f) = stream.next_frame()? {
            seen |= f.valid_mask;
            window.push(f, &mut put)?;
        }
        window.finish(&mut put)?;
        w.flush().map_err(write_error)?;
    }
    if seen == layout {
        out.commit()?;
    }
    Ok((report, seen))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    /// Frames of one sensor turning at a varying rate, rates to be derived.
    fn turning(n: usize, rate_hz: f64) -> Vec<ImuFrame> {
        (0..n)
            .map(|k| {
                let t = k as f64 / rate_hz;
                let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.3 * t, (2.0 * t).sin(), 0.1 * t * t));
                let mut f = ImuFrame {
                    sequence: k as u64,
                    timestamp_ns: 1_000_000_000 + (t * 1e9).round() as u64,
                    valid_mask: 1,
                    ..Default::default()
                };
                f.samples[0].orientation_wxyz = [q.w as f32, q.i as f32, q.j as f32, q.k as f32];
                f.samples[0].status = status::GYRO_DERIVED | status::NO_FREE_ACC;
                f
            })
            .collect()
    }

    #[test]
    fn streamed_rates_equal_the_whole_table_s() {
        for n in [
            1,
            2,
            BLOCK_FRAMES - 1,
            BLOCK_FRAMES,
            BLOCK_FRAMES + 1,
            3 * BLOCK_FRAMES + 7,
        ] {
            let mut whole = turning(n, 100.0);
            derive_rates(&mut whole, 100.0);
            let mut streamed = Vec::new();
            let mut window = RateWindow::new(100.0);
            for f in turning(n, 100.0) {
                window
                    .push(f, |f| -> Result<(), ()> {
                        streamed.push(*f);
                        Ok(())
                    })
                    .unwrap();
            }
            window
                .finish(|f| -> Result<(), ()> {
                    streamed.push(*f);
                    Ok(())
                })
                .unwrap();
            assert_eq!(streamed, whole, "{n} frames");
        }
    }
}
