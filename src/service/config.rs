//! The service configuration file (`deploy/ergostream.toml`): subjects, filter, root,
//! headings, limits, sensor layouts.

use std::path::{Path, PathBuf};

use ergostream_proto::{is_gateway_name, MAX_GATEWAY_NAME};
use serde::Deserialize;

use crate::model::layout::{LayoutError, SensorLayout};
use crate::pipeline::calibrate::LayoutSource;
use crate::pipeline::ergonomics::ErgonomicsConfig;
use crate::pipeline::heading::{HeadingMode, DEFAULT_HEADING_MODE};
use crate::pipeline::monitor::{Limits, LimitsError};
use crate::pipeline::{
    check_layout, filter_choice, FilterChoice, PipelineError, Root, DEFAULT_FILTER, DEFAULT_ROOT, FILTERS,
};
use crate::support::files::{read_config, toml_error, ReadError};

/// Why a configuration file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ServiceConfigError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{}:{line}:{column}: {message}", file.display())]
    Syntax {
        file: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}: {source}")]
    Invalid { file: PathBuf, source: InvalidConfig },
}

/// A configuration value out of range, by key.
#[derive(Debug, thiserror::Error)]
pub enum InvalidConfig {
    #[error("filter: unknown `{0}` (known: {known})", known = FILTERS.map(|f| f.name).join(", "))]
    Filter(String),
    #[error("root: unknown `{0}` (known: {known})", known = Root::ALL.map(|r| r.name()).join(", "))]
    Root(String),
    #[error("headings: unknown `{0}` (known: {known})", known = HeadingMode::ALL.map(|m| m.name()).join(", "))]
    Headings(String),
    #[error("cumulative_period_s: {}: must be a positive number of seconds", crate::support::text::Shown(*.0))]
    CumulativePeriod(f64),
    #[error("{key}: {source}")]
    Limits { key: String, source: LimitsError },
    #[error("{key}: {message}")]
    Ergonomics { key: String, message: String },
    #[error("subject.{0}: subject ids are numbers")]
    SubjectId(String),
    #[error("{key}: {source}")]
    Layout { key: String, source: LayoutError },
    #[error("{key}: {source}")]
    LayoutUnsupported { key: String, source: PipelineError },
    #[error("gateway: `{0}` is not a gateway name (1 to {MAX_GATEWAY_NAME} letters, digits, `-` or `_`)")]
    Gateway(String),
    #[error("workers: {0}: must be 1 to {MAX_WORKERS}")]
    Workers(usize),
    #[error("subjects: {0} is listed twice")]
    DuplicateSubject(u32),
}

/// Most worker threads of a gateway service.
pub const MAX_WORKERS: usize = 64;

/// A sensor layout as the file gives it: `detect` (the sensors that report in the
/// first still window), a named layout (`lower-body`), or a list of sensor names.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum LayoutValue {
    Name(String),
    Sensors(Vec<String>),
}

impl LayoutValue {
    pub fn source(&self) -> Result<LayoutSource, LayoutError> {
        match self {
            LayoutValue::Name(n) if n == "detect" => Ok(LayoutSource::Detect),
            LayoutValue::Name(n) => SensorLayout::parse(n).map(LayoutSource::Declared),
            LayoutValue::Sensors(names) => SensorLayout::from_names(names).map(LayoutSource::Declared),
        }
    }
}

/// The service configuration file.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServiceConfig {
    pub subjects: Vec<u32>,
    pub filter: String,
    /// Where the Newton–Euler pass starts: `right-foot` or `pelvis`.
    pub root: String,
    /// How the sensors' headings are taken: `motion` (each estimated from the motion
    /// relative to the pelvis sensor's) or `shared` (as reported).
    pub headings: String,
    /// Cumulative load is published this often, s (sensor time).
    pub cumulative_period_s: f64,
    /// Limits for every subject...
    pub limits: Limits,
    /// ...unless a subject has its own: `[subject.<id>] limits = { ... }`.
    pub subject: std::collections::BTreeMap<String, SubjectConfig>,
    /// The suits' sensors, for every subject (default `detect`)...
    pub layout: Option<LayoutValue>,
    /// Serve the subjects from this gateway's streams (`ergostream/gateway/<name>/...`,
    /// many subjects per sample) instead of each subject's own topics.
    pub gateway: Option<String>,
    /// Worker threads serving a gateway's subjects (default: one per core).
    pub workers: Option<usize>,
    /// The ergonomic scores' settings for every subject (NIOSH coupling and work
    /// duration, the RULA/REBA scoring period)...
    pub ergonomics: ErgonomicsConfig,
    /// Serve subjects that another running service already serves (every load and
    /// alert then comes out twice); by default such a start is refused.
    pub allow_second_service: bool,
}

