//! Progress: a live bar on a terminal, a few short lines otherwise.

use std::collections::{BTreeMap, HashSet};
use std::io::IsTerminal;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::ThreadId;
use std::time::{Duration, Instant};

use flow_cache::{KeyMap, KeySet};
use flow_engine::{Dag, Event, Reporter, TaskKey};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::clock::duration;

/// Off a terminal, a progress line at most this often when something changed (a task
/// started, finished or failed) since the last line...
const LINE_EVERY: Duration = Duration::from_secs(10);
/// ...and at least this often while nothing changed, so the log is never silent for long.
const QUIET_LINE_EVERY: Duration = Duration::from_secs(30);
/// How many running tasks a line off a terminal names.
const NAMED_RUNNING: usize = 4;
/// On a terminal without colour, the redrawn line is updated at most this often.
const REDRAW_EVERY: Duration = Duration::from_millis(100);
/// Longer lines would wrap, and a carriage return cannot go back up a line.
const REDRAW_WIDTH: usize = 79;

/// How progress is shown.
enum Display {
    /// `-q`: nothing.
    Off,
    /// A terminal with colour: a live bar.
    Bar(ProgressBar),
    /// A terminal without colour (`NO_COLOR`, `--color never`): one line redrawn with a
    /// carriage return, so the output holds no escape codes at all. Holds the last draw
    /// time and width.
    Redraw(Mutex<(Option<Instant>, usize)>),
    /// Not a terminal (a CI log, a file): a line per finished stage kind, and one naming
    /// the running tasks every [`LINE_EVERY`] when something changed or every
    /// [`QUIET_LINE_EVERY`] when nothing did, so the log stays short but never silent
    /// for long.
    Lines,
}

/// Draws [`Event`]s as a bar or as lines; see [`Display`].
pub struct Progress {
    display: Display,
    shared: Arc<Shared>,
    ticker: Mutex<Option<std::thread::JoinHandle<()>>>,
}

struct Shared {
    tally: Mutex<Tally>,
    /// Set by [`Progress::finish`]; wakes the ticker.
    stop: Mutex<bool>,
    wake: Condvar,
}

