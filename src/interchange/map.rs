//! Sensor-name map files: names other systems give their sensors (table columns,
//! Xsens sensor ids, Movella DOT device tags).
//!
//! Two forms, chosen by [`read_map`]:
//! - lines `name = sensor` (sensor as `SensorSite::name`, e.g. `right_foot`; the
//!   sensor may be TOML-quoted, `00B421E6 = "right_foot"`, so a map can be a TOML
//!   file of bare or quoted keys); `#` starts a comment;
//! - OpenSense's IMU mappings (`myIMUMappings.xml` of OpenSim's `XsensDataReader`,
//!   OpenSim documentation "OpenSense: Reading IMU Data"): `<ExperimentalSensor
//!   name="_00B421E6"><name_in_model>calcn_r_imu</name_in_model></ExperimentalSensor>`
//!   under `<XsensDataReaderSettings><experimental_sensors>`; the leading `_` of a
//!   sensor's name is dropped (OpenSense writes the id with one), and `name_in_model`
//!   is an OpenSense IMU name (`calcn_r_imu`, [`crate::interchange::columns::opensense_name`])
//!   or one of ours.

use std::path::Path;

use ergostream_proto::SensorSite;
use quick_xml::events::Event;

use super::{without_bom, ImportError, TableError};
use crate::interchange::columns::opensense_name;
use crate::support::files::{excerpt, read_config};

/// A map: each outside name with the sensor it is.
pub type SensorMap = Vec<(String, SensorSite)>;

/// The map file at `path` (at most [`crate::support::files::MAX_CONFIG_BYTES`]): OpenSense XML
/// when it ends in `.xml` or its text starts with `<`, else `name = sensor` lines.
pub fn read_map(path: &Path) -> Result<SensorMap, ImportError> {
    let text = read_config(path)?;
    let file = path.display().to_string();
    let xml = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("xml"))
        || without_bom(&text).trim_start().starts_with('<');
    Ok(if xml {
        parse_imu_mappings(&text, &file)?
    } else {
        parse_map(&text, &file)?
    })
}

/// `text` without one pair of matching quotes around it (`"…"` or `'…'`).
fn unquoted(text: &str) -> &str {
    for q in ['"', '\''] {
        if let Some(inner) = text.strip_prefix(q).and_then(|t| t.strip_suffix(q)) {
            return inner;
        }
    }
    text
}

/// Name overrides: lines `name = sensor` (sensor as `SensorSite::name`, e.g.
/// `right_foot`, bare or in quotes); `#` starts a comment. The file is read by
/// [`crate::support::files::read_config`] (at most 1 MiB).
pub fn parse_map(text: &str, file: &str) -> Result<SensorMap, TableError> {
    let text = without_bom(text);
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let err = |column: &str, message: String| TableError::in_file(file)(i + 1, column, message);
        let (col, sensor) = line
            .split_once('=')
            .ok_or_else(|| err(line, "expected `column = sensor` (or `id = sensor`)".into()))?;
        let (col, sensor) = (unquoted(col.trim()), unquoted(sensor.trim()));
        let site = SensorSite::ALL
            .into_iter()
            .find(|s| s.name() == sensor)
            .ok_or_else(|| err(col, format!("unknown sensor `{}`", excerpt(sensor))))?;
        out.push((col.to_string(), site));
    }
    Ok(out)
}

/// Whether `name` may be the root of an OpenSense mappings file.
fn check_root(name: &str) -> Result<(), String> {
    match name {
        "XsensDataReaderSettings" | "OpenSimDocument" => Ok(()),
        _ => Err(format!(
            "not an OpenSense IMU mappings file: its root is `{}`, not `XsensDataReaderSettings`",
            excerpt(name)
        )),
    }
}

/// Most sensors an OpenSense mappings file may list.
const MAX_MAPPED: usize = 256;

