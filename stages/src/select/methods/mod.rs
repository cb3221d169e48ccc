//! The selection procedures, one file each, and the one list of them ([`METHODS`]).
//!
//! Adding a selector: write `<name>.rs` with a unit struct implementing
//! [`super::Method`] (its name, what it reads, how it scores a row) and add it to
//! [`METHODS`]. Validation, planning, the select stage, the figure procedure, the
//! report and the error message that lists the selectors all read it from there
//! (`dummy.rs`, compiled in tests only, is the proof).

mod bca;
mod bvft;
mod cv2;
mod cv_fold;
#[cfg(test)]
pub(crate) mod dummy;
mod nested_cv;
mod one_split;
mod oracle;
mod rrs;

use super::selector::Method;

/// Every selector, in the order the paper's table has them (which is the order a name is
/// tried when parsing: exact names come before the counted family they would also fit).
pub(crate) static METHODS: &[&dyn Method] = &[
    &one_split::OneSplit,
    &bca::Bca,
    &bvft::BvftPiXFqe,
    &bvft::BvftPiPlusFqe,
    &cv2::Cv2,
    &cv_fold::CvFold,
    &nested_cv::NestedCv,
    &rrs::Rrs,
    &oracle::Oracle,
    #[cfg(test)]
    &dummy::Dummy,
];

/// Mean of the finite-or-not values (NaN in, NaN out); NaN when there are none.
pub(crate) fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for x in xs {
        sum += x;
        n += 1;
    }
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

#[cfg(test)]
mod tests {
    /// The README's table of selectors lists exactly the shipped ones, as users write
    /// them (`rrs-K`), in this list's order.
    #[test]
    fn the_readme_lists_every_selector() {
        let readme =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
        let table = readme
            .split("**Selectors.**")
            .nth(1)
            .expect("a Selectors section");
        let listed: Vec<&str> = table
            .lines()
            .skip_while(|l| !l.starts_with('|'))
            .take_while(|l| l.starts_with('|'))
            .skip(2)
            .filter_map(|l| l.split('`').nth(1))
            .collect();
        let shipped: Vec<String> = super::METHODS
            .iter()
            .filter(|m| m.stem() != super::Method::stem(&super::dummy::Dummy))
            .map(|m| match m.count() {
                Some(c) => format!("{}-{}", m.stem(), c.letter),
                None => m.stem().to_string(),
            })
            .collect();
        assert_eq!(listed, shipped);
    }
}
