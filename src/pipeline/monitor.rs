//! L5/S1 threshold monitor: warning and critical levels per quantity, with hysteresis
//! and a minimum duration, and a cumulative load per subject.
//!
//! An alert at level `L` starts once the quantity has stayed at or above `L` for
//! `min_duration_s`; its start time is the first sample of that run. It ends once the
//! quantity has stayed below `L (1 - hysteresis)` for `min_duration_s`; its end time
//! is the first sample of that run. Lateral flexion and twist are judged by magnitude
//! (either side), extension and compression by their signed value.

use serde::{Deserialize, Serialize};

/// The monitored quantities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u32)]
pub enum Quantity {
    /// L5/S1 extension moment, N m.
    Extension = 0,
    /// L5/S1 lateral flexion moment, N m (magnitude).
    LateralFlexion = 1,
    /// L5/S1 twist moment, N m (magnitude).
    Twist = 2,
    /// L5/S1 disc compression, N.
    Compression = 3,
    /// Revised NIOSH lifting index of a lift (dimensionless; judged once per lift).
    LiftingIndex = 4,
    /// RULA grand score, 1–7.
    Rula = 5,
    /// REBA score, 1–15.
    Reba = 6,
}

impl Quantity {
    /// The L5/S1 quantities, judged every frame by [`Monitor`].
    pub const L5S1: [Quantity; 4] = [
        Quantity::Extension,
        Quantity::LateralFlexion,
        Quantity::Twist,
        Quantity::Compression,
    ];

    /// Every quantity, in wire order (`AlertEvent::quantity`).
    pub const ALL: [Quantity; 7] = [
        Quantity::Extension,
        Quantity::LateralFlexion,
        Quantity::Twist,
        Quantity::Compression,
        Quantity::LiftingIndex,
        Quantity::Rula,
        Quantity::Reba,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Quantity::Extension => "extension",
            Quantity::LateralFlexion => "lateral_flexion",
            Quantity::Twist => "twist",
            Quantity::Compression => "compression",
            Quantity::LiftingIndex => "lifting_index",
            Quantity::Rula => "rula",
            Quantity::Reba => "reba",
        }
    }

    /// For people: "L5/S1 extension moment", "REBA score".
    pub fn title(self) -> &'static str {
        match self {
            Quantity::Extension => "L5/S1 extension moment",
            Quantity::LateralFlexion => "L5/S1 lateral flexion moment",
            Quantity::Twist => "L5/S1 twist moment",
            Quantity::Compression => "L5/S1 compression",
            Quantity::LiftingIndex => "lifting index",
            Quantity::Rula => "RULA score",
            Quantity::Reba => "REBA score",
        }
    }

    /// `""` for the dimensionless scores.
    pub fn unit(self) -> &'static str {
        match self {
            Quantity::Compression => "N",
            Quantity::Extension | Quantity::LateralFlexion | Quantity::Twist => "N m",
            Quantity::LiftingIndex | Quantity::Rula | Quantity::Reba => "",
        }
    }

    /// Whether this is an L5/S1 quantity (else an ergonomic score).
    pub fn is_l5s1(self) -> bool {
        (self as usize) < Quantity::L5S1.len()
    }
}

/// Warning and critical levels of one quantity (either may be absent).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Levels {
    pub warning: Option<f64>,
    pub critical: Option<f64>,
}

impl Levels {
    pub fn at(&self, severity: Severity) -> Option<f64> {
        match severity {
            Severity::Warning => self.warning,
            Severity::Critical => self.critical,
        }
    }
}

