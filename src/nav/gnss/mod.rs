//! GNSS in the navigation core: what a fix is, which fixes are good enough to use,
//! the geo-reference fitted from them (where the local frame's origin is on the earth
//! and which way its x axis points), and what the filter did with them.
//!
//! Pure like the rest of `nav`: fixes arrive already stamped on the IMU's clock (the
//! sources and the recording do that); see [`crate::nav::Pipeline::push_fix`].

use serde::{Deserialize, Serialize};

use super::geo::Origin;
use super::validate::Invalid;

mod fit;
pub use fit::{Georeferencer, Offered, Rigid2, fit_rigid_2d};

/// The receiver's fix mode (NMEA GSA, gpsd TPV `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FixMode {
    /// Mode not reported.
    #[default]
    Unknown,
    NoFix,
    #[serde(rename = "2d")]
    TwoD,
    #[serde(rename = "3d")]
    ThreeD,
}

impl FixMode {
    /// gpsd's and GSA's number: 0 unknown, 1 no fix, 2 2-D, 3 3-D.
    pub fn from_number(n: i64) -> Self {
        match n {
            1 => Self::NoFix,
            2 => Self::TwoD,
            3 => Self::ThreeD,
            _ => Self::Unknown,
        }
    }

    pub fn number(self) -> u8 {
        match self {
            Self::Unknown => 0,
            Self::NoFix => 1,
            Self::TwoD => 2,
            Self::ThreeD => 3,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Unknown => "unknown",
            Self::NoFix => "no fix",
            Self::TwoD => "2D",
            Self::ThreeD => "3D",
        }
    }
}

/// One position fix of a GNSS receiver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// When it was taken, on the IMU's clock (the recording's time column), s.
    pub t_s: f64,
    /// The receiver's UTC time of the fix, seconds since 1970, when it gave one.
    pub utc_s: Option<f64>,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, m.
    pub height_m: Option<f64>,
    /// Estimated horizontal and vertical position error (1 sigma), m.
    pub eph_m: Option<f64>,
    pub epv_m: Option<f64>,
    pub hdop: Option<f64>,
    pub mode: FixMode,
    /// Satellites used in the fix.
    pub sats: Option<u32>,
}

/// The most satellites a fix can be computed from (every constellation together).
pub const MAX_SATS: u32 = 1000;
/// Heights a walker's fix can have (the Dead Sea shore to a high aircraft), m.
const HEIGHT_RANGE_M: std::ops::RangeInclusive<f64> = -1000.0..=100_000.0;
/// An error estimate, a DOP larger than this is no estimate.
const MAX_ERROR_M: f64 = 1.0e6;

impl GnssFix {
    /// What is wrong with the fix's values, if anything: a latitude past a pole, a
    /// longitude past the date line, a height off the earth, a negative or absurd error
    /// estimate, a satellite count no receiver has. A fix with such a value is no fix:
    /// it is counted where it was read and neither used nor recorded.
    pub fn check(&self) -> Result<(), String> {
        let on_earth = self.lat_deg.is_finite()
            && self.lat_deg.abs() <= 90.0
            && self.lon_deg.is_finite()
            && self.lon_deg.abs() <= 180.0;
        if !on_earth {
            return Err(format!(
                "{},{} is not a latitude and longitude",
                short(self.lat_deg),
                short(self.lon_deg)
            ));
        }
        if let Some(h) = self.height_m
            && !HEIGHT_RANGE_M.contains(&h)
        {
            return Err(format!("height {} m is not on the earth", short(h)));
        }
        for (name, v) in [
            ("eph", self.eph_m),
            ("epv", self.epv_m),
            ("hdop", self.hdop),
        ] {
            if let Some(v) = v
                && !(0.0..=MAX_ERROR_M).contains(&v)
            {
                return Err(format!("{name} {} is not an error estimate", short(v)));
            }
        }
        if let Some(u) = self.utc_s
            && !(0.0..=crate::nav::gnss::MAX_UTC_S).contains(&u)
        {
            return Err(format!("UTC {} s is not a time", short(u)));
        }
        if let Some(n) = self.sats
            && n > MAX_SATS
        {
            return Err(format!("{n} satellites is not a count (0..{MAX_SATS})"));
        }
        Ok(())
    }

