//! `demo`: its console prints each alert once (the service's log of alerts is off
//! there) with times from the session's start, and its dashboard answers beside it.

mod common;

use std::io::{Read, Write};
use std::time::Duration;

use common::procs::{ergostream, spawn_collecting, wait_exit, wait_for, Prefix};

#[test]
fn the_demo_prints_each_alert_once_from_the_session_start_and_runs_the_dashboard() {
    let prefix = Prefix::new("demo_console");
    let (mut demo, out, err) = spawn_collecting(&mut ergostream(
        &prefix,
        &["demo", "--duration", "12", "--dashboard", "127.0.0.1:0"],
    ));
    let mut addr = None;
    wait_for("the dashboard's address", Duration::from_secs(30), || {
        addr = err.lock().unwrap().iter().find_map(|l| {
            l.split("ergostream dashboard: http://")
                .nth(1)
                .and_then(|a| a.split('/').next())
                .map(str::to_string)
        });
        addr.is_some()
    });
    let addr = addr.unwrap();
    let mut s = std::net::TcpStream::connect(&addr).unwrap();
    write!(
        s,
        "GET /api/subjects HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).unwrap();
    assert!(reply.starts_with("HTTP/1.1 200"), "{reply}");
    assert!(reply.contains("\"id\":1"), "{reply}");

    assert!(wait_exit(&mut demo, Duration::from_secs(60)).success());
    let out = out.lock().unwrap().clone();
    let err = err.lock().unwrap().clone();
    let starts: Vec<&String> = out
        .iter()
        .filter(|l| l.contains("L5/S1 compression above"))
        .collect();
    assert!(!starts.is_empty(), "the paper tasks raise alerts: {out:?}");
    let mut seen = std::collections::HashSet::new();
    for l in &starts {
        assert!(seen.insert(l.as_str()), "printed twice: {l}");
        let since: f64 = l
            .split("since ")
            .nth(1)
            .and_then(|t| t.split(' ').next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("{l}"));
        assert!((0.0..12.0).contains(&since), "time from the session's start: {l}");
    }
    assert!(
        !err.iter().any(|l| l.contains("L5/S1 compression")),
        "the log repeats the console's alerts: {err:?}"
    );
    let first = out.iter().find(|l| l.starts_with("t ")).expect("a loads line");
    let t: f64 = first.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(t < 1.0, "the first loads line counts from the start: {first}");
}
