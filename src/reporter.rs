//! Progress: a live bar on a terminal, plain `tracing` lines otherwise; human readable
//! times.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use flow_engine::{Event, Reporter};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Draws [`Event`]s: done/total, cached, running and ETA.
pub struct Progress {
    bar: Option<ProgressBar>,
    total: AtomicUsize,
    done: AtomicUsize,
    cached: AtomicUsize,
    running: AtomicUsize,
    failed: AtomicUsize,
    last_log: Mutex<std::time::Instant>,
}

impl Progress {
    /// A bar when stderr is a terminal and not `quiet`; log lines otherwise.
    pub fn new(quiet: bool) -> Progress {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template("{bar:30} {pos}/{len} tasks  {msg}  ETA {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        });
        Progress {
            bar,
            total: AtomicUsize::new(0),
            done: AtomicUsize::new(0),
            cached: AtomicUsize::new(0),
            running: AtomicUsize::new(0),
            failed: AtomicUsize::new(0),
            last_log: Mutex::new(std::time::Instant::now()),
        }
    }

    fn refresh(&self) {
        let msg = format!(
            "cached {}, running {}, failed {}",
            self.cached.load(Ordering::Relaxed),
            self.running.load(Ordering::Relaxed),
            self.failed.load(Ordering::Relaxed)
        );
        if let Some(b) = &self.bar {
            b.set_length(self.total.load(Ordering::Relaxed) as u64);
            b.set_position(self.done.load(Ordering::Relaxed) as u64);
            b.set_message(msg);
        } else {
            let mut last = self.last_log.lock().unwrap_or_else(|p| p.into_inner());
            if last.elapsed().as_secs_f64() >= 2.0 {
                *last = std::time::Instant::now();
                tracing::info!(
                    "{}/{} tasks, {msg}",
                    self.done.load(Ordering::Relaxed),
                    self.total.load(Ordering::Relaxed)
                );
            }
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Reporter for Progress {
    fn event(&self, e: &Event) {
        match e {
            Event::Planned { total, .. } => {
                self.total.store(*total, Ordering::Relaxed);
            }
            Event::Discovered { .. } => {
                self.total.fetch_add(1, Ordering::Relaxed);
            }
            Event::Cached { .. } => {
                self.cached.fetch_add(1, Ordering::Relaxed);
                self.done.fetch_add(1, Ordering::Relaxed);
            }
            Event::Started { label, .. } => {
                self.running.fetch_add(1, Ordering::Relaxed);
                tracing::debug!("start {label}");
            }
            Event::Finished { label, seconds, .. } => {
                self.running.fetch_sub(1, Ordering::Relaxed);
                self.done.fetch_add(1, Ordering::Relaxed);
                tracing::debug!("done {label} in {}", duration(*seconds));
            }
            Event::Failed { label, error, .. } => {
                if !error.starts_with("skipped") {
                    self.running.fetch_sub(1, Ordering::Relaxed);
                }
                self.failed.fetch_add(1, Ordering::Relaxed);
                self.done.fetch_add(1, Ordering::Relaxed);
                tracing::debug!("failed {label}: {error}");
            }
            Event::Corrupt { label, .. } => {
                tracing::warn!("cached artifact of `{label}` is corrupt; recomputing");
            }
        }
        self.refresh();
    }
}

/// Installs the stderr subscriber: `FLOW_LOG` wins, else `-q`/`-v` pick the level.
pub fn init_tracing(verbose: u8, quiet: bool) {
    let default = match (quiet, verbose) {
        (true, _) => "error",
        (_, 0) => "info",
        (_, 1) => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("FLOW_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::stderr().is_terminal())
        .without_time()
        .try_init();
}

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
