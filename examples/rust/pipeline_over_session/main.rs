//! The live pipeline in-process over a recorded session, as fast as the machine goes:
//! the frames' peak L5/S1 extension moment and the alerts it raised.
//!
//!     cargo run --example pipeline_over_session -- replay_data/squat-symmetric-close.ergo

use std::error::Error;
use std::io::Write;

use ergostream::ergo::reader::{self, mass_change, RecordRef};
use ergostream::model::spec::BodySpec;
use ergostream::pipeline::calibrate::LayoutSource;
use ergostream::pipeline::recording_run::{Filtering, RecordingRun};
use ergostream::pipeline::PipelineConfig;

fn main() -> Result<(), Box<dyn Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: pipeline_over_session SESSION.ergo")?;
    let session = reader::read(path.as_ref())?;
    // The paper's model and subject; a session made by another suit declares its sensors.
    let model = BodySpec::default().build()?;
    let config = PipelineConfig {
        rate_hz: session.header.rate_hz,
        layout: LayoutSource::Declared(session.header.layout()?),
        ..PipelineConfig::default()
    };
    let mut run = RecordingRun::new(&model, config, Filtering::Live)?;
    let (mut rows, mut peak_nm) = (0u64, 0.0f64);
    let mut out = std::io::stdout().lock();
    let mut take = |run: &mut RecordingRun, out: &mut dyn Write| -> std::io::Result<()> {
        for row in run.rows.drain(..) {
            rows += 1;
            peak_nm = peak_nm.max(row.named[0]);
        }
        for alert in run.alerts.drain(..) {
            writeln!(
                out,
                "{:>8.2} s  {:?} {:?} {:?}: level {:.0}, peak {:.0}",
                alert.start_ns.saturating_sub(session.frames[0].timestamp_ns) as f64 * 1e-9,
                alert.phase,
                alert.severity,
                alert.quantity,
                alert.level,
                alert.peak
            )?;
        }
        Ok(())
    };
    for record in session.in_file_order() {
        match record {
            RecordRef::HandLoad(h) => {
                if let Some((t_ns, kg)) = mass_change(h) {
                    run.hand_load(t_ns, kg);
                }
            }
            RecordRef::Imu(frame) => {
                run.frame(&model, frame)?;
                take(&mut run, &mut out)?;
            }
            RecordRef::Truth(_) | RecordRef::Annotation(_) | RecordRef::Alert(_) => {}
        }
    }
    run.finish(&model)?;
    take(&mut run, &mut out)?;
    writeln!(
        out,
        "{rows} output frames; peak L5/S1 extension {peak_nm:.1} N m; {}",
        run.screen
    )?;
    Ok(())
}