/// A subject's own settings; the others are the common ones.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SubjectConfig {
    pub limits: Option<Limits>,
    /// ...unless a subject has its own: `[subject.<id>] layout = "lower-body"`.
    pub layout: Option<LayoutValue>,
    /// ...unless a subject has its own: `[subject.<id>] ergonomics = { coupling = "poor" }`.
    pub ergonomics: Option<ErgonomicsConfig>,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            subjects: vec![1],
            filter: DEFAULT_FILTER.into(),
            root: DEFAULT_ROOT.name().into(),
            headings: DEFAULT_HEADING_MODE.name().into(),
            cumulative_period_s: 1.0,
            limits: Limits::default(),
            subject: Default::default(),
            layout: None,
            gateway: None,
            workers: None,
            ergonomics: ErgonomicsConfig::default(),
            allow_second_service: false,
        }
    }
}

impl ServiceConfig {
    /// Reads (at most [`crate::support::files::MAX_CONFIG_BYTES`]) and checks a configuration
    /// file; errors name the file and the key, syntax errors its line and column.
    pub fn load(path: &Path) -> Result<Self, ServiceConfigError> {
        Self::parse(&read_config(path)?, path)
    }

    /// Parses and checks configuration text; `file` names it in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Self, ServiceConfigError> {
        let config: ServiceConfig = toml::from_str(text).map_err(|e| {
            let (line, column, message) = toml_error(text, &e);
            ServiceConfigError::Syntax {
                file: file.into(),
                line,
                column,
                message,
            }
        })?;
        config.validate().map_err(|source| ServiceConfigError::Invalid {
            file: file.into(),
            source,
        })?;
        Ok(config)
    }

    /// Checks the values the file format cannot (filter and root names, periods,
    /// limits, layouts).
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        if filter_choice(&self.filter).is_none() {
            return Err(InvalidConfig::Filter(self.filter.clone()));
        }
        self.root_choice()?;
        self.heading_mode()?;
        if !(self.cumulative_period_s > 0.0 && self.cumulative_period_s.is_finite()) {
            return Err(InvalidConfig::CumulativePeriod(self.cumulative_period_s));
        }
        self.limits.validate().map_err(|source| InvalidConfig::Limits {
            key: "limits".into(),
            source,
        })?;
        self.ergonomics
            .validate()
            .map_err(|message| InvalidConfig::Ergonomics {
                key: "ergonomics".into(),
                message,
            })?;
        let root = self.root_choice()?;
        check_layout_value(&self.layout, "layout", root)?;
        if let Some(g) = &self.gateway {
            if !is_gateway_name(g) {
                return Err(InvalidConfig::Gateway(g.clone()));
            }
        }
        if let Some(w) = self.workers {
            if !(1..=MAX_WORKERS).contains(&w) {
                return Err(InvalidConfig::Workers(w));
            }
        }
        let mut seen = ahash::AHashSet::with_capacity(self.subjects.len());
        if let Some(&s) = self.subjects.iter().find(|&&s| !seen.insert(s)) {
            return Err(InvalidConfig::DuplicateSubject(s));
        }
        for (id, s) in &self.subject {
            id.parse::<u32>()
                .map_err(|_| InvalidConfig::SubjectId(id.clone()))?;
            if let Some(limits) = &s.limits {
                limits.validate().map_err(|source| InvalidConfig::Limits {
                    key: format!("subject.{id}.limits"),
                    source,
                })?;
            }
            check_layout_value(&s.layout, &format!("subject.{id}.layout"), root)?;
            if let Some(e) = &s.ergonomics {
                e.validate().map_err(|message| InvalidConfig::Ergonomics {
                    key: format!("subject.{id}.ergonomics"),
                    message,
                })?;
            }
        }
        Ok(())
    }

    /// The filter the configuration names (checked by [`Self::validate`]).
    pub fn filter_choice(&self) -> Result<FilterChoice, InvalidConfig> {
        filter_choice(&self.filter).ok_or_else(|| InvalidConfig::Filter(self.filter.clone()))
    }

    /// The root the configuration names (checked by [`Self::validate`]).
    pub fn root_choice(&self) -> Result<Root, InvalidConfig> {
        Root::from_name(&self.root).ok_or_else(|| InvalidConfig::Root(self.root.clone()))
    }

    /// The heading mode the configuration names (checked by [`Self::validate`]).
    pub fn heading_mode(&self) -> Result<HeadingMode, InvalidConfig> {
        HeadingMode::from_name(&self.headings).ok_or_else(|| InvalidConfig::Headings(self.headings.clone()))
    }

    /// Worker threads for a gateway: as configured, else one per core, at most one per
    /// subject.
    pub fn worker_count(&self) -> usize {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        self.workers.unwrap_or(cores).min(self.subjects.len()).max(1)
    }

    pub fn ergonomics_for(&self, subject: u32) -> ErgonomicsConfig {
        self.subject
            .get(&subject.to_string())
            .and_then(|s| s.ergonomics)
            .unwrap_or(self.ergonomics)
    }

    pub fn limits_for(&self, subject: u32) -> Limits {
        self.subject
            .get(&subject.to_string())
            .and_then(|s| s.limits)
            .unwrap_or(self.limits)
    }

    /// The sensor layout of `subject`'s suit (checked by [`Self::validate`]; `detect`
    /// where none is given).
    pub fn layout_for(&self, subject: u32) -> LayoutSource {
        self.subject
            .get(&subject.to_string())
            .and_then(|s| s.layout.as_ref())
            .or(self.layout.as_ref())
            .and_then(|l| l.source().ok())
            .unwrap_or(LayoutSource::Detect)
    }
}

