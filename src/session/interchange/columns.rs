//! Which sensor a table column names.

use ergostream_proto::SensorSite;

use crate::session::opensim::opensense_name;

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
