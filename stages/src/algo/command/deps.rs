//! Dependency files: which files a pair's `script` and `deps` name on disk (read by the
//! planner at load time), and laying their recorded bytes out in the work directory (at
//! run time). A stage never reads the pipeline folder, so the command sees exactly the
//! bytes that entered the key.

use std::collections::BTreeSet;
use std::os::unix::fs::PermissionsExt;
use std::path::{Component, Path, PathBuf};

use super::params::{CommandParams, Invalid};
use crate::error::Result;

/// Names flow writes at the top of the work directory; a dependency may not take them.
pub(super) const FLOW_FILES: &[&str] = &[
    "train.json",
    "policy.json",
    "train.npz",
    "policy.out",
    "stdout.log",
    "stderr.log",
];

/// Most files one pair's dependencies may hold, so `deps: [data]` on a huge folder is
/// refused at load time instead of being read into memory.
pub const MAX_DEP_FILES: usize = 10_000;
/// Most bytes one pair's dependencies may hold in total (1 GiB): the planner reads them
/// into memory to hash and record them.
pub const MAX_DEP_BYTES: u64 = 1 << 30;

/// A file to ingest for a pair: where it appears in the work directory and where it is
/// read from now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepFile {
    /// `/`-separated path relative to the pipeline file's folder (and to the work
    /// directory), without `.` or `..` components.
    pub rel: String,
    /// The file to read: the pipeline folder joined with `rel`.
    pub abs: PathBuf,
}

/// The normalised form of a `script` or `deps` entry, or why it is refused: it must be a
/// relative path that stays inside the pipeline folder and does not name flow's own files.
pub(super) fn rel_path(entry: &str) -> std::result::Result<String, String> {
    if entry.contains('\0') {
        return Err("holds a NUL byte".into());
    }
    let mut parts = Vec::new();
    for c in Path::new(entry).components() {
        match c {
            Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
            Component::CurDir => {}
            Component::ParentDir => {
                return Err(
                    "has a `..` component; dependencies must be inside the pipeline \
                     file's folder"
                        .into(),
                );
            }
            Component::RootDir | Component::Prefix(_) => {
                return Err("is absolute; write it relative to the pipeline file's folder".into());
            }
        }
    }
    let Some(first) = parts.first() else {
        return Err(
            "names the pipeline folder itself; list the files or sub-folders the \
             command reads"
                .into(),
        );
    };
    if FLOW_FILES.contains(&first.as_str()) {
        return Err(format!(
            "would replace flow's own `{first}` in the work directory; rename it"
        ));
    }
    Ok(parts.join("/"))
}

/// The pair's entries with their YAML field, `script` first.
fn entries(p: &CommandParams) -> impl Iterator<Item = (&'static str, &str)> {
    p.script
        .iter()
        .map(|s| ("script", s.as_str()))
        .chain(p.deps.iter().map(|d| ("deps", d.as_str())))
}

/// Path rules of every entry, without touching the disk (part of the load-time check).
pub(super) fn check_paths(p: &CommandParams) -> std::result::Result<(), Invalid> {
    for (field, entry) in entries(p) {
        rel_path(entry).map_err(|m| Invalid::new(field, format!("`{entry}` {m}")))?;
    }
    Ok(())
}

/// Every file the pair's `script` and `deps` name, for the planner to read and ingest at
/// load time, sorted by `rel` and without duplicates. Folders are walked recursively.
/// Symbolic links are followed (what counts is the content they lead to, which may lie
/// outside the folder; the file appears at the link's own path), and a link that leads
/// back into a folder being walked is an error. Anything but files and folders (a FIFO,
/// a socket, a device) is an error, as is a file name that is not UTF-8. Each error names
/// the YAML field and the entry. At most [`MAX_DEP_FILES`] files and [`MAX_DEP_BYTES`]
/// bytes in all. An empty folder adds nothing (only files are recorded).
pub fn dependency_files(pipeline_dir: &Path, p: &CommandParams) -> Result<Vec<DepFile>> {
    let mut out = Vec::new();
    let mut budget = Budget::default();
    for (field, entry) in entries(p) {
        let invalid = |msg: String| Invalid::new(field, format!("`{entry}` {msg}"));
        let rel = rel_path(entry).map_err(invalid)?;
        let abs = pipeline_dir.join(&rel);
        let meta = std::fs::metadata(&abs)
            .map_err(|e| invalid(format!("cannot be read at {}: {e}", abs.display())))?;
        if meta.is_dir() && field == "script" {
            return Err(invalid(format!(
                "is a folder ({}); `script` must be a file",
                abs.display()
            ))
            .into());
        }
        let mut ancestors = Vec::new();
        walk(&abs, &rel, &meta, &mut ancestors, &mut budget, &mut out).map_err(invalid)?;
    }
    out.sort_by(|a, b| a.rel.cmp(&b.rel));
    out.dedup_by(|a, b| a.rel == b.rel);
    Ok(out)
}

