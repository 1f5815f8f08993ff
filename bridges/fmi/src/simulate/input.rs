//! Input signals of `trocar fmu simulate --input`: a CSV table, read and
//! interpolated as FMPy's `Input` does.

use std::path::Path;

use super::isclose;
use crate::{Error, Result};

/// A table of input signals: a time column and one column per input, as
/// read from a CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct InputTable {
    /// Column names (without `time`).
    pub names: Vec<String>,
    /// Times, non-decreasing.
    pub time: Vec<f64>,
    /// `columns[j][i]`: column j at `time[i]`.
    pub columns: Vec<Vec<f64>>,
}

impl InputTable {
    /// Reads a CSV with a header (names may be quoted) whose first column is
    /// `time`; values are numbers (`true`/`false` are read as 1/0).
    ///
    /// # Errors
    /// An unreadable file, no `time` column first, a row of the wrong length
    /// or a value that is not a number (with its line), time going back.
    pub fn read_csv(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let bad = |line: usize, m: String| Error::Io {
            path: path.to_path_buf(),
            message: format!("line {line}: {m}"),
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines
            .next()
            .ok_or_else(|| bad(1, "the file is empty".into()))?;
        let names: Vec<String> = header
            .split(',')
            .map(|s| s.trim().trim_matches('"').to_string())
            .collect();
        if names.first().map(String::as_str) != Some("time") {
            return Err(bad(
                1,
                format!("the first column must be \"time\", not {:?}", names.first()),
            ));
        }
        let mut time = Vec::new();
        let mut columns = vec![Vec::new(); names.len() - 1];
        for (i, line) in lines {
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != names.len() {
                return Err(bad(
                    i + 1,
                    format!("{} values for {} columns", cells.len(), names.len()),
                ));
            }
            for (j, c) in cells.iter().enumerate() {
                let v = match *c {
                    "true" | "True" => 1.0,
                    "false" | "False" => 0.0,
                    c => c.parse::<f64>().map_err(|_| {
                        bad(
                            i + 1,
                            format!("column \"{}\": {c:?} is not a number", names[j]),
                        )
                    })?,
                };
                if j == 0 {
                    if let Some(&prev) = time.last()
                        && v < prev
                    {
                        return Err(bad(i + 1, format!("time goes back from {prev} to {v}")));
                    }
                    time.push(v);
                } else {
                    columns[j - 1].push(v);
                }
            }
        }
        if time.is_empty() {
            return Err(bad(2, "no rows".into()));
        }
        Ok(Self {
            names: names[1..].to_vec(),
            time,
            columns,
        })
    }

    /// Column `j` at `t`: FMPy's rule. Before the first row the first
    /// value, after the last the last; continuous signals linearly
    /// interpolated (`w0·v0 + w1·v1`, the value after an event where a time
    /// repeats); discrete ones hold the row at or before `t`.
    #[must_use]
    pub fn value(&self, j: usize, t: f64, discrete: bool) -> f64 {
        self.value_at(j, t, discrete, true)
    }

    /// Column `j` at `t` as FMPy's `Input.interpolate`: with `after_event`
    /// false, at a row's time a discrete signal still holds the row before
    /// and a repeated time gives its first value.
    #[must_use]
    pub fn value_at(&self, j: usize, t: f64, discrete: bool, after_event: bool) -> f64 {
        let (ts, col) = (&self.time, &self.columns[j]);
        if ts.len() < 2 {
            return col[0];
        }
        // First index with ts[i] >= t (numpy's searchsorted, side left).
        let i0 = ts.partition_point(|&x| x < t);
        if i0 == 0 {
            return col[0];
        }
        if i0 == ts.len() {
            return col[ts.len() - 1];
        }
        if discrete {
            let mut i = i0 - 1;
            while after_event && i + 1 < ts.len() && (ts[i + 1] < t || isclose(t, ts[i + 1])) {
                i += 1;
            }
            return col[i];
        }
        if isclose(t, ts[i0]) && i0 < ts.len() - 1 && isclose(ts[i0], ts[i0 + 1]) {
            let mut i = i0;
            while after_event && i < ts.len() - 1 && isclose(ts[i], ts[i + 1]) {
                i += 1;
            }
            return col[i];
        }
        let (a, b) = (i0 - 1, i0);
        let w0 = (ts[b] - t) / (ts[b] - ts[a]);
        let w1 = 1.0 - w0;
        w0 * col[a] + w1 * col[b]
    }
}
