//! CSV import and export in the authors' formats (FACTS.md section 1).
//!
//! - `ssr-sepsis`: Sepsis-POMDP files (`marginalized_sepsis_*_w_noise_05.csv`): 21 rows per
//!   trajectory; rows with `Action_taken = -1` (the terminal state and padding with
//!   `State_id = -1`) are dropped; the reward sits on the last real row. `State_id` holds
//!   the full-state index, kept in [`Step::full_state`].
//! - `ssr-sepsis-full`: the same with `glucose_state` and `diabetes_idx`; the observation is
//!   the full index.
//! - `ssr-tutorbot`: one row per step (`user_id, pre, anxiety, thinking, last_step, action,
//!   reward, p_encourage, p_hint, p_guided_prompt`).
//!
//! Floats are written in Rust's shortest round-trip form, so a written file reads back to
//! the identical [`Dataset`].

use std::collections::HashMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::{Dataset, DomainKind, Step, Trajectory};
use crate::error::{Error, Result};

/// Tolerance on the sum of a row's behaviour probabilities.
const PROB_TOL: f64 = 1e-6;
/// Rows per Sepsis trajectory in the authors' files (20 steps + terminal row).
const SEPSIS_ROWS: usize = 21;

named! {
    /// A supported file layout.
    pub enum Format ("format") {
        /// Sepsis-POMDP file.
        SsrSepsis = "ssr-sepsis",
        /// Sepsis full-state file (Sepsis-MDP).
        SsrSepsisFull = "ssr-sepsis-full",
        /// TutorBot file.
        SsrTutorbot = "ssr-tutorbot",
    }
}

impl Format {
    /// The domain of the data the format holds.
    pub fn domain(self) -> DomainKind {
        match self {
            Format::SsrSepsis => DomainKind::SepsisPomdp,
            Format::SsrSepsisFull => DomainKind::SepsisMdp,
            Format::SsrTutorbot => DomainKind::Tutorbot,
        }
    }

    /// The format that writes a dataset of `domain`, if any.
    pub fn for_domain(domain: DomainKind) -> Option<Format> {
        match domain {
            DomainKind::SepsisPomdp => Some(Format::SsrSepsis),
            DomainKind::SepsisMdp => Some(Format::SsrSepsisFull),
            DomainKind::Tutorbot => Some(Format::SsrTutorbot),
            DomainKind::Chain => None,
        }
    }
}

/// Reads a file in `format`.
pub fn read(path: &Path, format: Format) -> Result<Dataset> {
    let file = std::fs::File::open(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_from(std::io::BufReader::new(file), path, format)
}

/// The longest line a data file may hold. A row of any format is a few hundred bytes; a
/// file that is one endless line (of zeros, say) is refused here instead of being
/// gathered into one record.
pub const MAX_LINE: usize = 1 << 20;

/// Reads the data file at `path` in `format` and returns its bytes with the dataset (a
/// CSV enters the cache as its bytes). The file is parsed as it is read: a malformed file
/// is refused at its first bad row, a NUL byte or an over-long line where it stands,
/// before the rest is read, so a huge bad file costs neither the time nor the memory of
/// reading it. Only a valid file's bytes are kept whole. Errors: [`Error::Io`] when it
/// cannot be opened or read (or is not a regular file), else [`Error::Csv`].
pub fn read_keeping_bytes(path: &Path, format: Format) -> Result<(Dataset, Vec<u8>)> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(io(std::io::Error::other("not a regular file")));
    }
    // Room for a file of ordinary size up front; a huge one grows as it proves valid.
    let reserve = usize::try_from(meta.len().min(64 << 20)).unwrap_or(0);
    read_keeping(file, reserve, path, format)
}

/// [`read_keeping_bytes`] of the bytes `reader` yields.
fn read_keeping<R: Read>(
    reader: R,
    reserve: usize,
    path: &Path,
    format: Format,
) -> Result<(Dataset, Vec<u8>)> {
    let mut keeper = Keeper {
        inner: reader,
        bytes: Vec::with_capacity(reserve),
        line: 1,
        line_len: 0,
        problem: None,
    };
    match read_from(&mut keeper, path, format) {
        Ok(data) => Ok((data, keeper.bytes)),
        // The reader's own refusal, at the line it found, not the record csv was on.
        Err(e) => match keeper.problem {
            Some((line, msg)) => Err(csv_err(path, line, "row", msg)),
            None => Err(e),
        },
    }
}

