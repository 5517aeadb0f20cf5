//! Known points for check-ins: a door, a stairwell, a surveyed mark. A TOML file of
//! `[[point]]` tables, each with a `name`, either `x_m`/`y_m` (the walk's local frame:
//! metres from the start, x along the initial heading) or `lat_deg`/`lon_deg` (WGS84,
//! placed through the walk's origin), an optional `floor`, and `sigma_m`: how well the
//! point is known (its horizontal error, m).
//!
//! ```toml
//! [[point]]
//! name = "Door A (entry)"
//! x_m = 0.0
//! y_m = 0.0
//! floor = 0
//! sigma_m = 0.3
//! ```

use std::path::{Path, PathBuf};

use nalgebra::Vector2;
use serde::Deserialize;

use super::geo::Origin;

/// `[checkin]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct CheckInConfig {
    /// The known points file; "" = `points.toml` beside the user's config file
    /// (`$XDG_CONFIG_HOME/pdr/points.toml`), when there is one.
    pub points: String,
}

impl CheckInConfig {
    /// The points file to read, if any: the configured one (which must exist), else
    /// the user's `points.toml` when it exists.
    pub fn path(&self, user_config: Option<&Path>) -> Option<PathBuf> {
        if !self.points.is_empty() {
            return Some(PathBuf::from(&self.points));
        }
        let p = user_config?.with_file_name("points.toml");
        p.is_file().then_some(p)
    }
}

/// The most points a file may hold.
pub const MAX_POINTS: usize = 10_000;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KnownPoint {
    pub name: String,
    #[serde(default)]
    pub x_m: Option<f64>,
    #[serde(default)]
    pub y_m: Option<f64>,
    #[serde(default)]
    pub lat_deg: Option<f64>,
    #[serde(default)]
    pub lon_deg: Option<f64>,
    #[serde(default)]
    pub floor: Option<i32>,
    pub sigma_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PointsFile {
    #[serde(default)]
    point: Vec<KnownPoint>,
}

/// A points file that cannot be used: the file, and what is wrong (which point).
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct PointsError {
    pub path: PathBuf,
    pub message: String,
}

impl KnownPoint {
    /// Where the point is in the walk's local frame (lat/lon through `origin`; without
    /// one, a lat/lon point is nowhere).
    pub fn local(&self, origin: Option<&Origin>) -> Option<Vector2<f64>> {
        match (self.x_m, self.y_m, self.lat_deg, self.lon_deg, origin) {
            (Some(x), Some(y), _, _, _) => Some(Vector2::new(x, y)),
            (_, _, Some(la), Some(lo), Some(o)) => Some(o.local_of(la, lo, o.alt_m).xy()),
            _ => None,
        }
    }

    fn check(&self) -> Result<(), String> {
        if self.name.trim().is_empty() || self.name.chars().count() > 80 {
            return Err("a name of 1 to 80 characters is needed".into());
        }
        let num = |k: &str, v: Option<f64>, r: std::ops::RangeInclusive<f64>| match v {
            Some(v) if !(v.is_finite() && r.contains(&v)) => {
                Err(format!("{k} {v} is not within {}..{}", r.start(), r.end()))
            }
            _ => Ok(()),
        };
        num("x_m", self.x_m, -1e6..=1e6)?;
        num("y_m", self.y_m, -1e6..=1e6)?;
        num("lat_deg", self.lat_deg, -90.0..=90.0)?;
        num("lon_deg", self.lon_deg, -180.0..=180.0)?;
        num("sigma_m", Some(self.sigma_m), 0.0..=1000.0)?;
        let local = self.x_m.is_some() && self.y_m.is_some();
        let geo = self.lat_deg.is_some() && self.lon_deg.is_some();
        match (local, geo) {
            (true, false) | (false, true) => Ok(()),
            (true, true) => Err("give x_m/y_m or lat_deg/lon_deg, not both".into()),
            (false, false) => Err("needs x_m and y_m, or lat_deg and lon_deg".into()),
        }
    }
}

/// Reads a points file; every point is checked (the first bad one is named).
pub fn load_points(path: &Path) -> Result<Vec<KnownPoint>, PointsError> {
    let err = |message: String| PointsError {
        path: path.to_path_buf(),
        message,
    };
    let text = crate::files::read_settings(path).map_err(|e| err(e.to_string()))?;
    let f: PointsFile = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
    if f.point.len() > MAX_POINTS {
        return Err(err(format!(
            "{} points, at most {MAX_POINTS}",
            f.point.len()
        )));
    }
    for (i, p) in f.point.iter().enumerate() {
        p.check().map_err(|m| {
            err(format!(
                "point {} ({}): {m}",
                i + 1,
                crate::files::quote(&p.name)
            ))
        })?;
    }
    Ok(f.point)
}

/// The points nearest `at` (at most `n`), nearest first, with their local positions
/// and distances; points that cannot be placed (lat/lon without an origin) are left
/// out.
pub fn nearest<'a>(
    points: &'a [KnownPoint],
    at: Vector2<f64>,
    origin: Option<&Origin>,
    n: usize,
) -> Vec<(&'a KnownPoint, Vector2<f64>, f64)> {
    let mut v: Vec<_> = points
        .iter()
        .filter_map(|p| p.local(origin).map(|q| (p, q, (q - at).norm())))
        .collect();
    v.sort_by(|a, b| a.2.total_cmp(&b.2));
    v.truncate(n);
    v
}

