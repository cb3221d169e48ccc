//! A part of the report: its files (figure, CSV, tables) and its place on the HTML page.

/// One figure or table of the report.
#[derive(Debug, Clone, Default)]
pub(crate) struct Section {
    /// Heading on the page.
    pub title: String,
    /// The caption under it (HTML).
    pub caption: String,
    /// The PNG shown on the page, if any.
    pub image: Option<String>,
    /// A table shown on the page (HTML), if any.
    pub table: Option<String>,
    /// Every file, name -> bytes, in the order the page links them.
    pub files: Vec<(String, Vec<u8>)>,
}

/// A CSV file as text, `\n` line ends.
pub(crate) fn csv_text(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    // Writing to a Vec cannot fail, and csv escapes every field.
    let _ = w.write_record(header);
    for r in rows {
        let _ = w.write_record(r);
    }
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

/// Text made safe for HTML.
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// An HTML table; the cells are escaped.
pub(crate) fn html_table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut s = String::from("<table>\n<thead><tr>");
    for h in header {
        s += &format!("<th>{}</th>", esc(h));
    }
    s += "</tr></thead>\n<tbody>\n";
    for r in rows {
        s += "<tr>";
        for c in r {
            s += &format!("<td>{}</td>", esc(c));
        }
        s += "</tr>\n";
    }
    s += "</tbody>\n</table>";
    s
}
