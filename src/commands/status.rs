use std::collections::BTreeMap;

use super::{Outcome, open_existing_cache, outln};
use crate::cli::CacheOnly;

/// `flow status`: cache size and entries per stage.
pub fn status(a: CacheOnly) -> Outcome {
    let Some(cache) = open_existing_cache(&a.cache.cache)? else {
        outln!("no cache at {}", a.cache.cache.display());
        return Ok(crate::exit_code::OK);
    };
    let results = cache.index().all_results().map_err(anyhow::Error::from)?;
    let mut per: BTreeMap<String, (usize, u64)> = BTreeMap::new();
    for r in &results {
        let e = per.entry(r.stage.clone()).or_default();
        e.0 += 1;
        e.1 += r.size;
    }
    let objects = cache.store().list().map_err(anyhow::Error::from)?;
    let bytes: u64 = objects.iter().map(|(_, n)| n).sum();
    outln!(
        "cache {}: {} results, {} artifacts, {:.1} MiB",
        a.cache.cache.display(),
        results.len(),
        objects.len(),
        bytes as f64 / 1048576.0
    );
    for (stage, (n, size)) in per {
        outln!(
            "  {stage:<9} {n:>6} entries  {:>10.1} KiB",
            size as f64 / 1024.0
        );
    }
    Ok(crate::exit_code::OK)
}