impl Progress {
    /// `dag` fixes the total: tasks that stages ask for at run time are counted apart.
    /// `jobs` (default: all cores) spreads the ETA.
    pub fn new(quiet: bool, color: bool, dag: &Dag, jobs: Option<usize>) -> Progress {
        let jobs = jobs.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        });
        let display = match (quiet, std::io::stderr().is_terminal(), color) {
            (true, _, _) => Display::Off,
            (false, true, true) => {
                let b = ProgressBar::with_draw_target(
                    Some(dag.len() as u64),
                    ProgressDrawTarget::stderr(),
                );
                b.set_style(
                    ProgressStyle::with_template("{bar:20} {pos}/{len} tasks, {wide_msg}")
                        .unwrap_or_else(|_| ProgressStyle::default_bar()),
                );
                Display::Bar(b)
            }
            (false, true, false) => Display::Redraw(Mutex::new((None, 0))),
            (false, false, _) => Display::Lines,
        };
        let shared = Arc::new(Shared {
            tally: Mutex::new(Tally::new(
                dag.tasks().map(|t| (t.key(), t.stage())),
                jobs,
                Instant::now(),
            )),
            stop: Mutex::new(false),
            wake: Condvar::new(),
        });
        // A stage can run for minutes without an event: a thread keeps the log alive.
        let ticker = matches!(display, Display::Lines).then(|| {
            let s = shared.clone();
            std::thread::spawn(move || {
                let mut stop = s.stop.lock().unwrap_or_else(|p| p.into_inner());
                while !*stop {
                    stop = s
                        .wake
                        .wait_timeout(stop, Duration::from_secs(1))
                        .map(|r| r.0)
                        .unwrap_or_else(|p| p.into_inner().0);
                    if *stop {
                        break;
                    }
                    // Printed under the lock, so lines never leave their order.
                    let mut t = s.lock_tally();
                    if let Some(l) = t.tick(Instant::now()) {
                        crate::term::emit_err(&format!("{l}\n"));
                    }
                }
            })
        });
        Progress {
            display,
            shared,
            ticker: Mutex::new(ticker),
        }
    }

    /// Removes the bar or line, stops the ticker. Idempotent.
    pub fn finish(&self) {
        match &self.display {
            Display::Bar(b) => b.finish_and_clear(),
            Display::Redraw(state) => {
                let mut st = state.lock().unwrap_or_else(|p| p.into_inner());
                if st.1 > 0 {
                    crate::term::emit_err(&format!("\r{}\r", " ".repeat(st.1)));
                    st.1 = 0;
                }
            }
            Display::Off | Display::Lines => {}
        }
        *self.shared.stop.lock().unwrap_or_else(|p| p.into_inner()) = true;
        self.shared.wake.notify_all();
        let handle = self.ticker.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(h) = handle {
            let _ = h.join();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}

impl Shared {
    fn lock_tally(&self) -> std::sync::MutexGuard<'_, Tally> {
        self.tally.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Reporter for Progress {
    fn event(&self, e: &Event) {
        match e {
            Event::Started { label, .. } => tracing::debug!("start {label}"),
            Event::Finished { label, seconds, .. } => {
                tracing::debug!("done {label} in {}", duration(*seconds));
            }
            Event::Failed { label, error, .. } => tracing::debug!("failed {label}: {error}"),
            Event::Corrupt { label, .. } => {
                tracing::warn!("cached artifact of `{label}` is corrupt; recomputing");
            }
            Event::Planned { .. } | Event::Cached { .. } | Event::Discovered { .. } => {}
        }
        let mut t = self.shared.lock_tally();
        let line = t.event(e, Instant::now());
        match &self.display {
            Display::Off => {}
            Display::Bar(b) => {
                b.set_position(t.done.len() as u64);
                b.set_message(t.status_text());
            }
            Display::Redraw(state) => {
                let mut st = state.lock().unwrap_or_else(|p| p.into_inner());
                let now = Instant::now();
                if st.0.is_none_or(|at| now.duration_since(at) >= REDRAW_EVERY) {
                    let text: String = t.counts_text().chars().take(REDRAW_WIDTH).collect();
                    let width = text.chars().count();
                    let pad = " ".repeat(st.1.saturating_sub(width));
                    crate::term::emit_err(&format!("\r{text}{pad}"));
                    *st = (Some(now), width);
                }
            }
            Display::Lines => {
                if let Some(l) = line {
                    crate::term::emit_err(&format!("{l}\n"));
                }
            }
        }
    }
}

/// A task started and not yet finished.
#[derive(Debug)]
struct Running {
    /// The thread computing it.
    thread: ThreadId,
    /// Its kind and label (`train bcq{epochs=15} on rrs-1/train`).
    name: String,
    since: Instant,
}

/// Per-stage mean of computed (not cached) task durations.
#[derive(Debug, Default, Clone, Copy)]
struct Mean {
    sum: f64,
    n: usize,
}

/// A stage kind of the plan and the counts of its planned tasks. Tasks point at their kind
/// by its place in [`Tally::kinds`]: a rerun of the paper's grid reports 57,281 cached tasks
/// one by one, and a dozen kinds are counted by index, not looked up by name.
#[derive(Debug)]
struct Kind {
    name: String,
    total: usize,
    /// Finished, cached or failed.
    done: usize,
    /// Of `done`, found in the cache.
    cached: usize,
}

/// The counts behind the bar and the lines, fed one event at a time. Sets of keys, not
/// counters, so that an event seen twice for a task (a planned task a stage computed
/// early, then found cached by the executor) never counts it twice.
#[derive(Debug)]
struct Tally {
    /// Every planned task and its stage kind (a place in `kinds`): the total never
    /// changes.
    planned: KeyMap<TaskKey, usize>,
    /// The plan's stage kinds, in the order of their names.
    kinds: Vec<Kind>,
    /// Planned tasks that finished, were cached or failed.
    done: KeySet<TaskKey>,
    /// Of `done`, found in the cache.
    cached: KeySet<TaskKey>,
    /// Of `done`, failed or skipped.
    failed: usize,
    /// Started and not yet finished (planned or not), and the thread computing each. A
    /// stage that asks for a task computes it on its own thread while it waits, so a
    /// thread may hold two; "running" counts threads, never more than the jobs.
    running: KeyMap<TaskKey, Running>,
    /// Whether a task started, finished or failed since the last line.
    changed: bool,
    /// When the last computed task finished, for the ETA's aging.
    last_finish: Option<Instant>,
    /// Tasks a stage asked for at run time that are not in the plan.
    extra: KeySet<TaskKey>,
    extra_done: KeySet<TaskKey>,
    /// Durations of computed tasks, per stage kind, for the ETA.
    means: BTreeMap<String, Mean>,
    /// Planned tasks that were not cached when the run began.
    to_run: usize,
    jobs: usize,
    last_line: Instant,
}

impl Tally {
    fn new<'a>(
        planned: impl Iterator<Item = (TaskKey, &'a str)>,
        jobs: usize,
        now: Instant,
    ) -> Tally {
        let planned: Vec<(TaskKey, &str)> = planned.collect();
        let mut names: Vec<&str> = planned.iter().map(|(_, s)| *s).collect();
        names.sort_unstable();
        names.dedup();
        let mut kinds: Vec<Kind> = names
            .iter()
            .map(|n| Kind {
                name: n.to_string(),
                total: 0,
                done: 0,
                cached: 0,
            })
            .collect();
        let planned: KeyMap<TaskKey, usize> = planned
            .into_iter()
            .map(|(key, stage)| {
                let kind = names.binary_search(&stage).unwrap_or_default();
                kinds[kind].total += 1;
                (key, kind)
            })
            .collect();
        Tally {
            to_run: planned.len(),
            planned,
            kinds,
            done: KeySet::default(),
            cached: KeySet::default(),
            failed: 0,
            running: KeyMap::default(),
            changed: false,
            last_finish: None,
            extra: KeySet::default(),
            extra_done: KeySet::default(),
            means: BTreeMap::new(),
            jobs: jobs.max(1),
            last_line: now,
        }
    }

    /// Applies one event, sent from the thread it happened on (the runner reports
    /// synchronously); returns a line to print off a terminal, if this event is worth one.
    fn event(&mut self, e: &Event, now: Instant) -> Option<String> {
        self.event_on(e, now, std::thread::current().id())
    }

    fn event_on(&mut self, e: &Event, now: Instant, thread: ThreadId) -> Option<String> {
        if !matches!(
            e,
            Event::Planned { .. } | Event::Discovered { .. } | Event::Corrupt { .. }
        ) {
            self.changed = true;
        }
        let line = match e {
            Event::Planned { cached, .. } => {
                self.to_run = self.planned.len().saturating_sub(*cached);
                Some(format!(
                    "flow: {} tasks, {} cached, {} to run on {} jobs",
                    self.planned.len(),
                    cached,
                    self.to_run,
                    self.jobs
                ))
            }
            Event::Discovered { key } => {
                if !self.planned.contains_key(key) {
                    self.extra.insert(*key);
                }
                None
            }
            Event::Started { key, stage, label } => {
                let name = if label.starts_with(stage) {
                    label.to_string()
                } else {
                    format!("{stage} {label}")
                };
                self.running.insert(
                    *key,
                    Running {
                        thread,
                        name,
                        since: now,
                    },
                );
                None
            }
            Event::Cached { key, .. } => {
                self.running.remove(key);
                if let Some(&kind) = self.planned.get(key)
                    && !self.done.contains(key)
                {
                    self.cached.insert(*key);
                    self.kinds[kind].cached += 1;
                }
                self.complete(key)
            }
            Event::Finished {
                key,
                stage,
                seconds,
                ..
            } => {
                self.running.remove(key);
                let m = self.means.entry(stage.to_string()).or_default();
                m.sum += seconds;
                m.n += 1;
                self.last_finish = Some(now);
                self.complete(key)
            }
            Event::Failed { key, .. } => {
                // The executor reports a failure once the task's thread is back from it, so
                // whatever that thread started is over, a run-time task that failed inside
                // it included (it sends no event of its own).
                self.running.remove(key);
                self.running.retain(|_, r| r.thread != thread);
                if self.planned.contains_key(key) && !self.done.contains(key) {
                    self.failed += 1;
                }
                self.complete(key)
            }
            Event::Corrupt { .. } => None,
        };
        if line.is_some() {
            self.last_line = now;
            self.changed = false;
        }
        line
    }

    /// Marks a task done; a line when it was the last of a stage kind that had work to do.
    fn complete(&mut self, key: &TaskKey) -> Option<String> {
        let Some(&kind) = self.planned.get(key) else {
            if self.extra.contains(key) {
                self.extra_done.insert(*key);
            }
            return None;
        };
        if !self.done.insert(*key) {
            return None;
        }
        self.kinds[kind].done += 1;
        let k = &self.kinds[kind];
        (k.done == k.total && k.cached < k.total)
            .then(|| format!("flow: {} done; {}", k.name, self.counts_text()))
    }

    /// A line naming the running tasks, if something changed and none was printed for
    /// [`LINE_EVERY`], or none was for [`QUIET_LINE_EVERY`].
    fn tick(&mut self, now: Instant) -> Option<String> {
        let since = now.duration_since(self.last_line);
        if since < LINE_EVERY || (!self.changed && since < QUIET_LINE_EVERY) {
            return None;
        }
        self.last_line = now;
        self.changed = false;
        let mut line = format!("flow: {}", self.counts_text_at(now));
        let mut running: Vec<&Running> = self.running.values().collect();
        running.sort_by_key(|r| r.since);
        if !running.is_empty() {
            let named: Vec<String> = running
                .iter()
                .take(NAMED_RUNNING)
                .map(|r| {
                    format!(
                        "{} ({})",
                        r.name,
                        duration(now.duration_since(r.since).as_secs_f64())
                    )
                })
                .collect();
            line.push_str("; running ");
            line.push_str(&named.join(", "));
            if running.len() > NAMED_RUNNING {
                line.push_str(&format!(", +{} more", running.len() - NAMED_RUNNING));
            }
        }
        Some(line)
    }

    /// `288/478 tasks, ` and [`Tally::status_text`].
    fn counts_text(&self) -> String {
        self.counts_text_at_opt(None)
    }

    /// [`Tally::counts_text`] with the ETA as of `now`.
    fn counts_text_at(&self, now: Instant) -> String {
        self.counts_text_at_opt(Some(now))
    }

    fn counts_text_at_opt(&self, now: Option<Instant>) -> String {
        format!(
            "{}/{} tasks, {}",
            self.done.len(),
            self.planned.len(),
            self.status_text_at(now)
        )
    }

    /// `cached 0, running 2, failed 0[, +3 found at run time (1 done)][, ETA 4 s]`.
    fn status_text(&self) -> String {
        self.status_text_at(None)
    }

    /// [`Tally::status_text`]; given `now`, the ETA is aged by the time since the last
    /// task finished, and left out once that time has passed it (the estimate is then
    /// worth nothing: a task runs longer than the means said).
    fn status_text_at(&self, now: Option<Instant>) -> String {
        let threads: HashSet<&ThreadId> = self.running.values().map(|r| &r.thread).collect();
        let mut s = format!(
            "cached {}, running {}, failed {}",
            self.cached.len(),
            threads.len(),
            self.failed
        );
        if !self.extra.is_empty() {
            s.push_str(&format!(
                ", +{} found at run time ({} done)",
                self.extra.len(),
                self.extra_done.len()
            ));
        }
        let aged = match (now, self.last_finish) {
            (Some(now), Some(at)) => now.duration_since(at).as_secs_f64(),
            _ => 0.0,
        };
        if let Some(eta) = self.eta().map(|e| e - aged).filter(|e| *e > 0.0) {
            s.push_str(&format!(", ETA {}", duration(eta)));
        }
        s
    }

    /// Seconds left: per stage kind, the tasks left times the mean duration of that kind's
    /// computed tasks (cached ones say nothing about compute time), spread over the jobs.
    /// `None` until enough tasks were computed for the means to mean something.
    fn eta(&self) -> Option<f64> {
        let computed: usize = self.means.values().map(|m| m.n).sum();
        if computed < (self.to_run / 10).max(5) {
            return None;
        }
        let all = self.means.values().fold(Mean::default(), |a, m| Mean {
            sum: a.sum + m.sum,
            n: a.n + m.n,
        });
        let overall = all.sum / all.n as f64;
        let work: f64 = self
            .kinds
            .iter()
            .map(|k| {
                let mean = self
                    .means
                    .get(&k.name)
                    .map_or(overall, |m| m.sum / m.n as f64);
                (k.total - k.done) as f64 * mean
            })
            .sum();
        (work > 0.0).then(|| work / self.jobs as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(n: u8) -> TaskKey {
        TaskKey([n; 32])
    }

    /// `t<n>`, for the life of the test process (events borrow their strings).
    fn label(n: u8) -> &'static str {
        Box::leak(format!("t{n}").into_boxed_str())
    }

    fn finished(n: u8, stage: &str, seconds: f64) -> Event<'_> {
        Event::Finished {
            key: key(n),
            stage,
            label: label(n),
            seconds,
        }
    }

    fn started(n: u8, stage: &str) -> Event<'_> {
        Event::Started {
            key: key(n),
            stage,
            label: label(n),
        }
    }

    fn cached(n: u8, stage: &str) -> Event<'_> {
        Event::Cached {
            key: key(n),
            stage,
            label: label(n),
        }
    }

    /// Tasks 0..4 are `split`, 4..20 are `train`.
    fn tally(jobs: usize, t0: Instant) -> Tally {
        Tally::new(
            (0..20u8).map(|n| (key(n), if n < 4 { "split" } else { "train" })),
            jobs,
            t0,
        )
    }

    /// Ids of `n` distinct threads (each spawned and joined).
    fn threads(n: usize) -> Vec<ThreadId> {
        (0..n)
            .map(|_| {
                std::thread::spawn(|| std::thread::current().id())
                    .join()
                    .unwrap()
            })
            .collect()
    }

    #[test]
    fn running_counts_busy_threads_and_the_total_never_grows() {
        let t0 = Instant::now();
        let mut t = tally(2, t0);
        let [a, b] = threads(2)[..] else {
            unreachable!()
        };
        let planned = Event::Planned {
            total: 20,
            cached: 0,
        };
        t.event_on(&planned, t0, a);
        t.event_on(&started(0, "split"), t0, a);
        t.event_on(&started(1, "split"), t0, b);
        let text = t.counts_text();
        assert!(
            text.starts_with("0/20 tasks, cached 0, running 2,"),
            "{text}"
        );
        t.event_on(&finished(0, "split", 0.1), t0, a);
        assert!(t.counts_text().contains("running 1"));
        // A stage on thread a asks for a task outside the plan (retrain's training on all
        // data) and computes it on a while it waits: a is still one busy thread.
        t.event_on(&started(6, "train"), t0, a);
        t.event_on(&Event::Discovered { key: key(99) }, t0, a);
        t.event_on(&started(99, "train"), t0, a);
        let text = t.counts_text();
        assert!(text.contains("running 2,"), "{text}");
        t.event_on(&finished(99, "train", 0.1), t0, a);
        t.event_on(&finished(6, "train", 0.1), t0, a);
        let text = t.counts_text();
        assert!(
            text.starts_with("2/20 tasks, cached 0, running 1,")
                && text.contains("+1 found at run time (1 done)"),
            "{text}"
        );
        // A planned task a stage asked for early, then seen cached by the executor.
        t.event_on(&Event::Discovered { key: key(5) }, t0, a);
        t.event_on(&started(5, "train"), t0, a);
        t.event_on(&finished(5, "train", 0.1), t0, a);
        t.event_on(&cached(5, "train"), t0, a);
        let text = t.counts_text();
        assert!(
            text.starts_with("3/20 tasks, cached 0, running 1,"),
            "{text}"
        );
        assert!(text.contains("+1 found"), "{text}");
    }

    #[test]
    fn a_line_per_finished_stage_kind_and_every_ten_seconds() {
        let t0 = Instant::now();
        let mut t = tally(2, t0);
        let planned = t.event(
            &Event::Planned {
                total: 20,
                cached: 2,
            },
            t0,
        );
        assert_eq!(
            planned.as_deref(),
            Some("flow: 20 tasks, 2 cached, 18 to run on 2 jobs")
        );
        assert_eq!(t.event(&cached(0, "split"), t0), None);
        assert_eq!(t.event(&cached(1, "split"), t0), None);
        assert_eq!(t.event(&finished(2, "split", 0.5), t0), None);
        let at = t0 + Duration::from_secs(3);
        let line = t.event(&finished(3, "split", 0.5), at);
        assert_eq!(
            line.as_deref(),
            Some("flow: split done; 4/20 tasks, cached 2, running 0, failed 0")
        );
        assert_eq!(t.tick(at + Duration::from_secs(9)), None);
        // Nothing changed since the split line: no line until 30 s have passed.
        assert_eq!(t.tick(at + Duration::from_secs(10)), None);
        let line = t.tick(at + Duration::from_secs(30));
        assert!(line.is_some_and(|l| l.starts_with("flow: 4/20 tasks")));
        assert_eq!(t.tick(at + Duration::from_secs(45)), None);
    }

    #[test]
    fn a_stage_found_all_cached_gets_no_line() {
        let t0 = Instant::now();
        let mut t = tally(1, t0);
        t.event(
            &Event::Planned {
                total: 20,
                cached: 4,
            },
            t0,
        );
        for n in 0..4 {
            assert_eq!(t.event(&cached(n, "split"), t0), None);
        }
    }

    #[test]
    fn the_eta_waits_for_computed_tasks_and_ignores_cached_ones() {
        let t0 = Instant::now();
        let mut t = tally(2, t0);
        t.event(
            &Event::Planned {
                total: 20,
                cached: 4,
            },
            t0,
        );
        for n in 0..4 {
            t.event(&cached(n, "split"), t0);
        }
        for n in 4..8 {
            t.event(&finished(n, "train", 2.0), t0);
        }
        assert_eq!(t.eta(), None, "four computed tasks are not enough");
        t.event(&finished(8, "train", 2.0), t0);
        // 11 train tasks left at 2 s each, over 2 jobs.
        assert_eq!(t.eta(), Some(11.0));
        assert!(t.counts_text().ends_with("ETA 11 s"), "{}", t.counts_text());
    }

    #[test]
    fn failures_count_once_and_leave_running() {
        let t0 = Instant::now();
        let mut t = tally(2, t0);
        t.event(&started(4, "train"), t0);
        let failed = |n: u8| Event::Failed {
            key: key(n),
            stage: "train",
            label: label(n),
            error: "boom",
        };
        t.event(&failed(4), t0);
        t.event(&failed(4), t0);
        // A run-time task that failed inside a stage on thread a sends no event; the
        // stage's own failure, reported on a, ends it too.
        let [a, b] = threads(2)[..] else {
            unreachable!()
        };
        t.event_on(&started(8, "train"), t0, a);
        t.event_on(&started(98, "train"), t0, a);
        t.event_on(&started(9, "train"), t0, b);
        t.event_on(&failed(8), t0, a);
        assert!(
            t.counts_text().contains("running 1,"),
            "{}",
            t.counts_text()
        );
        t.event_on(&failed(9), t0, b);
        // Skipped dependents never started: running must not go below zero.
        t.event(&failed(5), t0);
        let text = t.counts_text();
        assert!(
            text.starts_with("4/20 tasks, cached 0, running 0, failed 4"),
            "{text}"
        );
    }
}

