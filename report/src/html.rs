//! `index.html`: every section with its caption, images by relative path, readable from disk.

use crate::section::{Section, esc};

const STYLE: &str = "body{font-family:'DejaVu Sans',Verdana,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}\
h1{font-size:1.6em}h2{font-size:1.25em;margin-top:2em;border-bottom:1px solid #ccc}\
img{max-width:100%;height:auto;border:1px solid #eee}\
table{border-collapse:collapse;font-size:.9em;margin:.5em 0}\
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right}\
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}\
.files a{margin-right:1em}.note{color:#555;font-size:.9em}";

/// The page: a title, a line under it, a list of links to other pages, then the sections.
pub(crate) fn page(
    title: &str,
    intro: &str,
    links: &[(String, String)],
    sections: &[Section],
) -> String {
    let mut s = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>{t}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{t}</h1>\n<p>{intro}</p>\n",
        t = esc(title)
    );
    if !links.is_empty() {
        s += "<ul>\n";
        for (href, label) in links {
            s += &format!("<li><a href=\"{}\">{}</a></li>\n", esc(href), esc(label));
        }
        s += "</ul>\n";
    }
    for sec in sections {
        s += &format!("<section>\n<h2>{}</h2>\n", esc(&sec.title));
        if let Some(img) = &sec.image {
            s += &format!(
                "<figure>\n<img src=\"{}\" alt=\"{}\">\n<figcaption>{}</figcaption>\n</figure>\n",
                esc(img),
                esc(&sec.title),
                sec.caption
            );
        } else {
            s += &format!("<p>{}</p>\n", sec.caption);
        }
        if let Some(t) = &sec.table {
            s += t;
            s += "\n";
        }
        if !sec.files.is_empty() {
            s += "<p class=\"files\">Files: ";
            for (name, _) in &sec.files {
                s += &format!("<a href=\"{n}\">{n}</a>", n = esc(name));
            }
            s += "</p>\n";
        }
        s += "</section>\n";
    }
    s += "</body>\n</html>\n";
    s
}
