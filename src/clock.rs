//! Times as people read them: durations (`1 min 5 s`) and RFC 3339 timestamps.

/// `12 ms`, `1.2 s`, `34 s`, `3 min 4 s`, `2 h 5 min`.
pub fn duration(secs: f64) -> String {
    let secs = secs.max(0.0);
    if secs < 0.9995 {
        let ms = (secs * 1000.0).round();
        return if ms < 1.0 {
            "< 1 ms".into()
        } else {
            format!("{ms:.0} ms")
        };
    }
    if (secs * 10.0).round() < 100.0 {
        return format!("{secs:.1} s");
    }
    let whole = secs.round() as u64;
    match whole {
        0..60 => format!("{whole} s"),
        60..3600 => match whole % 60 {
            0 => format!("{} min", whole / 60),
            s => format!("{} min {s} s", whole / 60),
        },
        _ => {
            let m = (whole % 3600 + 30) / 60;
            match (whole / 3600, m) {
                (h, 0) => format!("{h} h"),
                (h, 60) => format!("{} h", h + 1),
                (h, m) => format!("{h} h {m} min"),
            }
        }
    }
}

/// A Unix time as RFC 3339 UTC to the second: `2026-12-16T01:32:30Z`.
pub fn timestamp(unix: f64) -> String {
    let secs = unix.floor() as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Proleptic Gregorian (year, month, day) of a day count since 1970-01-01 (Howard
/// Hinnant's `civil_from_days`): 400-year eras, years starting in March so the leap day
/// comes last.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097); // [0, 146096]
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365; // [0, 399]
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // [0, 365]
    let mp = (5 * doy + 2) / 153; // [0, 11], March = 0
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_like_a_person_would_say_them() {
        let cases = [
            (0.0, "< 1 ms"),
            (0.0004, "< 1 ms"),
            (0.012, "12 ms"),
            (0.9996, "1.0 s"),
            (1.23, "1.2 s"),
            (9.94, "9.9 s"),
            (9.96, "10 s"),
            (34.4, "34 s"),
            (59.6, "1 min"),
            (184.0, "3 min 4 s"),
            (3599.6, "1 h"),
            (7500.0, "2 h 5 min"),
            (7199.0, "2 h"),
        ];
        for (secs, want) in cases {
            assert_eq!(duration(secs), want, "{secs}");
        }
    }

    #[test]
    fn timestamps_are_rfc3339_utc() {
        assert_eq!(timestamp(0.0), "1970-01-01T00:00:00Z");
        assert_eq!(timestamp(951_782_400.0), "2000-02-29T00:00:00Z");
        assert_eq!(timestamp(1_797_384_750.4), "2026-12-16T01:32:30Z");
        assert_eq!(timestamp(4_107_542_399.0), "2100-02-28T23:59:59Z");
        assert_eq!(timestamp(-1.0), "1969-12-31T23:59:59Z");
    }
}
