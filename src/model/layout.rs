//! Sensor layouts: which of the 16 sites of the suit carry a sensor.
//!
//! A session declares its layout in its header, the service takes it from its
//! configuration (or from the sensors that report in the first still window), the
//! simulator wears one. The named layouts are [`NAMED_LAYOUTS`]; any other set is a
//! list of sensor names ([`SensorSite::name`]). Every layout the pipeline runs needs
//! the pelvis (waist) sensor, the segment the others hang from
//! ([`SensorLayout::require_pelvis`]).

use std::fmt;

use ergostream_proto::{SensorSite, N_SENSORS};

use crate::support::files::excerpt;

/// A set of sensor sites (bit i: [`SensorSite`] i).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SensorLayout(u32);

/// The layouts known by name: (name, sites, what it is).
pub const NAMED_LAYOUTS: [(&str, &[SensorSite], &str); 4] = [
    ("full", &SensorSite::ALL, "all 16 sensors of the STT-IWS suit"),
    (
        "lower-body",
        &[
            SensorSite::RightFoot,
            SensorSite::LeftFoot,
            SensorSite::RightLowerLeg,
            SensorSite::LeftLowerLeg,
            SensorSite::RightUpperLeg,
            SensorSite::LeftUpperLeg,
            SensorSite::Waist,
            SensorSite::T3,
        ],
        "pelvis, trunk (T3), thighs, shanks and feet: 8, as OpenSense's gait examples",
    ),
    (
        "upper-body",
        &[
            SensorSite::Waist,
            SensorSite::T3,
            SensorSite::RightHand,
            SensorSite::LeftHand,
            SensorSite::RightLowerArm,
            SensorSite::LeftLowerArm,
            SensorSite::RightUpperArm,
            SensorSite::LeftUpperArm,
            SensorSite::Chest,
            SensorSite::Head,
        ],
        "pelvis, trunk (T3 and chest), head, upper arms, forearms and hands: 10",
    ),
    (
        "trunk",
        &[SensorSite::Waist, SensorSite::T3],
        "pelvis and trunk (T3): 2",
    ),
];

/// Why a layout was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    #[error("`{}` is neither a named layout ({}) nor a list of sensors ({})", excerpt(.0), layout_names(), sensor_names())]
    Unknown(String),
    #[error("unknown sensor `{}` (sensors: {})", excerpt(.0), sensor_names())]
    UnknownSensor(String),
    #[error("sensor `{}` is listed twice: two sensors cannot claim one site", .0.name())]
    Duplicate(SensorSite),
    #[error(
        "no `waist` sensor: every layout needs the pelvis (waist) sensor, the segment the others hang from"
    )]
    NoPelvis,
}

fn layout_names() -> String {
    NAMED_LAYOUTS.map(|l| l.0).join(", ")
}

fn sensor_names() -> String {
    SensorSite::ALL.map(|s| s.name()).join(", ")
}

impl SensorLayout {
    /// All 16 sensors.
    pub const FULL: SensorLayout = SensorLayout((1 << N_SENSORS) - 1);

    /// The sensors of `mask` (bits beyond the 16 sensors are dropped).
    pub fn from_mask(mask: u32) -> Self {
        SensorLayout(mask & Self::FULL.0)
    }

    /// The layout of these sites; a site given twice is an error.
    pub fn of(sites: &[SensorSite]) -> Result<Self, LayoutError> {
        let mut mask = 0u32;
        for &s in sites {
            if mask & bit(s) != 0 {
                return Err(LayoutError::Duplicate(s));
            }
            mask |= bit(s);
        }
        Ok(SensorLayout(mask))
    }