/// Limits of one subject. Defaults: NIOSH's action limit (3400 N) and maximum
/// permissible limit (6400 N) for compression (NIOSH Work Practices Guide for Manual
/// Lifting, 1981); no moment limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    pub extension_nm: Levels,
    pub lateral_flexion_nm: Levels,
    pub twist_nm: Levels,
    pub compression_n: Levels,
    /// Fraction of a level the quantity must fall below to end an alert.
    pub hysteresis: f64,
    /// s
    pub min_duration_s: f64,
    /// An extension moment above this counts a lift (N m); it must fall below half of
    /// it before the next lift counts.
    pub lift_extension_nm: f64,
    /// Lifting index of a lift (revised NIOSH equation): an alert when a lift's LI is
    /// above a level. Defaults: 1 and 3 (Waters et al. 1994, Applications Manual,
    /// section 1.4: "many workers" above 1, "nearly all" above 3).
    pub lifting_index: Levels,
    /// RULA grand score. Default: warning at 7 (action level 4, "investigate and
    /// change immediately"; McAtamney & Corlett 1993).
    pub rula: Levels,
    /// REBA score. Defaults: warning at 8 (high risk), critical at 11 (very high risk;
    /// Hignett & McAtamney 2000, table 7).
    pub reba: Levels,
    /// How long a RULA or REBA score must hold at or above a level (and below its
    /// release level) before its alert starts (ends), s. Default 5 s: the methods score
    /// held postures, not a moment passing through one.
    pub score_dwell_s: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            extension_nm: Levels::default(),
            lateral_flexion_nm: Levels::default(),
            twist_nm: Levels::default(),
            compression_n: Levels {
                warning: Some(3400.0),
                critical: Some(6400.0),
            },
            hysteresis: 0.05,
            min_duration_s: 0.03,
            lift_extension_nm: 60.0,
            lifting_index: Levels {
                warning: Some(1.0),
                critical: Some(3.0),
            },
            rula: Levels {
                warning: Some(7.0),
                critical: None,
            },
            reba: Levels {
                warning: Some(8.0),
                critical: Some(11.0),
            },
            score_dwell_s: 5.0,
        }
    }
}

/// Why limits are unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitsError {
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
}

impl Limits {
    pub fn levels(&self, q: Quantity) -> Levels {
        match q {
            Quantity::Extension => self.extension_nm,
            Quantity::LateralFlexion => self.lateral_flexion_nm,
            Quantity::Twist => self.twist_nm,
            Quantity::Compression => self.compression_n,
            Quantity::LiftingIndex => self.lifting_index,
            Quantity::Rula => self.rula,
            Quantity::Reba => self.reba,
        }
    }

    pub fn validate(&self) -> Result<(), LimitsError> {
        let bad = |field: &str, message: &str| {
            Err(LimitsError::Invalid {
                field: field.into(),
                message: message.into(),
            })
        };
        for q in Quantity::ALL {
            let l = self.levels(q);
            for (name, v) in [("warning", l.warning), ("critical", l.critical)] {
                if let Some(v) = v {
                    if !(v.is_finite() && v > 0.0) {
                        return bad(&format!("{}.{name}", q.name()), "must be a positive number");
                    }
                }
            }
            if let (Some(w), Some(c)) = (l.warning, l.critical) {
                if c < w {
                    return bad(
                        &format!("{}.critical", q.name()),
                        "must not be below the warning level",
                    );
                }
            }
        }
        if !(0.0..1.0).contains(&self.hysteresis) {
            return bad("hysteresis", "must lie in [0, 1)");
        }
        if !(self.min_duration_s >= 0.0 && self.min_duration_s.is_finite()) {
            return bad("min_duration_s", "must be a non-negative number of seconds");
        }
        if !(self.lift_extension_nm > 0.0 && self.lift_extension_nm.is_finite()) {
            return bad("lift_extension_nm", "must be a positive number");
        }
        if !(self.score_dwell_s >= 0.0 && self.score_dwell_s.is_finite()) {
            return bad("score_dwell_s", "must be a non-negative number of seconds");
        }
        Ok(())
    }
}

/// Alert severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u32)]
pub enum Severity {
    Warning = 1,
    Critical = 2,
}

impl Severity {
    pub const BOTH: [Severity; 2] = [Severity::Warning, Severity::Critical];

    pub fn name(self) -> &'static str {
        match self {
            Severity::Warning => "warning",
            Severity::Critical => "critical",
        }
    }
}

/// What an alert event reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Start,
    End,
}

/// One alert event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alert {
    pub phase: Phase,
    pub quantity: Quantity,
    pub severity: Severity,
    /// The level crossed (N or N m).
    pub level: f64,
    /// Time the quantity first reached the level, ns (the time the estimate refers to).
    pub start_ns: u64,
    /// Time the quantity first fell below the release level, ns (End only).
    pub end_ns: u64,
    /// Largest value so far.
    pub peak: f64,
    /// Time integral of the value since start, N s or N m s.
    pub impulse: f64,
    /// Sequence number of the frame that raised this event.
    pub sequence: u64,
}

