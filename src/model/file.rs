//! The model file (TOML): what a user reads and edits. [`Model::build`](super::Model::build)
//! validates it and turns it into the flat [`Model`](super::Model).

use std::collections::BTreeMap;
use std::fmt;
use std::marker::PhantomData;
use std::path::Path;

use ahash::{AHashMap, AHashSet};
use serde::de::{Deserializer, IgnoredAny, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

use super::axis::parse_axis;
use super::expr::Scalar;
pub use super::inertia::InertiaSpec;
use super::ranges;
pub use super::ranges::Fault;
use crate::support::files::ReadError;
use crate::support::text::Shown;

/// A whole model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    pub model: ModelInfo,
    /// The subject the numbers below were made for (informational, used by subject scaling).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subject: Option<SubjectInfo>,
    /// Named lengths in metres, referred to by frame `a` and `d` fields.
    #[serde(default)]
    pub lengths: BTreeMap<String, f64>,
    /// Frames 1..N; frame 0 is the base and is implicit.
    #[serde(rename = "frame")]
    pub frames: Vec<FrameSpec>,
    #[serde(rename = "segment", default)]
    pub segments: Vec<SegmentSpec>,
    #[serde(rename = "joint", default)]
    pub joints: Vec<JointSpec>,
    #[serde(default)]
    pub load: LoadSpec,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelInfo {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Where the frames and numbers come from.
    #[serde(default)]
    pub source: String,
    /// Name of the base frame 0 (e.g. "right_foot").
    #[serde(default = "default_base_name")]
    pub base_name: String,
}

fn default_base_name() -> String {
    "base".into()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sex {
    #[serde(alias = "m")]
    Male,
    #[serde(alias = "f")]
    Female,
}

impl fmt::Display for Sex {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Sex::Male => "male",
            Sex::Female => "female",
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubjectInfo {
    pub name: String,
    /// Standing height, m.
    pub stature_m: f64,
    /// Body mass, kg.
    pub mass_kg: f64,
    pub sex: Sex,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub age_years: Option<f64>,
}

/// One row of the modified (Craig) DH table:
/// `parent_T_i = Rx(alpha) Dx(a) Rz(theta_offset + q) Dz(d)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    pub id: usize,
    pub parent: usize,
    pub name: String,
    /// rad
    #[serde(default)]
    pub alpha: Scalar,
    /// m
    #[serde(default)]
    pub a: Scalar,
    /// rad
    #[serde(default)]
    pub theta_offset: Scalar,
    /// m
    #[serde(default)]
    pub d: Scalar,
    /// Present when the frame's rotation about its z axis is a joint variable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q: Option<VariableSpec>,
}

/// What a joint variable means anatomically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariableSpec {
    /// The pair of motions, e.g. "flexion/extension".
    pub motion: String,
    /// The motion a positive angle produces, e.g. "flexion".
    pub positive: String,
}

/// A rigid segment attached to a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentSpec {
    pub name: String,
    /// The frame the segment moves with (0 = base).
    pub frame: usize,
    /// kg
    pub mass: f64,
    /// Centre of mass in `frame`, m: exactly three numbers.
    #[serde(deserialize_with = "exactly")]
    pub com: [f64; 3],
    /// Inertia about the centre of mass, kg m^2, along `inertia_axes`.
    pub inertia: InertiaSpec,
    /// The inertia's x, y, z axes as signed axes of `frame` (e.g. `["z", "x", "y"]`);
    /// identity when absent.
    #[serde(
        default,
        deserialize_with = "exactly_some",
        skip_serializing_if = "Option::is_none"
    )]
    pub inertia_axes: Option<[String; 3]>,
    /// The axis of `frame` that runs along the segment ("x", "-y", ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub long_axis: Option<String>,
    /// Where the numbers come from.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub source: String,
}

/// When the loads a joint reports are physically meaningful.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Validity {
    /// Always: the joint is reached from the free ends (hands, head) only.
    Always,
    /// Only while the left foot carries no ground reaction, or that reaction is given
    /// as an external wrench at the left foot: otherwise both legs form a closed loop
    /// through the ground and the split of the load between them is unknown.
    LeftFootUnloaded,
}