    /// The layout of sensors named as [`SensorSite::name`] does, in any order; an
    /// unknown name or one given twice is an error.
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<Self, LayoutError> {
        let sites = names
            .iter()
            .map(|n| {
                let n = n.as_ref();
                SensorSite::ALL
                    .into_iter()
                    .find(|s| s.name() == n)
                    .ok_or_else(|| LayoutError::UnknownSensor(n.into()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Self::of(&sites)
    }

    /// A named layout ([`NAMED_LAYOUTS`]).
    pub fn named(name: &str) -> Option<Self> {
        NAMED_LAYOUTS
            .iter()
            .find(|l| l.0 == name)
            .map(|l| Self::of(l.1).expect("named layouts list each sensor once"))
    }

    /// A named layout, or sensor names separated by commas (`waist,t3,head`).
    pub fn parse(text: &str) -> Result<Self, LayoutError> {
        let text = text.trim();
        if let Some(l) = Self::named(text) {
            return Ok(l);
        }
        if !text.contains(',') && !SensorSite::ALL.iter().any(|s| s.name() == text) {
            return Err(LayoutError::Unknown(text.into()));
        }
        let names: Vec<&str> = text.split(',').map(str::trim).collect();
        Self::from_names(&names)
    }

    /// The layout itself, if it has the pelvis (waist) sensor.
    pub fn require_pelvis(self) -> Result<Self, LayoutError> {
        if self.contains(SensorSite::Waist) {
            Ok(self)
        } else {
            Err(LayoutError::NoPelvis)
        }
    }

    /// Bit i set: sensor i is worn ([`ergostream_proto::ImuFrame::valid_mask`]'s bits).
    pub fn mask(self) -> u32 {
        self.0
    }

    pub fn contains(self, site: SensorSite) -> bool {
        self.0 & bit(site) != 0
    }

    /// Sensors in the layout.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The sites, in site order.
    pub fn sites(self) -> impl Iterator<Item = SensorSite> {
        SensorSite::ALL.into_iter().filter(move |s| self.contains(*s))
    }

    /// The sensors' names, in site order (as a session header lists them).
    pub fn names(self) -> Vec<&'static str> {
        self.sites().map(|s| s.name()).collect()
    }

    /// Its name, or its sensors separated by commas: what [`Self::parse`] reads.
    pub fn label(self) -> String {
        self.name().map_or_else(|| self.names().join(","), String::from)
    }

    /// The name of the named layout this is, if it is one.
    pub fn name(self) -> Option<&'static str> {
        NAMED_LAYOUTS
            .iter()
            .find(|l| Self::of(l.1).ok() == Some(self))
            .map(|l| l.0)
    }
}

fn bit(site: SensorSite) -> u32 {
    1 << site as u32
}

impl fmt::Display for SensorLayout {
    /// `lower-body (8: right_foot, ...)`, or `waist, t3, head` for a layout without a
    /// name.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names = self.names().join(", ");
        match self.name() {
            Some(name) => write!(f, "{name} ({}: {names})", self.len()),
            None if names.is_empty() => write!(f, "no sensor"),
            None => write!(f, "{names}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_layouts_have_their_sizes() {
        let sizes: Vec<(&str, usize)> = NAMED_LAYOUTS
            .iter()
            .map(|l| (l.0, SensorLayout::named(l.0).unwrap().len()))
            .collect();
        assert_eq!(
            sizes,
            [("full", 16), ("lower-body", 8), ("upper-body", 10), ("trunk", 2)]
        );
        for l in NAMED_LAYOUTS {
            let layout = SensorLayout::named(l.0).unwrap();
            assert_eq!(layout.name(), Some(l.0));
            assert_eq!(SensorLayout::parse(&layout.names().join(",")), Ok(layout));
            assert_eq!(SensorLayout::parse(&layout.label()), Ok(layout));
            assert_eq!(layout.require_pelvis(), Ok(layout));
        }
    }

    #[test]
    fn bad_layouts_name_the_sensor() {
        assert_eq!(
            SensorLayout::parse("waist, t3, waist"),
            Err(LayoutError::Duplicate(SensorSite::Waist))
        );
        let e = SensorLayout::parse("waist,t3,wrist").unwrap_err();
        assert_eq!(e, LayoutError::UnknownSensor("wrist".into()));
        assert!(
            e.to_string()
                .starts_with("unknown sensor `wrist` (sensors: right_foot,"),
            "{e}"
        );
        assert_eq!(
            SensorLayout::parse("legs"),
            Err(LayoutError::Unknown("legs".into()))
        );
        let no_pelvis = SensorLayout::parse("t3,head").unwrap();
        assert_eq!(no_pelvis.require_pelvis(), Err(LayoutError::NoPelvis));
        assert!(LayoutError::NoPelvis.to_string().contains("`waist`"));
        assert_eq!(SensorLayout::parse("waist").map(|l| l.len()), Ok(1));
    }
}
