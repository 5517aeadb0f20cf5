//! Checks of settings (a leaf module: everything may use it). A failed check is an
//! [`Invalid`]: the key, and what it must be, with the value it got.

use std::ops::RangeInclusive;

/// Sample rates a recording, a manifest or a live link may state, Hz.
pub const RATE_RANGE_HZ: RangeInclusive<f64> = 1.0..=10_000.0;

/// A setting that failed its check.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("key `{key}` {message}")]
pub struct Invalid {
    /// The key as a file spells it: `nav.shoe.window_s`.
    pub key: String,
    /// What it must be, and what it got.
    pub message: String,
}

impl Invalid {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }

    /// The same failure one section up: `window_s` under `nav.shoe`.
    pub fn within(self, section: &str) -> Self {
        Self {
            key: format!("{section}.{}", self.key),
            message: self.message,
        }
    }
}

/// A number that must lie within `range` (and be finite).
pub fn check_range(key: &str, v: f64, range: RangeInclusive<f64>) -> Result<(), Invalid> {
    if v.is_finite() && range.contains(&v) {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!(
                "must be within {}..{}, got {}",
                num(*range.start()),
                num(*range.end()),
                num(v)
            ),
        ))
    }
}

/// A number as a message shows it: `1e300`, not three hundred digits.
pub fn num(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e9).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A count that must lie within `range`.
pub fn check_count<T>(key: &str, v: T, range: RangeInclusive<T>) -> Result<(), Invalid>
where
    T: PartialOrd + std::fmt::Display + Copy,
{
    if range.contains(&v) {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be within {}..{}, got {v}", range.start(), range.end()),
        ))
    }
}

/// A number above zero and at most `max` (every setting has a ceiling: a huge value
/// would size a buffer or a wait).
pub fn check_positive_max(key: &str, v: f64, max: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be above 0 and at most {}, got {}", num(max), num(v)),
        ))
    }
}

/// A finite number (any sign).
pub fn check_finite(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be a finite number, got {v}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_name_the_key_and_the_range() {
        let e = check_range("nav.shoe.window_s", 1e300, 0.005..=2.0).unwrap_err();
        assert_eq!(e.key, "nav.shoe.window_s");
        assert!(e.to_string().contains("0.005..2") && e.to_string().contains("1e300"));
        for bad in [f64::NAN, f64::INFINITY, -1.0, 0.0] {
            assert!(check_positive_max("k", bad, 10.0).is_err(), "{bad}");
        }
        assert!(check_positive_max("k", 1e-3, 10.0).is_ok());
        assert!(check_count("k", 0u32, 1..=10).is_err());
        assert_eq!(Invalid::new("a", "b").within("live").key, "live.a");
    }
}
