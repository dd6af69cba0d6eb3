//! Arguments and recorded times outside what can be meant are refused or reported, not
//! taken literally: a simulator asked for 10¹² Hz or 100 000 workers, a replay of a
//! session with a 10⁹ s pause.

mod common;

use std::process::Stdio;
use std::time::Duration;

use common::procs::{ergostream, wait_exit, Prefix, Proc};
use ergostream::session::format::{Header, Record, SessionWriter};
use ergostream_proto::ImuFrame;

fn output(prefix: &Prefix, args: &[&str]) -> (bool, String) {
    let mut p = Proc(
        ergostream(prefix, args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = wait_exit(&mut p, Duration::from_secs(30));
    let mut err = String::new();
    std::io::Read::read_to_string(p.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    (status.success(), err)
}

#[test]
fn simulator_arguments_out_of_range_are_refused_before_anything_is_opened() {
    let prefix = Prefix::new("simargs");
    for (args, expected) in [
        (
            &["--rate-hz", "1e12"][..],
            "rate 1e12: must be between 1 and 1000",
        ),
        (&["--rate-hz", "0"], "rate 0: must be between 1 and 1000"),
        (&["--lead-in", "1e12"], "lead-in 1e12: must be between 0 and 600"),
        (
            &["--subjects", "100000"],
            "subjects 100000: must be between 1 and 1000",
        ),
        (
            &["--first-subject", "4294967295", "--subjects", "2"],
            "last subject id 4.294967296e9",
        ),
        (
            &["--speed", "1e-300"],
            "speed 1e-300: must be between 0.01 and 1000",
        ),
        (&["--duration=-1"], "--duration -1: must be a positive number"),
        (
            &["--heading-offset-deg", "400"],
            "heading offset 400: must be between 0 and 180",
        ),
        (
            &["--heading-drift-deg-per-min", "NaN"],
            "heading drift NaN: must be between 0 and 60",
        ),
    ] {
        let mut all = vec!["simulate", "--count", "10"];
        all.extend_from_slice(args);
        let (ok, err) = output(&prefix, &all);
        assert!(!ok, "{args:?} accepted");
        assert!(err.contains(expected), "{args:?}: {err}");
        assert!(
            prefix.leftovers().is_empty(),
            "{args:?} left {:?}",
            prefix.leftovers()
        );
    }
}

#[test]
fn a_replayed_pause_of_a_billion_seconds_is_shortened_and_reported() {
    let prefix = Prefix::new("replaygap");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gap.ergo");
    let header = Header::new(1, "paper", "test", 100.0);
    let mut w = SessionWriter::new(std::fs::File::create(&path).unwrap(), &header).unwrap();
    for k in 0..100u64 {
        let jump = if k >= 50 { 1_000_000_000 * 1_000_000_000 } else { 0 };
        let frame = ImuFrame {
            sequence: k,
            timestamp_ns: 1_000_000_000 + k * 10_000_000 + jump,
            subject_id: 1,
            ..ImuFrame::default()
        };
        w.write(&Record::Imu(Box::new(frame))).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    let (ok, err) = output(&prefix, &["replay", path.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(err.contains("replayed 100 frames"), "{err}");
    assert!(
        err.contains("1 pauses longer than 10 s replayed as one frame period"),
        "{err}"
    );
}

/// Runs `simulate` with an open-file limit of `soft` (and `hard`).
fn simulate_with_file_limit(prefix: &Prefix, subjects: &str, soft: u64, hard: u64) -> (bool, String) {
    use std::os::unix::process::CommandExt;
    let mut cmd = ergostream(
        prefix,
        &[
            "simulate",
            "--subjects",
            subjects,
            "--count",
            "5",
            "--fast",
            "--noise",
            "none",
        ],
    );
    // SAFETY: setrlimit is async-signal-safe; it runs in the child before exec.
    unsafe {
        cmd.pre_exec(move || {
            let limit = libc::rlimit {
                rlim_cur: soft,
                rlim_max: hard,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let out = cmd.output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn subjects_beyond_the_open_file_limit_are_refused_before_their_services_open() {
    let prefix = Prefix::new("simfiles");
    let (ok, err) = simulate_with_file_limit(&prefix, "100", 1024, 1024);
    assert!(!ok);
    assert!(err.contains("100 subjects need about"), "{err}");
    assert!(err.contains("(1024)"), "{err}");
    assert!(prefix.leftovers().is_empty(), "{:?}", prefix.leftovers());
    // A soft limit below the need is raised to the hard one.
    let (ok, err) = simulate_with_file_limit(&prefix, "100", 1024, 4096);
    assert!(ok, "{err}");
}
