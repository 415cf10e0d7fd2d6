//! `OUT/results.csv`: one row per point, in point order: `point`, one column per swept key
//! (named exactly as the key), `status` (`ok` or `failed`), `error` (why a point failed, or
//! that it has not run), then the sweep's `columns`.
//!
//! Cells are written as the JSON of the summary has them (`serde_json`'s own formatting of
//! numbers: `30.0` stays `30.0`, integers stay integers), strings bare, lists and tables as
//! compact JSON, a missing key or a `null` as an empty cell, an error on one line; swept values go through the same
//! conversion, so the same point gives the same row wherever it ran. Quoting is the `csv`
//! crate's.

use std::path::PathBuf;

use serde_json::Value;

use super::exec::read_json;
use super::{Sweep, SweepError};

/// The columns every table has besides the swept keys and the sweep's `columns`.
pub const FIXED_COLUMNS: [&str; 3] = ["point", "status", "error"];

/// What the table says.
#[derive(Debug, Clone, Default)]
pub struct TableReport {
    pub path: PathBuf,
    pub ok: usize,
    pub failed: usize,
    /// Columns that no successful point's summary has (a typo, or a key of the other command).
    pub unknown_columns: Vec<String>,
}

/// A summary value at a dotted key (numeric segments index lists: `epochs.1.rate_hz`).
pub fn lookup<'v>(value: &'v Value, key: &str) -> Option<&'v Value> {
    key.split('.').try_fold(value, |v, seg| match v {
        Value::Array(a) => seg.parse::<usize>().ok().and_then(|i| a.get(i)),
        v => v.get(seg),
    })
}

/// A cell as the summary writes the value.
pub fn cell(value: Option<&Value>) -> String {
    match value {
        None | Some(Value::Null) => String::new(),
        Some(Value::String(s)) => s.clone(),
        Some(v) => v.to_string(),
    }
}

/// A message on one line (validation errors list their keys on lines of their own).
fn one_line(message: &str) -> String {
    let parts: Vec<&str> = message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    parts.join(" ")
}

/// Write `OUT/results.csv` (atomically) from whatever points are done.
pub fn write_table(sweep: &Sweep) -> Result<TableReport, SweepError> {
    let path = sweep.out.join("results.csv");
    std::fs::create_dir_all(&sweep.out).map_err(|error| SweepError::Io {
        what: "cannot create",
        path: sweep.out.clone(),
        error,
    })?;
    let mut report = TableReport {
        path: path.clone(),
        ..Default::default()
    };
    let mut seen = vec![false; sweep.columns.len()];
    let mut rows = Vec::with_capacity(sweep.points.len());
    for point in &sweep.points {
        let dir = sweep.point_dir(point.index);
        let mut row = vec![point.index.to_string()];
        row.extend(point.values.iter().map(|v| {
            let json = v.as_ref().and_then(|v| serde_json::to_value(v).ok());
            cell(json.as_ref())
        }));
        let summary = super::exec::is_done(sweep, point)
            .then(|| read_json(&dir.join("summary.json")))
            .flatten();
        match summary {
            Some(s) => {
                report.ok += 1;
                row.extend(["ok".to_string(), String::new()]);
                for (i, c) in sweep.columns.iter().enumerate() {
                    let v = lookup(&s, c);
                    seen[i] |= v.is_some();
                    row.push(cell(v));
                }
            }
            None => {
                report.failed += 1;
                let error = read_json(&dir.join("failed.json"))
                    .and_then(|f| f.get("error").and_then(Value::as_str).map(str::to_string))
                    .unwrap_or_else(|| {
                        "not done: no complete summary.json (not run yet, or stopped)".into()
                    });
                row.extend(["failed".to_string(), one_line(&error)]);
                row.extend(sweep.columns.iter().map(|_| String::new()));
            }
        }
        rows.push(row);
    }
    if report.ok > 0 {
        report.unknown_columns = sweep
            .columns
            .iter()
            .zip(&seen)
            .filter(|(_, s)| !**s)
            .map(|(c, _)| c.clone())
            .collect();
    }
    let csv_err = |error| SweepError::Csv {
        path: path.clone(),
        error,
    };
    crate::files::write_atomically(&path, |w| {
        let mut out = csv::Writer::from_writer(w);
        let mut header = vec!["point".to_string()];
        header.extend(sweep.keys.iter().cloned());
        header.extend(["status".to_string(), "error".to_string()]);
        header.extend(sweep.columns.iter().cloned());
        out.write_record(&header)?;
        for row in &rows {
            out.write_record(row)?;
        }
        out.flush()?;
        Ok::<(), csv::Error>(())
    })
    .map_err(csv_err)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_keep_the_summary_s_numbers() {
        let v: Value = serde_json::from_str(
            r#"{"a": 30.0, "b": 7, "c": {"d": [1, 2.5]}, "s": "cpu", "n": null}"#,
        )
        .unwrap();
        assert_eq!(cell(lookup(&v, "a")), "30.0");
        assert_eq!(cell(lookup(&v, "b")), "7");
        assert_eq!(cell(lookup(&v, "c.d.1")), "2.5");
        assert_eq!(cell(lookup(&v, "c.d")), "[1,2.5]");
        assert_eq!(cell(lookup(&v, "s")), "cpu");
        assert_eq!(cell(lookup(&v, "n")), "");
        assert_eq!(cell(lookup(&v, "missing")), "");
    }
}
