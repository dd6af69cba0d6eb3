//! Files in and out of every command, through the real binary: an output is never an
//! input, an existing output is replaced only with `--force` (or the command's own
//! documented rule), a failed command leaves its target as it was, and readers are
//! bounded (file size of configuration files, line length of tables, text quoted in
//! errors), checked under a 512 MiB address-space limit.

mod common;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::procs::Prefix;

/// Address space a bounded reader stays far below.
const MEMORY_LIMIT: u64 = 512 << 20;

/// The binary with `args`, on a prefix of its own (`run` here always fails before it
/// opens any IPC service).
fn command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ergostream"));
    c.args(args).env(
        "ERGOSTREAM_IPC_PREFIX",
        format!("es{}_files_cli_", std::process::id()),
    );
    c
}

fn ergostream(args: &[&str]) -> Output {
    command(args).output().expect("binary runs")
}

/// Runs with the address space limited to [`MEMORY_LIMIT`].
fn ergostream_limited(args: &[&str]) -> Output {
    let mut c = command(args);
    // SAFETY: setrlimit(2) only, between fork and exec.
    unsafe {
        c.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: MEMORY_LIMIT,
                rlim_max: MEMORY_LIMIT,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    c.output().expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The command failed by itself (exit status 1), not by a signal or an abort.
#[track_caller]
fn fails_cleanly(o: &Output) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "{:?}: {}", o.status, clip(&err));
    assert!(!err.contains("panicked"), "{}", clip(&err));
    err
}

