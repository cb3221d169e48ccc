//! `flow report` and the report `flow run` draws: byte-identical files for any `--jobs`, an
//! `index.html` that links only files that exist, and a page that loads in headless
//! Chromium with every image decoded and no console message.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::pipelines::SMALL;
use super::run::ok_run;
use super::util::{Sandbox, text};

/// The chain MDP of Theorem 1, as shipped.
const CHAIN: &str = include_str!("../../pipelines/chain.yaml");

/// Every file of a report folder, by name.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        out.insert(
            e.file_name().to_string_lossy().into_owned(),
            std::fs::read(e.path()).unwrap(),
        );
    }
    out
}

/// The values of every `src="..."` and `href="..."` of a page.
fn references(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for (i, _) in html.match_indices(attr) {
            let rest = &html[i + attr.len()..];
            out.push(rest[..rest.find('"').unwrap()].to_string());
        }
    }
    out
}

/// Asserts that every reference of `dir/index.html` is a relative path to a file that
/// exists; returns how many there were.
fn assert_links_exist(dir: &Path) -> usize {
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    let refs = references(&html);
    for r in &refs {
        assert!(
            !r.contains(':') && !r.starts_with('/'),
            "{}: `{r}` is not a relative path",
            dir.display()
        );
        let p = dir.join(r.replace("&amp;", "&"));
        assert!(p.is_file(), "{}: `{r}` does not exist", dir.display());
    }
    refs.len()
}

#[test]
fn report_files_do_not_depend_on_jobs_and_link_only_existing_files() {
    let a = Sandbox::new();
    a.write("p.yaml", SMALL);
    // Two of the shipped file's 10 datasets are enough here (`.ci/run` runs all 10).
    let chain = CHAIN.replace("replicates: 10\n", "replicates: 2\n");
    assert_ne!(chain, CHAIN);
    a.write("chain.yaml", &chain);
    let (out, _) = ok_run(&a, &["run", "p.yaml", "--jobs", "1"]);
    assert!(
        out.contains("report in results/small/report/index.html"),
        "{out}"
    );
    ok_run(&a, &["run", "chain.yaml", "--jobs", "1"]);
    let b = Sandbox::new();
    b.write("p.yaml", SMALL);
    ok_run(&b, &["run", "p.yaml", "--jobs", "2"]);

    let ra = files(&a.path().join("results/small/report"));
    let rb = files(&b.path().join("results/small/report"));
    assert_eq!(ra.keys().collect::<Vec<_>>(), rb.keys().collect::<Vec<_>>());
    let csvs: Vec<&String> = ra.keys().filter(|n| n.ends_with(".csv")).collect();
    assert!(csvs.len() >= 2, "{:?}", ra.keys());
    for (name, bytes) in &ra {
        assert!(
            bytes == &rb[name],
            "{name} differs between --jobs 1 and --jobs 2"
        );
    }

    // `flow report` redraws the same files from the cache, and a combined report.
    let (out, _) = ok_run(&a, &["report", "p.yaml", "chain.yaml"]);
    assert!(
        out.contains("combined report in results/combined/index.html"),
        "{out}"
    );
    assert_eq!(files(&a.path().join("results/small/report")), ra);
    for dir in [
        "results/small/report",
        "results/chain/report",
        "results/combined",
    ] {
        let n = assert_links_exist(&a.path().join(dir));
        assert!(n > 0, "{dir}: no links");
    }
    let combined = std::fs::read_to_string(a.path().join("results/combined/index.html")).unwrap();
    assert!(
        combined.contains("../small/report/index.html"),
        "{combined}"
    );
}

#[test]
fn report_before_run_says_what_to_do() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    let out = sb.run(&["report", "p.yaml"]);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("flow run"), "{err}");
    assert!(!sb.path().join("results").exists());
}

/// The Chromium binary on `PATH`, if any.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| [d.join("chromium"), d.join("chromium-browser")])
        .find(|p| p.is_file())
}

/// Runs headless Chromium on `url` with a fresh profile and no network use; returns stdout
/// and stderr. Fails the test after two minutes.
fn headless(chromium: &Path, profile: &Path, args: &[&str], url: &str) -> (String, String) {
    let mut child = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("chromium did not finish within two minutes");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    text(&out)
}

/// A page that loads the report in a frame and writes, once everything has loaded, how
/// many images it has and which did not decode.
const HARNESS: &str = r#"<!DOCTYPE html>
<html><body><pre id="result">pending</pre>
<iframe id="report" src="results/small/report/index.html" width="1280" height="900"></iframe>
<script>
window.addEventListener('load', function () {
  var out = document.getElementById('result');
  try {
    var doc = document.getElementById('report').contentDocument;
    var imgs = Array.prototype.slice.call(doc.images);
    var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
      .map(function (i) { return i.getAttribute('src'); });
    out.textContent = 'images=' + imgs.length + ' broken=' + broken.join(',') + ' end';
  } catch (e) {
    out.textContent = 'error=' + e;
  }
});
</script></body></html>
"#;

#[test]
fn report_page_loads_in_headless_chromium() {
    let Some(chromium) = chromium() else {
        assert!(
            std::env::var_os("FLOW_REQUIRE_CHROMIUM").is_none_or(|v| v != "1"),
            "FLOW_REQUIRE_CHROMIUM=1 but no chromium on PATH"
        );
        println!("skipped: no chromium");
        return;
    };
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    ok_run(&sb, &["run", "p.yaml"]);
    let harness = sb.write("check.html", HARNESS);
    let profile = tempfile::tempdir().unwrap();

    let (dom, log) = headless(
        &chromium,
        profile.path(),
        &["--allow-file-access-from-files", "--dump-dom"],
        &format!("file://{}", harness.display()),
    );
    let result = dom
        .split("<pre id=\"result\">")
        .nth(1)
        .and_then(|r| r.split("</pre>").next())
        .unwrap_or_else(|| panic!("no result in the page:\n{dom}\n{log}"));
    let images: usize = result
        .strip_prefix("images=")
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{result}\n{log}"));
    assert!(images >= 2, "{result}");
    assert!(
        result.ends_with("broken= end"),
        "images that did not decode: {result}"
    );
    let console: Vec<&str> = log.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(
        console.is_empty(),
        "console messages:\n{}",
        console.join("\n")
    );

    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("report-screenshot.png");
    let _ = std::fs::remove_file(&shot);
    let page = sb.path().join("results/small/report/index.html");
    headless(
        &chromium,
        profile.path(),
        &[
            &format!("--screenshot={}", shot.display()),
            "--window-size=1280,2400",
            "--hide-scrollbars",
        ],
        &format!("file://{}", page.display()),
    );
    let png = std::fs::read(&shot).unwrap_or_else(|e| panic!("{}: {e}", shot.display()));
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "{}",
        shot.display()
    );
    println!("screenshot: {}", shot.display());
}
