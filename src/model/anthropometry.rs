//! Subjects for the paper's whole-body model: lengths, masses, centres of mass and
//! inertias, from the paper's example subject or from height, mass and sex.
//!
//! Sources:
//! - Lengths: the paper's table 2 (example subject, 169 cm). Other subjects are scaled
//!   from it by stature, unless a segment length is measured.
//! - Masses: the paper's table 3 (Gillette's ratios of segment to body mass). The
//!   example subject keeps the table's kilograms as printed.
//! - Inertias of torso, upper arm, forearm and head: the paper's table 4; other
//!   subjects scale them by `m L^2`.
//! - Centres of mass, and the inertias table 4 lacks (hands, feet, shanks, thighs):
//!   de Leva P. (1996), "Adjustments to Zatsiorsky-Seluyanov's segment inertia
//!   parameters", J. Biomech. 29(9):1223-1230, table 4 (joint-centre based; hand to the
//!   3rd metacarpale). Radii of gyration `r` are fractions of the segment length `L`,
//!   `I = m (r L)^2`.

use std::collections::BTreeMap;

use super::file::{Fault, InertiaSpec, ModelFile, SegmentSpec, Sex, SubjectInfo};
use super::ranges;

/// Table 2 of the paper, m.
pub const PAPER_LENGTHS: &[(&str, f64)] = &[
    ("l1", 0.24),
    ("l20", 0.24),
    ("l3", 0.34),
    ("l16", 0.34),
    ("l6", 0.44),
    ("l13", 0.44),
    ("l10", 0.14),
    ("l11", 0.14),
    ("l21", 0.16),
    ("l23", 0.49),
    ("l25", 0.19),
    ("l35", 0.19),
    ("l27", 0.30),
    ("l37", 0.30),
    ("l30", 0.25),
    ("l40", 0.25),
    ("l33", 0.10),
    ("l43", 0.10),
    ("l44", 0.10),
    ("l47", 0.08),
];

/// The paper's example subject (section 2.5).
pub const PAPER_STATURE_M: f64 = 1.69;
pub const PAPER_MASS_KG: f64 = 84.0;

/// Segment kinds of the whole-body model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Foot,
    Shank,
    Thigh,
    Torso,
    UpperArm,
    Forearm,
    Hand,
    Head,
}

impl Kind {
    /// Table 3: segment mass / body mass, and the example subject's kg as printed.
    fn mass_ratio_and_paper_kg(self) -> (f64, f64) {
        match self {
            Kind::Foot => (0.0147, 1.18),
            Kind::Shank => (0.0410, 3.28),
            Kind::Thigh => (0.1400, 11.20),
            Kind::Torso => (0.4400, 35.20),
            Kind::UpperArm => (0.0270, 2.16),
            Kind::Forearm => (0.0151, 1.21),
            Kind::Hand => (0.0062, 0.50),
            Kind::Head => (0.0720, 5.76),
        }
    }

    /// Table 4 (kg m^2), as printed: (xx, yy, zz).
    fn paper_inertia(self) -> Option<[f64; 3]> {
        match self {
            Kind::Torso => Some([0.843, 0.080, 0.833]),
            Kind::UpperArm => Some([0.0062, 0.0173, 0.0165]),
            Kind::Forearm => Some([0.00129, 0.00951, 0.00881]),
            Kind::Head => Some([0.0225, 0.0174, 0.0205]),
            _ => None,
        }
    }

    /// de Leva (1996) table 4: centre of mass from the proximal end / L, and radii of
    /// gyration / L about the sagittal (antero-posterior), transverse (medio-lateral)
    /// and longitudinal axes.
    fn de_leva(self, sex: Sex) -> (f64, [f64; 3]) {
        match (self, sex) {
            (Kind::Head, Sex::Male) => (0.5002, [0.303, 0.315, 0.261]),
            (Kind::Head, Sex::Female) => (0.4841, [0.271, 0.295, 0.261]),
            (Kind::Torso, Sex::Male) => (0.5138, [0.328, 0.306, 0.169]),
            (Kind::Torso, Sex::Female) => (0.4964, [0.307, 0.292, 0.147]),
            (Kind::UpperArm, Sex::Male) => (0.5772, [0.285, 0.269, 0.158]),
            (Kind::UpperArm, Sex::Female) => (0.5754, [0.278, 0.260, 0.148]),
            (Kind::Forearm, Sex::Male) => (0.4574, [0.276, 0.265, 0.121]),
            (Kind::Forearm, Sex::Female) => (0.4559, [0.261, 0.257, 0.094]),
            (Kind::Hand, Sex::Male) => (0.7900, [0.628, 0.513, 0.401]),
            // Sagittal radius 0.531: a tabulation that prints 0.631 gives an inertia no
            // body can have (it breaks the triangle inequality); 0.531 does not.
            (Kind::Hand, Sex::Female) => (0.7474, [0.531, 0.454, 0.335]),
            (Kind::Thigh, Sex::Male) => (0.4095, [0.329, 0.329, 0.149]),
            (Kind::Thigh, Sex::Female) => (0.3612, [0.369, 0.364, 0.162]),
            (Kind::Shank, Sex::Male) => (0.4395, [0.251, 0.246, 0.102]),
            (Kind::Shank, Sex::Female) => (0.4352, [0.267, 0.263, 0.092]),
            (Kind::Foot, Sex::Male) => (0.4415, [0.257, 0.245, 0.124]),
            (Kind::Foot, Sex::Female) => (0.4014, [0.299, 0.279, 0.139]),
        }
    }
}