/// A reader that keeps what it passes on and refuses, at the first, a NUL byte or a line
/// longer than [`MAX_LINE`]: neither is CSV text.
struct Keeper<R> {
    inner: R,
    bytes: Vec<u8>,
    /// 1-based line of the next byte.
    line: usize,
    /// Bytes of that line so far.
    line_len: usize,
    /// The refusal, once made: its line and message.
    problem: Option<(usize, String)>,
}

impl<R: Read> Read for Keeper<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.problem.is_none() {
            let n = self.inner.read(buf)?;
            for &b in &buf[..n] {
                match b {
                    b'\n' => {
                        self.line += 1;
                        self.line_len = 0;
                    }
                    0 => {
                        self.problem = Some((
                            self.line,
                            "holds a NUL byte: this is not CSV text (a binary file, or one \
                             padded with zeros?)"
                                .into(),
                        ));
                        break;
                    }
                    _ => {
                        self.line_len += 1;
                        if self.line_len > MAX_LINE {
                            self.problem = Some((
                                self.line,
                                format!("is longer than {} MiB; no row is", MAX_LINE >> 20),
                            ));
                            break;
                        }
                    }
                }
            }
            if self.problem.is_none() {
                self.bytes.extend_from_slice(&buf[..n]);
                return Ok(n);
            }
        }
        let msg = self.problem.as_ref().map_or("", |(_, m)| m.as_str());
        Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            msg.to_string(),
        ))
    }
}

/// Reads CSV text from `reader`; `path` only labels errors.
pub fn read_from<R: Read>(reader: R, path: &Path, format: Format) -> Result<Dataset> {
    let mut rdr = csv::ReaderBuilder::new()
        .flexible(false)
        .from_reader(reader);
    let headers = rdr
        .headers()
        .map_err(|e| csv_err(path, 1, "header", e.to_string()))?
        .clone();
    let cols = Columns::new(path, &headers, format)?;
    let mut p = Parser {
        path: path.to_path_buf(),
        format,
        cols,
        trajectories: Vec::new(),
        current: None,
    };
    for (i, rec) in rdr.records().enumerate() {
        let row = i + 2;
        let rec = rec.map_err(|e| csv_err(path, row, "row", e.to_string()))?;
        p.row(row, &rec)?;
    }
    p.finish()?;
    Ok(Dataset {
        domain: format.domain(),
        trajectories: p.trajectories,
    })
}

fn csv_err(path: &Path, row: usize, column: &str, msg: impl Into<String>) -> Error {
    Error::Csv {
        path: path.to_path_buf(),
        row,
        column: column.to_string(),
        msg: msg.into(),
    }
}

const SEPSIS_LEVELS: [&str; 6] = [
    "hr_state",
    "sysbp_state",
    "oxygen_state",
    "antibiotic_state",
    "vaso_state",
    "vent_state",
];
const SEPSIS_HIDDEN: [&str; 2] = ["glucose_state", "diabetes_idx"];
const TUTOR_FEATURES: [&str; 4] = ["pre", "anxiety", "thinking", "last_step"];
const TUTOR_PROBS: [&str; 3] = ["p_encourage", "p_hint", "p_guided_prompt"];

/// Column positions resolved from the header.
struct Columns {
    index: HashMap<String, usize>,
}

impl Columns {
    fn new(path: &Path, headers: &csv::StringRecord, format: Format) -> Result<Columns> {
        let index: HashMap<String, usize> = headers
            .iter()
            .enumerate()
            .map(|(i, h)| (h.to_string(), i))
            .collect();
        let c = Columns { index };
        for name in required(format) {
            if !c.index.contains_key(&name) {
                return Err(csv_err(path, 1, &name, "missing column"));
            }
        }
        Ok(c)
    }

