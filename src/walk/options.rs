//! What an export needs besides the walk.

use super::geo::Origin;

/// What an export needs besides the walk.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    pub origin: Option<Origin>,
    pub track_rate_hz: f64,
    /// CSV: a row per sample instead of per footfall.
    pub samples: bool,
    /// How well the origin is known: its position (m, DRMS) and heading (rad). A typed
    /// origin's, from `nav.uncertainty`; [`export`] takes the GNSS fit's own when the
    /// walk placed itself.
    pub origin_error: (f64, f64),
}

impl Options {
    /// A footfall's honest uncertainty as exported: on the earth with an origin (its
    /// own error added), else relative to the start.
    pub fn uncertainty(&self, u: &crate::nav::Uncertainty) -> crate::nav::Uncertainty {
        match self.origin {
            Some(_) => u.with_origin(self.origin_error.0, self.origin_error.1),
            None => *u,
        }
    }
}
