//! Prints one subject's L5/S1 loads as the service publishes them: sequence, hand load
//! (kg), extension, lateral flexion, twist (N m) and disc compression (N).
//!
//!     cargo run --example subscribe_loads -- [--subject 1] [--count N] [--prefix ergostream_]

use std::error::Error;
use std::io::Write;

use ergostream::ingest::{run_stream, StreamEvent};
use ergostream::ipc::{IpcError, IpcSettings, StreamSubscriber};
use ergostream_proto::{LoadFrame, Topic};
use iceoryx2::prelude::CallbackProgression;

fn main() -> Result<(), Box<dyn Error>> {
    let (mut subject, mut count, mut prefix) = (1u32, u64::MAX, None::<String>);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--subject" => subject = value()?.parse()?,
            "--count" => count = value()?.parse()?,
            "--prefix" => prefix = Some(value()?),
            _ => return Err(format!("unknown argument `{a}`").into()),
        }
    }
    let settings = IpcSettings::new(None, prefix.as_deref())?;
    let node = settings.node(&format!("example-subscribe-loads-{}", std::process::id()))?;
    let loads = StreamSubscriber::<LoadFrame>::new(&node, Topic::Loads, subject)?;
    eprintln!("subscribed to subject {subject}'s loads");
    let mut received = 0;
    let mut out = std::io::stdout().lock();
    run_stream(&node, &loads, None, |event| -> Result<_, IpcError> {
        match event {
            StreamEvent::Frame(f) => {
                let [extension, lateral, twist] = [f.named[0], f.named[1], f.named[2]];
                let line = writeln!(
                    out,
                    "{} {:.1} kg  L5/S1 {extension:.1} {lateral:.1} {twist:.1} N m  {:.0} N",
                    f.sequence, f.hand_load_kg, f.l5s1_compression_n
                );
                if line.is_err() {
                    // The reader went away (a closed pipe): nothing more to print.
                    return Ok(CallbackProgression::Stop);
                }
                received += 1;
            }
            StreamEvent::Lost => eprintln!("no loads for a while"),
            StreamEvent::Died => eprintln!("the service's process died"),
            _ => {}
        }
        Ok(if received >= count {
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        })
    })?;
    Ok(())
}