    fn get<'r>(&self, rec: &'r csv::StringRecord, name: &str) -> &'r str {
        self.index
            .get(name)
            .and_then(|&i| rec.get(i))
            .unwrap_or("")
            .trim()
    }
}

fn required(format: Format) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    match format {
        Format::SsrSepsis | Format::SsrSepsisFull => {
            v.extend(["Trajectory", "State_id", "Reward", "Action_taken"].map(String::from));
            v.extend(SEPSIS_LEVELS.map(String::from));
            if format == Format::SsrSepsisFull {
                v.extend(SEPSIS_HIDDEN.map(String::from));
            }
            v.extend((0..8).map(|k| format!("beh_p_{k}")));
        }
        Format::SsrTutorbot => {
            v.extend(["user_id", "action", "reward"].map(String::from));
            v.extend(TUTOR_FEATURES.map(String::from));
            v.extend(TUTOR_PROBS.map(String::from));
        }
    }
    v
}

/// A trajectory being read: its id, the row it started on, its real steps.
struct Open {
    id: u32,
    first_row: usize,
    steps: Vec<Step>,
    /// Row of the first non-zero reward, which must be the last real row.
    reward_row: Option<usize>,
    /// Row of the terminal (`Action_taken = -1`) row, after which only padding may follow.
    ended_row: Option<usize>,
}

struct Parser {
    path: PathBuf,
    format: Format,
    cols: Columns,
    trajectories: Vec<Trajectory>,
    current: Option<Open>,
}

impl Parser {
    fn err(&self, row: usize, column: &str, msg: impl Into<String>) -> Error {
        csv_err(&self.path, row, column, msg)
    }

    fn num(&self, rec: &csv::StringRecord, row: usize, name: &str) -> Result<f64> {
        let s = self.cols.get(rec, name);
        let v: f64 = s
            .parse()
            .map_err(|_| self.err(row, name, format!("`{s}` is not a number")))?;
        if !v.is_finite() {
            return Err(self.err(row, name, format!("`{s}` is not finite")));
        }
        Ok(v)
    }

    /// An integer in `lo..hi` (written as an integer or an integral float).
    fn int(
        &self,
        rec: &csv::StringRecord,
        row: usize,
        name: &str,
        lo: i64,
        hi: i64,
    ) -> Result<i64> {
        let v = self.num(rec, row, name)?;
        if v.fract() != 0.0 || v < lo as f64 || v >= hi as f64 {
            return Err(self.err(
                row,
                name,
                format!("{v} is outside {lo}..{hi} or not an integer"),
            ));
        }
        Ok(v as i64)
    }

