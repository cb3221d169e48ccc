use anyhow::Context;

use super::{Failure, Outcome, open_existing_cache, outln};
use crate::cli::ShowArgs;

/// `flow show KEY`: a task's provenance.
pub fn show(a: ShowArgs) -> Outcome {
    let cache = open_existing_cache(&a.cache.cache)?.ok_or_else(|| {
        Failure::BadInput(format!("error: no cache at {}", a.cache.cache.display()))
    })?;
    let key = cache.index().resolve_prefix(&a.key).map_err(|_| {
        Failure::BadInput(format!(
            "error: `{}` is not the key (or a unique prefix of 6+ digits) of a task in this cache",
            a.key
        ))
    })?;
    let row = cache
        .index()
        .task(&key)
        .map_err(anyhow::Error::from)?
        .context("task vanished")?;
    let spec = flow_engine::TaskSpec::from_row(&row).map_err(anyhow::Error::from)?;
    outln!("key:      {key}");
    outln!(
        "stage:    {} (version {})",
        spec.stage(),
        spec.fingerprint.version
    );
    outln!("label:    {}", spec.label);
    if let Some(ah) = &spec.ah {
        outln!("ah:       {ah}");
    }
    outln!(
        "params:   {}",
        serde_json::to_string(&spec.fingerprint.params).unwrap_or_default()
    );
    for (i, k) in spec.fingerprint.inputs.iter().enumerate() {
        let label = cache
            .index()
            .task(k)
            .ok()
            .flatten()
            .map(|r| r.label)
            .unwrap_or_else(|| "?".into());
        outln!("input {i}:  {}  {label}", k.short());
    }
    match cache.index().result(&key).map_err(anyhow::Error::from)? {
        Some(r) => {
            outln!("artifact: {} ({} bytes)", r.artifact, r.size);
            outln!(
                "computed: {} on {} (pid {}), finished {}",
                crate::reporter::duration(r.finished - r.started),
                r.host,
                r.pid,
                crate::reporter::timestamp(r.finished)
            );
        }
        None => outln!("artifact: none (pending)"),
    }
    Ok(crate::exit_code::OK)
}
