use anyhow::Context;
use flow_engine::{Cache, TaskKey, TaskSpec};

use super::{Failure, Outcome, emit, open_existing_cache};
use crate::cli::ShowArgs;

/// `flow show KEY`: a task's provenance. `flow show A B`: what differs between two tasks.
pub fn show(a: ShowArgs) -> Outcome {
    let cache = open_existing_cache(&a.cache.cache)?.ok_or_else(|| {
        Failure::BadInput(format!("error: no cache at {}", a.cache.cache.display()))
    })?;
    let specs = a
        .keys
        .iter()
        .map(|k| lookup(&cache, k))
        .collect::<Result<Vec<_>, _>>()?;
    match specs.as_slice() {
        [one] => provenance(&cache, one),
        [old, new] => diff(&cache, old, new),
        _ => Err(Failure::BadInput("error: give one or two task keys".into())),
    }
}

pub(super) fn lookup(cache: &Cache, prefix: &str) -> Result<TaskSpec, Failure> {
    let key = cache.index().resolve_prefix(prefix).map_err(|_| {
        Failure::BadInput(format!(
            "error: `{prefix}` is not the key (or a unique prefix of 6+ digits) of a task in this cache"
        ))
    })?;
    let row = cache
        .index()
        .task(&key)
        .map_err(anyhow::Error::from)?
        .context("task vanished")?;
    Ok(TaskSpec::from_row(&row).map_err(anyhow::Error::from)?)
}

fn label_of(cache: &Cache, k: &TaskKey) -> String {
    cache
        .index()
        .task(k)
        .ok()
        .flatten()
        .map(|r| r.label)
        .unwrap_or_else(|| "?".into())
}

fn provenance(cache: &Cache, spec: &TaskSpec) -> Outcome {
    let key = spec.key();
    let mut out = format!("key:      {key}\n");
    out += &format!(
        "stage:    {} (version {})\n",
        spec.stage(),
        spec.fingerprint.version
    );
    out += &format!("label:    {}\n", spec.label);
    if let Some(ah) = &spec.ah {
        out += &format!("ah:       {ah}\n");
    }
    out += &format!(
        "params:   {}\n",
        serde_json::to_string(&spec.fingerprint.params).unwrap_or_default()
    );
    for (i, k) in spec.fingerprint.inputs.iter().enumerate() {
        out += &format!("input {i}:  {}  {}\n", k.short(), label_of(cache, k));
    }
    match cache.index().result(&key).map_err(anyhow::Error::from)? {
        Some(r) => {
            out += &format!("artifact: {} ({} bytes)\n", r.artifact, r.size);
            out += &format!(
                "computed: {} on {} (pid {}), finished {}\n",
                crate::clock::duration(r.finished - r.started),
                r.host,
                r.pid,
                crate::clock::timestamp(r.finished)
            );
        }
        None => out += "artifact: none (pending)\n",
    }
    emit(&out);
    Ok(crate::exit_code::OK)
}

fn diff(cache: &Cache, old: &TaskSpec, new: &TaskSpec) -> Outcome {
    let find = |k: &TaskKey| {
        let row = cache.index().task(k).ok().flatten()?;
        TaskSpec::from_row(&row).ok()
    };
    let changes = flow_engine::why::diff(new, old, &find, &find);
    let reason = flow_engine::why::Reason {
        against: Some((old.key(), old.label.clone())),
        changes,
    };
    let mut out = format!("{}  {}\n", new.key().short(), new.label);
    if reason.changes.is_empty() {
        out += "    identical fingerprints\n";
    } else {
        out += &reason.render(4);
    }
    emit(&out);
    Ok(crate::exit_code::OK)
}