    fn probs(&self, rec: &csv::StringRecord, row: usize, names: &[String]) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(names.len());
        for n in names {
            let p = self.num(rec, row, n)?;
            if !(0.0..=1.0 + PROB_TOL).contains(&p) {
                return Err(self.err(row, n, format!("probability {p} outside [0, 1]")));
            }
            out.push(p);
        }
        let sum: f64 = out.iter().sum();
        if (sum - 1.0).abs() > PROB_TOL {
            return Err(self.err(
                row,
                &names.join("+"),
                format!("behaviour probabilities sum to {sum}"),
            ));
        }
        Ok(out)
    }

    fn row(&mut self, row: usize, rec: &csv::StringRecord) -> Result<()> {
        let (id_col, max_id) = match self.format {
            Format::SsrTutorbot => ("user_id", i64::from(u32::MAX)),
            _ => ("Trajectory", i64::from(u32::MAX)),
        };
        let id = self.int(rec, row, id_col, 0, max_id)? as u32;
        if self.current.as_ref().is_none_or(|c| c.id != id) {
            self.close()?;
            if self.trajectories.iter().any(|t| t.id == id) {
                return Err(self.err(row, id_col, format!("trajectory {id} is not contiguous")));
            }
            self.current = Some(Open {
                id,
                first_row: row,
                steps: Vec::new(),
                reward_row: None,
                ended_row: None,
            });
        }
        let step = match self.format {
            Format::SsrTutorbot => Some(self.tutor_step(rec, row)?),
            _ => self.sepsis_step(rec, row)?,
        };
        let Some(cur) = self.current.as_mut() else {
            unreachable!("a trajectory is open")
        };
        let Some(step) = step else {
            cur.ended_row.get_or_insert(row);
            return Ok(());
        };
        {
            if let Some(r) = cur.ended_row {
                let msg = format!("a real row follows the trajectory's terminal row {r}");
                return Err(csv_err(&self.path, row, "Action_taken", msg));
            }
            let reward = step.reward;
            if let Some(r) = cur.reward_row {
                let msg = format!("reward on row {r} is not on the trajectory's last real row");
                return Err(csv_err(&self.path, row, "Reward", msg));
            }
            if reward != 0.0 && self.format != Format::SsrTutorbot {
                cur.reward_row = Some(row);
            }
            cur.steps.push(step);
        }
        Ok(())
    }

    fn sepsis_step(&self, rec: &csv::StringRecord, row: usize) -> Result<Option<Step>> {
        let action = self.int(rec, row, "Action_taken", -1, 8)?;
        if action == -1 {
            return Ok(None);
        }
        let mut lv = [0u8; 6];
        for (k, name) in SEPSIS_LEVELS.iter().enumerate() {
            let hi = if k == 0 || k == 1 { 3 } else { 2 };
            lv[k] = self.int(rec, row, name, 0, hi)? as u8;
        }
        let [hr, bp, o2, abx, vaso, vent] = lv;
        let obs = hr as u32 * 48
            + bp as u32 * 16
            + o2 as u32 * 8
            + abx as u32 * 4
            + vaso as u32 * 2
            + vent as u32;
        let state_id = self.int(rec, row, "State_id", -1, 1440)?;
        let reward = self.num(rec, row, "Reward")?;
        if ![-1.0, 0.0, 1.0].contains(&reward) {
            return Err(self.err(
                row,
                "Reward",
                format!("sepsis reward {reward} is not -1, 0 or 1"),
            ));
        }
        let beh_names: Vec<String> = (0..8).map(|k| format!("beh_p_{k}")).collect();
        let behavior = self.probs(rec, row, &beh_names)?;
        self.logged_action_possible(&behavior, action as usize, row, &beh_names)?;
        let mut features: Vec<f64> = lv.iter().map(|&v| f64::from(v)).collect();
        let (obs, full_state) = if self.format == Format::SsrSepsisFull {
            let gl = self.int(rec, row, "glucose_state", 0, 5)? as u32;
            let diab = self.int(rec, row, "diabetes_idx", 0, 2)? as u32;
            features.push(f64::from(gl));
            features.push(f64::from(diab));
            let full = diab * 720
                + hr as u32 * 240
                + bp as u32 * 80
                + o2 as u32 * 40
                + gl * 8
                + abx as u32 * 4
                + vaso as u32 * 2
                + vent as u32;
            if state_id != i64::from(full) {
                return Err(self.err(
                    row,
                    "State_id",
                    format!("{state_id} does not match the state columns (full index {full})"),
                ));
            }
            (full, Some(full))
        } else {
            // The authors' POMDP files carry the full index; accept an observation index too.
            let full = u32::try_from(state_id)
                .ok()
                .filter(|&f| full_to_obs(f) == obs);
            if full.is_none() && state_id != i64::from(obs) {
                return Err(self.err(
                    row,
                    "State_id",
                    format!("{state_id} does not match the state columns (observation {obs})"),
                ));
            }
            (obs, full)
        };
        Ok(Some(Step {
            obs,
            features,
            action: action as u32,
            reward,
            behavior,
            full_state,
        }))
    }

    fn tutor_step(&self, rec: &csv::StringRecord, row: usize) -> Result<Step> {
        let mut features = Vec::with_capacity(4);
        for name in TUTOR_FEATURES {
            features.push(self.num(rec, row, name)?);
        }
        if !(0.0..=8.0).contains(&features[0]) {
            return Err(self.err(row, "pre", format!("{} outside 0..=8", features[0])));
        }
        if features[3] != 0.0 && features[3] != 1.0 {
            return Err(self.err(row, "last_step", format!("{} is not 0 or 1", features[3])));
        }
        let action = self.int(rec, row, "action", 0, 3)? as u32;
        let reward = self.num(rec, row, "reward")?;
        let names: Vec<String> = TUTOR_PROBS.iter().map(|s| s.to_string()).collect();
        let behavior = self.probs(rec, row, &names)?;
        self.logged_action_possible(&behavior, action as usize, row, &names)?;
        Ok(Step {
            obs: 0,
            features,
            action,
            reward,
            behavior,
            full_state: None,
        })
    }

    /// A logged action the behaviour policy could not take makes every importance weight
    /// of its trajectory undefined: refuse the row.
    fn logged_action_possible(
        &self,
        behavior: &[f64],
        action: usize,
        row: usize,
        names: &[String],
    ) -> Result<()> {
        match behavior.get(action) {
            Some(&p) if p > 0.0 => Ok(()),
            _ => Err(self.err(
                row,
                names.get(action).map(String::as_str).unwrap_or("action"),
                format!(
                    "the logged action {action} has behaviour probability 0, so importance weights are undefined"
                ),
            )),
        }
    }

    fn close(&mut self) -> Result<()> {
        if let Some(cur) = self.current.take() {
            if cur.steps.is_empty() {
                return Err(self.err(
                    cur.first_row,
                    "Action_taken",
                    format!("trajectory {} has no real rows", cur.id),
                ));
            }
            self.trajectories.push(Trajectory {
                id: cur.id,
                steps: cur.steps,
            });
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        self.close()?;
        if self.trajectories.is_empty() {
            return Err(self.err(1, "file", "no trajectories"));
        }
        Ok(())
    }
}