/// At most 2000 characters of `s`, for assertion messages.
fn clip(s: &str) -> String {
    s.chars().take(2000).collect()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Names in `dir` (temporary files left behind would show here).
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn states(dir: &Path) -> PathBuf {
    let p = dir.join("states.csv");
    let o = ergostream(&["lift", "--states", s(&p)]);
    assert!(o.status.success(), "{}", stderr(&o));
    p
}

fn session(dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    let o = ergostream(&[
        "simulate",
        "--task",
        "stand",
        "--noise",
        "none",
        "--count",
        "300",
        "--out",
        s(&p),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    p
}

/// A small orientation CSV of one sensor.
fn orientation_csv(dir: &Path) -> PathBuf {
    let p = dir.join("v.csv");
    let mut text = String::from("time_s,waist_qw,waist_qx,waist_qy,waist_qz\n");
    for k in 0..20 {
        text += &format!("{:.2},1,0,0,0\n", k as f64 * 0.01);
    }
    std::fs::write(&p, text).unwrap();
    p
}

/// A sparse file of `len` NUL bytes (no disk blocks).
fn nul_file(path: &Path, len: u64) -> PathBuf {
    std::fs::File::create(path).unwrap().set_len(len).unwrap();
    path.to_path_buf()
}

/// `path`'s text followed by a line of `len` NUL bytes (sparse), without a newline.
fn append_long_line(path: &Path, len: u64) {
    let f = std::fs::OpenOptions::new().append(true).open(path).unwrap();
    let at = f.metadata().unwrap().len();
    f.set_len(at + len).unwrap();
}

// ---- 3. inputs destroyed ----

/// `dynamics --input x.csv --output x.csv` truncated its input before reading it; so
/// did a hard link or a symlink to it. Each is refused before anything is written and
/// the input keeps every byte.
#[test]
fn dynamics_refuses_an_output_that_is_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let input = states(dir.path());
    let original = std::fs::read(&input).unwrap();
    let hard = dir.path().join("hard.csv");
    std::fs::hard_link(&input, &hard).unwrap();
    let soft = dir.path().join("soft.csv");
    std::os::unix::fs::symlink(&input, &soft).unwrap();
    for output in [&input, &hard, &soft] {
        for force in [false, true] {
            let mut args = vec!["dynamics", "--input", s(&input), "--output", s(output)];
            if force {
                args.push("--force");
            }
            let err = fails_cleanly(&ergostream(&args));
            assert!(
                err.contains(&format!("{}: is the input {}", output.display(), input.display())),
                "{err}"
            );
            assert_eq!(std::fs::read(&input).unwrap(), original, "{output:?} {force}");
        }
    }
    // A model file is an input too.
    let model = dir.path().join("body.toml");
    let o = ergostream(&["model", "export", "--format", "toml", "-o", s(&model)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let model_text = std::fs::read(&model).unwrap();
    let err = fails_cleanly(&ergostream(&[
        "dynamics",
        "--input",
        s(&input),
        "--output",
        s(&model),
        "--model",
        s(&model),
        "--force",
    ]));
    assert!(err.contains("is the input"), "{err}");
    assert_eq!(std::fs::read(&model).unwrap(), model_text);
    let err = fails_cleanly(&ergostream(&[
        "model",
        "export",
        "--format",
        "urdf",
        "--model",
        s(&model),
        "-o",
        s(&model),
        "--force",
    ]));
    assert!(err.contains("is the input"), "{err}");
    assert_eq!(std::fs::read(&model).unwrap(), model_text);
}

/// `analyze D/loads.sto --out D` wrote its `loads.sto` over the session; a session
/// named `l5s1.png` was removed by `--no-plot`. Both are refused and the session kept.
#[test]
fn analyze_refuses_a_session_among_its_outputs() {
    let dir = tempfile::tempdir().unwrap();
    for (name, extra) in [("loads.sto", None), ("l5s1.png", Some("--no-plot"))] {
        let session = session(dir.path(), name);
        let original = std::fs::read(&session).unwrap();
        let mut args = vec!["analyze", s(&session), "--out", s(dir.path())];
        args.extend(extra);
        let err = fails_cleanly(&ergostream(&args));
        assert!(err.contains("is the input"), "{err}");
        assert_eq!(std::fs::read(&session).unwrap(), original, "{name}");
        std::fs::remove_file(&session).unwrap();
    }
    // Its configuration file is an input as well.
    let session = session(dir.path(), "s.ergo");
    let config = dir.path().join("out/alerts.csv");
    std::fs::create_dir(dir.path().join("out")).unwrap();
    std::fs::write(&config, "filter = \"paper\"\n").unwrap();
    let out = dir.path().join("out");
    let err = fails_cleanly(&ergostream(&[
        "analyze",
        s(&session),
        "--out",
        s(&out),
        "--config",
        s(&config),
    ]));
    assert!(err.contains("is the input"), "{err}");
    assert_eq!(std::fs::read_to_string(&config).unwrap(), "filter = \"paper\"\n");
}

/// `import v.csv --out h.ergo` with h.ergo a hard link to v.csv replaced the input, and
/// any existing output was overwritten silently.
#[test]
fn import_refuses_a_linked_output_and_replaces_an_existing_one_only_with_force() {
    let dir = tempfile::tempdir().unwrap();
    let table = orientation_csv(dir.path());
    let original = std::fs::read(&table).unwrap();
    let hard = dir.path().join("h.ergo");
    std::fs::hard_link(&table, &hard).unwrap();
    let err = fails_cleanly(&ergostream(&["import", s(&table), "--out", s(&hard), "--force"]));
    assert!(err.contains("is the input"), "{err}");
    assert_eq!(std::fs::read(&table).unwrap(), original);
    // A map file is an input.
    let map = dir.path().join("m.txt");
    std::fs::write(&map, "back = t3\n").unwrap();
    let err = fails_cleanly(&ergostream(&[
        "import",
        s(&table),
        "--map",
        s(&map),
        "--out",
        s(&map),
        "--force",
    ]));
    assert!(err.contains("is the input"), "{err}");
    assert_eq!(std::fs::read_to_string(&map).unwrap(), "back = t3\n");

    let out = dir.path().join("s.ergo");
    std::fs::write(&out, "keep me").unwrap();
    let err = fails_cleanly(&ergostream(&["import", s(&table), "--out", s(&out)]));
    assert!(
        err.contains(&format!("{}: exists", out.display())) && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me");
    let o = ergostream(&["import", s(&table), "--out", s(&out), "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(&out).unwrap().starts_with(b"ERGOSESS"));
}

/// Every command that writes a file refuses an existing one without `--force`, leaves
/// it as it was, and replaces it with `--force`; no temporary file is left behind.
#[test]
fn every_command_replaces_an_existing_output_only_with_force() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = states(d);
    let session = session(d, "s.ergo");
    let table = orientation_csv(d);
    let target = d.join("target.out");
    let t = s(&target);
    std::fs::write(&target, "keep me").unwrap();
    let commands: Vec<Vec<&str>> = vec![
        vec!["dynamics", "--input", s(&input), "--output", t],
        vec!["model", "export", "--format", "urdf", "-o", t],
        vec!["lift", "--states", t],
        vec!["simulate", "--task", "stand", "--count", "50", "--out", t],
        vec!["import", s(&table), "--format", "csv", "--out", t],
        vec!["export", s(&session), "--orientations", t],
        vec!["export", s(&session), "--csv", t],
    ];
    let before = names(d);
    for args in &commands {
        std::fs::write(&target, "keep me").unwrap();
        let err = fails_cleanly(&ergostream(args));
        assert!(
            err.contains(&format!("{t}: exists")) && err.contains("--force"),
            "{args:?}: {err}"
        );
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep me", "{args:?}");
        let mut forced = args.clone();
        forced.push("--force");
        let o = ergostream(&forced);
        assert!(o.status.success(), "{forced:?}: {}", stderr(&o));
        assert_ne!(std::fs::read_to_string(&target).ok().as_deref(), Some("keep me"));
        assert_eq!(names(d), before, "{args:?}: files left beside the target");
    }
    // Two outputs that are one file.
    let err = fails_cleanly(&ergostream(&[
        "export",
        s(&session),
        "--orientations",
        t,
        "--csv",
        t,
        "--force",
    ]));
    assert!(err.contains("given twice"), "{err}");
}

/// A command that fails after its output was opened leaves the existing target as it
/// was (it used to be truncated first) and no temporary file beside it.
#[test]
fn a_failed_command_leaves_its_target_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = states(d);
    let text = std::fs::read_to_string(&input).unwrap();
    let broken = d.join("broken.csv");
    std::fs::write(&broken, text.replacen("qd_25,", "", 1)).unwrap();
    let target = d.join("loads.csv");
    std::fs::write(&target, "earlier loads").unwrap();
    let before = names(d);
    let err = fails_cleanly(&ergostream(&[
        "dynamics",
        "--input",
        s(&broken),
        "--output",
        s(&target),
        "--force",
    ]));
    assert!(err.contains("missing column `qd_25`"), "{err}");
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "earlier loads");
    assert_eq!(names(d), before);
    // import: a bad table after the output was checked.
    let table = d.join("t.csv");
    std::fs::write(&table, "time_s,waist_qw,waist_qx,waist_qy,waist_qz\n0,2,0,0,0\n").unwrap();
    let out = d.join("s.ergo");
    std::fs::write(&out, "earlier session").unwrap();
    let before = names(d);
    let err = fails_cleanly(&ergostream(&["import", s(&table), "--out", s(&out), "--force"]));
    assert!(err.contains("quaternion norm 2"), "{err}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "earlier session");
    assert_eq!(names(d), before);
}

/// `record` writes its file in place (a recording stays readable under its name if the
/// process dies); an existing file is refused before subscribing, unless `--force`.
#[test]
fn record_refuses_an_existing_output_without_force() {
    let prefix = Prefix::new("files_record");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.ergo");
    std::fs::write(&out, "earlier recording").unwrap();
    let mut child = common::procs::Proc(
        common::procs::ergostream(&prefix, &["record", "--out", s(&out), "--count", "1"])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = common::procs::wait_exit(&mut child, std::time::Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.0.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("{}: exists", out.display())) && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "earlier recording");
}

// ---- 4. readers without bounds ----

/// A gigabyte of NUL bytes (a sparse file) given to each reader: a clear error under a
/// 512 MiB address-space limit, where they used to grow to 2-4 GB.
#[test]
fn a_gigabyte_of_nul_bytes_is_refused_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let zeros_csv = nul_file(&d.join("zeros.csv"), 1 << 30);
    let zeros_sto = nul_file(&d.join("zeros.sto"), 1 << 30);
    let zeros_toml = nul_file(&d.join("zeros.toml"), 1 << 30);
    let zeros_txt = nul_file(&d.join("zeros.txt"), 1 << 30);
    let table = orientation_csv(d);
    let session = session(d, "s.ergo");
    let out = d.join("out.ergo");
    let loads = d.join("l.csv");
    let too_long = |f: &Path| format!("{}:1: line longer than 65536 bytes", f.display());
    let too_large = |f: &Path| format!("{}: larger than 1048576 bytes", f.display());
    let cases: Vec<(Vec<&str>, String)> = vec![
        (
            vec!["import", s(&zeros_csv), "--out", s(&out)],
            too_long(&zeros_csv),
        ),
        (
            vec!["import", s(&zeros_sto), "--out", s(&out)],
            too_long(&zeros_sto),
        ),
        (
            vec!["dynamics", "--input", s(&zeros_csv), "--output", s(&loads)],
            too_long(&zeros_csv),
        ),
        (vec!["run", "--config", s(&zeros_toml)], too_large(&zeros_toml)),
        (
            vec!["analyze", s(&session), "--config", s(&zeros_toml)],
            too_large(&zeros_toml),
        ),
        (
            vec!["model", "show", "--model", s(&zeros_toml)],
            too_large(&zeros_toml),
        ),
        (
            vec!["import", s(&table), "--map", s(&zeros_txt), "--out", s(&out)],
            too_large(&zeros_txt),
        ),
    ];
    for (args, want) in cases {
        let err = fails_cleanly(&ergostream_limited(&args));
        assert!(err.contains(&want), "{args:?}: {}", clip(&err));
        assert!(err.len() < 1000, "{args:?}: {}", clip(&err));
    }
    assert!(!out.exists());
}

/// `/dev/zero` never ends: `--map` and `dynamics --input` grew without end.
#[test]
fn dev_zero_is_refused_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let table = orientation_csv(d);
    let zero = "/dev/zero";
    let (out, loads) = (d.join("o.ergo"), d.join("l.csv"));
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["import", s(&table), "--map", zero, "--out", s(&out)],
            "/dev/zero: larger than 1048576 bytes",
        ),
        (
            vec!["dynamics", "--input", zero, "--output", s(&loads)],
            "/dev/zero:1: line longer than 65536 bytes",
        ),
        (
            vec!["import", zero, "--format", "csv", "--out", s(&out)],
            "/dev/zero:1: line longer than 65536 bytes",
        ),
        (
            vec!["model", "show", "--model", zero],
            "/dev/zero: larger than 1048576 bytes",
        ),
        (
            vec!["run", "--config", zero],
            "/dev/zero: larger than 1048576 bytes",
        ),
    ];
    for (args, want) in cases {
        let err = fails_cleanly(&ergostream_limited(&args));
        assert!(err.contains(want), "{args:?}: {}", clip(&err));
    }
    assert_eq!(names(d), vec!["v.csv".to_string()]);
}

/// A 200 MB line is refused with its line number without being held in memory; the
/// rows before it are kept where a command keeps good rows (`dynamics`).
#[test]
fn a_long_line_is_refused_with_its_line_number() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let full = std::fs::read_to_string(states(d)).unwrap();
    let input = d.join("long.csv");
    let head: Vec<&str> = full.lines().take(3).collect();
    std::fs::write(&input, head.join("\n") + "\n").unwrap();
    append_long_line(&input, 200 << 20);
    let loads = d.join("loads.csv");
    let err = fails_cleanly(&ergostream_limited(&[
        "dynamics",
        "--input",
        s(&input),
        "--output",
        s(&loads),
    ]));
    assert!(
        err.contains(&format!("{}:4: line longer than 65536 bytes", input.display())),
        "{}",
        clip(&err)
    );
    assert_eq!(csv::Reader::from_path(&loads).unwrap().records().count(), 2);

    let table = orientation_csv(d);
    append_long_line(&table, 200 << 20);
    let err = fails_cleanly(&ergostream_limited(&[
        "import",
        s(&table),
        "--out",
        s(&d.join("o.ergo")),
    ]));
    assert!(
        err.contains(&format!("{}:22: line longer than 65536 bytes", table.display())),
        "{}",
        clip(&err)
    );
    let sto = d.join("long.sto");
    std::fs::write(&sto, "DataRate=100\nendheader\ntime\tpelvis_imu\n0\t1,0,0,0\n").unwrap();
    append_long_line(&sto, 200 << 20);
    let err = fails_cleanly(&ergostream_limited(&[
        "import",
        s(&sto),
        "--out",
        s(&d.join("o.ergo")),
    ]));
    assert!(
        err.contains(&format!("{}:5: line longer than 65536 bytes", sto.display())),
        "{}",
        clip(&err)
    );
}

