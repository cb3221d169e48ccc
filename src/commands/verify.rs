use std::collections::BTreeMap;

use super::{Outcome, open_existing_cache, outln, results_in_artifacts};
use crate::cli::CacheOnly;

/// `flow verify`: rehash every artifact a result names, each once. A corrupt or missing
/// artifact is removed and every result naming it forgotten (so the next run recomputes
/// them), and reported; the exit code is 1 if any were found.
pub fn verify(a: CacheOnly) -> Outcome {
    let Some(cache) = open_existing_cache(&a.cache.cache)? else {
        outln!("no cache at {}", a.cache.cache.display());
        return Ok(crate::exit_code::OK);
    };
    let results = cache.index().all_results().map_err(anyhow::Error::from)?;
    // Tasks with byte-identical outputs share one artifact.
    let mut by_artifact: BTreeMap<_, Vec<&flow_cache::ResultRow>> = BTreeMap::new();
    for r in &results {
        by_artifact.entry(r.artifact).or_default().push(r);
    }
    let (mut bad, mut forgotten) = (0, 0);
    for (artifact, rows) in &by_artifact {
        match cache.get(artifact) {
            Ok(_) => {}
            Err(e @ (flow_cache::Error::Corrupt { .. } | flow_cache::Error::Missing(_))) => {
                bad += 1;
                for r in rows {
                    outln!("corrupt: {} {}: {e}", r.key.short(), r.label);
                    cache.index().forget(&r.key).map_err(anyhow::Error::from)?;
                    forgotten += 1;
                }
                let _ = cache.remove(artifact);
            }
            // Unreadable is not corrupt: report it and leave the entry alone.
            Err(e) => {
                return Err(super::Failure::Other(anyhow::anyhow!(
                    "reading {}: {e}",
                    rows.first().map_or("?", |r| r.label.as_str())
                )));
            }
        }
    }
    let plural = if forgotten == 1 { "" } else { "s" };
    outln!(
        "checked {}: {bad} corrupt, {forgotten} result{plural} forgotten",
        results_in_artifacts(&results)
    );
    Ok(if bad == 0 {
        crate::exit_code::OK
    } else {
        crate::exit_code::TASKS_FAILED
    })
}
