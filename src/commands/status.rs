use std::collections::{BTreeMap, HashSet};

use super::{Outcome, open_existing_cache, outln, results_in_artifacts};
use crate::cli::CacheOnly;
use crate::clock::{duration, timestamp};

/// `flow status`: cache size, entries per stage, and the runs in progress that hold it.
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
    let named: HashSet<_> = results.iter().map(|r| r.artifact).collect();
    let objects = cache.objects().map_err(anyhow::Error::from)?;
    let bytes: u64 = objects.iter().map(|(_, n)| n).sum();
    outln!(
        "cache {}: {}, {}",
        a.cache.cache.display(),
        results_in_artifacts(&results),
        mib(bytes)
    );
    // Objects no result names: left by gc's grace period or an interrupted writer.
    let (n, size) = objects
        .iter()
        .filter(|(h, _)| !named.contains(h))
        .fold((0, 0), |(n, s), (_, b)| (n + 1, s + b));
    if n > 0 {
        outln!(
            "  and {n} artifacts no result names ({}); `flow gc` removes them",
            mib(size)
        );
    }
    for (stage, (n, size)) in per {
        outln!(
            "  {stage:<9} {n:>6} results  {:>10.1} KiB",
            size as f64 / 1024.0
        );
    }
    // The `runs` table: `flow run`s registered and alive, whose plans gc keeps. Said
    // only when there are some: every line after the first is a stage's otherwise.
    let runs = cache.index().live_runs().map_err(anyhow::Error::from)?;
    if !runs.is_empty() {
        outln!(
            "{} run(s) in progress hold the cache (gc keeps their tasks):",
            runs.len()
        );
        let now = flow_cache::now();
        for (owner, started) in runs {
            outln!(
                "  pid {} on {}, started {} ({} ago)",
                owner.pid,
                owner.host,
                timestamp(started),
                duration(now - started)
            );
        }
    }
    Ok(crate::exit_code::OK)
}

fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / 1048576.0)
}
