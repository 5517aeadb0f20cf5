//! Turning a scenario file's sections into the path and the sensor, with every value
//! checked (an error names the file and the key).

use std::path::Path as FsPath;

use super::*;

pub(super) fn invalid(path: &FsPath, key: &str, message: impl Into<String>) -> ScenarioError {
    ScenarioError::invalid(path, crate::error::Invalid::new(key, message))
}

/// The largest number a scenario takes (metres, seconds, ...): a walk is not longer.
pub(super) const MAX_NUMBER: f64 = 1e5;

pub(super) fn positive(path: &FsPath, key: &str, v: f64) -> Result<f64, ScenarioError> {
    crate::nav::validate::check_positive_max(key, v, MAX_NUMBER)
        .map(|()| v)
        .map_err(|e| ScenarioError::invalid(path, e))
}

pub(super) fn nonneg(path: &FsPath, key: &str, v: f64) -> Result<f64, ScenarioError> {
    crate::nav::validate::check_range(key, v, 0.0..=MAX_NUMBER)
        .map(|()| v)
        .map_err(|e| ScenarioError::invalid(path, e))
}

/// Merges `over` into `base` (tables recursively, other values replaced).
pub(super) fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

pub(super) fn build_sensor(
    path: &FsPath,
    table: Option<&toml::Table>,
) -> Result<SensorProfile, ScenarioError> {
    let Some(t) = table else {
        return Ok(SensorProfile::ideal());
    };
    let name = match t.get("profile") {
        None => "ideal".to_string(),
        Some(toml::Value::String(s)) => s.clone(),
        Some(_) => return Err(invalid(path, "sensor.profile", "must be a string")),
    };
    let base = SensorProfile::by_name(&name).ok_or_else(|| {
        invalid(
            path,
            "sensor.profile",
            format!("{name:?} is not one of {}", PROFILE_NAMES.join(", ")),
        )
    })?;
    let mut over = t.clone();
    over.remove("profile");
    if over.contains_key("name") {
        return Err(invalid(
            path,
            "sensor.name",
            "is not a key (use sensor.profile)",
        ));
    }
    let mut merged = toml::Table::try_from(&base).map_err(|e| ScenarioError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    merge(&mut merged, &over);
    let profile: SensorProfile =
        toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| ScenarioError::Parse {
                path: path.to_path_buf(),
                message: format!("in [sensor]: {}", e.message()),
            })?;
    profile
        .validate()
        .map_err(|e| ScenarioError::invalid(path, e.within("sensor")))?;
    Ok(profile)
}

/// The path, and for each of its legs whether it is under open sky (`outdoors = true`
/// legs; on a there-and-back walk the way back and the far turn as the way out).
pub(super) fn build_path(
    file: &FsPath,
    p: &PathSpec,
    dir: Direction,
) -> Result<(Path, Vec<bool>), ScenarioError> {
    let path = build_legs(file, p)?;
    let n = path.legs().len();
    let outdoors = match (&p.legs, p.shape) {
        (Some(specs), Shape::Legs) => {
            let out: Vec<bool> = specs.iter().map(|l| l.outdoors.unwrap_or(false)).collect();
            if p.there_and_back.unwrap_or(false) {
                let back: Vec<bool> = specs
                    .iter()
                    .zip(&out)
                    .filter(|(l, _)| l.stand_s.is_none())
                    .map(|(_, o)| *o)
                    .rev()
                    .collect();
                let far = n.saturating_sub(out.len() + back.len() + 1);
                let mut all = out.clone();
                all.extend(std::iter::repeat_n(
                    out.last().copied().unwrap_or(false),
                    far,
                ));
                all.extend(back);
                all.push(out.first().copied().unwrap_or(false));
                all
            } else {
                out
            }
        }
        _ => vec![false; n],
    };
    debug_assert_eq!(outdoors.len(), n);
    Ok((
        match dir {
            Direction::Ccw => path,
            Direction::Cw => path.mirrored(),
        },
        outdoors,
    ))
}

