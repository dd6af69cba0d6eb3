//! Implausible values: joint states outside their bounds in `dynamics`, bodies outside
//! the human range on the command line, and non-finite numbers on their way into a
//! table.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ergostream::analysis::joint_states::{self, Bound, StateWriter};
use ergostream::dynamics::{rnea, Data, State};
use ergostream::interchange::formats::opensim;
use ergostream::model::file::{InertiaSpec, ModelFile};
use ergostream::model::ranges::{BODY_MASS_KG, MAX_ANGLE_RAD, MAX_LENGTH_M, MAX_RADIUS_M, STATURE_M};
use ergostream::model::{Model, Scalar, PRESETS};
use ergostream::pipeline::recording_run::Row;
use ergostream::support::table::TableWriter;
use ergostream_proto::{N_JOINT_VARIABLES, N_NAMED_OUTPUTS};
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn ergostream(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ergostream"))
        .args(args)
        .output()
        .expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn shipped_states() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("replay_data/squat_symmetric_close_states.csv")
}

const SHIPPED_ROWS: usize = 451;

/// The shipped states with the cell of `column` on data row `row` (0-based) set to
/// `value`; returns the file and the 1-based line of that row.
fn states_with(dir: &Path, edits: &[(&str, usize, &str)]) -> (PathBuf, Vec<usize>) {
    let text = std::fs::read_to_string(shipped_states()).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let header: Vec<String> = lines[0].split(',').map(String::from).collect();
    let mut at = Vec::new();
    for &(column, row, value) in edits {
        let col = header.iter().position(|h| h == column).unwrap();
        let mut cells: Vec<String> = lines[row + 1].split(',').map(String::from).collect();
        cells[col] = value.into();
        lines[row + 1] = cells.join(",");
        at.push(row + 2);
    }
    let path = dir.join("states.csv");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    (path, at)
}

fn run_dynamics(input: &Path, output: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "dynamics",
        "--input",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ergostream(&args)
}

fn assert_all_finite(loads: &Path) -> usize {
    let mut r = csv::Reader::from_path(loads).unwrap();
    let mut rows = 0;
    for record in r.records() {
        for cell in record.unwrap().iter() {
            let v: f64 = cell.parse().unwrap();
            assert!(v.is_finite(), "{cell} in {}", loads.display());
        }
        rows += 1;
    }
    rows
}

#[test]
fn a_joint_acceleration_of_1e308_is_refused_by_file_line_and_column_and_the_rest_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let (input, lines) = states_with(dir.path(), &[("qdd_21", 100, "1e308")]);
    let loads = dir.path().join("loads.csv");
    let o = run_dynamics(&input, &loads, &[]);
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    let needle = format!(
        "{}:{}: column `qdd_21`: skipped: 1e308",
        input.display(),
        lines[0]
    );
    assert!(err.contains(&needle), "missing `{needle}` in {err}");
    assert!(err.contains("rad/s^2"), "{err}");
    assert_eq!(assert_all_finite(&loads), SHIPPED_ROWS - 1);
}

#[test]
fn every_input_quantity_has_its_bound() {
    let dir = tempfile::tempdir().unwrap();
    let edits = [
        ("q_5", 10, "13"),
        ("qd_27", 20, "-1e5"),
        ("qdd_3", 30, "2e5"),
        ("a0_y", 40, "1e6"),
        ("w0_x", 50, "500"),
        ("wd0_z", 60, "-1e9"),
        ("load_kg", 70, "1e308"),
        ("load_kg", 80, "-1"),
    ];
    let (input, lines) = states_with(dir.path(), &edits);
    let loads = dir.path().join("loads.csv");
    let o = run_dynamics(&input, &loads, &[]);
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    for ((column, _, value), line) in edits.iter().zip(&lines) {
        let needle = format!("{}:{line}: column `{column}`: skipped: {value}", input.display());
        assert!(err.contains(&needle), "missing `{needle}` in {err}");
    }
    assert!(
        err.contains(&format!("{} bad rows skipped", edits.len())),
        "{err}"
    );
    assert_eq!(assert_all_finite(&loads), SHIPPED_ROWS - edits.len());
}

#[test]
fn a_default_load_out_of_range_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let loads = dir.path().join("loads.csv");
    let o = run_dynamics(&shipped_states(), &loads, &["--load-kg", "1e308"]);
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(err.contains("1e308") && err.contains("kg"), "{err}");
    assert!(!loads.exists());
}

