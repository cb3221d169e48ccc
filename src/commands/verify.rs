use super::{Outcome, open_existing_cache, outln};
use crate::cli::CacheOnly;

/// `flow verify`: rehash every recorded artifact. Corrupt or missing ones are forgotten
/// (so the next run recomputes them) and reported; the exit code is 1 if any were found.
pub fn verify(a: CacheOnly) -> Outcome {
    let Some(cache) = open_existing_cache(&a.cache.cache)? else {
        outln!("no cache at {}", a.cache.cache.display());
        return Ok(crate::exit_code::OK);
    };
    let results = cache.index().all_results().map_err(anyhow::Error::from)?;
    let mut bad = 0;
    for r in &results {
        match cache.store().get(&r.artifact) {
            Ok(_) => {}
            Err(e @ (flow_cache::Error::Corrupt { .. } | flow_cache::Error::Missing(_))) => {
                bad += 1;
                outln!("corrupt: {} {}: {e}", r.key.short(), r.label);
                cache.index().forget(&r.key).map_err(anyhow::Error::from)?;
                let _ = cache.store().remove(&r.artifact);
            }
            // Unreadable is not corrupt: report it and leave the entry alone.
            Err(e) => {
                return Err(super::Failure::Other(anyhow::anyhow!(
                    "reading {}: {e}",
                    r.label
                )));
            }
        }
    }
    outln!("{} artifacts checked, {bad} corrupt", results.len());
    Ok(if bad == 0 {
        crate::exit_code::OK
    } else {
        crate::exit_code::TASKS_FAILED
    })
}
