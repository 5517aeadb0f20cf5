//! Times as pdr writes them: ISO 8601 UTC, read back strictly.

/// Seconds since the epoch of a UTC time as pdr writes it, `YYYY-MM-DDTHH:MM:SSZ` or
/// with a fraction (`...:SS.sssZ`); None for anything else (each field checked).
pub fn parse_iso(s: &str) -> Option<f64> {
    let b = s.as_bytes();
    if b.len() < 20 || b.len() > 30 || *b.last()? != b'Z' {
        return None;
    }
    let num = |r: std::ops::Range<usize>| -> Option<i64> {
        let t = s.get(r)?;
        (t.bytes().all(|c| c.is_ascii_digit())).then(|| t.parse().ok())?
    };
    if b[4] != b'-' || b[7] != b'-' || b[10] != b'T' || b[13] != b':' || b[16] != b':' {
        return None;
    }
    let (y, mo, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (h, mi, sec) = (num(11..13)?, num(14..16)?, num(17..19)?);
    let leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    let month_days = match mo {
        2 if leap => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    };
    if !(1970..=9999).contains(&y) || !(1..=12).contains(&mo) || !(1..=month_days).contains(&d) {
        return None;
    }
    // No second 60: xs:dateTime (CoT, GPX) has none, so a time that names one is not
    // passed on.
    if h > 23 || mi > 59 || sec > 59 {
        return None;
    }
    let frac = match &s[19..s.len() - 1] {
        "" => 0.0,
        f if f.starts_with('.') && f.len() > 1 && f[1..].bytes().all(|c| c.is_ascii_digit()) => {
            f.parse::<f64>().ok()?
        }
        _ => return None,
    };
    // Days from the civil date (Howard Hinnant's algorithm).
    let (yy, m) = if mo <= 2 {
        (y - 1, mo + 9)
    } else {
        (y, mo - 3)
    };
    let era = yy.div_euclid(400);
    let yoe = yy - era * 400;
    let doy = (153 * m + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some((days * 86_400 + h * 3600 + mi * 60 + sec) as f64 + frac)
}

/// ISO 8601 UTC with milliseconds.
pub fn iso_ms(epoch_s: f64) -> String {
    let whole = epoch_s.floor();
    let ms = ((epoch_s - whole) * 1000.0).round().min(999.0) as u32;
    let t = std::time::UNIX_EPOCH + std::time::Duration::from_secs(whole.max(0.0) as u64);
    let (_, iso) = crate::imu::recorder::utc_stamps(t);
    format!("{}.{ms:03}Z", iso.trim_end_matches('Z'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_times_are_read_strictly() {
        let t = parse_iso("2026-12-14T12:00:00Z").unwrap();
        assert_eq!(parse_iso("2026-12-14T12:00:00.250Z"), Some(t + 0.25));
        assert_eq!(iso_ms(t + 0.25), "2026-12-14T12:00:00.250Z");
        assert!(parse_iso("2028-02-29T12:00:00Z").is_some());
        assert!(parse_iso("2000-02-29T23:59:59Z").is_some());
        assert!(parse_iso("2100-02-29T12:00:00Z").is_none());
        for bad in [
            "yesterday <b>",
            "2026-13-14T12:00:00Z",
            "2026-12-14T25:00:00Z",
            "2026-12-14T12:00:00.Z",
            "2026-12-14T12:00:00.5xZ",
            "2026-12-14 12:00:00Z",
            "+026-12-14T12:00:00Z",
            "2026-02-31T12:00:00Z",
            "2026-02-29T12:00:00Z",
            "2026-04-31T12:00:00Z",
            "2026-12-14T12:00:60Z",
        ] {
            assert!(parse_iso(bad).is_none(), "{bad}");
        }
    }
}