#[test]
fn a_model_of_implausible_values_writes_no_table() {
    let dir = tempfile::tempdir().unwrap();
    let exported = dir.path().join("body.toml");
    assert!(ergostream(&[
        "model",
        "export",
        "--format",
        "toml",
        "-o",
        exported.to_str().unwrap()
    ])
    .status
    .success());
    let text = std::fs::read_to_string(&exported).unwrap();
    for (from, to, needle) in [
        (
            "mass = 35.2\n",
            "mass = 1e308\n",
            "segment \"torso\": field `mass`: 1e308 kg",
        ),
        ("l27 = 0.3\n", "l27 = 1e308\n", "[lengths]: field `l27`: 1e308 m"),
    ] {
        let body = dir.path().join("implausible.toml");
        let changed = text.replacen(from, to, 1);
        assert_ne!(changed, text, "{from}");
        std::fs::write(&body, changed).unwrap();
        let loads = dir.path().join("loads.csv");
        let o = run_dynamics(&shipped_states(), &loads, &["--model", body.to_str().unwrap()]);
        let err = stderr(&o);
        assert!(!o.status.success(), "{err}");
        assert!(err.contains(needle), "missing `{needle}` in {err}");
        assert!(!loads.exists(), "{err}");
    }
}

#[test]
fn subject_arguments_outside_the_human_range_are_refused() {
    for (args, needle) in [
        (
            &["--height", "100", "--mass", "75", "--sex", "m"][..],
            "height = 100 m",
        ),
        (
            &["--height", "1.8", "--mass", "1e308", "--sex", "f"][..],
            "mass = 1e308 kg",
        ),
        (&["--length", "l27=1e308"][..], "l27 = 1e308 m"),
        (&["--length", "l27=-0.3"][..], "l27 = -0.3 m"),
    ] {
        let mut all = vec!["model", "show"];
        all.extend_from_slice(args);
        let o = ergostream(&all);
        let err = stderr(&o);
        assert!(!o.status.success(), "{args:?}");
        assert!(err.contains(needle), "missing `{needle}` in {err}");
    }
}

fn row(i: u64) -> Row {
    Row {
        sequence: i,
        described: i,
        time_ns: i * 10_000_000,
        flags: 0,
        q: [0.0; N_JOINT_VARIABLES],
        hand_load_kg: 0.0,
        base_acc_in_base: [0.0, 9.81, 0.0],
        named: [1.0; N_NAMED_OUTPUTS],
        compression_n: 500.0,
    }
}

#[test]
fn a_nan_reaching_the_table_writer_refuses_its_row_and_fails_naming_it() {
    let mut rows: Vec<Row> = (0..5).map(row).collect();
    rows[2].named[1] = f64::NAN;
    let names: Vec<String> = (0..N_NAMED_OUTPUTS).map(|k| format!("out{k}")).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let header = opensim::joint_loads_header(rows.len(), &names);
    let mut out = format!("{header}\n").into_bytes();
    let mut table = TableWriter::behind(&mut out, b'\t', &header);
    for r in &rows {
        opensim::joint_loads_row(&mut table, r, 0).unwrap();
    }
    let e = table.finish().unwrap_err();
    let text = String::from_utf8(out).unwrap();
    assert!(!text.to_lowercase().contains("nan"), "{text}");
    // Seven header lines, then the rows: row 2 is line 10.
    let message = e.to_string();
    assert!(
        message.contains("line 10 (time 0.020000): column `out1`: NaN"),
        "{message}"
    );
    let data_rows = text.lines().skip(7).count();
    assert_eq!(data_rows, 4, "the other rows are written");
}

/// A value in `[lo, hi]`, now and then exactly an end.
fn pick(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    match rng.gen_range(0..10) {
        0 => lo,
        1 => hi,
        _ => rng.gen_range(lo..=hi),
    }
}

fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        if (0.01..=1.0).contains(&v.norm_squared()) {
            return v.normalize();
        }
    }
}

