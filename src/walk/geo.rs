//! From the walk's local frame to WGS84: the geodesy is the navigation core's
//! ([`crate::nav::geo`]), where GNSS fixes are brought into the local frame too.

pub use crate::nav::geo::{Origin, east_north_m};
