//! The README says what the program prints: the columns its table of `summary.md` lists
//! are the columns a run writes, in order, and no more.

use super::pipelines::SMALL;
use super::run::ok_run;
use super::util::Sandbox;

/// The cells of a Markdown table row, trimmed.
fn cells(row: &str) -> Vec<String> {
    row.trim()
        .trim_matches('|')
        .split('|')
        .map(|c| c.trim().to_string())
        .collect()
}

#[test]
fn the_readme_lists_every_column_of_the_summary_and_no_other() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let table = readme
        .split("| column | meaning |")
        .nth(1)
        .expect("the README's table of summary columns");
    let mut documented = Vec::new();
    for row in table.lines().skip(2).take_while(|l| l.starts_with('|')) {
        // "`kendall`, `spearman`" documents two columns.
        for name in cells(row)[0].split(',') {
            documented.push(name.trim().trim_matches('`').to_string());
        }
    }

    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    ok_run(&sb, &["run", "p.yaml", "-q"]);
    let summary = std::fs::read_to_string(sb.path().join("results/small/summary.md")).unwrap();
    let header = summary
        .lines()
        .find(|l| l.starts_with("| selector |"))
        .expect("the summary table");
    let printed = cells(header);
    assert_eq!(printed, documented, "{header}");
}
