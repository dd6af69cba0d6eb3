//! The body model: built once from a model file, never changed by an algorithm.
//!
//! Frames follow Craig's modified Denavit–Hartenberg convention (the primary paper's
//! equation 3): `parent_T_i = Rx(alpha) Dx(a) Rz(theta_offset + q_i) Dz(d)`. Frame 0 is the
//! base; every frame `i > 0` has `parent < i`, so one forward and one backward sweep over
//! the flat arrays visit a tree in the right order.

pub mod anthropometry;
mod axis;
mod expr;
pub mod file;
pub mod inertia;
pub mod layout;
pub mod mvn;
pub mod ranges;
pub mod sensors;
pub mod spec;
pub mod urdf;

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};

pub use expr::Scalar;
pub use file::{ModelError, ModelFile, Problem, Sex, Validity};

/// Built-in model files: (name, TOML text).
pub const PRESETS: &[(&str, &str)] = &[("paper", include_str!("presets/paper.toml"))];

/// One frame as the algorithms use it.
#[derive(Debug, Clone)]
pub struct Link {
    pub parent: usize,
    /// Index into q, q', q'' when the frame rotates about its z axis with a joint variable.
    pub q_index: Option<usize>,
    /// cos and sin of the DH twist alpha.
    pub cos_alpha: f64,
    pub sin_alpha: f64,
    /// DH theta offset, rad (the whole theta of a fixed frame).
    pub theta_offset: f64,
    /// `parent_R_i` at q = 0: `Rx(alpha) Rz(theta_offset)`.
    pub parent_rotation_fixed: Matrix3<f64>,
    /// Origin of frame i in the parent frame, m: `(a, -d sin(alpha), d cos(alpha))`.
    pub parent_translation: Vector3<f64>,
    /// Whether `parent_translation` is zero (frames sharing a joint centre).
    pub at_parent_origin: bool,
    /// Total mass moving with this frame, kg.
    pub mass: f64,
    /// Its centre of mass in this frame, m.
    pub com: Vector3<f64>,
    /// Its inertia about that centre of mass, in this frame's axes, kg m^2.
    pub inertia_com: Matrix3<f64>,
}

impl Link {
    /// DH theta of this frame for the joint angles `q`, rad.
    #[inline]
    pub fn theta(&self, q: &[f64]) -> f64 {
        match self.q_index {
            Some(k) => self.theta_offset + q[k],
            None => self.theta_offset,
        }
    }

    /// `parent_R_i^T v`: a parent-frame vector in frame i, for theta with `(c, s)`.
    #[inline]
    pub fn to_child(&self, (c, s): (f64, f64), v: &Vector3<f64>) -> Vector3<f64> {
        let (ca, sa) = (self.cos_alpha, self.sin_alpha);
        let uy = ca * v.y + sa * v.z;
        let uz = ca * v.z - sa * v.y;
        Vector3::new(c * v.x + s * uy, c * uy - s * v.x, uz)
    }

    /// `parent_R_i v`: a frame-i vector in the parent frame, for theta with `(c, s)`.
    #[inline]
    pub fn to_parent(&self, (c, s): (f64, f64), v: &Vector3<f64>) -> Vector3<f64> {
        let (ca, sa) = (self.cos_alpha, self.sin_alpha);
        let ux = c * v.x - s * v.y;
        let uy = s * v.x + c * v.y;
        Vector3::new(ux, ca * uy - sa * v.z, sa * uy + ca * v.z)
    }
}

/// A segment of the model, after its inertia has been rotated into its frame.
#[derive(Debug, Clone)]
pub struct Segment {
    pub name: String,
    pub frame: usize,
    /// kg
    pub mass: f64,
    /// m, in `frame`
    pub com: Vector3<f64>,
    /// kg m^2 about the centre of mass, in `frame` axes
    pub inertia_com: Matrix3<f64>,
    /// Unit vector along the segment, in `frame`.
    pub long_axis: Option<Vector3<f64>>,
    pub source: String,
}

/// One reported load component: `sign * moment[frame][axis]`.
#[derive(Debug, Clone)]
pub struct NamedOutput {
    /// `<joint>_<component>`, e.g. `l5s1_extension`.
    pub name: String,
    pub joint: usize,
    pub frame: usize,
    pub axis: usize,
    pub sign: f64,
    pub positive: String,
}

