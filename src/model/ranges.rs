//! Physical ranges of the quantities a body model holds. A value outside its range is
//! a typo or corrupt data, never a person: model files, the built-in presets and
//! subjects (`--height`, `--mass`, `--length`) are all held to these by
//! [`ModelFile::validate`](super::ModelFile::validate), which every model passes
//! through on its way to a [`Model`](super::Model).
//!
//! Within these ranges every model gives finite joint loads for every joint state
//! within the input bounds of the `dynamics` command (a seeded random test checks it): the
//! largest possible loads are many orders of magnitude below the largest `f64`.

use crate::support::text::Shown;

/// Whole-body mass, kg: from a premature newborn (about 1 kg) to beyond anyone who can
/// stand and work in a suit (the heaviest people on record, above 600 kg, were
/// bedridden).
pub const BODY_MASS_KG: (f64, f64) = (1.0, 500.0);

/// Standing height, m: the shortest adult on record measured 0.55 m, the tallest
/// 2.72 m (Guinness World Records: Chandra Bahadur Dangi, Robert Wadlow).
pub const STATURE_M: (f64, f64) = (0.5, 2.8);

/// Age, years (informational): 0 to beyond the oldest person on record (122 years).
pub const AGE_YEARS: (f64, f64) = (0.0, 150.0);

/// Longest length a model may hold, m: a named length, a DH offset `a` or `d`, a
/// centre of mass's distance from its frame origin. Winter, "Biomechanics and Motor
/// Control of Human Movement" (4th ed., 2009), figure 4.1 gives segment lengths as
/// fractions of stature H: thigh 0.245 H, shank 0.246 H, trunk (hip to shoulder)
/// 0.288 H, the ground to the hip 0.530 H. At the tallest stature (2.8 m) that is
/// 0.81 m for the longest segment and 1.48 m for a leg taken as one offset.
pub const MAX_LENGTH_M: f64 = 1.5;

/// Largest DH angle `alpha` or `theta_offset`, rad: a full turn; more is a typo.
pub const MAX_ANGLE_RAD: f64 = std::f64::consts::TAU;

/// Farthest any part of a segment lies from its centre of mass, m, so that each
/// principal moment of a segment of mass m is at most `m MAX_LENGTH_M^2`.
pub const MAX_RADIUS_M: f64 = MAX_LENGTH_M;

/// Relative slack of the checks of derived quantities (a distance, a principal moment)
/// against their bounds: the rounding of computing them, not a wider range.
pub const ROUNDING: f64 = 1e-9;

/// `value` is finite and within `[min, max]`; `fault` builds the error otherwise.
fn within(value: f64, (min, max): (f64, f64), fault: impl FnOnce(Shown) -> Fault) -> Result<(), Fault> {
    if !value.is_finite() {
        Err(Fault::NotFinite { value: Shown(value) })
    } else if value < min || value > max {
        Err(fault(Shown(value)))
    } else {
        Ok(())
    }
}

pub fn check_body_mass(kg: f64) -> Result<(), Fault> {
    within(kg, BODY_MASS_KG, |value| Fault::BodyMass { value })
}

pub fn check_stature(m: f64) -> Result<(), Fault> {
    within(m, STATURE_M, |value| Fault::Stature { value })
}

pub fn check_age(years: f64) -> Result<(), Fault> {
    within(years, AGE_YEARS, |value| Fault::Age { value })
}

/// A named length of a model file: 0 (coincident joints) to [`MAX_LENGTH_M`].
pub fn check_length(m: f64) -> Result<(), Fault> {
    within(m, (0.0, MAX_LENGTH_M), |value| Fault::Length { value })
}

/// A measured segment length (`--length`): a segment has one, above 0, up to
/// [`MAX_LENGTH_M`].
pub fn check_measured_length(m: f64) -> Result<(), Fault> {
    within(m, (f64::MIN_POSITIVE, MAX_LENGTH_M), |value| {
        Fault::MeasuredLength { value }
    })
}

/// A DH offset `a` or `d` (signed: a direction along its axis).
pub fn check_offset(m: f64) -> Result<(), Fault> {
    within(m, (-MAX_LENGTH_M, MAX_LENGTH_M), |value| Fault::Offset { value })
}

/// A DH angle `alpha` or `theta_offset`.
pub fn check_angle(rad: f64) -> Result<(), Fault> {
    within(rad, (-MAX_ANGLE_RAD, MAX_ANGLE_RAD), |value| Fault::Angle {
        value,
    })
}

