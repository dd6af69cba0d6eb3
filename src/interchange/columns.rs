//! Which sensor a table column names: ours (`right_foot`) or OpenSense's (`calcn_r_imu`).

use ergostream_proto::SensorSite;

/// The sensor a column (or CSV column prefix) names: the map first, then our sensor
/// names (`right_foot`), then OpenSense's (`calcn_r_imu`).
pub(crate) fn site_named(column: &str, map: &[(String, SensorSite)]) -> Option<SensorSite> {
    map.iter()
        .find(|(name, _)| name == column)
        .map(|(_, s)| *s)
        .or_else(|| {
            SensorSite::ALL
                .into_iter()
                .find(|s| s.name() == column || opensense_name(*s) == column)
        })
}

/// The sensor of each column, and the columns that name none.
pub(crate) type ColumnSites = (Vec<Option<SensorSite>>, Vec<String>);

/// [`ColumnSites`] of `columns`. A second column for one sensor is an error:
/// `Err((column, sensor))`.
pub(crate) fn columns_to_sites<'a>(
    columns: &[&'a str],
    map: &[(String, SensorSite)],
) -> Result<ColumnSites, (&'a str, SensorSite)> {
    let (mut sites, mut ignored) = (Vec::new(), Vec::new());
    for &c in columns {
        let site = site_named(c, map);
        match site {
            None => ignored.push(c.to_string()),
            Some(s) if sites.contains(&Some(s)) => return Err((c, s)),
            Some(_) => {}
        }
        sites.push(site);
    }
    Ok((sites, ignored))
}

/// OpenSense column name of each of our sensors (chest has none in OpenSense; ours is
/// `sternum_imu`).
pub fn opensense_name(site: SensorSite) -> &'static str {
    match site {
        SensorSite::RightFoot => "calcn_r_imu",
        SensorSite::LeftFoot => "calcn_l_imu",
        SensorSite::RightLowerLeg => "tibia_r_imu",
        SensorSite::LeftLowerLeg => "tibia_l_imu",
        SensorSite::RightUpperLeg => "femur_r_imu",
        SensorSite::LeftUpperLeg => "femur_l_imu",
        SensorSite::Waist => "pelvis_imu",
        SensorSite::T3 => "torso_imu",
        SensorSite::RightHand => "hand_r_imu",
        SensorSite::LeftHand => "hand_l_imu",
        SensorSite::RightLowerArm => "radius_r_imu",
        SensorSite::LeftLowerArm => "radius_l_imu",
        SensorSite::RightUpperArm => "humerus_r_imu",
        SensorSite::LeftUpperArm => "humerus_l_imu",
        SensorSite::Chest => "sternum_imu",
        SensorSite::Head => "head_imu",
    }
}