fn full_to_obs(full: u32) -> u32 {
    let (hr, bp, o2) = (full / 240 % 3, full / 80 % 3, full / 40 % 2);
    hr * 48 + bp * 16 + o2 * 8 + full % 8
}

/// Writes `data` to a file in `format`.
pub fn write(path: &Path, data: &Dataset, format: Format) -> Result<()> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    write_to(&mut w, data, format)?;
    w.flush().map_err(io)
}

/// Writes `data` as CSV text to `out`. Sepsis trajectories get `max(21, len + 1)` rows:
/// the real rows, then padding rows (`State_id = -1`, `Action_taken = -1`, the last
/// state's levels, behaviour `-1`).
pub fn write_to<W: Write>(out: W, data: &Dataset, format: Format) -> Result<()> {
    if data.domain != format.domain() {
        return Err(Error::Data(format!(
            "cannot write {} data as {}",
            data.domain.name(),
            format.name()
        )));
    }
    let mut w = csv::Writer::from_writer(out);
    let e = |err: csv::Error| Error::Data(format!("writing csv: {err}"));
    match format {
        Format::SsrTutorbot => {
            let mut header: Vec<&str> = vec!["user_id"];
            header.extend(TUTOR_FEATURES);
            header.extend(["action", "reward"]);
            header.extend(TUTOR_PROBS);
            w.write_record(&header).map_err(e)?;
            for t in &data.trajectories {
                for s in &t.steps {
                    check_step(s, 4, 3)?;
                    let mut rec = vec![t.id.to_string()];
                    rec.extend(s.features.iter().map(|v| v.to_string()));
                    rec.push(s.action.to_string());
                    rec.push(s.reward.to_string());
                    rec.extend(s.behavior.iter().map(|v| v.to_string()));
                    w.write_record(&rec).map_err(e)?;
                }
            }
        }
        Format::SsrSepsis | Format::SsrSepsisFull => {
            let full = format == Format::SsrSepsisFull;
            let mut header: Vec<String> = [
                "",
                "Trajectory",
                "State_id",
                "hr_state",
                "sysbp_state",
                "oxygen_state",
            ]
            .map(String::from)
            .to_vec();
            if full {
                header.extend(SEPSIS_HIDDEN.map(String::from));
            }
            header.extend(
                [
                    "antibiotic_state",
                    "vaso_state",
                    "vent_state",
                    "Reward",
                    "Action_taken",
                ]
                .map(String::from),
            );
            header.extend((0..8).map(|k| format!("beh_p_{k}")));
            header.push("difficulty".into());
            w.write_record(&header).map_err(e)?;
            let n_feat = if full { 8 } else { 6 };
            let mut line = 0usize;
            for t in &data.trajectories {
                let n_rows = SEPSIS_ROWS.max(t.steps.len() + 1);
                for r in 0..n_rows {
                    let real = t.steps.get(r);
                    let s = real
                        .or(t.steps.last())
                        .ok_or_else(|| Error::Data(format!("trajectory {} is empty", t.id)))?;
                    check_step(s, n_feat, 8)?;
                    let lv = |k: usize| format!("{}", s.features[k] as i64);
                    let state_id = match real {
                        None => "-1".to_string(),
                        Some(s) if full => s.obs.to_string(),
                        Some(s) => s.full_state.unwrap_or(s.obs).to_string(),
                    };
                    let mut rec = vec![
                        line.to_string(),
                        t.id.to_string(),
                        state_id,
                        lv(0),
                        lv(1),
                        lv(2),
                    ];
                    if full {
                        rec.push(lv(6));
                        rec.push(lv(7));
                    }
                    rec.extend([lv(3), lv(4), lv(5)]);
                    match real {
                        Some(s) => {
                            rec.push(s.reward.to_string());
                            rec.push(s.action.to_string());
                            rec.extend(s.behavior.iter().map(|v| v.to_string()));
                        }
                        None => {
                            rec.push("0".into());
                            rec.push("-1".into());
                            rec.extend(std::iter::repeat_n("-1".to_string(), 8));
                        }
                    }
                    rec.push(String::new());
                    w.write_record(&rec).map_err(e)?;
                    line += 1;
                }
            }
        }
    }
    w.flush()
        .map_err(|err| Error::Data(format!("writing csv: {err}")))
}