impl fmt::Display for Validity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Validity::Always => "always",
            Validity::LeftFootUnloaded => "left foot unloaded (or its ground reaction given)",
        })
    }
}

/// A named anatomical joint, the load components it reports and its named angles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    pub name: String,
    pub frames: Vec<usize>,
    pub valid: Validity,
    #[serde(rename = "output", default)]
    pub outputs: Vec<OutputSpec>,
    #[serde(rename = "angle", default, skip_serializing_if = "Vec::is_empty")]
    pub angles: Vec<AngleSpec>,
}

/// One reported component: `sign * n_frame . axis`, the moment exerted on link
/// `frame` by its parent, about the frame origin, along one axis of that frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    pub name: String,
    pub frame: usize,
    pub axis: String,
    pub sign: f64,
    /// What a positive value means.
    pub positive: String,
}

/// One named joint angle, `<joint>_<name>`: `sign * q` of the joint variable of
/// `frame` (one of the joint's frames), rad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AngleSpec {
    pub name: String,
    pub frame: usize,
    pub sign: f64,
    /// The motion a positive angle is.
    pub positive: String,
}

/// Where a mass carried in the hands is applied, split equally (point masses at the
/// frame origins).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    #[serde(default)]
    pub frames: Vec<usize>,
}

/// One thing wrong with a model file, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// e.g. `frame 12`, `segment "torso"`, `joint "l5s1"`, `[lengths]`.
    pub item: String,
    pub field: String,
    pub fault: Fault,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: field `{}`: {}", self.item, self.field, self.fault)
    }
}

/// Why a model file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{file}: cannot read: {source}")]
    Io { file: String, source: std::io::Error },
    /// Too large, or not UTF-8.
    #[error(transparent)]
    Input(ReadError),
    #[error("{file}:{line}:{column}: {message}")]
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// A value of the wrong type or form in a known field.
    #[error("{file}:{line}:{column}: {item}: field `{field}`: {message}")]
    Field {
        file: String,
        line: usize,
        column: usize,
        item: String,
        field: String,
        message: String,
    },
    /// A fixed-length array (`com`, `inertia_axes`) of another length.
    #[error("{file}:{line}:{column}: {item}: field `{field}`: expected {expected} elements, got {got}")]
    ArrayLength {
        file: String,
        line: usize,
        column: usize,
        item: String,
        field: String,
        expected: usize,
        got: usize,
    },
    #[error("{file}: invalid model:\n{}", problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"))]
    Invalid { file: String, problems: Vec<Problem> },
    #[error("unknown model preset `{0}` (known: {known})", known = super::PRESETS.iter().map(|p| p.0).collect::<Vec<_>>().join(", "))]
    UnknownPreset(String),
}

/// Length of every fixed-length array of a model file.
const ARRAY_LENGTH: usize = 3;

/// Deserializes an array of exactly `N` elements. Serde's own arrays read the first
/// `N` elements of a TOML array and drop the rest silently; this counts them all (the
/// extra ones unparsed) and refuses any other length.
fn exactly<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    struct Exactly<T, const N: usize>(PhantomData<T>);
    impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for Exactly<T, N> {
        type Value = [T; N];
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(f, "an array of {N} elements")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
            let mut items = Vec::with_capacity(N);
            while items.len() < N {
                match seq.next_element::<T>()? {
                    Some(v) => items.push(v),
                    None => break,
                }
            }
            let mut got = items.len();
            while seq.next_element::<IgnoredAny>()?.is_some() {
                got += 1;
            }
            let wrong = || serde::de::Error::custom(format!("expected {N} elements, got {got}"));
            if got != N {
                return Err(wrong());
            }
            items.try_into().map_err(|_| wrong())
        }
    }
    d.deserialize_seq(Exactly(PhantomData))
}

