//! `bench service`: generator, service and subscriber as processes of their own.

mod common;

use common::procs::{ergostream, Prefix};

/// `bench service` runs generator, service and subscriber (through a gateway) for each
/// subject count and reports every frame through (no loss at a light load), with its
/// figures.
#[test]
fn the_service_bench_runs_its_three_processes_and_loses_nothing() {
    let prefix = Prefix::new("bench");
    let out = ergostream(
        &prefix,
        &[
            "bench",
            "service",
            "--subjects",
            "1,3",
            "--duration",
            "3",
            "--prefix",
            &prefix.0,
        ],
    )
    .output()
    .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let rows: Vec<Vec<&str>> = stdout
        .lines()
        .map(|l| l.split_whitespace().filter(|c| *c != "|").collect::<Vec<_>>())
        .filter(|c| c.first().is_some_and(|c| c.parse::<u32>().is_ok()))
        .collect();
    assert_eq!(rows.len(), 2, "{stdout}");
    for (r, n) in rows.iter().zip([1u64, 3]) {
        let num = |i: usize| r[i].parse::<f64>().unwrap();
        assert_eq!(num(0) as u64, n);
        assert!(num(1).is_finite() && num(1) >= 0.0, "idle share: {stdout}");
        // 6 s of session (3 s + the still start) at 100 Hz per subject.
        assert_eq!(num(2) as u64, 600 * n, "{stdout}");
        assert_eq!(num(3), num(2), "the service received every frame: {stdout}");
        assert!(
            num(4) > 0.0 && num(5) == num(4),
            "the subscriber got every output: {stdout}"
        );
        assert_eq!(r.len(), 17, "{stdout}");
        assert!((6..=16).all(|i| num(i).is_finite() && num(i) >= 0.0), "{stdout}");
    }
    assert!(prefix.leftovers().is_empty(), "{:?}", prefix.leftovers());
}