fn check_step(s: &Step, n_features: usize, n_actions: usize) -> Result<()> {
    if s.features.len() != n_features || s.behavior.len() != n_actions {
        return Err(Error::ShapeMismatch {
            what: "step features/behaviour",
            expected: format!("{n_features} features, {n_actions} probabilities"),
            got: format!(
                "{} features, {} probabilities",
                s.features.len(),
                s.behavior.len()
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::stats::DatasetStats;
    use crate::testutil::ssr_data;

    fn err_of(text: &str, format: Format) -> Error {
        read_from(text.as_bytes(), Path::new("t.csv"), format).unwrap_err()
    }

    const HEAD: &str = ",Trajectory,State_id,hr_state,sysbp_state,oxygen_state,antibiotic_state,vaso_state,vent_state,Reward,Action_taken,beh_p_0,beh_p_1,beh_p_2,beh_p_3,beh_p_4,beh_p_5,beh_p_6,beh_p_7,difficulty";
    const P: &str = "0.125,0.125,0.125,0.125,0.125,0.125,0.125,0.125";

    #[test]
    fn shipped_files_import_with_facts_stats() {
        let Some(dir) = ssr_data("shipped_files_import_with_facts_stats") else {
            return;
        };
        for (file, format, n, transitions, death, disch) in [
            (
                "marginalized_sepsis_200_w_noise_05.csv",
                Format::SsrSepsis,
                200,
                2571,
                0.335,
                0.230,
            ),
            (
                "marginalized_sepsis_1000_w_noise_05.csv",
                Format::SsrSepsis,
                1000,
                12890,
                0.337,
                0.232,
            ),
            (
                "marginalized_sepsis_1000_w_noise_05_full_states.csv",
                Format::SsrSepsisFull,
                1000,
                12890,
                0.337,
                0.232,
            ),
        ] {
            let d = read(&dir.join(file), format).unwrap();
            let st = DatasetStats::of(&d);
            println!("{file}: {st}");
            assert_eq!(st.trajectories, n);
            assert_eq!(st.transitions, transitions);
            assert!((st.death_rate.unwrap() - death).abs() < 5e-4);
            assert!((st.discharge_rate.unwrap() - disch).abs() < 5e-4);
            assert!((st.mean_return + 0.105).abs() < 5e-4);
            assert!(
                d.trajectories
                    .iter()
                    .flat_map(|t| &t.steps)
                    .all(|s| s.full_state.is_some())
            );
        }
        let pomdp = read(
            &dir.join("marginalized_sepsis_1000_w_noise_05.csv"),
            Format::SsrSepsis,
        )
        .unwrap();
        let full = read(
            &dir.join("marginalized_sepsis_1000_w_noise_05_full_states.csv"),
            Format::SsrSepsisFull,
        )
        .unwrap();
        for (a, b) in pomdp.trajectories.iter().zip(&full.trajectories) {
            for (x, y) in a.steps.iter().zip(&b.steps) {
                assert_eq!(x.full_state, y.full_state);
                assert_eq!(x.features[..], y.features[..6]);
            }
        }
        let t = read(&dir.join("student_200_rand.csv"), Format::SsrTutorbot).unwrap();
        let st = DatasetStats::of(&t);
        println!("tutorbot: {st}");
        assert_eq!((st.trajectories, st.transitions), (200, 987));
        assert_eq!((st.min_length, st.max_length), (2, 8));
        assert!((st.mean_return - 1.246).abs() < 5e-4);
    }

    #[test]
    fn written_samples_read_back_unchanged() {
        for (domain, format) in [
            (DomainKind::SepsisPomdp, Format::SsrSepsis),
            (DomainKind::SepsisMdp, Format::SsrSepsisFull),
        ] {
            let p = crate::sim::sepsis::pomdp_behavior(0.05);
            let d = crate::sim::sepsis::generate(domain, &p, 40, 9).unwrap();
            let mut buf = Vec::new();
            write_to(&mut buf, &d, format).unwrap();
            let text = String::from_utf8(buf.clone()).unwrap();
            assert_eq!(text.lines().count(), 1 + 40 * 21);
            let back = read_from(buf.as_slice(), Path::new("mem"), format).unwrap();
            assert_eq!(back, d);
        }
        let d =
            crate::sim::tutorbot::generate(&crate::sim::tutorbot::uniform_policy(), 30, 4).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        write(&path, &d, Format::SsrTutorbot).unwrap();
        assert_eq!(read(&path, Format::SsrTutorbot).unwrap(), d);
    }

    #[test]
    fn malformed_files_name_row_and_column() {
        let missing = HEAD.replace(",vent_state", "");
        match err_of(&format!("{missing}\n"), Format::SsrSepsis) {
            Error::Csv { row, column, .. } => assert_eq!((row, column.as_str()), (1, "vent_state")),
            e => panic!("{e}"),
        }
        let bad_sum = format!(
            "{HEAD}\n0,0,136,0,1,1,0,0,0,0.0,2,0.5,0.125,0.125,0.125,0.125,0.125,0.125,0.125,\n"
        );
        match err_of(&bad_sum, Format::SsrSepsis) {
            Error::Csv { row, msg, .. } => {
                assert_eq!(row, 2);
                assert!(msg.contains("sum"), "{msg}");
            }
            e => panic!("{e}"),
        }
        let bad_level = format!("{HEAD}\n0,0,136,3,1,1,0,0,0,0.0,2,{P},\n");
        match err_of(&bad_level, Format::SsrSepsis) {
            Error::Csv { row, column, .. } => assert_eq!((row, column.as_str()), (2, "hr_state")),
            e => panic!("{e}"),
        }
        let no_real =
            format!("{HEAD}\n0,0,136,0,1,1,0,0,0,0.0,2,{P},\n1,1,-1,0,1,1,0,0,0,0.0,-1,{P},\n");
        match err_of(&no_real, Format::SsrSepsis) {
            Error::Csv { row, msg, .. } => {
                assert_eq!(row, 3);
                assert!(msg.contains("no real rows"), "{msg}");
            }
            e => panic!("{e}"),
        }
        let early_reward =
            format!("{HEAD}\n0,0,136,0,1,1,0,0,0,1.0,2,{P},\n1,0,137,0,1,1,0,0,1,0.0,2,{P},\n");
        match err_of(&early_reward, Format::SsrSepsis) {
            Error::Csv { row, column, .. } => assert_eq!((row, column.as_str()), (3, "Reward")),
            e => panic!("{e}"),
        }
        let bad_id = format!("{HEAD}\n0,0,999,0,1,1,0,0,0,0.0,2,{P},\n");
        assert!(matches!(
            err_of(&bad_id, Format::SsrSepsis),
            Error::Csv { .. }
        ));
        let good = format!(
            "{HEAD}\n0,0,136,0,1,1,0,0,0,0.0,2,{P},\n1,0,137,0,1,1,0,0,1,-1.0,2,{P},\n2,0,-1,0,1,1,0,0,1,0.0,-1,{P},\n"
        );
        let d = read_from(good.as_bytes(), Path::new("t"), Format::SsrSepsis).unwrap();
        assert_eq!(d.trajectories[0].steps.len(), 2);
        assert_eq!(d.trajectories[0].ret(), -1.0);
        assert_eq!(d.trajectories[0].steps[0].obs, 24);
    }

    /// Yields `head`, then `fill` without end, counting what was pulled.
    struct Endless<'a> {
        head: &'a [u8],
        fill: u8,
        pulled: &'a std::cell::Cell<usize>,
    }

    impl Read for Endless<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = if self.head.is_empty() {
                buf.fill(self.fill);
                buf.len()
            } else {
                let n = self.head.len().min(buf.len());
                buf[..n].copy_from_slice(&self.head[..n]);
                self.head = &self.head[n..];
                n
            };
            self.pulled.set(self.pulled.get() + n);
            Ok(n)
        }
    }

    /// Issue 26: a header then 2 GiB of NUL bytes was read whole before parsing (and
    /// aborted on the allocation). Streamed, a bad file is refused at its first bad line
    /// with little of it read.
    #[test]
    fn an_endless_bad_file_is_refused_at_its_first_bad_line() {
        let head = format!("{HEAD}\n0,0,136,0,1,1,0,0,0,0.0,2,{P},\n");
        for (fill, line, needle) in [(0u8, 3, "NUL byte"), (b'7', 3, "longer than 1 MiB")] {
            let pulled = std::cell::Cell::new(0);
            let reader = Endless {
                head: head.as_bytes(),
                fill,
                pulled: &pulled,
            };
            match read_keeping(reader, 0, Path::new("t.csv"), Format::SsrSepsis) {
                Err(Error::Csv { row, msg, .. }) => {
                    assert_eq!(row, line, "{msg}");
                    assert!(msg.contains(needle), "{msg}");
                }
                other => panic!("{other:?}"),
            }
            assert!(
                pulled.get() < MAX_LINE + (1 << 20),
                "read {} bytes",
                pulled.get()
            );
        }
        // A bad row stops the read too, however much follows it.
        let pulled = std::cell::Cell::new(0);
        let bad = format!("{HEAD}\n0,0,136,3,1,1,0,0,0,0.0,2,{P},\n");
        let reader = Endless {
            head: bad.as_bytes(),
            fill: b'\n',
            pulled: &pulled,
        };
        let e = read_keeping(reader, 0, Path::new("t.csv"), Format::SsrSepsis).unwrap_err();
        assert!(matches!(e, Error::Csv { row: 2, .. }), "{e}");
        assert!(pulled.get() < 1 << 20, "read {} bytes", pulled.get());
    }

    #[test]
    fn a_valid_file_is_kept_byte_for_byte() {
        let good = format!(
            "{HEAD}\r\n0,0,136,0,1,1,0,0,0,0.0,2,{P},\r\n1,0,137,0,1,1,0,0,1,-1.0,2,{P},\n2,0,-1,0,1,1,0,0,1,0.0,-1,{P},"
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.csv");
        std::fs::write(&path, &good).unwrap();
        let (d, bytes) = read_keeping_bytes(&path, Format::SsrSepsis).unwrap();
        assert_eq!(bytes, good.as_bytes());
        assert_eq!(
            d,
            read_from(good.as_bytes(), &path, Format::SsrSepsis).unwrap()
        );
        assert!(matches!(
            read_keeping_bytes(dir.path(), Format::SsrSepsis),
            Err(Error::Io { .. })
        ));
    }
}