fn exactly_some<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    exactly(d).map(Some)
}

type SpannedFields = BTreeMap<String, toml::Spanned<toml::Value>>;

/// Where every field of a model file's tables lies in its text, read leniently (any
/// value, unknown keys ignored), to name the item and field an error belongs to.
#[derive(Deserialize)]
struct Spans {
    #[serde(default)]
    frame: Vec<SpannedFields>,
    #[serde(default)]
    segment: Vec<SpannedFields>,
    #[serde(default)]
    joint: Vec<SpannedFields>,
    #[serde(default)]
    model: SpannedFields,
    #[serde(default)]
    subject: SpannedFields,
    #[serde(default)]
    lengths: SpannedFields,
    #[serde(default)]
    load: SpannedFields,
}

/// The item, field and value whose text holds byte `offset` of `text`.
fn locate(text: &str, offset: usize) -> Option<(String, String, toml::Value)> {
    let spans: Spans = toml::from_str(text).ok()?;
    let in_table = |fields: &SpannedFields| {
        fields
            .iter()
            .find(|(_, v)| v.span().contains(&offset))
            .map(|(k, v)| (k.clone(), v.get_ref().clone()))
    };
    let name = |fields: &SpannedFields, key: &str, i: usize, kind: &str| match fields
        .get(key)
        .map(|v| v.get_ref())
    {
        Some(toml::Value::String(s)) => format!("{kind} \"{s}\""),
        Some(toml::Value::Integer(n)) => format!("{kind} {n}"),
        _ => format!("{kind} #{} of the file", i + 1),
    };
    for (kind, key, list) in [
        ("frame", "id", &spans.frame),
        ("segment", "name", &spans.segment),
        ("joint", "name", &spans.joint),
    ] {
        for (i, fields) in list.iter().enumerate() {
            if let Some((field, value)) = in_table(fields) {
                return Some((name(fields, key, i, kind), field, value));
            }
        }
    }
    for (item, fields) in [
        ("[model]", &spans.model),
        ("[subject]", &spans.subject),
        ("[lengths]", &spans.lengths),
        ("[load]", &spans.load),
    ] {
        if let Some((field, value)) = in_table(fields) {
            return Some((item.to_string(), field, value));
        }
    }
    None
}

