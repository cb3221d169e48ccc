//! The `executions` log: one row per computation, written with its result row.

use super::{Index, parse_key};
use crate::TaskKey;
use crate::error::Result;

impl Index {
    /// How many times each key was computed, over the cache's whole life: the evidence
    /// that concurrent runs never compute a task twice.
    pub fn execution_counts(&self) -> Result<Vec<(TaskKey, u64)>> {
        let raw: Vec<(String, i64)> = self.with(|c| {
            let mut st =
                c.prepare("SELECT key, COUNT(*) FROM executions GROUP BY key ORDER BY key")?;
            st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect()
        })?;
        raw.into_iter()
            .map(|(k, n)| Ok((parse_key(&k)?, n as u64)))
            .collect()
    }
}
