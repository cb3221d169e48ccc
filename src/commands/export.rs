//! `flow export KEY --out FILE`: a task's artifact, byte for byte, outside the cache.

use std::io::Write;
use std::path::Path;

use anyhow::Context;

use super::{Failure, Outcome, open_existing_cache};
use crate::cli::ExportArgs;

/// Writes the artifact of the task `KEY` names (its bytes as stored: a policy's JSON, a
/// score table's) to `--out`, after checking they still hash right. An unknown key, or a
/// task not computed yet, is bad input (exit 2).
pub fn export(a: ExportArgs) -> Outcome {
    let cache = open_existing_cache(&a.cache.cache)?.ok_or_else(|| {
        Failure::BadInput(format!("error: no cache at {}", a.cache.cache.display()))
    })?;
    let spec = super::show::lookup(&cache, &a.key)?;
    let row = cache
        .index()
        .result(&spec.key())
        .map_err(anyhow::Error::from)?
        .ok_or_else(|| {
            Failure::BadInput(format!(
                "error: task `{}` ({}) has no artifact yet: run its pipeline first",
                spec.label,
                spec.key().short()
            ))
        })?;
    let bytes = cache
        .get(&row.artifact)
        .with_context(|| format!("reading the artifact of `{}`", spec.label))?;
    write_whole(&a.out, &bytes)?;
    tracing::info!(
        "wrote {} bytes of `{}` to {}",
        bytes.len(),
        spec.label,
        a.out.display()
    );
    Ok(crate::exit_code::OK)
}

/// Writes to a temporary name beside `dest`, syncs and renames: `dest` is the old file or
/// the whole new one, never a torn one.
fn write_whole(dest: &Path, bytes: &[u8]) -> Result<(), Failure> {
    if dest.is_dir() {
        return Err(Failure::BadInput(format!(
            "error: --out {} is a folder, expected a file",
            dest.display()
        )));
    }
    let name = dest.file_name().unwrap_or_default().to_string_lossy();
    let tmp = dest.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let written = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
        .and_then(|()| std::fs::rename(&tmp, dest));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
        .with_context(|| format!("writing {}", dest.display()))
        .map_err(Failure::Other)
}