/// An OpenSense IMU mappings file (see the module): each `ExperimentalSensor`'s name
/// (without its leading `_`) with the sensor its `name_in_model` is. Errors name the
/// line and the element.
pub fn parse_imu_mappings(text: &str, file: &str) -> Result<SensorMap, TableError> {
    let text = without_bom(text);
    let err = |pos: u64, element: &str, message: String| {
        let before = &text.as_bytes()[..(pos as usize).min(text.len())];
        let line = 1 + before.iter().filter(|&&b| b == b'\n').count();
        TableError::in_file(file)(line, element, message)
    };
    let mut reader = quick_xml::Reader::from_str(text);
    reader.config_mut().trim_text(true);
    let mut path: Vec<String> = Vec::new();
    let mut out: SensorMap = Vec::new();
    // The open ExperimentalSensor: its name, where it starts, its name_in_model so far.
    let mut sensor: Option<(String, u64, Option<String>)> = None;
    let mut settings = false;
    loop {
        let event = reader.read_event().map_err(|e| {
            err(
                reader.error_position(),
                "xml",
                format!("not well-formed XML: {}", excerpt(&e.to_string())),
            )
        })?;
        // Where the event ends: the line errors give.
        let pos = reader.buffer_position();
        match event {
            Event::Start(e) => {
                let name = e.local_name().as_ref().to_string();
                if path.is_empty() {
                    check_root(&name).map_err(|m| err(pos, &name, m))?;
                }
                if path.len() > 16 {
                    return Err(err(pos, &name, "elements nested deeper than 16".into()));
                }
                settings |= name == "XsensDataReaderSettings";
                if name == "ExperimentalSensor" {
                    if sensor.is_some() {
                        return Err(err(pos, &name, "an ExperimentalSensor inside another".into()));
                    }
                    let id = e
                        .try_get_attribute("name")
                        .ok()
                        .flatten()
                        .and_then(|a| {
                            a.normalized_value(quick_xml::XmlVersion::Implicit1_0)
                                .ok()
                                .map(|v| v.into_owned())
                        })
                        .ok_or_else(|| err(pos, &name, "no `name` attribute".into()))?;
                    sensor = Some((id, pos, None));
                }
                path.push(name);
            }
            Event::Empty(e) => {
                let name = e.local_name().as_ref().to_string();
                if path.is_empty() {
                    check_root(&name).map_err(|m| err(pos, &name, m))?;
                }
                if name == "ExperimentalSensor" {
                    return Err(err(
                        pos,
                        &name,
                        "an ExperimentalSensor without `name_in_model`".into(),
                    ));
                }
            }
            Event::End(_) => {
                let name = path.pop().unwrap_or_default();
                if name == "ExperimentalSensor" {
                    let (id, at, model) = sensor.take().expect("opened above");
                    let model = model.ok_or_else(|| err(at, &name, "no `name_in_model`".into()))?;
                    let site = SensorSite::ALL
                        .into_iter()
                        .find(|s| opensense_name(*s) == model || s.name() == model)
                        .ok_or_else(|| {
                            err(
                                at,
                                "name_in_model",
                                format!("`{}` is none of our sensors' OpenSense names", excerpt(&model)),
                            )
                        })?;
                    let id = id.trim();
                    let id = id.strip_prefix('_').unwrap_or(id).to_string();
                    if id.is_empty() {
                        return Err(err(at, "name", "an empty sensor name".into()));
                    }
                    if out.len() == MAX_MAPPED {
                        return Err(err(at, &name, format!("more than {MAX_MAPPED} sensors")));
                    }
                    out.push((id, site));
                }
            }
            Event::Text(t) if path.last().is_some_and(|p| p == "name_in_model") => {
                if let Some((_, _, model)) = sensor.as_mut() {
                    let mut s = model.take().unwrap_or_default();
                    s.push_str(t.xml10_content().trim());
                    if s.len() > 256 {
                        return Err(err(pos, "name_in_model", "longer than 256 bytes".into()));
                    }
                    *model = Some(s);
                }
            }
            Event::GeneralRef(_) if path.last().is_some_and(|p| p == "name_in_model") => {
                return Err(err(
                    pos,
                    "name_in_model",
                    "an entity reference in a sensor name".into(),
                ));
            }
            Event::Eof => {
                if let Some(open) = path.last() {
                    return Err(err(
                        pos,
                        open,
                        format!("the file ends inside `<{}>`", excerpt(open)),
                    ));
                }
                break;
            }
            _ => {}
        }
    }
    if !settings {
        return Err(err(
            0,
            "XsensDataReaderSettings",
            "not an OpenSense IMU mappings file (no `XsensDataReaderSettings`)".into(),
        ));
    }
    if out.is_empty() {
        return Err(err(
            0,
            "ExperimentalSensor",
            "no ExperimentalSensor: maps no sensor".into(),
        ));
    }
    Ok(out)
}
