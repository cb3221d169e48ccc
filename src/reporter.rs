//! Progress: a live bar on a terminal, plain `tracing` lines otherwise.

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
                tracing::debug!("done {label} in {seconds:.3}s");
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