impl ModelFile {
    /// Parses TOML text; `file` names the source in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ModelError> {
        toml::from_str(text).map_err(|e| {
            let offset = e.span().map(|s| s.start);
            let (line, column, message) = crate::support::files::toml_error(text, &e);
            let file = file.to_string();
            match offset.and_then(|o| locate(text, o)) {
                Some((item, field, toml::Value::Array(a)))
                    if ["com", "inertia_axes"].contains(&field.as_str()) && a.len() != ARRAY_LENGTH =>
                {
                    ModelError::ArrayLength {
                        file,
                        line,
                        column,
                        item,
                        field,
                        expected: ARRAY_LENGTH,
                        got: a.len(),
                    }
                }
                Some((item, field, _)) => ModelError::Field {
                    file,
                    line,
                    column,
                    item,
                    field,
                    message,
                },
                None => ModelError::Syntax {
                    file,
                    line,
                    column,
                    message,
                },
            }
        })
    }

    /// Reads and parses a model file of at most [`crate::support::files::MAX_CONFIG_BYTES`].
    pub fn read(path: &Path) -> Result<Self, ModelError> {
        let file = path.display().to_string();
        let text = crate::support::files::read_config(path).map_err(|e| match e {
            ReadError::Io { file, source } => ModelError::Io { file, source },
            e => ModelError::Input(e),
        })?;
        Self::parse(&text, &file)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("model files always serialize")
    }

    /// Length table as a lookup map.
    pub fn length_map(&self) -> AHashMap<String, f64> {
        self.lengths.iter().map(|(k, v)| (k.clone(), *v)).collect()
    }

    /// Checks everything a [`Model`](super::Model) relies on, and that every number
    /// lies in its physical range ([`super::ranges`]); all problems at once.
    pub fn validate(&self) -> Vec<Problem> {
        let mut p = Vec::new();
        let mut push = |item: String, field: &str, fault: Fault| {
            p.push(Problem {
                item,
                field: field.to_string(),
                fault,
            })
        };
        let structure = |message: String| Fault::Structure(message);
        let mut body_kg = ranges::BODY_MASS_KG.1;
        if let Some(s) = &self.subject {
            if let Err(f) = ranges::check_stature(s.stature_m) {
                push("[subject]".into(), "stature_m", f);
            }
            match ranges::check_body_mass(s.mass_kg) {
                Ok(()) => body_kg = s.mass_kg,
                Err(f) => push("[subject]".into(), "mass_kg", f),
            }
            if let Some(Err(f)) = s.age_years.map(ranges::check_age) {
                push("[subject]".into(), "age_years", f);
            }
        }
        let lengths = self.length_map();
        for (name, &v) in &self.lengths {
            if let Err(f) = ranges::check_length(v) {
                push("[lengths]".into(), name, f);
            }
        }
        let n = self.frames.len();
        let mut seen_ids = AHashSet::new();
        let mut names = AHashSet::new();
        names.insert(self.model.base_name.clone());
        for f in &self.frames {
            let item = format!("frame {}", f.id);
            if f.id == 0 || f.id > n {
                push(
                    item.clone(),
                    "id",
                    structure(format!(
                        "must be in 1..={n} (frame 0 is the implicit base; ids are contiguous)"
                    )),
                );
            }
            if !seen_ids.insert(f.id) {
                push(item.clone(), "id", structure("duplicate frame id".into()));
            }
            if f.parent >= f.id {
                push(
                    item.clone(),
                    "parent",
                    structure(format!(
                        "parent {} must come before its child (parent < id); this also rules out cycles",
                        f.parent
                    )),
                );
            }
            if f.name.trim().is_empty() {
                push(item.clone(), "name", structure("empty name".into()));
            } else if !names.insert(f.name.clone()) {
                push(
                    item.clone(),
                    "name",
                    structure(format!("name `{}` is used twice", f.name)),
                );
            }
            for (field, s, check) in [
                (
                    "alpha",
                    &f.alpha,
                    ranges::check_angle as fn(f64) -> Result<(), Fault>,
                ),
                ("a", &f.a, ranges::check_offset),
                ("theta_offset", &f.theta_offset, ranges::check_angle),
                ("d", &f.d, ranges::check_offset),
            ] {
                match s.eval(&lengths) {
                    Ok(v) => {
                        if let Err(fault) = check(v) {
                            push(item.clone(), field, fault);
                        }
                    }
                    Err(e) => push(item.clone(), field, structure(e)),
                }
            }
            if let Some(q) = &f.q {
                if q.positive.trim().is_empty() {
                    push(
                        item.clone(),
                        "q.positive",
                        structure("say what a positive angle means".into()),
                    );
                }
            }
        }
        let frame_exists = |id: usize| id == 0 || (id <= n && seen_ids.contains(&id));
        let mut seg_names = AHashSet::new();
        for s in &self.segments {
            let item = format!("segment \"{}\"", s.name);
            if !seg_names.insert(s.name.clone()) {
                push(item.clone(), "name", structure("segment name used twice".into()));
            }
            if !frame_exists(s.frame) {
                push(item.clone(), "frame", structure(format!("no frame {}", s.frame)));
            }
            if let Err(f) = ranges::check_segment_mass(s.mass, body_kg) {
                push(item.clone(), "mass", f);
            }
            if let Err(f) = ranges::check_com(&s.com) {
                push(item.clone(), "com", f);
            }
            if let Err(f) = super::inertia::check_physical(&s.inertia, s.mass) {
                push(item.clone(), "inertia", f);
            }
            if let Some(axes) = &s.inertia_axes {
                if let Err(e) = super::inertia::axes_rotation(axes) {
                    push(item.clone(), "inertia_axes", structure(e));
                }
            }
            if let Some(a) = &s.long_axis {
                if parse_axis(a).is_none() {
                    push(
                        item.clone(),
                        "long_axis",
                        structure(format!("`{a}` is not x, y, z or -x, -y, -z")),
                    );
                }
            }
        }
        let total: f64 = self.segments.iter().map(|s| s.mass).sum();
        // Scaled subjects' segments sum to the body mass up to rounding.
        if total > body_kg * (1.0 + ranges::ROUNDING) {
            push(
                "[[segment]]".into(),
                "mass",
                Fault::TotalMass {
                    total: Shown(total),
                    body: Shown(body_kg),
                },
            );
        }
        let mut joint_names = AHashSet::new();
        let mut output_names = AHashSet::new();
        let mut angle_names = AHashSet::new();
        // Named angle of each variable's frame.
        let mut named_variables: AHashMap<usize, String> = AHashMap::new();
        let variable_of = |id: usize| self.frames.iter().find(|f| f.id == id).and_then(|f| f.q.as_ref());
        for j in &self.joints {
            let item = format!("joint \"{}\"", j.name);
            if !joint_names.insert(j.name.clone()) {
                push(item.clone(), "name", structure("joint name used twice".into()));
            }
            for &fr in &j.frames {
                if !frame_exists(fr) {
                    push(item.clone(), "frames", structure(format!("no frame {fr}")));
                }
            }
            for o in &j.outputs {
                let field = format!("output \"{}\"", o.name);
                if !output_names.insert(format!("{}_{}", j.name, o.name)) {
                    push(item.clone(), &field, structure("output name used twice".into()));
                }
                if o.frame == 0 || !frame_exists(o.frame) {
                    push(
                        item.clone(),
                        &field,
                        structure(format!("frame {} is not a frame 1..={n}", o.frame)),
                    );
                }
                if parse_axis(&o.axis).map(|(_, s)| s) != Some(1.0) {
                    push(
                        item.clone(),
                        &field,
                        structure(format!("axis `{}` is not x, y or z", o.axis)),
                    );
                }
                if o.sign != 1.0 && o.sign != -1.0 {
                    push(
                        item.clone(),
                        &field,
                        structure(format!("sign {} is not 1 or -1", Shown(o.sign))),
                    );
                }
            }
            for a in &j.angles {
                let field = format!("angle \"{}\"", a.name);
                let name = format!("{}_{}", j.name, a.name);
                if a.name.trim().is_empty() {
                    push(item.clone(), &field, structure("empty name".into()));
                } else if !angle_names.insert(name.clone()) {
                    push(
                        item.clone(),
                        &field,
                        structure(format!("angle name `{name}` used twice")),
                    );
                }
                if !frame_exists(a.frame) {
                    push(item.clone(), &field, structure(format!("no frame {}", a.frame)));
                } else if variable_of(a.frame).is_none() {
                    push(
                        item.clone(),
                        &field,
                        structure(format!("frame {} has no joint variable", a.frame)),
                    );
                } else if !j.frames.contains(&a.frame) {
                    push(
                        item.clone(),
                        &field,
                        structure(format!(
                            "frame {} is not one of the joint's frames {:?}",
                            a.frame, j.frames
                        )),
                    );
                } else if let Some(other) = named_variables.insert(a.frame, name.clone()) {
                    push(
                        item.clone(),
                        &field,
                        structure(format!(
                            "the variable of frame {} is already named `{other}`",
                            a.frame
                        )),
                    );
                }
                if a.sign != 1.0 && a.sign != -1.0 {
                    push(
                        item.clone(),
                        &field,
                        structure(format!("sign {} is not 1 or -1", Shown(a.sign))),
                    );
                }
                if a.positive.trim().is_empty() {
                    push(
                        item.clone(),
                        &field,
                        structure("say what a positive angle means".into()),
                    );
                }
            }
        }
        for &fr in &self.load.frames {
            if !frame_exists(fr) {
                push("[load]".into(), "frames", structure(format!("no frame {fr}")));
            }
        }
        p
    }
}
