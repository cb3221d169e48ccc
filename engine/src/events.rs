use flow_cache::TaskKey;

/// What the executor reports while it runs. A [`Reporter`] turns these into a progress
/// bar, log lines or (in tests) a recording. It borrows its strings from the task: a rerun
/// of a large grid reports every cached task, and copying two strings for each was a tenth
/// of the rerun.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event<'a> {
    /// The run starts: `total` tasks, `cached` of them already done.
    Planned {
        /// Tasks in the plan.
        total: usize,
        /// Already cached.
        cached: usize,
    },
    /// A task found in the cache (including one another process finished meanwhile).
    Cached {
        /// Key.
        key: TaskKey,
        /// Stage kind.
        stage: &'a str,
        /// Label.
        label: &'a str,
    },
    /// A task begins computing.
    Started {
        /// Key.
        key: TaskKey,
        /// Stage kind.
        stage: &'a str,
        /// Label.
        label: &'a str,
    },
    /// A task finished computing.
    Finished {
        /// Key.
        key: TaskKey,
        /// Stage kind.
        stage: &'a str,
        /// Label.
        label: &'a str,
        /// Seconds it took.
        seconds: f64,
    },
    /// A task failed, or was skipped because an input failed.
    Failed {
        /// Key.
        key: TaskKey,
        /// Stage kind.
        stage: &'a str,
        /// Label.
        label: &'a str,
        /// The error.
        error: &'a str,
    },
    /// A task discovered while running (a stage asked for it), not in the original plan.
    Discovered {
        /// Key.
        key: TaskKey,
    },
    /// A cached artifact failed its hash check and will be recomputed.
    Corrupt {
        /// Key.
        key: TaskKey,
        /// Label.
        label: &'a str,
    },
}

/// Receives [`Event`]s from worker threads.
pub trait Reporter: Send + Sync {
    /// Called once per event, from any thread.
    fn event(&self, event: &Event<'_>);
}

/// Ignores every event.
#[derive(Debug, Default)]
pub struct NullReporter;

impl Reporter for NullReporter {
    fn event(&self, _event: &Event<'_>) {}
}
