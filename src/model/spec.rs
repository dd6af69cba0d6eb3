//! Which body to build: a model file or preset, and the subject to fit it to. The
//! command line, the service configuration and the tests all describe a body this way.

use std::path::PathBuf;

use super::anthropometry::{Anthropometry, AnthropometryError};
use super::{Model, ModelError, ModelFile, Sex, PRESETS};

/// A body: model source and subject.
#[derive(Debug, Clone, PartialEq)]
pub struct BodySpec {
    /// Model file (TOML); `None`: the built-in [`Self::preset`].
    pub model: Option<PathBuf>,
    /// Built-in model preset (see [`PRESETS`]).
    pub preset: String,
    /// The subject the model is fitted to; `None` keeps the model file's own.
    pub subject: Option<AnthropometrySpec>,
    /// Measured segment lengths replacing the scaled ones (name, m), e.g. `("l27", 0.31)`.
    pub lengths: Vec<(String, f64)>,
}

/// Who the model is fitted to.
#[derive(Debug, Clone, PartialEq)]
pub enum AnthropometrySpec {
    /// The paper's example subject (tables 2-4).
    Paper,
    /// Lengths scaled by stature, masses by body mass.
    Anthropometrics { stature_m: f64, mass_kg: f64, sex: Sex },
}

impl Default for BodySpec {
    fn default() -> Self {
        BodySpec {
            model: None,
            preset: "paper".into(),
            subject: None,
            lengths: Vec::new(),
        }
    }
}

/// Why a body could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Anthropometry(#[from] AnthropometryError),
}

impl BodySpec {
    /// The subject as a session header names it: `paper`, or `height=… mass=… sex=…`.
    pub fn profile(&self) -> String {
        match &self.subject {
            Some(AnthropometrySpec::Anthropometrics {
                stature_m,
                mass_kg,
                sex,
            }) => {
                let sex = match sex {
                    Sex::Male => "m",
                    Sex::Female => "f",
                };
                format!("height={stature_m} m mass={mass_kg} kg sex={sex}")
            }
            _ => "paper".into(),
        }
    }

    /// Loads the model file and fits it to the subject.
    pub fn build(&self) -> Result<Model, BodyError> {
        let (mut file, label) = match &self.model {
            Some(path) => (ModelFile::read(path)?, path.display().to_string()),
            None => {
                let text = PRESETS
                    .iter()
                    .find(|p| p.0 == self.preset)
                    .map(|p| p.1)
                    .ok_or_else(|| ModelError::UnknownPreset(self.preset.clone()))?;
                let label = format!("<preset {}>", self.preset);
                (ModelFile::parse(text, &label)?, label)
            }
        };
        let subject = match &self.subject {
            Some(AnthropometrySpec::Anthropometrics {
                stature_m,
                mass_kg,
                sex,
            }) => Some(Anthropometry::from_anthropometrics(*stature_m, *mass_kg, *sex)?),
            Some(AnthropometrySpec::Paper) => Some(Anthropometry::paper()),
            None if !self.lengths.is_empty() => Some(Anthropometry::paper()),
            None => None,
        };
        if let Some(mut subject) = subject {
            for (name, metres) in &self.lengths {
                subject = subject.with_length(name, *metres)?;
            }
            subject.apply(&mut file)?;
        }
        Ok(Model::build(file, &label)?)
    }
}
