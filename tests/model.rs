//! The model file format, its validation, and the subjects.

mod common;

use common::*;
use ergostream::model::anthropometry::Anthropometry;
use ergostream::model::{inertia, Model, ModelError, ModelFile, Sex, PRESETS};

fn paper_text() -> &'static str {
    PRESETS.iter().find(|p| p.0 == "paper").unwrap().1
}

fn build_err(text: &str) -> String {
    match Model::from_toml(text, "body.toml") {
        Ok(_) => panic!("model should have been rejected"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn paper_model_has_38_variables_and_the_fixed_frames_of_table_1() {
    let model = paper();
    assert_eq!(model.n_frames(), 49);
    assert_eq!(model.nv(), 38);
    let fixed: Vec<usize> = (1..49).filter(|&f| model.links[f].q_index.is_none()).collect();
    // Auxiliary frames 10, 24, 29, 30, 39, 40 and end frames 20, 34, 44, 48 (section 2.1).
    assert_eq!(fixed, vec![10, 20, 24, 29, 30, 34, 39, 40, 44, 48]);
    for (f, parent) in [(11, 10), (21, 10), (25, 24), (35, 24), (45, 24)] {
        assert_eq!(model.links[f].parent, parent);
    }
}

#[test]
fn smallest_principal_moment_lies_along_each_segment() {
    for model in [
        paper(),
        build_subject(Anthropometry::from_anthropometrics(1.82, 95.0, Sex::Male).unwrap()),
        build_subject(Anthropometry::from_anthropometrics(1.58, 52.0, Sex::Female).unwrap()),
    ] {
        for s in &model.segments {
            let (moments, axes) = inertia::principal(&s.inertia_com);
            let long = s.long_axis.expect("every paper segment names its long axis");
            let along = axes.column(0).dot(&long).abs();
            assert!(
                along > 1.0 - 1e-12,
                "{}: smallest moment {} not along the long axis",
                s.name,
                moments[0]
            );
            assert!(moments[0] < moments[1]);
        }
    }
}

#[test]
fn table_4_torso_and_head_are_rotated_into_their_dh_frames() {
    let model = paper();
    let torso = model.segments.iter().find(|s| s.name == "torso").unwrap();
    // Frame 23: x up (long axis) <- table's y; y right <- table's z; z forward <- table's x.
    let d = torso.inertia_com;
    assert_eq!((d[(0, 0)], d[(1, 1)], d[(2, 2)]), (0.080, 0.833, 0.843));
    let upper_arm = model
        .segments
        .iter()
        .find(|s| s.name == "right_upper_arm")
        .unwrap();
    assert_eq!(upper_arm.inertia_com[(0, 0)], 0.0062);
}

fn build_subject(subject: Anthropometry) -> Model {
    let mut file = ModelFile::parse(paper_text(), "paper").unwrap();
    subject.apply(&mut file).unwrap();
    Model::build(file, "paper").unwrap()
}

#[test]
fn the_preset_is_what_the_paper_subject_generates() {
    let file = ModelFile::parse(paper_text(), "paper").unwrap();
    let mut regenerated = file.clone();
    Anthropometry::paper().apply(&mut regenerated).unwrap();
    assert_eq!(file.lengths, regenerated.lengths);
    assert_eq!(file.segments.len(), regenerated.segments.len());
    for (a, b) in file.segments.iter().zip(&regenerated.segments) {
        assert_eq!((a.name.as_str(), a.frame), (b.name.as_str(), b.frame));
        assert!((a.mass - b.mass).abs() < 1e-12, "{}", a.name);
        for k in 0..3 {
            assert!((a.com[k] - b.com[k]).abs() < 1e-11, "{} com", a.name);
        }
        for (x, y) in [
            (a.inertia.xx, b.inertia.xx),
            (a.inertia.yy, b.inertia.yy),
            (a.inertia.zz, b.inertia.zz),
        ] {
            assert!(
                (x - y).abs() <= 1e-11 * x.abs().max(1e-3),
                "{} inertia {x} vs {y}",
                a.name
            );
        }
        assert_eq!(a.inertia_axes, b.inertia_axes);
    }
}

#[test]
fn paper_subject_keeps_tables_3_and_4_as_printed() {
    let model = paper();
    let mass = |n: &str| model.segments.iter().find(|s| s.name == n).unwrap().mass;
    assert_eq!(mass("torso"), 35.20);
    assert_eq!(mass("head"), 5.76);
    assert_eq!(mass("right_thigh"), 11.20);
    assert_eq!(mass("left_hand"), 0.50);
    assert!(
        (model.total_mass() - 80.02).abs() < 1e-9,
        "table 3 sums to 80.02 kg"
    );
}

#[test]
fn scaled_subjects_sum_to_body_mass_and_scale_with_stature() {
    let s = Anthropometry::from_anthropometrics(1.80, 75.0, Sex::Female).unwrap();
    let model = build_subject(s.clone());
    assert!((model.total_mass() - 75.0).abs() < 1e-9);
    let data = fk(&model, &vec![0.0; model.nv()]);
    let shoulder = data.world_from_frame[25].translation.y;
    assert!((shoulder - 1.43 * 1.80 / 1.69).abs() < 1e-12);
    // A measured length replaces the scaled one.
    let measured = build_subject(
        s.with_length("l27", 0.33)
            .unwrap()
            .with_length("l37", 0.33)
            .unwrap(),
    );
    let d = fk(&measured, &vec![0.0; measured.nv()]);
    let upper_arm = d.world_from_frame[25].translation.y - d.world_from_frame[28].translation.y;
    assert!((upper_arm - 0.33).abs() < 1e-12);
    // Female and male centres of mass differ (de Leva), masses do not (table 3).
    let male = build_subject(Anthropometry::from_anthropometrics(1.80, 75.0, Sex::Male).unwrap());
    let com = |m: &Model, n: &str| m.segments.iter().find(|s| s.name == n).unwrap().com;
    assert!((com(&model, "right_thigh") - com(&male, "right_thigh")).norm() > 0.01);
}

#[test]
fn subject_errors_name_the_field() {
    let e = Anthropometry::from_anthropometrics(-1.7, 70.0, Sex::Male)
        .unwrap_err()
        .to_string();
    assert!(e.contains("height") && e.contains("-1.7"), "{e}");
    let e = Anthropometry::paper()
        .with_length("l99", 0.3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("l99"), "{e}");
    let mut file = ModelFile::parse(paper_text(), "paper").unwrap();
    let e = Anthropometry::from_anthropometrics(1.0, 70.0, Sex::Male)
        .unwrap()
        .with_length("l23", 0.9)
        .unwrap()
        .apply(&mut file)
        .unwrap_err()
        .to_string();
    assert!(e.contains("stature"), "{e}");
}

#[test]
fn syntax_errors_name_file_line_and_column() {
    let text = paper_text().replacen("l3 = 0.34", "l3 = 0.34 0.1", 1);
    let e = build_err(&text);
    let line = paper_text()
        .lines()
        .position(|l| l.starts_with("l3 = 0.34"))
        .unwrap()
        + 1;
    assert!(e.starts_with(&format!("body.toml:{line}:")), "{e}");
}

#[test]
fn unknown_fields_are_rejected_with_their_name() {
    let text = paper_text().replacen("theta_offset = \"-pi/2\"", "theta_ofset = \"-pi/2\"", 1);
    let e = build_err(&text);
    assert!(e.contains("theta_ofset"), "{e}");
}

#[test]
fn validation_reports_every_problem_with_item_and_field() {
    let text = paper_text()
        .replacen("id = 22\nparent = 21", "id = 22\nparent = 30", 1)
        .replacen("mass = 35.2", "mass = -35.2", 1)
        .replacen(
            "inertia = { xx = 0.0062, yy = 0.0173, zz = 0.0165 }",
            "inertia = { xx = 0.0062, yy = 0.0173, zz = 0.0165, xy = 0.05 }",
            1,
        )
        .replacen("d = \"-l1\"", "d = \"-l99\"", 1)
        .replacen("name = \"l5s1_3\"", "name = \"l5s1_2\"", 1)
        .replacen(
            "frame = 21, axis = \"z\", sign = -1.0",
            "frame = 21, axis = \"w\", sign = -1.0",
            1,
        );
    let e = build_err(&text);
    for needle in [
        "frame 22: field `parent`: parent 30 must come before its child",
        "segment \"torso\": field `mass`: -35.2 kg is not a positive number",
        "segment \"right_upper_arm\": field `inertia`: not positive definite",
        "frame 1: field `d`: `-l99`",
        "frame 23: field `name`: name `l5s1_2` is used twice",
        "joint \"l5s1\": field `output \"extension\"`: axis `w`",
    ] {
        assert!(e.contains(needle), "missing `{needle}` in:\n{e}");
    }
    assert!(e.starts_with("body.toml: invalid model:"), "{e}");
}

#[test]
fn non_finite_and_unphysical_numbers_are_rejected() {
    let e = build_err(&paper_text().replacen("l6 = 0.44", "l6 = nan", 1));
    assert!(e.contains("l6") && e.contains("not finite"), "{e}");
    let e = build_err(&paper_text().replacen(
        "inertia = { xx = 0.00129, yy = 0.00951, zz = 0.00881 }",
        "inertia = { xx = 0.00129, yy = 0.00951, zz = 0.0201 }",
        1,
    ));
    assert!(
        e.contains("right_forearm") && e.contains("not a physical inertia"),
        "{e}"
    );
}

#[test]
fn io_errors_name_the_file() {
    let e = Model::from_path(std::path::Path::new("/nonexistent/body.toml")).unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/body.toml"));
}

#[test]
fn toml_export_round_trips() {
    let model = paper();
    let text = model.file.to_toml();
    let again = Model::from_toml(&text, "exported").unwrap();
    assert_eq!(again.file, model.file);
}

/// The 1-based line of the first line of `text` that starts with `prefix`.
fn line_of(text: &str, prefix: &str) -> usize {
    text.lines().position(|l| l.starts_with(prefix)).unwrap() + 1
}

#[test]
fn a_segment_mass_of_1e308_is_refused_with_segment_field_and_value() {
    let e = build_err(&paper_text().replacen("mass = 35.2", "mass = 1e308", 1));
    assert!(e.contains("segment \"torso\": field `mass`: 1e308 kg"), "{e}");
    assert!(e.contains("84 kg"), "the bound, the subject's body mass: {e}");
}

#[test]
fn a_length_of_1e308_is_refused_with_its_name_and_value() {
    let e = build_err(&paper_text().replacen("l27 = 0.30", "l27 = 1e308", 1));
    assert!(e.contains("[lengths]: field `l27`: 1e308 m"), "{e}");
}

#[test]
fn a_com_of_four_elements_is_refused_with_file_line_segment_and_lengths() {
    let text = paper_text().replacen("com = [0.0, 0.0, -0.13404]", "com = [0.0, 0.0, -0.13404, 2.0]", 1);
    let line = line_of(&text, "com = [0.0, 0.0, -0.13404, 2.0]");
    let e = Model::from_toml(&text, "body.toml").unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::ArrayLength {
                expected: 3,
                got: 4,
                ..
            }
        ),
        "{e:?}"
    );
    let e = e.to_string();
    assert!(e.starts_with(&format!("body.toml:{line}:")), "{e}");
    assert!(
        e.contains("segment \"right_foot\": field `com`: expected 3 elements, got 4"),
        "{e}"
    );
}

#[test]
fn a_com_of_a_million_elements_is_refused_not_cut_to_three() {
    let million = vec!["0.25"; 1_000_000].join(", ");
    let text = paper_text().replacen("com = [0.0, 0.0, -0.13404]", &format!("com = [{million}]"), 1);
    let e = build_err(&text);
    assert!(
        e.contains("segment \"right_foot\": field `com`: expected 3 elements, got 1000000"),
        "{}",
        &e[..e.len().min(300)]
    );
}

#[test]
fn inertia_axes_of_the_wrong_length_are_refused() {
    let text = paper_text().replacen(
        "inertia_axes = [\"z\", \"x\", \"y\"]",
        "inertia_axes = [\"z\", \"x\"]",
        1,
    );
    let e = build_err(&text);
    assert!(
        e.contains("segment \"torso\": field `inertia_axes`: expected 3 elements, got 2"),
        "{e}"
    );
}

#[test]
fn values_outside_their_physical_ranges_are_refused_with_field_and_value() {
    for (from, to, needle) in [
        (
            "mass_kg = 84.0",
            "mass_kg = 0.5",
            "[subject]: field `mass_kg`: 0.5 kg",
        ),
        (
            "stature_m = 1.69",
            "stature_m = 3.5",
            "[subject]: field `stature_m`: 3.5 m",
        ),
        (
            "mass = 35.2",
            "mass = 90.0",
            "segment \"torso\": field `mass`: 90 kg",
        ),
        ("l6 = 0.44", "l6 = -0.44", "[lengths]: field `l6`: -0.44 m"),
        ("l6 = 0.44", "l6 = 1.6", "[lengths]: field `l6`: 1.6 m"),
        (
            "com = [0.0, 0.0, -0.13404]",
            "com = [0.0, 0.0, -2.0]",
            "segment \"right_foot\": field `com`: 2 m",
        ),
        (
            "inertia = { xx = 0.0062, yy = 0.0173, zz = 0.0165 }",
            "inertia = { xx = 6.2, yy = 17.3, zz = 16.5 }",
            "segment \"right_upper_arm\": field `inertia`: principal moment 17.3 kg m^2",
        ),
        ("d = \"-l1\"", "d = 1e308", "frame 1: field `d`: 1e308 m"),
        (
            "alpha = \"-pi/2\"",
            "alpha = 1e6",
            "frame 2: field `alpha`: 1000000 rad",
        ),
        (
            "age_years = 36.0",
            "age_years = 1e9",
            "[subject]: field `age_years`: 1e9 years",
        ),
    ] {
        let text = paper_text().replacen(from, to, 1);
        assert_ne!(text, paper_text(), "{from}");
        let e = build_err(&text);
        assert!(e.contains(needle), "missing `{needle}` in:\n{e}");
    }
}

#[test]
fn the_segments_together_may_not_outweigh_the_body() {
    let text =
        paper_text()
            .replacen("mass = 35.2", "mass = 60.0", 1)
            .replacen("mass = 11.2", "mass = 20.0", 1);
    let e = build_err(&text);
    assert!(e.contains("segments together weigh"), "{e}");
}

#[test]
fn subjects_outside_the_human_range_are_refused() {
    for (stature, mass, needle) in [
        (100.0, 75.0, "height = 100 m"),
        (0.3, 75.0, "height = 0.3 m"),
        (1.8, 1e308, "mass = 1e308 kg"),
        (1.8, 0.2, "mass = 0.2 kg"),
    ] {
        let e = Anthropometry::from_anthropometrics(stature, mass, Sex::Male)
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "missing `{needle}` in {e}");
    }
    let e = Anthropometry::paper()
        .with_length("l27", 1e308)
        .unwrap_err()
        .to_string();
    assert!(e.contains("l27 = 1e308 m"), "{e}");
    assert!(Anthropometry::paper().with_length("l27", 0.0).is_err());
}

#[test]
fn subjects_at_the_ends_of_the_ranges_build() {
    use ergostream::model::ranges::{BODY_MASS_KG, STATURE_M};
    for stature in [STATURE_M.0, STATURE_M.1] {
        for mass in [BODY_MASS_KG.0, BODY_MASS_KG.1] {
            for sex in [Sex::Male, Sex::Female] {
                build_subject(Anthropometry::from_anthropometrics(stature, mass, sex).unwrap());
            }
        }
    }
}