#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Detector {
    active: bool,
    /// Start of the current run above (inactive) or below (active) the threshold.
    run_start_ns: Option<u64>,
    /// Time integral and peak of the current run (inactive) / episode (active).
    impulse: f64,
    peak: f64,
    start_ns: u64,
}

/// An episode's start or end, from [`Detector::judge`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Episode {
    pub phase: Phase,
    pub start_ns: u64,
    /// End only.
    pub end_ns: u64,
    pub peak: f64,
    pub impulse: f64,
}

impl Episode {
    pub fn alert(self, quantity: Quantity, severity: Severity, level: f64, sequence: u64) -> Alert {
        Alert {
            phase: self.phase,
            quantity,
            severity,
            level,
            start_ns: self.start_ns,
            end_ns: self.end_ns,
            peak: self.peak,
            impulse: self.impulse,
            sequence,
        }
    }
}

impl Detector {
    /// Judges sample `v` at `t_ns` (`dt` s after the previous one) against `level`: an
    /// episode starts once `v >= level` has held for `min_ns`, and ends once
    /// `v < level (1 - hysteresis)` has held for `min_ns` (see the module's rules).
    pub(crate) fn judge(
        &mut self,
        v: f64,
        level: f64,
        t_ns: u64,
        dt: f64,
        min_ns: u64,
        hysteresis: f64,
    ) -> Option<Episode> {
        if !self.active {
            if v >= level {
                if self.run_start_ns.is_none() {
                    self.run_start_ns = Some(t_ns);
                    self.impulse = 0.0;
                    self.peak = v;
                } else {
                    self.impulse += v * dt;
                }
                self.peak = self.peak.max(v);
                let start = self.run_start_ns.unwrap_or(t_ns);
                if t_ns.saturating_sub(start) >= min_ns {
                    self.active = true;
                    self.start_ns = start;
                    self.run_start_ns = None;
                    return Some(Episode {
                        phase: Phase::Start,
                        start_ns: start,
                        end_ns: 0,
                        peak: self.peak,
                        impulse: self.impulse,
                    });
                }
            } else {
                self.run_start_ns = None;
            }
        } else if v < level * (1.0 - hysteresis) {
            let start = *self.run_start_ns.get_or_insert(t_ns);
            if t_ns.saturating_sub(start) >= min_ns {
                let end = Episode {
                    phase: Phase::End,
                    start_ns: self.start_ns,
                    end_ns: start,
                    peak: self.peak,
                    impulse: self.impulse,
                };
                *self = Detector::default();
                return Some(end);
            }
        } else {
            // The episode's impulse and peak count while the value is at or above the
            // release level.
            self.impulse += v * dt;
            self.peak = self.peak.max(v);
            self.run_start_ns = None;
        }
        None
    }

    /// The end of an active episode at `end_ns` (the stream broke off), and a reset.
    pub(crate) fn interrupt(&mut self, end_ns: u64) -> Option<Episode> {
        let end = self.active.then(|| Episode {
            phase: Phase::End,
            start_ns: self.start_ns,
            end_ns: end_ns.max(self.start_ns),
            peak: self.peak,
            impulse: self.impulse,
        });
        *self = Detector::default();
        end
    }

    pub(crate) fn active(&self) -> bool {
        self.active
    }
}

/// Running totals of one subject.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Cumulative {
    /// Time integral of the positive extension moment, N m s.
    pub extension_impulse_nms: f64,
    /// Lifts counted (see [`Limits::lift_extension_nm`]).
    pub lifts: u64,
    /// Time with compression at or above the warning level, s.
    pub seconds_above_warning: f64,
    pub peak_compression_n: f64,
    pub peak_extension_nm: f64,
    /// Frames monitored.
    pub frames: u64,
}

/// Most events one frame can produce (one per quantity and severity).
pub const MAX_EVENTS_PER_FRAME: usize = 8;

/// The alert events of one frame, at most `N`. Clearing writes only the count: a
/// frame without events touches none of the slots.
#[derive(Debug, Clone, Copy)]
pub struct Events<const N: usize> {
    slots: [Option<Alert>; N],
    len: usize,
}

impl<const N: usize> Default for Events<N> {
    fn default() -> Self {
        Events {
            slots: [None; N],
            len: 0,
        }
    }
}