/// One named joint angle: `sign * q[variable]`, rad, positive for the motion
/// `positive` says (flexion, abduction, internal rotation on both sides).
#[derive(Debug, Clone)]
pub struct NamedAngle {
    /// `<joint>_<motion>`, e.g. `right_knee_flexion`.
    pub name: String,
    pub joint: usize,
    /// The frame of the joint variable.
    pub frame: usize,
    /// Its index into q.
    pub variable: usize,
    pub sign: f64,
    pub positive: String,
}

impl NamedAngle {
    /// This angle for joint angles `q`, rad.
    #[inline]
    pub fn of(&self, q: &[f64]) -> f64 {
        self.sign * q[self.variable]
    }
}

#[derive(Debug, Clone)]
pub struct NamedJoint {
    pub name: String,
    pub frames: Vec<usize>,
    pub valid: Validity,
}

/// The body model. Built once; algorithms take it by shared reference.
#[derive(Debug, Clone)]
pub struct Model {
    pub name: String,
    pub links: Vec<Link>,
    /// Frame of each joint variable, in q order.
    pub variable_frames: Vec<usize>,
    pub segments: Vec<Segment>,
    pub joints: Vec<NamedJoint>,
    pub outputs: Vec<NamedOutput>,
    /// Named joint angles, in file order (joint by joint).
    pub angles: Vec<NamedAngle>,
    /// Frames that share a mass carried in the hands equally (point masses at their origins).
    pub load_frames: Vec<usize>,
    /// The file this model was built from.
    pub file: ModelFile,
}

impl Model {
    /// Number of frames including the base frame 0.
    pub fn n_frames(&self) -> usize {
        self.links.len()
    }

    /// Number of joint variables.
    pub fn nv(&self) -> usize {
        self.variable_frames.len()
    }

    pub fn preset(name: &str) -> Result<Self, ModelError> {
        let text = PRESETS
            .iter()
            .find(|p| p.0 == name)
            .ok_or_else(|| ModelError::UnknownPreset(name.to_string()))?
            .1;
        Self::from_toml(text, &format!("<preset {name}>"))
    }

    pub fn from_toml(text: &str, file: &str) -> Result<Self, ModelError> {
        Self::build(ModelFile::parse(text, file)?, file)
    }

    pub fn from_path(path: &Path) -> Result<Self, ModelError> {
        Self::build(ModelFile::read(path)?, &path.display().to_string())
    }