/// The paper's frames with every number drawn from its range: lengths, DH angle
/// offsets, body and segment masses, centres of mass anywhere within reach, and
/// inertias of any orientation up to the triangle inequality and `m MAX_RADIUS_M^2`.
fn random_model(rng: &mut ChaCha8Rng) -> Model {
    let text = PRESETS.iter().find(|p| p.0 == "paper").unwrap().1;
    let mut file = ModelFile::parse(text, "paper").unwrap();
    let subject = file.subject.as_mut().unwrap();
    subject.stature_m = pick(rng, STATURE_M.0, STATURE_M.1);
    subject.mass_kg = pick(rng, BODY_MASS_KG.0, BODY_MASS_KG.1);
    let body_kg = subject.mass_kg;
    for v in file.lengths.values_mut() {
        *v = pick(rng, 0.0, MAX_LENGTH_M);
    }
    for f in &mut file.frames {
        f.theta_offset = Scalar::Number(pick(rng, -MAX_ANGLE_RAD, MAX_ANGLE_RAD));
    }
    let weights: Vec<f64> = file.segments.iter().map(|_| rng.gen_range(0.01..1.0)).collect();
    let sum: f64 = weights.iter().sum();
    let share = pick(rng, 0.01, 1.0);
    for (s, w) in file.segments.iter_mut().zip(&weights) {
        s.mass = body_kg * share * w / sum;
        s.com = (unit_vector(rng) * pick(rng, 0.0, MAX_LENGTH_M)).into();
        // Principal moments a, b, c with |a - b| <= c <= a + b, the largest at most
        // m MAX_RADIUS_M^2, about random axes.
        let (a, b): (f64, f64) = (rng.gen_range(0.01..1.0), rng.gen_range(0.01..1.0));
        let c = (a - b).abs() + rng.gen_range(0.0..=1.0) * (a + b - (a - b).abs());
        let largest = [a, b, c].into_iter().fold(0.0, f64::max);
        let scale = s.mass * MAX_RADIUS_M * MAX_RADIUS_M * pick(rng, 1e-6, 1.0) / largest;
        let r = Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(unit_vector(rng)),
            rng.gen_range(0.0..6.3),
        );
        let i = r.matrix() * Matrix3::from_diagonal(&Vector3::new(a, b, c)) * scale * r.matrix().transpose();
        s.inertia = InertiaSpec {
            xx: i[(0, 0)],
            yy: i[(1, 1)],
            zz: i[(2, 2)],
            xy: i[(0, 1)],
            xz: i[(0, 2)],
            yz: i[(1, 2)],
        };
        s.inertia_axes = None;
    }
    Model::build(file, "random").expect("a model within the ranges is accepted")
}

fn draw(rng: &mut ChaCha8Rng, bound: &Bound, corner: Option<bool>) -> f64 {
    match corner {
        Some(true) => bound.max,
        Some(false) => bound.min,
        None => pick(rng, bound.min, bound.max),
    }
}

/// Random states within the input bounds, and the two corners (every value at its
/// largest, every value at its smallest).
fn random_state(rng: &mut ChaCha8Rng, model: &Model, corner: Option<bool>) -> State {
    let mut s = State::new(model);
    for k in 0..model.nv() {
        s.q[k] = draw(rng, &joint_states::ANGLE, corner);
        s.qd[k] = draw(rng, &joint_states::RATE, corner);
        s.qdd[k] = draw(rng, &joint_states::ACCELERATION, corner);
    }
    for a in 0..3 {
        s.base.linear_acc_in_base[a] = draw(rng, &joint_states::BASE_ACCELERATION, corner);
        s.base.angular_vel_in_base[a] = draw(rng, &joint_states::BASE_RATE, corner);
        s.base.angular_acc_in_base[a] = draw(rng, &joint_states::BASE_ANGULAR_ACCELERATION, corner);
    }
    s.hand_load_kg = draw(rng, &joint_states::LOAD, corner);
    s
}

#[test]
fn every_model_within_the_ranges_gives_finite_loads_for_every_state_within_the_bounds() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut largest = 0.0f64;
    for m in 0..40 {
        let model = random_model(&mut rng);
        let mut data = Data::new(&model);
        let mut states = Vec::new();
        let mut file = Vec::new();
        let mut writer = StateWriter::new(&model, &mut file).unwrap();
        for k in 0..100 {
            let corner = match k {
                0 => Some(true),
                1 => Some(false),
                _ => None,
            };
            let state = random_state(&mut rng, &model, corner);
            rnea(&model, &mut data, &state).unwrap();
            for v in data.force.iter().chain(&data.moment) {
                assert!(v.iter().all(|x| x.is_finite()), "model {m}, state {k}: {v}");
                largest = largest.max(v.amax());
            }
            assert!(data.named.iter().all(|x| x.is_finite()), "model {m}, state {k}");
            writer.write(k as f64 * 0.01, &state).unwrap();
            states.push(state);
        }
        writer.finish().unwrap();
        // The same states through the batch reader and writer: nothing refused.
        let mut loads = Vec::new();
        let report = joint_states::run(&model, file.as_slice(), &mut loads, 0.0, "states.csv").unwrap();
        assert!(report.skipped.is_empty(), "model {m}: {:?}", report.skipped);
        assert_eq!(report.rows_written, states.len());
    }
    println!("largest load component: {largest:.3e} (N, N m)");
    assert!(largest < 1e20, "far from overflow: {largest:e}");
}
