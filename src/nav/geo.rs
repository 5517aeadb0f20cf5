//! From the walk's local frame to WGS84: local x/y (x along the initial heading, y to
//! its left, z up) to east-north-up at an origin, then exactly to geodetic through ECEF.

use nalgebra::Vector3;

const A: f64 = 6_378_137.0;
const F: f64 = 1.0 / 298.257_223_563;
const E2: f64 = F * (2.0 - F);

/// East and north, m, of `to` from `from` (latitude, longitude in degrees), on a flat
/// earth: right across a building or a block, not across a country.
pub fn east_north_m(from: (f64, f64), to: (f64, f64)) -> (f64, f64) {
    let k = std::f64::consts::PI / 180.0 * 6_371_000.0;
    (
        (to.1 - from.1) * k * from.0.to_radians().cos(),
        (to.0 - from.0) * k,
    )
}

/// Where the walk's origin is on the earth, and which way its x axis points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    /// Bearing of the local x axis, degrees clockwise from true north.
    pub heading_deg: f64,
}

/// The heights an origin can have, m above the ellipsoid.
pub const ORIGIN_ALT_RANGE_M: std::ops::RangeInclusive<f64> = -1000.0..=10_000.0;

impl Origin {
    /// Parses `LAT,LON,ALT_M,HEADING_DEG`.
    /// `LAT,LON,ALT_M,HEADING_DEG`: latitude within +-90, longitude +-180, the
    /// height above the ellipsoid within [`ORIGIN_ALT_RANGE_M`] (the Dead Sea shore to
    /// higher than any building or mountain a walker stands on), the heading within
    /// +-360 degrees.
    pub fn parse(s: &str) -> Result<Self, String> {
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("{s:?} is not LAT,LON,ALT_M,HEADING_DEG (four numbers)"))?;
        let [lat_deg, lon_deg, alt_m, heading_deg] = v[..] else {
            return Err(format!(
                "{s:?} is not LAT,LON,ALT_M,HEADING_DEG (four numbers)"
            ));
        };
        if !(-90.0..=90.0).contains(&lat_deg) || !(-180.0..=180.0).contains(&lon_deg) {
            return Err(format!(
                "{s:?}: latitude must be within +-90, longitude +-180"
            ));
        }
        if !(alt_m.is_finite() && heading_deg.is_finite()) {
            return Err(format!("{s:?}: altitude and heading must be numbers"));
        }
        if !ORIGIN_ALT_RANGE_M.contains(&alt_m) {
            return Err(format!(
                "{s:?}: the altitude must be within {}..{} m (height above the ellipsoid)",
                ORIGIN_ALT_RANGE_M.start(),
                ORIGIN_ALT_RANGE_M.end()
            ));
        }
        if !(-360.0..=360.0).contains(&heading_deg) {
            return Err(format!("{s:?}: the heading must be within +-360 degrees"));
        }
        Ok(Self {
            lat_deg,
            lon_deg,
            alt_m,
            heading_deg,
        })
    }

    /// Local x/y/z to east/north/up.
    pub fn enu(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        Vector3::new(p.x * s - p.y * c, p.x * c + p.y * s, p.z)
    }

    /// Local x/y/z to (latitude deg, longitude deg, ellipsoidal height m).
    pub fn geodetic(&self, p: &Vector3<f64>) -> (f64, f64, f64) {
        let enu = self.enu(p);
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let o = ecef(lat0, lon0, self.alt_m);
        let (sl, cl) = lat0.sin_cos();
        let (so, co) = lon0.sin_cos();
        let d = Vector3::new(
            -so * enu.x - sl * co * enu.y + cl * co * enu.z,
            co * enu.x - sl * so * enu.y + cl * so * enu.z,
            cl * enu.y + sl * enu.z,
        );
        let (lat, lon, h) = from_ecef(&(o + d));
        (lat.to_degrees(), lon.to_degrees(), h)
    }

    /// East/north/up, m, of a geodetic point (degrees, ellipsoidal height) from the
    /// origin: exact through ECEF.
    pub fn enu_of(&self, lat_deg: f64, lon_deg: f64, h_m: f64) -> Vector3<f64> {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let d =
            ecef(lat_deg.to_radians(), lon_deg.to_radians(), h_m) - ecef(lat0, lon0, self.alt_m);
        let (sl, cl) = lat0.sin_cos();
        let (so, co) = lon0.sin_cos();
        Vector3::new(
            -so * d.x + co * d.y,
            -sl * co * d.x - sl * so * d.y + cl * d.z,
            cl * co * d.x + cl * so * d.y + sl * d.z,
        )
    }

    /// A geodetic point in the local frame: the inverse of [`Origin::geodetic`].
    pub fn local_of(&self, lat_deg: f64, lon_deg: f64, h_m: f64) -> Vector3<f64> {
        let e = self.enu_of(lat_deg, lon_deg, h_m);
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        // The transpose of `enu`'s rotation.
        Vector3::new(e.x * s + e.y * c, -e.x * c + e.y * s, e.z)
    }

    /// `LAT,LON,ALT_M,HEADING_DEG`, as [`Origin::parse`] reads it (to the millimetre
    /// and the hundredth of a degree of heading).
    pub fn to_arg(&self) -> String {
        format!(
            "{:.8},{:.8},{:.3},{:.2}",
            self.lat_deg, self.lon_deg, self.alt_m, self.heading_deg
        )
    }
}