fn check_layout_value(value: &Option<LayoutValue>, key: &str, root: Root) -> Result<(), InvalidConfig> {
    let Some(value) = value else {
        return Ok(());
    };
    let source = value.source().map_err(|source| InvalidConfig::Layout {
        key: key.into(),
        source,
    })?;
    check_layout(source, root).map_err(|source| InvalidConfig::LayoutUnsupported {
        key: key.into(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gateway_workers_and_subjects_are_checked() {
        let file = Path::new("service.toml");
        let err = |text: &str| ServiceConfig::parse(text, file).unwrap_err().to_string();
        assert_eq!(
            err("gateway = \"floor 1\"\n"),
            "service.toml: gateway: `floor 1` is not a gateway name (1 to 64 letters, digits, `-` or `_`)"
        );
        assert_eq!(err("workers = 0\n"), "service.toml: workers: 0: must be 1 to 64");
        assert_eq!(
            err("subjects = [1, 2, 1]\n"),
            "service.toml: subjects: 1 is listed twice"
        );
        let c =
            ServiceConfig::parse("subjects = [1, 2, 3]\ngateway = \"floor-1\"\nworkers = 8\n", file).unwrap();
        assert_eq!(c.gateway.as_deref(), Some("floor-1"));
        assert_eq!(c.worker_count(), 3, "at most one worker per subject");
    }

    #[test]
    fn the_root_key_names_a_root() {
        let file = Path::new("service.toml");
        assert_eq!(
            ServiceConfig::parse("", file).unwrap().root_choice().unwrap(),
            DEFAULT_ROOT
        );
        let c = ServiceConfig::parse("root = \"pelvis\"\n", file).unwrap();
        assert_eq!(c.root_choice().unwrap(), Root::Pelvis);
        let e = ServiceConfig::parse("headings = \"magnetic\"\n", file)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "service.toml: headings: unknown `magnetic` (known: shared, motion)"
        );
        let e = ServiceConfig::parse("root = \"hips\"\n", file)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "service.toml: root: unknown `hips` (known: right-foot, pelvis)"
        );
    }
}
