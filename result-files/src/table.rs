//! The columns of the paper's Table *alldomains*: each selector declares its own beside
//! its definition (in `flow-stages`), and `flow report` draws them in that order.

/// One column of Table *alldomains*.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableColumn {
    /// Its heading in Markdown and HTML, and the `column` field of `alldomains.csv`: a
    /// selector (`cv-5`), or a counted family's stem (`nested-cv`) for any of its counts.
    pub name: String,
    /// Whether it holds any `<name>-K` (`nested-cv-3`) rather than the selector `name`.
    pub any_count: bool,
    /// Its heading in LaTeX (`BCa (LB)`).
    pub latex: String,
    /// Whether its value competes for the row's best, set in bold (not the oracle's, which
    /// selects on the true values themselves).
    pub contends: bool,
}

impl TableColumn {
    /// The column of a selector that no declared column holds (`rrs-3`): headed by its
    /// name, in capitals in LaTeX.
    pub fn of_selector(selector: &str) -> TableColumn {
        TableColumn {
            name: selector.to_string(),
            any_count: false,
            latex: selector.to_uppercase(),
            contends: true,
        }
    }

    /// Whether `selector` (as `methods.csv` names it) fills this column.
    pub fn holds(&self, selector: &str) -> bool {
        if self.any_count {
            selector
                .strip_prefix(self.name.as_str())
                .and_then(|rest| rest.strip_prefix('-'))
                .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
        } else {
            selector == self.name
        }
    }
}

#[cfg(test)]
mod tests {
    use super::TableColumn;

    #[test]
    fn a_family_column_holds_every_count_and_only_those() {
        let c = TableColumn {
            name: "nested-cv".into(),
            any_count: true,
            latex: "Nested CV".into(),
            contends: true,
        };
        assert!(c.holds("nested-cv-3") && c.holds("nested-cv-10"));
        assert!(!c.holds("nested-cv") && !c.holds("nested-cv-") && !c.holds("cv-3"));
        let own = TableColumn::of_selector("rrs-3");
        assert!(own.holds("rrs-3") && !own.holds("rrs-30"));
        assert_eq!(own.latex, "RRS-3");
    }
}