    /// Validates `file` and builds the model; `label` names it in errors.
    pub fn build(file: ModelFile, label: &str) -> Result<Self, ModelError> {
        let problems = file.validate();
        if !problems.is_empty() {
            return Err(ModelError::Invalid {
                file: label.to_string(),
                problems,
            });
        }
        let lengths = file.length_map();
        let eval = |s: &Scalar| s.eval(&lengths).expect("validated");
        let n = file.frames.len() + 1;
        let mut specs: Vec<&file::FrameSpec> = file.frames.iter().collect();
        specs.sort_by_key(|f| f.id);

        let mut links = Vec::with_capacity(n);
        let mut variable_frames = Vec::new();
        links.push(Link {
            parent: 0,
            q_index: None,
            cos_alpha: 1.0,
            sin_alpha: 0.0,
            theta_offset: 0.0,
            parent_rotation_fixed: Matrix3::identity(),
            parent_translation: Vector3::zeros(),
            at_parent_origin: true,
            mass: 0.0,
            com: Vector3::zeros(),
            inertia_com: Matrix3::zeros(),
        });
        for f in specs {
            let (alpha, a, theta, d) = (eval(&f.alpha), eval(&f.a), eval(&f.theta_offset), eval(&f.d));
            let q_index = f.q.as_ref().map(|_| {
                variable_frames.push(f.id);
                variable_frames.len() - 1
            });
            let r = Rotation3::from_axis_angle(&Vector3::x_axis(), alpha)
                * Rotation3::from_axis_angle(&Vector3::z_axis(), theta);
            let translation = Vector3::new(a, -d * alpha.sin(), d * alpha.cos());
            links.push(Link {
                parent: f.parent,
                q_index,
                cos_alpha: alpha.cos(),
                sin_alpha: alpha.sin(),
                theta_offset: theta,
                parent_rotation_fixed: *r.matrix(),
                parent_translation: translation,
                at_parent_origin: translation == Vector3::zeros(),
                mass: 0.0,
                com: Vector3::zeros(),
                inertia_com: Matrix3::zeros(),
            });
        }

        let mut segments = Vec::with_capacity(file.segments.len());
        for s in &file.segments {
            let r = match &s.inertia_axes {
                Some(axes) => inertia::axes_rotation(axes).expect("validated"),
                None => Matrix3::identity(),
            };
            segments.push(Segment {
                name: s.name.clone(),
                frame: s.frame,
                mass: s.mass,
                com: Vector3::from(s.com),
                inertia_com: r * inertia::tensor(&s.inertia) * r.transpose(),
                long_axis: s
                    .long_axis
                    .as_deref()
                    .and_then(axis::parse_axis)
                    .map(|(i, sign)| {
                        let mut v = Vector3::zeros();
                        v[i] = sign;
                        v
                    }),
                source: s.source.clone(),
            });
        }
        // Combine the segments of each frame into one rigid body.
        for (i, link) in links.iter_mut().enumerate() {
            let on: Vec<&Segment> = segments.iter().filter(|s| s.frame == i).collect();
            let mass: f64 = on.iter().map(|s| s.mass).sum();
            if mass == 0.0 {
                continue;
            }
            let com = on.iter().map(|s| s.com * s.mass).sum::<Vector3<f64>>() / mass;
            let about_origin: Matrix3<f64> = on
                .iter()
                .map(|s| inertia::about_origin(s.mass, &s.com, &s.inertia_com))
                .sum();
            link.mass = mass;
            link.com = com;
            link.inertia_com =
                about_origin - mass * (Matrix3::identity() * com.norm_squared() - com * com.transpose());
        }

        let mut joints = Vec::new();
        let mut outputs = Vec::new();
        let mut angles = Vec::new();
        for (ji, j) in file.joints.iter().enumerate() {
            joints.push(NamedJoint {
                name: j.name.clone(),
                frames: j.frames.clone(),
                valid: j.valid,
            });
            for o in &j.outputs {
                outputs.push(NamedOutput {
                    name: format!("{}_{}", j.name, o.name),
                    joint: ji,
                    frame: o.frame,
                    axis: axis::parse_axis(&o.axis).expect("validated").0,
                    sign: o.sign,
                    positive: o.positive.clone(),
                });
            }
            for a in &j.angles {
                angles.push(NamedAngle {
                    name: format!("{}_{}", j.name, a.name),
                    joint: ji,
                    frame: a.frame,
                    variable: links[a.frame].q_index.expect("validated"),
                    sign: a.sign,
                    positive: a.positive.clone(),
                });
            }
        }
        Ok(Model {
            name: file.model.name.clone(),
            links,
            variable_frames,
            segments,
            joints,
            outputs,
            angles,
            load_frames: file.load.frames.clone(),
            file,
        })
    }

    /// Total mass of all segments, kg.
    pub fn total_mass(&self) -> f64 {
        self.segments.iter().map(|s| s.mass).sum()
    }

    pub fn output_index(&self, name: &str) -> Option<usize> {
        self.outputs.iter().position(|o| o.name == name)
    }

    /// The frame the model file names `name` (`right_ankle_1`).
    pub fn frame_named(&self, name: &str) -> Option<usize> {
        self.file.frames.iter().find(|f| f.name == name).map(|f| f.id)
    }

    pub fn angle_index(&self, name: &str) -> Option<usize> {
        self.angles.iter().position(|a| a.name == name)
    }

    /// The named angles of joint angles `q` into `out` (`angles` order), rad; no
    /// allocation.
    pub fn named_angles(&self, q: &[f64], out: &mut [f64]) {
        for (v, a) in out.iter_mut().zip(&self.angles) {
            *v = a.of(q);
        }
    }

    /// Index into q of the variable of `frame`.
    pub fn q_index_of_frame(&self, frame: usize) -> Option<usize> {
        self.links.get(frame).and_then(|l| l.q_index)
    }

    /// Whether `frame` is `ancestor` or lies in its subtree.
    pub fn is_in_subtree(&self, frame: usize, ancestor: usize) -> bool {
        let mut f = frame;
        loop {
            if f == ancestor {
                return true;
            }
            if f == 0 {
                return false;
            }
            f = self.links[f].parent;
        }
    }
}
