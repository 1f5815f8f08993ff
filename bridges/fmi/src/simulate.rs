//! Co-simulating one FMU on its own (`trocar fmu simulate`), with FMPy's
//! algorithm so that the two tools' results can be diffed: the same start
//! values at the same moments, inputs interpolated the same way, the
//! communication points `t_n = t_0 + n·h` (never accumulated), and a CSV in
//! FMPy's layout (`"time"` and every output; reals, then integers, then
//! Booleans; strings are not recorded).

use std::fmt::Write as _;
use std::path::Path;

use crate::model::{Causality, FmiVersion, Value, VarType, Variability, Variable};
use crate::{Error, Fmu, Result, StepOutcome};

mod defaults;
pub use defaults::{auto_interval, default_interval};

/// What to simulate.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Start time (default: the default experiment's, else 0).
    pub start: Option<f64>,
    /// Stop time (default: the default experiment's, else start + 1).
    pub stop: Option<f64>,
    /// Communication step (default: the FMU's fixed internal step or the
    /// default experiment's step, doubled until at most 1000 steps).
    pub step: Option<f64>,
    /// Start values by name, as text (parsed by each variable's type).
    pub set: Vec<(String, String)>,
    /// Input signals.
    pub input: Option<InputTable>,
    /// Relative tolerance passed to the FMU (default: none).
    pub tolerance: Option<f64>,
}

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
            while i + 1 < ts.len() && (ts[i + 1] < t || isclose(t, ts[i + 1])) {
                i += 1;
            }
            return col[i];
        }
        if isclose(t, ts[i0]) && i0 < ts.len() - 1 && isclose(ts[i0], ts[i0 + 1]) {
            let mut i = i0;
            while i < ts.len() - 1 && isclose(ts[i], ts[i + 1]) {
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

/// Python's `math.isclose` with its defaults (relative 1e-9, absolute 0).
#[must_use]
pub fn isclose(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// A simulation's recorded result.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// The recorded variables (outputs, in FMPy's column order).
    pub names: Vec<String>,
    /// Their types.
    pub types: Vec<VarType>,
    /// Rows: time, then one value per name.
    pub rows: Vec<(f64, Vec<Value>)>,
    /// Why the run ended early, if it did (the FMU terminated, or failed:
    /// then `error` says how).
    pub terminated_at: Option<f64>,
    /// The FMU's failure, if it failed mid-run (the rows are those before).
    pub error: Option<String>,
    /// Steps done.
    pub steps: u64,
}

/// The outputs FMPy records, in its column order for `version`.
fn recorded(fmu: &Fmu) -> Vec<Variable> {
    let outs: Vec<&Variable> = fmu
        .model
        .variables
        .iter()
        .filter(|v| v.causality == Causality::Output && v.name != "time")
        .collect();
    let order: &[VarType] = match fmu.model.fmi_version {
        FmiVersion::V2 => &[VarType::Real, VarType::Integer, VarType::Boolean],
        FmiVersion::V3 => &[
            VarType::Real,
            VarType::Integer,
            VarType::Int64,
            VarType::Boolean,
        ],
    };
    order
        .iter()
        .flat_map(|t| {
            outs.iter()
                .filter(move |v| v.ty == *t)
                .map(|v| (*v).clone())
        })
        .collect()
}

/// Runs `fmu` (loaded) with `opts`. `progress` is called about every 10 %
/// with the fraction done.
///
/// # Errors
/// A bad option (unknown `--set` name, a value of the wrong type, a step
/// that is not positive), or a failure before the first step. A failure
/// during the run is returned inside the result (`error`) with the rows
/// recorded until then.
pub fn simulate(fmu: &Fmu, opts: &Options, progress: &mut dyn FnMut(f64)) -> Result<SimResult> {
    let md = &fmu.model;
    let cs = md
        .co_simulation
        .as_ref()
        .ok_or_else(|| Error::NoCoSimulation {
            model: md.model_name.clone(),
            me: md.model_exchange.is_some(),
        })?;
    let exp = md.default_experiment;
    let start = opts.start.or(exp.start_time).unwrap_or(0.0);
    let stop = opts.stop.or(exp.stop_time).unwrap_or(start + 1.0);
    if !(start.is_finite() && stop.is_finite() && stop >= start) {
        return Err(Error::Value(format!(
            "start {start} and stop {stop}: need finite start ≤ stop"
        )));
    }
    let step = match opts.step {
        Some(h) => h,
        None => default_interval(cs.fixed_internal_step_size.or(exp.step_size), stop - start),
    };
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::Value(format!(
            "step {step}: must be a positive number of seconds"
        )));
    }
    // Resolve everything before instantiating: a bad name changes nothing.
    let mut starts = Vec::new();
    for (name, text) in &opts.set {
        let var = md.require(name)?;
        let value = crate::model::parse_value(var.ty, text)
            .map_err(|e| Error::Value(format!("--set {name}={text}: {e}")))?;
        if var.variability == Variability::Constant {
            return Err(Error::Value(format!(
                "--set {name}: the variable is a constant"
            )));
        }
        if !(var.settable_in_instantiated() || var.settable_in_initialization()) {
            return Err(Error::Value(format!(
                "--set {name}: the variable cannot be set (it is {} {}{}); set parameters or inputs",
                format!("{:?}", var.variability).to_lowercase(),
                format!("{:?}", var.causality).to_lowercase(),
                var.initial
                    .map(|i| format!(", initial {}", format!("{i:?}").to_lowercase()))
                    .unwrap_or_default()
            )));
        }
        starts.push((var.clone(), value));
    }
    let mut inputs = Vec::new();
    if let Some(table) = &opts.input {
        for (j, name) in table.names.iter().enumerate() {
            let Some(var) = md.variable(name) else {
                tracing::warn!(
                    "input column \"{name}\" is not a variable of {}; ignored",
                    md.model_name
                );
                continue;
            };
            if var.causality != Causality::Input && var.variability != Variability::Tunable {
                tracing::warn!(
                    "input column \"{name}\" is not an input of {}; ignored",
                    md.model_name
                );
                continue;
            }
            if matches!(var.ty, VarType::String | VarType::Unsupported(_)) {
                return Err(Error::Value(format!(
                    "input column \"{name}\": variables of type {} cannot be read from a CSV",
                    var.ty.name(md.fmi_version)
                )));
            }
            let discrete = var.ty != VarType::Real
                || matches!(
                    var.variability,
                    Variability::Discrete | Variability::Tunable
                );
            inputs.push((j, var.clone(), discrete));
        }
        for v in md
            .variables
            .iter()
            .filter(|v| v.causality == Causality::Input)
        {
            if !table.names.contains(&v.name) {
                tracing::warn!("missing input for variable \"{}\"", v.name);
            }
        }
    }
    let record = recorded(fmu);
    let version = md.fmi_version;
    let mut inst = fmu.instantiate(&md.model_name)?;
    let apply_inputs = |inst: &mut crate::Instance, t: f64| -> Result<()> {
        if let Some(table) = &opts.input {
            for (j, var, discrete) in &inputs {
                let x = table.value(*j, t, *discrete);
                #[allow(
                    clippy::cast_possible_truncation,
                    reason = "FMPy casts the same way (C conversion)"
                )]
                let value = match var.ty {
                    VarType::Real => Value::Real(x),
                    // FMI 2.0 Booleans are C ints (FMPy truncates first),
                    // FMI 3.0 ones C bools.
                    VarType::Boolean if version == FmiVersion::V2 => Value::Boolean(x as i64 != 0),
                    VarType::Boolean => Value::Boolean(x != 0.0),
                    _ => Value::Integer(x as i64),
                };
                inst.set(var, &value)?;
            }
        }
        Ok(())
    };
    let mut pending = Vec::new();
    for (var, value) in starts {
        if var.settable_in_instantiated() {
            inst.set(&var, &value)?;
        } else {
            pending.push((var, value));
        }
    }
    inst.enter_initialization(opts.tolerance, start, Some(stop))?;
    for (var, value) in &pending {
        inst.set(var, value)?;
    }
    apply_inputs(&mut inst, start)?;
    inst.exit_initialization()?;

    let sample = |inst: &mut crate::Instance, t: f64| -> Result<(f64, Vec<Value>)> {
        let mut row = Vec::with_capacity(record.len());
        for v in &record {
            row.push(inst.get(v)?);
        }
        Ok((t, row))
    };
    let mut out = SimResult {
        names: record.iter().map(|v| v.name.clone()).collect(),
        types: record.iter().map(|v| v.ty).collect(),
        rows: vec![sample(&mut inst, start)?],
        terminated_at: None,
        error: None,
        steps: 0,
    };
    // FMPy's input events: repeated times, and where a discrete input's
    // value changes; a variable-step FMU is stepped to them.
    let mut events: Vec<f64> = Vec::new();
    if let Some(table) = &opts.input {
        for w in table.time.windows(2) {
            if w[1] == w[0] {
                events.push(w[0]);
            }
        }
        for (j, var, _) in &inputs {
            if matches!(
                var.variability,
                Variability::Discrete | Variability::Tunable
            ) {
                let col = &table.columns[*j];
                for i in 1..col.len() {
                    if col[i] != col[i - 1] {
                        events.push(table.time[i]);
                    }
                }
            }
        }
        events.sort_by(f64::total_cmp);
        events.dedup();
    }
    let next_event = |t: f64| {
        events
            .iter()
            .copied()
            .find(|&e| e > t && !isclose(e, t))
            .unwrap_or(f64::INFINITY)
    };
    let mut time = start;
    let mut n: u64 = 0;
    let mut next_report = 0.1;
    loop {
        if time > stop || isclose(time, stop) {
            break;
        }
        #[allow(
            clippy::cast_precision_loss,
            reason = "step counts stay far below 2^52"
        )]
        let next_regular = start + (n + 1) as f64 * step;
        let mut next = next_regular;
        let event = next_event(time);
        if cs.can_handle_variable_step && next > event && !isclose(next, event) {
            next = event;
        }
        if next > stop && !isclose(next, stop) {
            if cs.can_handle_variable_step {
                next = stop;
            } else {
                break;
            }
        }
        let h = next - time;
        if let Err(e) = apply_inputs(&mut inst, time) {
            out.error = Some(e.to_string());
            break;
        }
        match inst.do_step(time, h) {
            Ok(StepOutcome::Completed) => time = next,
            Ok(StepOutcome::Terminated {
                last_successful_time,
            }) => {
                time = last_successful_time;
                out.terminated_at = Some(time);
                out.steps += 1;
                match sample(&mut inst, time) {
                    Ok(r) => out.rows.push(r),
                    Err(e) => out.error = Some(e.to_string()),
                }
                break;
            }
            Err(e) => {
                out.error = Some(e.to_string());
                break;
            }
        }
        out.steps += 1;
        match sample(&mut inst, time) {
            Ok(r) => out.rows.push(r),
            Err(e) => {
                out.error = Some(e.to_string());
                break;
            }
        }
        if isclose(time, next_regular) {
            n += 1;
        }
        let done = if stop > start {
            (time - start) / (stop - start)
        } else {
            1.0
        };
        if done >= next_report {
            progress(done.min(1.0));
            next_report += 0.1;
        }
    }
    if out.error.is_none()
        && let Err(e) = inst.terminate()
    {
        out.error = Some(e.to_string());
    }
    Ok(out)
}