/// Where a segment sits in the paper model, at the neutral pose.
struct Placement {
    name: &'static str,
    kind: Kind,
    frame: usize,
    /// The axis of `frame` that runs along the segment.
    long_axis: usize,
    /// Axes of `frame` about which de Leva's sagittal and transverse radii apply.
    sagittal_axis: usize,
    transverse_axis: usize,
}

/// x = 0, y = 1, z = 2. Axes at the neutral pose: frames 3, 6: x up, y forward,
/// z left; 13, 16, 23, 27, 30, 33, 37, 40, 43, 47: x up, y right, z forward;
/// 0, 20: x left, y up, z forward.
const PLACEMENTS: &[Placement] = &[
    Placement {
        name: "right_foot",
        kind: Kind::Foot,
        frame: 0,
        long_axis: 2,
        sagittal_axis: 1,
        transverse_axis: 0,
    },
    Placement {
        name: "right_shank",
        kind: Kind::Shank,
        frame: 3,
        long_axis: 0,
        sagittal_axis: 1,
        transverse_axis: 2,
    },
    Placement {
        name: "right_thigh",
        kind: Kind::Thigh,
        frame: 6,
        long_axis: 0,
        sagittal_axis: 1,
        transverse_axis: 2,
    },
    Placement {
        name: "left_thigh",
        kind: Kind::Thigh,
        frame: 13,
        long_axis: 0,
        sagittal_axis: 2,
        transverse_axis: 1,
    },
    Placement {
        name: "left_shank",
        kind: Kind::Shank,
        frame: 16,
        long_axis: 0,
        sagittal_axis: 2,
        transverse_axis: 1,
    },
    Placement {
        name: "left_foot",
        kind: Kind::Foot,
        frame: 20,
        long_axis: 2,
        sagittal_axis: 1,
        transverse_axis: 0,
    },
    Placement {
        name: "torso",
        kind: Kind::Torso,
        frame: 23,
        long_axis: 0,
        sagittal_axis: 2,
        transverse_axis: 1,
    },
    Placement {
        name: "right_upper_arm",
        kind: Kind::UpperArm,
        frame: 27,
        long_axis: 0,
        sagittal_axis: 2,
        transverse_axis: 1,
    },
    Placement {
        name: "right_forearm",
        kind: Kind::Forearm,
        frame: 30,
        long_axis: 0,
        sagittal_axis: 2,
        transverse_axis: 1,
    },
    // Palms face the thighs at the neutral pose, so the palm normal (de Leva's
    // sagittal axis in the anatomical position) is medio-lateral, y.
    Placement {
        name: "right_hand",
        kind: Kind::Hand,
        frame: 33,
        long_axis: 0,
        sagittal_axis: 1,
        transverse_axis: 2,
    },
    Placement {
        name: "left_upper_arm",
        kind: Kind::UpperArm,
        frame: 37,
        long_axis: 0,
        sagittal_axis: 2,
        transverse_axis: 1,
    },
    Placement {
        name: "left_forearm",
        kind: Kind::Forearm,
        frame: 40,
        long_axis: 0,
        sagittal_axis: 2,
        transverse_axis: 1,
    },
    Placement {
        name: "left_hand",
        kind: Kind::Hand,
        frame: 43,
        long_axis: 0,
        sagittal_axis: 1,
        transverse_axis: 2,
    },
    Placement {
        name: "head",
        kind: Kind::Head,
        frame: 47,
        long_axis: 0,
        sagittal_axis: 2,
        transverse_axis: 1,
    },
];