/// The point whose name is `name` (case-insensitive), else the only one it begins.
pub fn by_name<'a>(points: &'a [KnownPoint], name: &str) -> Option<&'a KnownPoint> {
    let low = name.trim().to_lowercase();
    if let Some(p) = points.iter().find(|p| p.name.to_lowercase() == low) {
        return Some(p);
    }
    let mut starts = points
        .iter()
        .filter(|p| p.name.to_lowercase().starts_with(&low));
    match (starts.next(), starts.next()) {
        (Some(p), None) if !low.is_empty() => Some(p),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_load_check_and_sort_by_distance() {
        let d = std::env::temp_dir().join(format!("pdr-points-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("points.toml");
        std::fs::write(
            &p,
            "[[point]]\nname = \"Door A\"\nx_m = 0\ny_m = 0\nsigma_m = 0.3\n\
             [[point]]\nname = \"Stairwell B\"\nx_m = 20\ny_m = 5\nfloor = 0\nsigma_m = 0.5\n\
             [[point]]\nname = \"Mast\"\nlat_deg = 52.0001\nlon_deg = 13.0\nsigma_m = 2\n",
        )
        .unwrap();
        let pts = load_points(&p).unwrap();
        assert_eq!(pts.len(), 3);
        let near = nearest(&pts, Vector2::new(18.0, 4.0), None, 5);
        assert_eq!(near.len(), 2, "the lat/lon point needs an origin");
        assert_eq!(near[0].0.name, "Stairwell B");
        let o = Origin {
            lat_deg: 52.0,
            lon_deg: 13.0,
            alt_m: 40.0,
            heading_deg: 0.0,
        };
        let mast = pts[2].local(Some(&o)).unwrap();
        assert!((mast.norm() - 11.1).abs() < 0.2, "{mast}");
        assert_eq!(by_name(&pts, "stair").unwrap().name, "Stairwell B");
        assert!(by_name(&pts, "").is_none());
        std::fs::write(&p, "[[point]]\nname = \"X\"\nx_m = 1\nsigma_m = 1\n").unwrap();
        let e = load_points(&p).unwrap_err().to_string();
        assert!(e.contains("point 1 (\"X\"): needs x_m and y_m"), "{e}");
        std::fs::write(
            &p,
            "[[point]]\nname = \"X\"\nx_m = 1\ny_m = 1\nsigma_m = -1\n",
        )
        .unwrap();
        assert!(
            load_points(&p)
                .unwrap_err()
                .to_string()
                .contains("sigma_m -1")
        );
        std::fs::remove_dir_all(&d).unwrap();
    }
}
