//! Rigid-body inertia helpers shared by model building and export.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use serde::{Deserialize, Serialize};

use super::axis::parse_axis;
use super::ranges::Fault;
use super::ranges::{MAX_RADIUS_M, ROUNDING};
use crate::support::text::Shown;

/// Inertia tensor components, kg m^2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct InertiaSpec {
    pub xx: f64,
    pub yy: f64,
    pub zz: f64,
    #[serde(default)]
    pub xy: f64,
    #[serde(default)]
    pub xz: f64,
    #[serde(default)]
    pub yz: f64,
}

/// The symmetric tensor of the six components, kg m^2.
pub fn tensor(i: &InertiaSpec) -> Matrix3<f64> {
    Matrix3::new(i.xx, i.xy, i.xz, i.xy, i.yy, i.yz, i.xz, i.yz, i.zz)
}

/// A physical inertia of a body of `mass` (kg): finite, positive definite, each
/// principal moment at most the sum of the other two (the triangle inequality every
/// real mass distribution satisfies) and at most `mass MAX_RADIUS_M^2`.
pub fn check_physical(i: &InertiaSpec, mass: f64) -> Result<(), Fault> {
    if let Some(&v) = [i.xx, i.yy, i.zz, i.xy, i.xz, i.yz]
        .iter()
        .find(|c| !c.is_finite())
    {
        return Err(Fault::NotFinite { value: Shown(v) });
    }
    let eig = SymmetricEigen::new(tensor(i)).eigenvalues;
    let (min, max) = (eig.min(), eig.max());
    if min <= 0.0 {
        return Err(Fault::InertiaNotPositive {
            moments: [Shown(eig[0]), Shown(eig[1]), Shown(eig[2])],
        });
    }
    let sum: f64 = eig.iter().sum();
    if max > (sum - max) * (1.0 + ROUNDING) {
        return Err(Fault::InertiaTriangle { largest: Shown(max) });
    }
    let limit = mass * MAX_RADIUS_M * MAX_RADIUS_M;
    if max > limit * (1.0 + ROUNDING) {
        return Err(Fault::InertiaTooLarge {
            moment: Shown(max),
            max: Shown(limit),
        });
    }
    Ok(())
}

/// The rotation whose columns are the given signed axes of the attachment frame
/// (`frame_R_given`). Must be a proper rotation.
pub fn axes_rotation(axes: &[String; 3]) -> Result<Matrix3<f64>, String> {
    let mut r = Matrix3::zeros();
    for (col, name) in axes.iter().enumerate() {
        let (i, s) = parse_axis(name).ok_or_else(|| format!("`{name}` is not a signed axis"))?;
        r[(i, col)] = s;
    }
    let det = r.determinant();
    if (det - 1.0).abs() > 1e-12 {
        return Err(format!(
            "{axes:?} is not a right-handed set of distinct axes (determinant {det})"
        ));
    }
    Ok(r)
}

/// Inertia about the frame origin of a body with `mass` at `com`, from the one about
/// its centre of mass (parallel axis theorem).
pub fn about_origin(mass: f64, com: &Vector3<f64>, i_com: &Matrix3<f64>) -> Matrix3<f64> {
    i_com + mass * (Matrix3::identity() * com.norm_squared() - com * com.transpose())
}

/// Eigen-decomposition sorted by increasing moment: (moments, axes as columns).
pub fn principal(i: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    let eig = SymmetricEigen::new(*i);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let moments = Vector3::new(
        eig.eigenvalues[idx[0]],
        eig.eigenvalues[idx[1]],
        eig.eigenvalues[idx[2]],
    );
    let axes = Matrix3::from_columns(&[
        eig.eigenvectors.column(idx[0]).into_owned(),
        eig.eigenvectors.column(idx[1]).into_owned(),
        eig.eigenvectors.column(idx[2]).into_owned(),
    ]);
    (moments, axes)
}