/// Offending text in an error is quoted to at most 80 characters and `…`; it used to
/// be echoed whole.
#[test]
fn errors_quote_at_most_80_characters_of_the_offending_text() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let long = "x".repeat(20_000);
    let quoted = format!("`{}…`", "x".repeat(80));
    let out = d.join("o.ergo");
    let bounded = |args: &[&str], want: &str| {
        let err = fails_cleanly(&ergostream(args));
        assert!(err.contains(want), "{args:?}: {}", clip(&err));
        assert!(err.len() < 600, "{args:?}: {} bytes: {}", err.len(), clip(&err));
    };
    // A cell of an orientation CSV.
    let csv = d.join("t.csv");
    std::fs::write(
        &csv,
        format!("time_s,waist_qw,waist_qx,waist_qy,waist_qz\n0,{long},0,0,0\n"),
    )
    .unwrap();
    bounded(
        &["import", s(&csv), "--out", s(&out)],
        &format!("waist_qw: {quoted} is not a number"),
    );
    // A cell of a .sto.
    let sto = d.join("t.sto");
    std::fs::write(&sto, format!("endheader\ntime\tpelvis_imu\n0\t{long}\n")).unwrap();
    bounded(
        &["import", s(&sto), "--out", s(&out)],
        &format!("pelvis_imu: {quoted} is not"),
    );
    // A line of a map file.
    let map = d.join("m.txt");
    std::fs::write(&map, format!("{long}\n")).unwrap();
    let table = orientation_csv(d);
    bounded(
        &["import", s(&table), "--map", s(&map), "--out", s(&out)],
        "expected `column = sensor`",
    );
    // A column name and a cell of a dynamics input.
    let states = std::fs::read_to_string(states(d)).unwrap();
    let input = d.join("in.csv");
    std::fs::write(&input, states.replacen("q_21,", &format!("{long},"), 1)).unwrap();
    bounded(
        &["dynamics", "--input", s(&input), "--output", s(&d.join("l.csv"))],
        &format!("{quoted} is not"),
    );
    let mut lines: Vec<String> = states.lines().map(String::from).collect();
    let mut cells: Vec<&str> = lines[3].split(',').collect();
    cells[1] = &long;
    lines[3] = cells.join(",");
    std::fs::write(&input, lines.join("\n") + "\n").unwrap();
    bounded(
        &[
            "dynamics",
            "--input",
            s(&input),
            "--output",
            s(&d.join("l.csv")),
            "--force",
        ],
        &format!("{quoted} is not a number"),
    );
    // An unknown key of a service configuration.
    let config = d.join("c.toml");
    std::fs::write(&config, format!("{long} = 1\n")).unwrap();
    bounded(
        &["run", "--config", s(&config)],
        &format!("{}:1:1", config.display()),
    );
}

/// A session record whose text claims 8 GiB (a crafted file, its CRC right) is damage
/// at that record, not an abort in the allocator.
#[test]
fn a_huge_length_inside_a_session_record_is_refused_without_allocating_it() {
    use ergostream::ergo::format::{Header, Record, SessionWriter};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crafted.ergo");
    let mut bytes = Vec::new();
    let header = Header::new(1, "paper", "test", 100.0);
    let mut w = SessionWriter::new(&mut bytes, &header).unwrap();
    w.write(&Record::Annotation(ergostream::ergo::format::Annotation {
        timestamp_ns: 0,
        text: "a".into(),
    }))
    .unwrap();
    drop(w);
    // kind 4, timestamp 0, then the text's length as bincode's u64 varint: 253 + 8 bytes.
    let mut body = vec![4u8, 0, 253];
    body.extend_from_slice(&(8u64 << 30).to_le_bytes());
    body.extend_from_slice(b"abc");
    bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&body);
    bytes.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let o = ergostream_limited(&["inspect", s(&path)]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{:?}: {}", o.status, stderr(&o));
    assert!(out.contains("record 1 at byte"), "{out}");
}