/// Python's `repr` of a float (what FMPy's CSV holds): the shortest
/// round-trip digits, positional for exponents −4 … 15, `1e-05` style
/// otherwise, `1.0` for integral values, `nan`, `inf`.
#[must_use]
pub fn python_float(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf".into() } else { "-inf".into() };
    }
    if x == 0.0 {
        return if x.is_sign_negative() {
            "-0.0".into()
        } else {
            "0.0".into()
        };
    }
    let e = format!("{x:e}"); // shortest round-trip, e.g. "-1.2345e-5"
    let (mant, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let neg = mant.starts_with('-');
    let digits: String = mant.chars().filter(char::is_ascii_digit).collect();
    let mut s = String::new();
    if neg {
        s.push('-');
    }
    if (-4..16).contains(&exp) {
        if exp < 0 {
            s.push_str("0.");
            for _ in 0..(-exp - 1) {
                s.push('0');
            }
            s.push_str(&digits);
        } else {
            let point = usize::try_from(exp).unwrap_or(0) + 1;
            if digits.len() <= point {
                s.push_str(&digits);
                for _ in digits.len()..point {
                    s.push('0');
                }
                s.push_str(".0");
            } else {
                s.push_str(&digits[..point]);
                s.push('.');
                s.push_str(&digits[point..]);
            }
        }
    } else {
        s.push_str(&digits[..1]);
        if digits.len() > 1 {
            s.push('.');
            s.push_str(&digits[1..]);
        }
        let _ = write!(s, "e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs());
    }
    s
}

impl SimResult {
    /// The CSV text in FMPy's `write_csv` layout.
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = String::from("\"time\"");
        for n in &self.names {
            let _ = write!(s, ",\"{n}\"");
        }
        s.push('\n');
        for (t, row) in &self.rows {
            s.push_str(&python_float(*t));
            for v in row {
                s.push(',');
                match v {
                    Value::Real(x) => s.push_str(&python_float(*x)),
                    Value::Integer(i) => {
                        let _ = write!(s, "{i}");
                    }
                    Value::Boolean(b) => s.push_str(if *b { "True" } else { "False" }),
                    Value::String(t) => s.push_str(t),
                }
            }
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
#[path = "simulate_tests.rs"]
mod tests;