fn ecef(lat: f64, lon: f64, h: f64) -> Vector3<f64> {
    let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
    Vector3::new(
        (n + h) * lat.cos() * lon.cos(),
        (n + h) * lat.cos() * lon.sin(),
        (n * (1.0 - E2) + h) * lat.sin(),
    )
}

/// ECEF to geodetic (iterated to well below a millimetre).
fn from_ecef(p: &Vector3<f64>) -> (f64, f64, f64) {
    let lon = p.y.atan2(p.x);
    let r = (p.x * p.x + p.y * p.y).sqrt();
    let mut lat = p.z.atan2(r * (1.0 - E2));
    let mut h = 0.0;
    for _ in 0..8 {
        let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
        h = r / lat.cos() - n;
        lat = p.z.atan2(r * (1.0 - E2 * n / (n + h)));
    }
    (lat, lon, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ten_metres_north_and_east() {
        let o = Origin::parse("48.0, 11.0, 500, 0").unwrap();
        // Heading 0: x is north, y (left) is west.
        let (lat, lon, h) = o.geodetic(&Vector3::new(100.0, -50.0, 2.0));
        let m_per_deg_lat = 111_200.0;
        assert!(((lat - 48.0) * m_per_deg_lat - 100.0).abs() < 0.5, "{lat}");
        let m_per_deg_lon = m_per_deg_lat * 48f64.to_radians().cos();
        assert!(((lon - 11.0) * m_per_deg_lon - 50.0).abs() < 0.5, "{lon}");
        assert!((h - 502.0).abs() < 0.01, "{h}");
        let (lat, lon, h) = o.geodetic(&Vector3::zeros());
        assert!(
            (lat - 48.0).abs() < 1e-10 && (lon - 11.0).abs() < 1e-10 && (h - 500.0).abs() < 1e-6
        );
    }

    #[test]
    fn heading_rotates_the_frame() {
        let o = Origin::parse("0,0,0,90").unwrap();
        let e = o.enu(&Vector3::new(1.0, 1.0, 0.0));
        // x along east, y (left of east) is north.
        assert!((e - Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-12);
        assert!(Origin::parse("1,2,3").is_err() && Origin::parse("95,0,0,0").is_err());
    }

    #[test]
    fn local_of_inverts_geodetic() {
        let o = Origin::parse("-37.78, 175.31, 60, 123.4").unwrap();
        for p in [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(250.0, -80.0, 3.0),
            Vector3::new(-1200.0, 900.0, -15.0),
        ] {
            let (lat, lon, h) = o.geodetic(&p);
            let back = o.local_of(lat, lon, h);
            assert!((back - p).norm() < 1e-4, "{p} -> {back}");
        }
        let q = Origin::parse(&o.to_arg()).unwrap();
        assert!((q.lat_deg - o.lat_deg).abs() < 1e-8 && q.heading_deg == 123.4);
    }
}