impl<const N: usize> Events<N> {
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Adds `alert`; a full list drops it and returns false.
    pub fn push(&mut self, alert: Alert) -> bool {
        let Some(slot) = self.slots.get_mut(self.len) else {
            return false;
        };
        *slot = Some(alert);
        self.len += 1;
        true
    }

    pub fn iter(&self) -> impl Iterator<Item = &Alert> {
        self.slots[..self.len].iter().flatten()
    }
}

/// The monitor of one subject; fixed-size state, nothing allocated per frame.
#[derive(Debug, Clone)]
pub struct Monitor {
    pub limits: Limits,
    detectors: [[Detector; 2]; 4],
    in_lift: bool,
    pub cumulative: Cumulative,
    last_ns: Option<u64>,
    events: Events<MAX_EVENTS_PER_FRAME>,
}

impl Monitor {
    pub fn new(limits: Limits) -> Self {
        Monitor {
            limits,
            detectors: [[Detector::default(); 2]; 4],
            in_lift: false,
            cumulative: Cumulative::default(),
            last_ns: None,
            events: Events::default(),
        }
    }

    /// Ends running episodes (the stream broke off: a long gap, a lost source): every
    /// active alert gets its end event, at the last sample judged. Totals are kept.
    pub fn interrupt(&mut self, sequence: u64) -> impl Iterator<Item = &Alert> {
        self.events.clear();
        let end_ns = self.last_ns.unwrap_or(0);
        for (qi, q) in Quantity::L5S1.iter().enumerate() {
            for (si, severity) in Severity::BOTH.into_iter().enumerate() {
                let level = self.limits.levels(*q).at(severity);
                if let (Some(e), Some(level)) = (self.detectors[qi][si].interrupt(end_ns), level) {
                    self.events.push(e.alert(*q, severity, level, sequence));
                }
            }
        }
        self.detectors = [[Detector::default(); 2]; 4];
        self.last_ns = None;
        self.events.iter()
    }

    /// Judges one sample of `[extension, lateral flexion, twist, compression]` at time
    /// `t_ns`; returns the alert events it raised.
    pub fn process(&mut self, t_ns: u64, sequence: u64, values: [f64; 4]) -> impl Iterator<Item = &Alert> {
        let dt = self.last_ns.map_or(0.0, |l| t_ns.saturating_sub(l) as f64 * 1e-9);
        self.last_ns = Some(t_ns);
        self.events.clear();
        let min_ns = (self.limits.min_duration_s * 1e9) as u64;
        let c = &mut self.cumulative;
        c.frames += 1;
        c.extension_impulse_nms += values[0].max(0.0) * dt;
        c.peak_extension_nm = c.peak_extension_nm.max(values[0]);
        c.peak_compression_n = c.peak_compression_n.max(values[3]);
        if let Some(w) = self.limits.compression_n.warning {
            if values[3] >= w {
                c.seconds_above_warning += dt;
            }
        }
        if !self.in_lift && values[0] >= self.limits.lift_extension_nm {
            self.in_lift = true;
            c.lifts += 1;
        } else if self.in_lift && values[0] < 0.5 * self.limits.lift_extension_nm {
            self.in_lift = false;
        }
        for (qi, q) in Quantity::L5S1.iter().enumerate() {
            let v = match q {
                Quantity::LateralFlexion | Quantity::Twist => values[qi].abs(),
                _ => values[qi],
            };
            let levels = self.limits.levels(*q);
            for (si, severity) in Severity::BOTH.into_iter().enumerate() {
                let Some(level) = levels.at(severity) else {
                    continue;
                };
                let d = &mut self.detectors[qi][si];
                if let Some(e) = d.judge(v, level, t_ns, dt, min_ns, self.limits.hysteresis) {
                    self.events.push(e.alert(*q, severity, level, sequence));
                }
            }
        }
        self.events.iter()
    }

    /// Alerts currently active: (quantity, severity).
    pub fn active(&self) -> impl Iterator<Item = (Quantity, Severity)> + '_ {
        Quantity::L5S1.iter().enumerate().flat_map(move |(qi, q)| {
            Severity::BOTH
                .into_iter()
                .enumerate()
                .filter(move |(si, _)| self.detectors[qi][*si].active())
                .map(move |(_, s)| (*q, s))
        })
    }
}