/// Why a subject could not be made or applied.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AnthropometryError {
    /// A height, mass or measured length outside its range ([`ranges`]).
    #[error("{field} = {fault}")]
    Implausible { field: String, fault: Fault },
    #[error("unknown segment length `{0}` (known: l1, l3, l6, l10, l11, l13, l16, l20, l21, l23, l25, l27, l30, l33, l35, l37, l40, l43, l44, l47)")]
    UnknownLength(String),
    #[error("the segment lengths stack to {stack_m:.3} m from the ground to C1, above the stature {stature_m:.3} m")]
    TooTall { stack_m: f64, stature_m: f64 },
    #[error(
        "model `{0}` is not the paper's whole-body model (frame {1} missing); subjects apply to it only"
    )]
    WrongModel(String, usize),
}

/// A person to build the whole-body model for.
#[derive(Debug, Clone, PartialEq)]
pub struct Anthropometry {
    pub name: String,
    /// m
    pub stature_m: f64,
    /// kg
    pub mass_kg: f64,
    pub sex: Sex,
    pub age_years: Option<f64>,
    /// The paper's subject keeps table 3's masses as printed.
    paper: bool,
    /// Measured lengths (m) replacing the scaled ones.
    measured: BTreeMap<String, f64>,
}

impl Anthropometry {
    /// The paper's example subject: 36 years, 169 cm, 84 kg, male, tables 2-4.
    pub fn paper() -> Self {
        Anthropometry {
            name: "paper".into(),
            stature_m: PAPER_STATURE_M,
            mass_kg: PAPER_MASS_KG,
            sex: Sex::Male,
            age_years: Some(36.0),
            paper: true,
            measured: BTreeMap::new(),
        }
    }

