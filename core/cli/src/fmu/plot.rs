//! `trocar fmu simulate --plot`: the outputs against time.

use std::path::Path;

use crate::error::{CliError, CliResult};

/// One panel per output (the first 12), against time.
pub(super) fn plot_result(
    r: &trocar_fmi::simulate::SimResult,
    model: &str,
    png: &Path,
) -> CliResult {
    use trocar_experiments::plot::{Panel, Series, write_panels};
    const MAX: usize = 12;
    let value = |v: &trocar_fmi::Value| match v {
        trocar_fmi::Value::Real(x) => Some(*x),
        #[allow(clippy::cast_precision_loss, reason = "plotted integers are small")]
        trocar_fmi::Value::Integer(i) => Some(*i as f64),
        trocar_fmi::Value::Boolean(b) => Some(if *b { 1.0 } else { 0.0 }),
        trocar_fmi::Value::String(_) => None,
    };
    let panels: Vec<Panel> = r
        .names
        .iter()
        .enumerate()
        .take(MAX)
        .map(|(k, name)| Panel {
            title: name.clone(),
            x_label: "t [s]".into(),
            y_label: name.clone(),
            series: vec![Series {
                label: name.clone(),
                points: r
                    .rows
                    .iter()
                    .filter_map(|(t, row)| row.get(k).and_then(value).map(|y| (*t, y)))
                    .collect(),
            }],
            ..Panel::default()
        })
        .collect();
    if panels.is_empty() {
        return Err(CliError(format!(
            "--plot: {model} has no numeric outputs to draw"
        )));
    }
    if r.names.len() > MAX {
        eprintln!(
            "--plot: drawing the first {MAX} of {} outputs (all are in the CSV)",
            r.names.len()
        );
    }
    let cols = panels.len().min(3);
    write_panels(
        png,
        &format!("{model}: trocar fmu simulate"),
        &panels,
        cols,
        (520, 300),
    )
    .map_err(|e| CliError(e.to_string()))
}