fn build_legs(file: &FsPath, p: &PathSpec) -> Result<Path, ScenarioError> {
    let allowed: &[&str] = match p.shape {
        Shape::Rectangle => &["width_m", "height_m", "corner_radius_m"],
        Shape::Line => &["length_m", "rise_m", "stairs", "tread_m"],
        Shape::OutAndBack => &["length_m", "rise_m", "turn_radius_m"],
        Shape::FigureEight => &["radius_m"],
        Shape::Legs => &["legs", "there_and_back", "turn_radius_m", "bulb_radius_m"],
    };
    let present = [
        ("width_m", p.width_m.is_some()),
        ("height_m", p.height_m.is_some()),
        ("corner_radius_m", p.corner_radius_m.is_some()),
        ("length_m", p.length_m.is_some()),
        ("rise_m", p.rise_m.is_some()),
        ("stairs", p.stairs.is_some()),
        ("tread_m", p.tread_m.is_some()),
        ("turn_radius_m", p.turn_radius_m.is_some()),
        ("radius_m", p.radius_m.is_some()),
        ("legs", p.legs.is_some()),
        ("there_and_back", p.there_and_back.is_some()),
        ("bulb_radius_m", p.bulb_radius_m.is_some()),
    ];
    for (k, here) in present {
        if here && !allowed.contains(&k) {
            return Err(invalid(
                file,
                &format!("path.{k}"),
                format!(
                    "is not used by shape {:?} (it takes {})",
                    p.shape,
                    allowed.join(", ")
                ),
            ));
        }
    }
    let need = |k: &str, v: Option<f64>| {
        v.ok_or_else(|| invalid(file, &format!("path.{k}"), "is required for this shape"))
            .and_then(|v| positive(file, &format!("path.{k}"), v))
    };
    let path = match p.shape {
        Shape::Rectangle => {
            let (w, h) = (need("width_m", p.width_m)?, need("height_m", p.height_m)?);
            let r = nonneg(
                file,
                "path.corner_radius_m",
                p.corner_radius_m.unwrap_or(1.0),
            )?;
            if 2.0 * r > w.min(h) {
                return Err(invalid(
                    file,
                    "path.corner_radius_m",
                    "must be at most half the shorter side",
                ));
            }
            Path::rectangle(w, h, r)
        }
        Shape::Line => {
            let len = need("length_m", p.length_m)?;
            let rise = p.rise_m.unwrap_or(0.0);
            let tread_m = if p.stairs.unwrap_or(false) {
                Some(positive(file, "path.tread_m", p.tread_m.unwrap_or(0.28))?)
            } else {
                None
            };
            Path::from_legs(vec![Leg::Straight {
                length_m: len,
                rise_m: rise,
                tread_m,
            }])
        }
        Shape::OutAndBack => Path::out_and_back(
            need("length_m", p.length_m)?,
            p.rise_m.unwrap_or(0.0),
            positive(file, "path.turn_radius_m", p.turn_radius_m.unwrap_or(0.5))?,
        ),
        Shape::FigureEight => Path::figure_eight(need("radius_m", p.radius_m)?),
        Shape::Legs => {
            let specs = p
                .legs
                .as_ref()
                .filter(|l| !l.is_empty())
                .ok_or_else(|| invalid(file, "path.legs", "needs at least one leg"))?;
            let mut legs = Vec::with_capacity(specs.len());
            for (i, l) in specs.iter().enumerate() {
                let key = |k: &str| format!("path.legs[{i}].{k}");
                let leg = match (l.straight_m, l.turn_deg) {
                    (None, None) if l.lift_m.is_some() => {
                        if l.radius_m.is_some()
                            || l.rise_m.is_some()
                            || l.stairs.is_some()
                            || l.stand_s.is_some()
                        {
                            return Err(invalid(
                                file,
                                &format!("path.legs[{i}]"),
                                "a lift ride takes only lift_m",
                            ));
                        }
                        let h = l.lift_m.unwrap_or(0.0);
                        if !(h.is_finite() && h.abs() >= 0.5 && h.abs() <= 500.0) {
                            return Err(invalid(
                                file,
                                &key("lift_m"),
                                "must be 0.5..500 m up or down",
                            ));
                        }
                        Leg::Lift { height_m: h }
                    }
                    _ if l.lift_m.is_some() => {
                        return Err(invalid(file, &key("lift_m"), "is a leg of its own"));
                    }
                    (None, None) if l.stand_s.is_some() => {
                        if l.radius_m.is_some() || l.rise_m.is_some() || l.stairs.is_some() {
                            return Err(invalid(
                                file,
                                &format!("path.legs[{i}]"),
                                "a stand takes only stand_s",
                            ));
                        }
                        Leg::Stand {
                            duration_s: positive(file, &key("stand_s"), l.stand_s.unwrap_or(0.0))?,
                        }
                    }
                    _ if l.stand_s.is_some() => {
                        return Err(invalid(file, &key("stand_s"), "is a leg of its own"));
                    }
                    (Some(len), None) => {
                        if l.radius_m.is_some() {
                            return Err(invalid(file, &key("radius_m"), "is for turns only"));
                        }
                        Leg::Straight {
                            length_m: positive(file, &key("straight_m"), len)?,
                            rise_m: l.rise_m.unwrap_or(0.0),
                            tread_m: if l.stairs.unwrap_or(false) {
                                Some(positive(file, &key("tread_m"), l.tread_m.unwrap_or(0.28))?)
                            } else {
                                None
                            },
                        }
                    }
                    (None, Some(turn)) => {
                        if l.stairs.is_some() || l.tread_m.is_some() {
                            return Err(invalid(file, &key("stairs"), "is for straights only"));
                        }
                        if !(turn.is_finite() && turn != 0.0) {
                            return Err(invalid(file, &key("turn_deg"), "must be non-zero"));
                        }
                        Leg::Arc {
                            radius_m: positive(file, &key("radius_m"), l.radius_m.unwrap_or(1.0))?,
                            turn_rad: turn.to_radians(),
                            rise_m: l.rise_m.unwrap_or(0.0),
                        }
                    }
                    _ => {
                        return Err(invalid(
                            file,
                            &format!("path.legs[{i}]"),
                            "needs exactly one of straight_m, turn_deg and stand_s",
                        ));
                    }
                };
                legs.push(leg);
            }
            if p.there_and_back.unwrap_or(false) {
                let r = positive(file, "path.turn_radius_m", p.turn_radius_m.unwrap_or(0.5))?;
                let bulb = p
                    .bulb_radius_m
                    .map(|b| positive(file, "path.bulb_radius_m", b))
                    .transpose()?;
                Path::there_and_back(&legs, r, bulb).map_err(|m| invalid(file, "path.legs", m))?
            } else if p.bulb_radius_m.is_some() {
                return Err(invalid(
                    file,
                    "path.bulb_radius_m",
                    "is the far end of a there-and-back walk: set there_and_back = true",
                ));
            } else {
                Path::from_legs(legs)
            }
        }
    };
    Ok(path)
}