    /// Anyone, from stature (m, [`ranges::STATURE_M`]), mass (kg,
    /// [`ranges::BODY_MASS_KG`]) and sex.
    pub fn from_anthropometrics(stature_m: f64, mass_kg: f64, sex: Sex) -> Result<Self, AnthropometryError> {
        let implausible = |field: &'static str| {
            move |fault| AnthropometryError::Implausible {
                field: field.into(),
                fault,
            }
        };
        ranges::check_stature(stature_m).map_err(implausible("height"))?;
        ranges::check_body_mass(mass_kg).map_err(implausible("mass"))?;
        Ok(Anthropometry {
            name: format!("{sex} {stature_m:.2} m {mass_kg:.1} kg"),
            stature_m,
            mass_kg,
            sex,
            age_years: None,
            paper: false,
            measured: BTreeMap::new(),
        })
    }

    /// Replaces one scaled length (`l27`, ...) by a measured one, m
    /// ([`ranges::check_measured_length`]).
    pub fn with_length(mut self, name: &str, metres: f64) -> Result<Self, AnthropometryError> {
        if !PAPER_LENGTHS.iter().any(|(n, _)| *n == name) {
            return Err(AnthropometryError::UnknownLength(name.into()));
        }
        ranges::check_measured_length(metres).map_err(|fault| AnthropometryError::Implausible {
            field: name.into(),
            fault,
        })?;
        self.measured.insert(name.into(), metres);
        Ok(self)
    }

    /// Segment lengths, m: table 2 scaled by stature, then the measured ones.
    pub fn lengths(&self) -> BTreeMap<String, f64> {
        let scale = self.stature_m / PAPER_STATURE_M;
        let mut l: BTreeMap<String, f64> = PAPER_LENGTHS
            .iter()
            .map(|(n, v)| (n.to_string(), v * scale))
            .collect();
        for (n, v) in &self.measured {
            l.insert(n.clone(), *v);
        }
        l
    }

    /// Sets the lengths, segments and subject of the paper model `file`.
    pub fn apply(&self, file: &mut ModelFile) -> Result<(), AnthropometryError> {
        for p in PLACEMENTS {
            if p.frame != 0 && !file.frames.iter().any(|f| f.id == p.frame) {
                return Err(AnthropometryError::WrongModel(file.model.name.clone(), p.frame));
            }
        }
        let lengths = self.lengths();
        let l = |n: &str| lengths[n];
        let stack = l("l3") + l("l6") + l("l21") + l("l23") + l("l44") + l("l47");
        let vertex_above_c1 = self.stature_m - stack;
        if vertex_above_c1 <= 0.0 {
            return Err(AnthropometryError::TooTall {
                stack_m: stack,
                stature_m: self.stature_m,
            });
        }
        let paper_lengths: BTreeMap<String, f64> =
            PAPER_LENGTHS.iter().map(|(n, v)| (n.to_string(), *v)).collect();
        let paper_vertex = PAPER_STATURE_M
            - ["l3", "l6", "l21", "l23", "l44", "l47"]
                .iter()
                .map(|n| paper_lengths[*n])
                .sum::<f64>();

        let mut segments = Vec::with_capacity(PLACEMENTS.len());
        for p in PLACEMENTS {
            let left = p.name.starts_with("left");
            let pick = |right: &'static str, left_name: &'static str| if left { left_name } else { right };
            // Proximal and distal ends of the segment along its long axis, m.
            let ends = |l: &dyn Fn(&str) -> f64, vertex: f64| -> (f64, f64) {
                match p.kind {
                    // Heel (the model's ankle) to toe tip, frame at the toe.
                    Kind::Foot => (-l(pick("l1", "l20")), 0.0),
                    Kind::Shank if left => (0.0, -l("l16")),
                    Kind::Shank => (l("l3"), 0.0),
                    Kind::Thigh if left => (0.0, -l("l13")),
                    Kind::Thigh => (l("l6"), 0.0),
                    // Shoulder line (cervicale taken at shoulder height) to hip line;
                    // frame 23 sits at L5/S1.
                    Kind::Torso => (l("l23"), -l("l21")),
                    Kind::UpperArm => (0.0, -l(pick("l27", "l37"))),
                    Kind::Forearm => (0.0, -l(pick("l30", "l40"))),
                    Kind::Hand => (0.0, -l(pick("l33", "l43"))),
                    // Vertex down to C4/C5 (frame 47): head and neck.
                    Kind::Head => (l("l47") + vertex, 0.0),
                }
            };
            let (proximal, distal) = ends(&l, vertex_above_c1);
            let len = (distal - proximal).abs();
            let (ratio, paper_kg) = p.kind.mass_ratio_and_paper_kg();
            let mass = if self.paper {
                paper_kg
            } else {
                ratio * self.mass_kg
            };
            let (com_frac, radii) = p.kind.de_leva(self.sex);
            let ax = p.long_axis;
            let mut com = [0.0; 3];
            com[ax] = proximal + com_frac * (distal - proximal);
            let (inertia, inertia_axes, source) = match p.kind.paper_inertia() {
                Some(table) => {
                    // m L^2 relative to the paper's subject: exactly 1 for that subject.
                    let (a, b) = ends(&|n| paper_lengths[n], paper_vertex);
                    let scale = (mass / paper_kg) * (len / (b - a).abs()).powi(2);
                    let axes = if matches!(p.kind, Kind::Torso | Kind::Head) {
                        // Table 4 gives these in an anatomical frame (x anterior, y superior,
                        // z right); frames 23 and 47 have x up, y right, z forward.
                        Some(["z".to_string(), "x".to_string(), "y".to_string()])
                    } else {
                        None
                    };
                    (
                        InertiaSpec {
                            xx: table[0] * scale,
                            yy: table[1] * scale,
                            zz: table[2] * scale,
                            ..Default::default()
                        },
                        axes,
                        if scale == 1.0 {
                            "mass: paper table 3; inertia: paper table 4; centre of mass: de Leva (1996)"
                        } else {
                            "mass: paper table 3 ratio; inertia: paper table 4 scaled by m L^2; centre of mass: de Leva (1996)"
                        },
                    )
                }
                None => {
                    let mut diag = [0.0; 3];
                    diag[p.sagittal_axis] = mass * (radii[0] * len).powi(2);
                    diag[p.transverse_axis] = mass * (radii[1] * len).powi(2);
                    diag[ax] = mass * (radii[2] * len).powi(2);
                    (
                        InertiaSpec {
                            xx: diag[0],
                            yy: diag[1],
                            zz: diag[2],
                            ..Default::default()
                        },
                        None,
                        if self.paper {
                            "mass: paper table 3; centre of mass and radii of gyration: de Leva (1996)"
                        } else {
                            "mass: paper table 3 ratio; centre of mass and radii of gyration: de Leva (1996)"
                        },
                    )
                }
            };
            segments.push(SegmentSpec {
                name: p.name.to_string(),
                frame: p.frame,
                mass,
                com,
                inertia,
                inertia_axes,
                long_axis: Some(["x", "y", "z"][ax].to_string()),
                source: source.to_string(),
            });
        }
        file.lengths = lengths;
        file.segments = segments;
        file.subject = Some(SubjectInfo {
            name: self.name.clone(),
            stature_m: self.stature_m,
            mass_kg: self.mass_kg,
            sex: self.sex,
            age_years: self.age_years,
        });
        Ok(())
    }
}
