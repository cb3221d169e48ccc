//! The report of result files built from `flow-results` rows and written by its writer, the
//! one `flow run` uses (`tests/fixture/`). Set `FLOW_REPORT_OUT=DIR` to keep the files for a
//! look.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use flow_report::{PipelineInput, Report, combined_report, pipeline_report};

mod fixture;

fn small() -> PipelineInput {
    fixture::small().input()
}

fn chain() -> PipelineInput {
    fixture::chain().input()
}

fn keep(r: &Report, sub: &str) {
    if let Some(dir) = std::env::var_os("FLOW_REPORT_OUT") {
        let d = Path::new(&dir).join(sub);
        std::fs::create_dir_all(&d).unwrap();
        for (n, b) in &r.files {
            std::fs::write(d.join(n), b).unwrap();
        }
    }
}

fn text(r: &Report, name: &str) -> String {
    String::from_utf8(
        r.files
            .get(name)
            .unwrap_or_else(|| panic!("no {name}: {:?}", r.files.keys()))
            .clone(),
    )
    .unwrap()
}

#[test]
fn one_pipeline_gives_every_figure_with_its_csv() {
    let r = pipeline_report(&small()).unwrap();
    keep(&r, "small/report");
    for stem in ["paired", "selection", "retrain", "heatmap", "variation"] {
        for ext in ["png", "svg", "csv"] {
            assert!(
                r.files.contains_key(&format!("{stem}.{ext}")),
                "{stem}.{ext}: {:?}",
                r.files.keys()
            );
        }
        assert!(r.files[&format!("{stem}.png")].starts_with(b"\x89PNG"));
    }
    for f in [
        "alldomains.md",
        "alldomains.csv",
        "alldomains.tex",
        "index.html",
        "paired.csv",
    ] {
        assert!(r.files.contains_key(f), "{f}");
    }
    assert!(
        !r.files.contains_key("theorem1.png"),
        "no split failures, no Theorem 1"
    );
}

#[test]
fn the_chain_gives_theorem_one() {
    let r = pipeline_report(&chain()).unwrap();
    keep(&r, "chain/report");
    let csv = text(&r, "theorem1.csv");
    assert_eq!(
        csv.lines().collect::<Vec<_>>()[..3],
        [
            "selector,k,split_failure,one_minus_p_best,p_best_se,theorem_one_split",
            "one-split,1,0.25,0.675,0.07405656621799313,0.246",
            "rrs-2,2,0.08,0.5,0.07905694150420949,0.246",
        ]
    );
    assert!(r.files.contains_key("theorem1.png") && !r.files.contains_key("paired.csv"));
    assert!(
        !r.files.contains_key("paired.png"),
        "one replicate, no paired figure"
    );
}

#[test]
fn replicates_give_the_paired_figure_with_its_count_of_comparisons() {
    let r = pipeline_report(&small()).unwrap();
    let csv = text(&r, "paired.csv");
    assert_eq!(
        csv.lines().collect::<Vec<_>>(),
        [
            "method,baseline,n,mean_diff,se,ci_low,ci_high,excludes_zero",
            "rrs-3,one-split,2,0.045462528546964115,0.05,-0.05253747145303589,0.14346252854696412,false",
            "rrs-2,one-split,2,0.0788694097999557,0.05,-0.019130590200044303,0.1768694097999557,false",
            "cv-5,one-split,2,0.14890292186985554,0.05,0.05090292186985554,0.24690292186985555,true",
        ]
    );
    let html = text(&r, "index.html");
    assert!(html.contains("<img src=\"paired.png\""), "{html}");
    assert!(html.contains("over 2 replicates"), "{html}");
    assert!(
        html.contains("3 comparisons: at 95% each, about 0.15 of them"),
        "{html}"
    );
    assert!(
        html.contains("Excluding 0 (1 of 3): <code>cv-5 - one-split</code>."),
        "{html}"
    );
    // The table sits under the figure, right after the methods table.
    let at = |s: &str| html.find(s).unwrap();
    assert!(at("<h2>Methods</h2>") < at("<h2>Paired differences"));
    assert!(at("<h2>Paired differences") < at("<h2>Selection comparison"));
}

#[test]
fn the_same_files_give_the_same_bytes() {
    assert_eq!(
        pipeline_report(&small()).unwrap(),
        pipeline_report(&small()).unwrap()
    );
}

#[test]
fn alldomains_has_the_papers_columns_and_marks_the_best() {
    let r = pipeline_report(&small()).unwrap();
    let md = text(&r, "alldomains.md");
    let head = md.lines().find(|l| l.starts_with("| pipeline")).unwrap();
    assert_eq!(
        head,
        "| pipeline | N | one-split | bca | bvft-pi-x-fqe | bvft-pi-plus-fqe | cv-2 | cv-5 | nested-cv | rrs-2 | rrs-5 | oracle | rrs-3 |"
    );
    assert!(md.contains("**"), "{md}");
    let tex = text(&r, "alldomains.tex");
    assert!(
        tex.contains("\\toprule") && tex.contains("\\mathbf{"),
        "{tex}"
    );
    let csv = text(&r, "alldomains.csv");
    assert!(
        csv.lines()
            .any(|l| l.starts_with("small,sepsis-pomdp,120,nested-cv,nested-cv-3,")),
        "{csv}"
    );
    assert!(
        csv.lines()
            .any(|l| l.starts_with("small,sepsis-pomdp,120,oracle,oracle,")
                && l.contains(",deployed,")),
        "{csv}"
    );
}

#[test]
fn several_pipelines_give_one_table() {
    let mut big = small();
    big.name = "small-240".to_string();
    big.trajectories = Some(240);
    let r = combined_report(&[small(), big, chain()], &[]).unwrap();
    keep(&r, "combined");
    let md = text(&r, "alldomains.md");
    assert!(
        md.contains("| small | 120 |") && md.contains("| chain | 200 |"),
        "{md}"
    );
    let size = text(&r, "dataset_size_sepsis-pomdp.csv");
    assert!(
        size.lines()
            .any(|l| l.starts_with("sepsis-pomdp,small-240,240,rrs-3,")),
        "{size}"
    );
    assert!(
        !r.files.contains_key("dataset_size_chain.png"),
        "one N only"
    );
}

#[test]
fn a_method_with_one_draw_is_marked_as_not_resampled() {
    let mut f = fixture::small();
    // As `flow run` writes it: cv-5's folds are fixed, so it has one draw.
    let cv5 = f.methods.iter_mut().find(|m| m.selector == "cv-5").unwrap();
    cv5.draws = Some(1);
    let p = f.input();
    let md = text(&pipeline_report(&p).unwrap(), "alldomains.md");
    let row: Vec<&str> = md
        .lines()
        .find(|l| l.starts_with("| small"))
        .unwrap()
        .split(" | ")
        .collect();
    // pipeline, N, one-split, bca, bvft-pi-x-fqe, bvft-pi-plus-fqe (empty), cv-2, cv-5:
    // only cv-5 carries the mark.
    assert!(row[7].ends_with('†'), "{row:?}");
    assert!(!row[2].contains('†'), "{row:?}");
}