    /// The horizontal accuracy (1 sigma, radial): the receiver's estimate, else HDOP
    /// times the range error (UERE).
    pub fn horizontal_sigma_m(&self, uere_m: f64) -> Option<f64> {
        self.eph_m
            .filter(|e| e.is_finite() && *e > 0.0)
            .or_else(|| {
                self.hdop
                    .filter(|h| h.is_finite() && *h > 0.0)
                    .map(|h| h * uere_m)
            })
    }
}

/// Why a fix is refused on its own merits, whatever the walk is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unfit {
    NotThreeD,
    FewSats,
    Inaccurate,
}

impl GnssFix {
    /// Whether the receiver's fix is good enough to use, and its horizontal accuracy
    /// (1 sigma) if so: a 3-D fix from `min_sats` or more satellites, accurate to
    /// `max_eph_m` (the receiver's own estimate, else HDOP times `uere_m`). The same
    /// decision whichever way the receiver is read (NMEA or gpsd).
    pub fn fitness(&self, cfg: &GnssConfig) -> Result<f64, Unfit> {
        if self.mode != FixMode::ThreeD {
            return Err(Unfit::NotThreeD);
        }
        if self.sats.is_some_and(|n| n < cfg.min_sats) {
            return Err(Unfit::FewSats);
        }
        self.horizontal_sigma_m(cfg.uere_m)
            .filter(|s| *s <= cfg.max_eph_m)
            .ok_or(Unfit::Inaccurate)
    }
}

/// The latest UTC a fix can carry: 9999-12-31T23:59:59Z, s since 1970.
pub const MAX_UTC_S: f64 = 253_402_300_799.0;

/// A number for a message: short whatever its size (a 309-digit value is `1.0e308`).
fn short(v: f64) -> String {
    if v.is_finite() && v.abs() < 1e7 {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// How fixes are judged and used (`[nav.gnss]`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct GnssConfig {
    /// Use fixes at all (off: they are recorded and counted, never used).
    pub enabled: bool,
    /// A fix whose horizontal accuracy (1 sigma) is worse than this is refused, m.
    pub max_eph_m: f64,
    /// Range error that turns HDOP into an accuracy when the receiver gives none, m.
    pub uere_m: f64,
    /// Fewer satellites than this: refused.
    pub min_sats: u32,
    /// A fix applied later than this after it was taken (on the IMU's clock) is
    /// stale, s.
    pub max_age_s: f64,
    /// A fix farther from the dead-reckoned position than this many sigmas (of both
    /// uncertainties together) is refused.
    pub gate_sigma: f64,
    /// This many refused fixes in a row that agree with each other are a fix regained
    /// far from the dead-reckoned position: the position is corrected to them.
    pub regain_fixes: u32,
    /// The heading is fitted once good fixes span this far, m.
    pub fit_min_m: f64,
    /// A fitted heading this uncertain (1 sigma) or worse waits for more fixes, deg.
    pub fit_max_heading_sigma_deg: f64,
    /// So does a fitted origin this uncertain (1 sigma, horizontal), m: the heading's
    /// error grows with the distance from the fixes back to where the walk started.
    pub fit_max_origin_sigma_m: f64,
}

impl Default for GnssConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_eph_m: 8.0,
            uere_m: 4.0,
            min_sats: 5,
            max_age_s: 2.0,
            gate_sigma: 5.0,
            regain_fixes: 5,
            fit_min_m: 30.0,
            fit_max_heading_sigma_deg: 1.0,
            fit_max_origin_sigma_m: 4.0,
        }
    }
}

