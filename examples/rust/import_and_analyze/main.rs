//! Another system's recording (OpenSense `.sto`, orientation CSV, MVNX, Xsens MT
//! Manager or Movella DOT exports) imported into a session and analysed with the
//! paper's zero-phase filter: its lifts and their peak L5/S1 loads.
//!
//!     cargo run --example import_and_analyze -- RECORDING [RATE_HZ]

use std::error::Error;
use std::io::Write;
use std::path::PathBuf;

use ergostream::analysis::analyze::{analyze, Sink};
use ergostream::ergo::format::open;
use ergostream::interchange::{as_session, ImportConfig};
use ergostream::model::spec::BodySpec;
use ergostream::pipeline::monitor::Alert;
use ergostream::pipeline::recording_run::{Filtering, Row};
use ergostream::pipeline::PipelineConfig;

/// Keeps nothing but the rows' count: the lifts and peaks come with the analysis.
struct Count(u64);

impl Sink for Count {
    type Error = std::convert::Infallible;
    fn rows(&mut self, rows: &[Row]) -> Result<(), Self::Error> {
        self.0 += rows.len() as u64;
        Ok(())
    }
    fn alerts(&mut self, _alerts: &[Alert]) -> Result<(), Self::Error> {
        Ok(())
    }
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1);
    let table = PathBuf::from(
        args.next()
            .ok_or("usage: import_and_analyze RECORDING [RATE_HZ]")?,
    );
    let rate_hz = args.next().map(|r| r.parse::<f64>()).transpose()?;
    let config = ImportConfig {
        table,
        out: PathBuf::new(),
        format: None,
        world: None,
        map: None,
        rate_hz,
        subject: 1,
        force: false,
        require_synced_clocks: false,
    };
    // A session is read as it is; anything else is imported into a temporary one.
    let input = as_session(config, |notice| eprintln!("{notice}"))?;
    let mut reader = open(input.path())?;
    let model = BodySpec::default().build()?;
    let pipeline = PipelineConfig {
        rate_hz: reader.header.rate_hz,
        ..PipelineConfig::default()
    };
    let a = analyze(&model, &mut reader, pipeline, Filtering::ZeroPhase, None, |_| {
        Ok(Count(0))
    })?;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{} frames, {} output rows, {} lifts",
        a.frames,
        a.sink.map_or(0, |s| s.0),
        a.lifts.len()
    )?;
    for (i, lift) in a.lifts.iter().enumerate() {
        let [ext, lat, twist, comp] = lift.peaks;
        writeln!(
            out,
            "lift {}: {:.1}-{:.1} s, peak L5/S1 {ext:.0} / {lat:.0} / {twist:.0} N m, {comp:.0} N",
            i + 1,
            (lift.start_ns - a.first_frame_ns.unwrap_or(0)) as f64 * 1e-9,
            (lift.end_ns - a.first_frame_ns.unwrap_or(0)) as f64 * 1e-9,
        )?;
    }
    Ok(())
}