#[cfg(test)]
mod lines {
    use super::*;

    fn key(n: u8) -> TaskKey {
        TaskKey([n; 32])
    }

    /// Off a terminal, a line names what runs and for how long, comes 10 s after a change
    /// or 30 s after the last line, and drops an ETA the running tasks have outlived.
    #[test]
    fn lines_name_the_running_tasks_and_drop_a_stale_eta() {
        let t0 = Instant::now();
        let mut t = Tally::new((0..20u8).map(|n| (key(n), "train")), 1, t0);
        t.event(
            &Event::Planned {
                total: 20,
                cached: 0,
            },
            t0,
        );
        for n in 0..5 {
            t.event(
                &Event::Finished {
                    key: key(n),
                    stage: "train",
                    label: &format!("bc on {n}"),
                    seconds: 0.2,
                },
                t0,
            );
        }
        t.event(
            &Event::Started {
                key: key(5),
                stage: "train",
                label: "bcq{epochs=15} on rrs-1/train",
            },
            t0,
        );
        // 15 tasks left at 0.2 s: an ETA of 3 s, aged by the 10 s since: none.
        let line = t
            .tick(t0 + Duration::from_secs(10))
            .expect("a change, 10 s on");
        assert!(
            line.ends_with("; running train bcq{epochs=15} on rrs-1/train (10 s)"),
            "{line}"
        );
        assert!(!line.contains("ETA"), "{line}");
        assert_eq!(
            t.tick(t0 + Duration::from_secs(25)),
            None,
            "nothing changed"
        );
        let line = t.tick(t0 + Duration::from_secs(40)).expect("30 s on");
        assert!(line.contains("(40 s)"), "{line}");
        // Fresh estimates are still shown.
        assert!(
            t.status_text_at(Some(t0)).contains("ETA 3.0 s"),
            "{}",
            t.status_text()
        );
    }
}