/// Files and bytes seen so far.
#[derive(Default)]
struct Budget {
    files: usize,
    bytes: u64,
}

fn walk(
    abs: &Path,
    rel: &str,
    meta: &std::fs::Metadata,
    ancestors: &mut Vec<PathBuf>,
    budget: &mut Budget,
    out: &mut Vec<DepFile>,
) -> std::result::Result<(), String> {
    if meta.is_file() {
        budget.files += 1;
        budget.bytes += meta.len();
        if budget.files > MAX_DEP_FILES {
            return Err(format!(
                "brings the dependencies over {MAX_DEP_FILES} files (at `{rel}`)"
            ));
        }
        if budget.bytes > MAX_DEP_BYTES {
            return Err(format!(
                "brings the dependencies over {MAX_DEP_BYTES} bytes (at `{rel}`)"
            ));
        }
        out.push(DepFile {
            rel: rel.to_string(),
            abs: abs.to_path_buf(),
        });
        return Ok(());
    }
    if !meta.is_dir() {
        return Err(format!(
            "holds `{rel}`, which is neither a file nor a folder"
        ));
    }
    let real = std::fs::canonicalize(abs).map_err(|e| format!("`{rel}`: {e}"))?;
    if ancestors.contains(&real) {
        return Err(format!(
            "holds `{rel}`, a symbolic link back into a folder it is inside"
        ));
    }
    let mut children = Vec::new();
    for item in std::fs::read_dir(abs).map_err(|e| format!("`{rel}`: {e}"))? {
        let item = item.map_err(|e| format!("`{rel}`: {e}"))?;
        let name = item.file_name();
        let Some(name) = name.to_str() else {
            return Err(format!(
                "holds {:?} in `{rel}`, whose name is not UTF-8",
                item.file_name()
            ));
        };
        children.push(name.to_string());
    }
    children.sort();
    ancestors.push(real);
    for name in children {
        let child_abs = abs.join(&name);
        let child_rel = format!("{rel}/{name}");
        let child_meta = std::fs::metadata(&child_abs)
            .map_err(|e| format!("holds `{child_rel}`, which cannot be read: {e}"))?;
        walk(&child_abs, &child_rel, &child_meta, ancestors, budget, out)?;
    }
    ancestors.pop();
    Ok(())
}