/// A segment's mass: above 0 and at most the body mass `body_kg`.
pub fn check_segment_mass(kg: f64, body_kg: f64) -> Result<(), Fault> {
    if !kg.is_finite() {
        return Err(Fault::NotFinite { value: Shown(kg) });
    }
    if kg <= 0.0 || kg > body_kg {
        return Err(Fault::SegmentMass {
            value: Shown(kg),
            body: Shown(body_kg),
        });
    }
    Ok(())
}

/// A centre of mass (m, in its frame): within [`MAX_LENGTH_M`] of the frame origin. A
/// centre of mass lies within its segment, whose frame sits at one of its joints.
pub fn check_com(com: &[f64; 3]) -> Result<(), Fault> {
    if let Some(&v) = com.iter().find(|c| !c.is_finite()) {
        return Err(Fault::NotFinite { value: Shown(v) });
    }
    let distance = com.iter().map(|c| c * c).sum::<f64>().sqrt();
    if distance > MAX_LENGTH_M * (1.0 + ROUNDING) {
        return Err(Fault::ComDistance {
            distance: Shown(distance),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_are_inclusive_and_refuse_non_finite_values() {
        assert!(check_length(MAX_LENGTH_M).is_ok());
        assert!(check_length(0.0).is_ok());
        assert!(check_measured_length(0.0).is_err());
        assert!(check_length(MAX_LENGTH_M * (1.0 + 1e-12)).is_err());
        assert!(check_body_mass(BODY_MASS_KG.0).is_ok());
        assert!(check_body_mass(BODY_MASS_KG.1).is_ok());
        assert!(matches!(
            check_stature(f64::INFINITY),
            Err(Fault::NotFinite { .. })
        ));
        assert!(check_segment_mass(84.0, 84.0).is_ok());
        assert!(check_segment_mass(0.0, 84.0).is_err());
        assert!(check_com(&[0.0, 1.5, 0.0]).is_ok());
        assert!(check_com(&[1.0, 1.0, 1.0]).is_err());
    }
}

/// What is wrong with one field. The ranges and their reasons: [`super::ranges`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fault {
    /// Ids, parents, names, references, axes, signs.
    #[error("{0}")]
    Structure(String),
    #[error("{value} is not finite")]
    NotFinite { value: Shown },
    #[error("{value} kg is outside {}-{} kg, the range of human body mass", BODY_MASS_KG.0, BODY_MASS_KG.1)]
    BodyMass { value: Shown },
    #[error("{value} m is outside {}-{} m, the range of human stature", STATURE_M.0, STATURE_M.1)]
    Stature { value: Shown },
    #[error("{value} years is outside {}-{} years", AGE_YEARS.0, AGE_YEARS.1)]
    Age { value: Shown },
    #[error("{value} m is outside 0-{MAX_LENGTH_M} m (no body segment is that long)")]
    Length { value: Shown },
    #[error("{value} m is not a segment length: above 0, at most {MAX_LENGTH_M} m")]
    MeasuredLength { value: Shown },
    #[error("{value} m is outside -{MAX_LENGTH_M} to {MAX_LENGTH_M} m (no body segment is that long)")]
    Offset { value: Shown },
    #[error("{value} rad is more than a full turn ({MAX_ANGLE_RAD:.4} rad) either way")]
    Angle { value: Shown },
    #[error("{value} kg is not a positive number up to the body mass, {body} kg")]
    SegmentMass { value: Shown, body: Shown },
    #[error("the segments together weigh {total} kg, more than the body mass {body} kg")]
    TotalMass { total: Shown, body: Shown },
    #[error("{distance} m from the frame origin: a centre of mass lies within its segment, at most {MAX_LENGTH_M} m long")]
    ComDistance { distance: Shown },
    #[error("not positive definite (principal moments {} {} {} kg m^2)", moments[0], moments[1], moments[2])]
    InertiaNotPositive { moments: [Shown; 3] },
    #[error("not a physical inertia: principal moment {largest} kg m^2 exceeds the sum of the other two")]
    InertiaTriangle { largest: Shown },
    #[error("principal moment {moment} kg m^2 exceeds mass x ({MAX_RADIUS_M} m)^2 = {max} kg m^2: no part of a segment lies that far from its centre of mass")]
    InertiaTooLarge { moment: Shown, max: Shown },
}
