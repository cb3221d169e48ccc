//! Writing and reading one CSV result file.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::{Error, columns};

/// The row type of one CSV file of `results/<name>/`.
pub trait ResultFile: Serialize + DeserializeOwned {
    /// The file's name (`scores.csv`, ...).
    const FILE: &'static str;
}

/// The file of `rows`: the header from the row type, then one line per row, quoted only
/// where a cell needs it.
pub fn to_csv<T: ResultFile>(rows: &[T]) -> Result<String, Error> {
    let err = |source| Error::Csv {
        file: T::FILE,
        source,
    };
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(columns::<T>()).map_err(err)?;
    for r in rows {
        w.serialize(r).map_err(err)?;
    }
    let bytes = w.into_inner().map_err(|e| err(e.into_error().into()))?;
    String::from_utf8(bytes).map_err(|e| err(csv::Error::from(std::io::Error::other(e))))
}

/// The rows of a file `to_csv` wrote, matched to the fields by the header.
pub fn from_csv<T: ResultFile>(text: &str) -> Result<Vec<T>, csv::Error> {
    csv::Reader::from_reader(text.as_bytes())
        .deserialize()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AhRow, CvMeans, DeployedRow, NumList};

    #[test]
    fn an_empty_file_still_has_its_header() {
        assert_eq!(
            to_csv::<crate::HeatRow>(&[]).unwrap(),
            "replicate,k,ah,true_value,count,draws\n"
        );
    }

    #[test]
    fn lists_in_one_cell_round_trip() {
        let ah = AhRow {
            ah: "bc{epochs=1,hidden=[16,16]}".into(),
            algo: "bc".into(),
            rrs_mean: Some(0.5),
            rrs_sd: None,
            nested_cv_mean: Some(f64::NAN),
            nested_cv_sd: Some(1.0),
            cv_means: CvMeans(vec![(2, Some(0.25)), (5, None)]),
            bca_lower: None,
            true_value_all: Some(-3.0),
            true_value_all_sd: None,
        };
        let text = to_csv(std::slice::from_ref(&ah)).unwrap();
        assert!(
            text.ends_with("\n\"bc{epochs=1,hidden=[16,16]}\",bc,0.5,,,1,2:0.25 5:,,-3,\n"),
            "{text}"
        );
        let back: Vec<AhRow> = from_csv(&text).unwrap();
        assert_eq!(back[0].cv_means, ah.cv_means);
        let d = DeployedRow {
            replicate: 1,
            selector: "rrs-5".into(),
            ah: "a".into(),
            score: 1.5,
            true_value_mean: None,
            true_value_sd: None,
            true_values: NumList(vec![Some(1.0), None, Some(0.5)]),
        };
        let text = to_csv(std::slice::from_ref(&d)).unwrap();
        assert!(text.ends_with("\n1,rrs-5,a,1.5,,,1  0.5\n"), "{text}");
        assert_eq!(from_csv::<DeployedRow>(&text).unwrap(), [d]);
    }
}