/// Writes each dependency at its relative path under `workdir` (fresh, so nothing there
/// can redirect a write). Paths are checked again: they come from task parameters, and
/// an absolute or `..` path must not write outside the work directory. Files get mode
/// 0755, since only their bytes are recorded and `./run.sh` should work.
pub(super) fn materialise(
    workdir: &Path,
    deps: &[(String, &[u8])],
) -> std::result::Result<(), String> {
    let mut seen = BTreeSet::new();
    for (entry, bytes) in deps {
        let rel = rel_path(entry).map_err(|m| format!("dependency `{entry}` {m}"))?;
        if !seen.insert(rel.clone()) {
            return Err(format!("dependency `{rel}` is given twice"));
        }
        let path = workdir.join(&rel);
        let io = |e: std::io::Error| format!("could not write dependency `{rel}`: {e}");
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        std::fs::write(&path, bytes).map_err(io)?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).map_err(io)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::symlink;

    use super::*;

    fn params(script: Option<&str>, deps: &[&str]) -> CommandParams {
        let mut p = CommandParams::new("true");
        p.script = script.map(str::to_string);
        p.deps = deps.iter().map(|d| d.to_string()).collect();
        p
    }

    fn err(r: Result<Vec<DepFile>>) -> (String, String) {
        match r {
            Err(crate::Error::Param { field, msg }) => (field, msg),
            other => panic!("expected a parameter error, got {other:?}"),
        }
    }

    #[test]
    fn relative_paths_are_normalised_and_escapes_refused() {
        assert_eq!(rel_path("./lib//a.py").unwrap(), "lib/a.py");
        assert_eq!(rel_path("lib/").unwrap(), "lib");
        for (bad, why) in [
            ("/etc/passwd", "absolute"),
            ("../secret", "`..`"),
            ("lib/../../x", "`..`"),
            (".", "pipeline folder itself"),
            ("", "pipeline folder itself"),
            ("policy.json", "flow's own"),
            ("./stderr.log/x", "flow's own"),
            ("a\0b", "NUL"),
        ] {
            let e = rel_path(bad).unwrap_err();
            assert!(e.contains(why), "{bad:?}: {e}");
        }
    }

    #[test]
    fn lists_files_and_walked_folders_sorted_once() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("train.py"), "print(1)").unwrap();
        std::fs::create_dir_all(d.join("lib/sub")).unwrap();
        std::fs::create_dir_all(d.join("lib/empty")).unwrap();
        std::fs::write(d.join("lib/b.py"), "b").unwrap();
        std::fs::write(d.join("lib/a.py"), "a").unwrap();
        std::fs::write(d.join("lib/sub/c.txt"), "c").unwrap();
        std::fs::write(d.join("unlisted.txt"), "no").unwrap();
        let files = dependency_files(
            d,
            &params(Some("./train.py"), &["lib", "lib/a.py", "train.py"]),
        )
        .unwrap();
        let rels: Vec<&str> = files.iter().map(|f| f.rel.as_str()).collect();
        assert_eq!(rels, ["lib/a.py", "lib/b.py", "lib/sub/c.txt", "train.py"]);
        assert_eq!(files[2].abs, d.join("lib/sub/c.txt"));
        assert!(dependency_files(d, &params(None, &[])).unwrap().is_empty());
    }

    #[test]
    fn symbolic_links_are_followed_and_cycles_refused() {
        let dir = tempfile::tempdir().unwrap();
        let outside = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(outside.path().join("weights.bin"), "w").unwrap();
        std::fs::create_dir_all(d.join("lib")).unwrap();
        symlink(outside.path(), d.join("lib/data")).unwrap();
        symlink(outside.path().join("weights.bin"), d.join("model.bin")).unwrap();
        let files = dependency_files(d, &params(Some("model.bin"), &["lib"])).unwrap();
        let rels: Vec<&str> = files.iter().map(|f| f.rel.as_str()).collect();
        assert_eq!(rels, ["lib/data/weights.bin", "model.bin"]);
        assert_eq!(std::fs::read(&files[0].abs).unwrap(), b"w");

        symlink("..", d.join("lib/up")).unwrap();
        let (field, msg) = err(dependency_files(d, &params(None, &["lib"])));
        assert_eq!(field, "deps");
        assert!(
            msg.contains("`lib`") && msg.contains("lib/up") && msg.contains("symbolic link"),
            "{msg}"
        );
    }

    #[test]
    fn errors_name_the_field_and_the_entry() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir_all(d.join("lib")).unwrap();
        let (field, msg) = err(dependency_files(d, &params(Some("missing.py"), &[])));
        assert_eq!(field, "script");
        assert!(
            msg.contains("`missing.py`") && msg.contains("cannot be read"),
            "{msg}"
        );
        let (field, msg) = err(dependency_files(d, &params(Some("lib"), &[])));
        assert_eq!(field, "script");
        assert!(msg.contains("must be a file"), "{msg}");
        let (field, msg) = err(dependency_files(d, &params(None, &["../x"])));
        assert_eq!(field, "deps");
        assert!(msg.contains("`../x`") && msg.contains(".."), "{msg}");
        let (_, msg) = err(dependency_files(d, &params(None, &["/etc"])));
        assert!(msg.contains("`/etc`") && msg.contains("absolute"), "{msg}");
        // A FIFO is neither a file nor a folder.
        let fifo = std::process::Command::new("mkfifo")
            .arg(d.join("lib/pipe"))
            .status();
        if fifo.is_ok_and(|s| s.success()) {
            let (_, msg) = err(dependency_files(d, &params(None, &["lib"])));
            assert!(msg.contains("lib/pipe") && msg.contains("neither"), "{msg}");
        }
    }

    #[test]
    fn too_many_files_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().join("many");
        std::fs::create_dir_all(&d).unwrap();
        for i in 0..=MAX_DEP_FILES {
            std::fs::write(d.join(format!("{i}")), "").unwrap();
        }
        let (_, msg) = err(dependency_files(dir.path(), &params(None, &["many"])));
        assert!(
            msg.contains(&format!("over {MAX_DEP_FILES} files")),
            "{msg}"
        );
    }

    #[test]
    fn materialise_writes_at_relative_paths_and_refuses_escapes() {
        let dir = tempfile::tempdir().unwrap();
        let work = dir.path().join("work");
        std::fs::create_dir_all(&work).unwrap();
        materialise(
            &work,
            &[
                ("./train.py".into(), b"print(1)"),
                ("lib/sub/u.py".into(), b"u"),
            ],
        )
        .unwrap();
        assert_eq!(std::fs::read(work.join("train.py")).unwrap(), b"print(1)");
        assert_eq!(std::fs::read(work.join("lib/sub/u.py")).unwrap(), b"u");
        let mode = std::fs::metadata(work.join("train.py"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o755);
        for bad in ["/tmp/x", "../x", "a/../../x", "train.json"] {
            let e = materialise(&work, &[(bad.into(), b"x")]).unwrap_err();
            assert!(e.contains(&format!("`{bad}`")), "{bad}: {e}");
        }
        assert!(!dir.path().join("x").exists());
        let e = materialise(&work, &[("a".into(), b"1"), ("./a".into(), b"2")]).unwrap_err();
        assert!(e.contains("twice"), "{e}");
    }
}