impl GnssConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        use super::validate::check_range;
        check_range("max_eph_m", self.max_eph_m, 0.1..=1000.0)?;
        check_range("uere_m", self.uere_m, 0.1..=100.0)?;
        check_range("min_sats", f64::from(self.min_sats), 0.0..=100.0)?;
        check_range("max_age_s", self.max_age_s, 0.01..=60.0)?;
        check_range("gate_sigma", self.gate_sigma, 1.0..=100.0)?;
        check_range("regain_fixes", f64::from(self.regain_fixes), 2.0..=1000.0)?;
        check_range("fit_min_m", self.fit_min_m, 1.0..=10_000.0)?;
        check_range(
            "fit_max_heading_sigma_deg",
            self.fit_max_heading_sigma_deg,
            0.01..=90.0,
        )?;
        check_range(
            "fit_max_origin_sigma_m",
            self.fit_max_origin_sigma_m,
            0.1..=1000.0,
        )
    }
}

/// Why fixes were not used, counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Refusals {
    /// No fix, or a 2-D or unknown mode.
    pub not_3d: u64,
    /// Accuracy worse than `max_eph_m`, or none given.
    pub inaccurate: u64,
    pub few_sats: u64,
    /// Taken longer ago than `max_age_s`, or older than a fix already used (a receiver
    /// clock running backwards).
    pub stale: u64,
    /// Beyond the gate from the dead-reckoned position (or from the other fixes of the
    /// geo-reference fit).
    pub gate: u64,
    /// Arrived before navigation started, or not a position on the earth.
    pub unusable: u64,
    /// GNSS is off in the config.
    pub disabled: u64,
}

impl Refusals {
    pub fn total(&self) -> u64 {
        self.not_3d
            + self.inaccurate
            + self.few_sats
            + self.stale
            + self.gate
            + self.unusable
            + self.disabled
    }

    /// "gate 3, inaccurate 2", the non-zero reasons, or "none".
    pub fn describe(&self) -> String {
        let parts: Vec<String> = [
            ("not 3D", self.not_3d),
            ("inaccurate", self.inaccurate),
            ("few satellites", self.few_sats),
            ("stale", self.stale),
            ("gate", self.gate),
            ("unusable", self.unusable),
            ("GNSS off", self.disabled),
        ]
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(", ")
        }
    }
}

/// Where the local frame is on the earth, as fitted from fixes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Georef {
    pub origin: Origin,
    /// 1 sigma of the origin's horizontal position, m, and of the heading, deg.
    pub position_sigma_m: f64,
    pub heading_sigma_deg: f64,
    /// When it was fitted (IMU clock), and from how many fixes.
    pub t_s: f64,
    pub fixes: usize,
}

/// What GNSS is doing, for the screen, the status lines and the eval report.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GnssStatus {
    /// Fixes handed to the navigation.
    pub received: u64,
    /// Fixes good enough to fit the geo-reference with, or used as updates.
    pub good: u64,
    /// Fixes the filter used as position updates.
    pub used: u64,
    pub refused: Refusals,
    /// The last fix received, and the time of the last one used (IMU clock).
    pub last: Option<GnssFix>,
    pub last_used_t_s: Option<f64>,
    /// The geo-reference, once fitted.
    pub georef: Option<Georef>,
    /// Fixes regained far from the dead-reckoned position: how many, and the last shift
    /// of the position they made, m.
    pub corrections: u64,
    pub last_correction_m: Option<f64>,
}

impl GnssStatus {
    /// "local frame only" or "placed to +-2.1 m, heading +-0.8 deg".
    pub fn geo_word(&self) -> String {
        match &self.georef {
            None => "local frame only".into(),
            Some(g) => format!(
                "placed to +-{:.1} m, heading +-{:.1} deg",
                g.position_sigma_m, g.heading_sigma_deg
            ),
        }
    }

    /// The CoT `how` of a position: GNSS-derived (`m-g-n`, GNSS fused with
    /// navigation) while the filter uses fixes and for a minute after, else `m-n`
    /// (navigation alone).
    pub fn cot_how(&self, now_t_s: f64) -> &'static str {
        match self.last_used_t_s {
            Some(t) if now_t_s - t <= 60.0 => "m-g-n",
            _ => "m-n",
        }
    }
}
