//! Rows the index's tests record and register.

use super::{ResultRow, TaskRow};
use crate::{ContentHash, TaskKey};

pub(super) fn row(key: TaskKey) -> ResultRow {
    ResultRow {
        key,
        stage: "s".into(),
        label: "l".into(),
        artifact: ContentHash::of(b"a"),
        size: 1,
        started: 1.0,
        finished: 2.0,
        host: "h".into(),
        pid: 1,
    }
}

pub(super) fn task(key: TaskKey) -> TaskRow {
    TaskRow {
        key,
        stage: "s".into(),
        label: "l".into(),
        ah: None,
        fingerprint: "{}".into(),
    }
}
