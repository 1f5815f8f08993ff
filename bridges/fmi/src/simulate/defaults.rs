//! FMPy's defaults for a run that gives no communication step.

/// FMPy's output interval of a co-simulation when none is given: the
/// FMU's fixed internal step size or its `DefaultExperiment` step size,
/// doubled until the run has at most 1000 steps; without either,
/// [`auto_interval`] of the run's length. A run of length 0 (one row)
/// takes any positive step.
#[must_use]
pub fn default_interval(given: Option<f64>, span: f64) -> f64 {
    match given {
        Some(mut h) if h > 0.0 => {
            while span / h > 1000.0 {
                h *= 2.0;
            }
            h
        }
        Some(h) => h,
        None if span > 0.0 => auto_interval(span),
        None => 1.0,
    }
}

/// FMPy's output interval of a model-exchange run when none is given
/// (its `simulate_fmu`): the step `10^(round(log10 span) − 3)` (numpy's
/// rounding, half to even), doubled until the run has at most 1000 output
/// points. A model-exchange run ignores the `DefaultExperiment`'s step
/// size, as FMPy does. A run of length 0 takes any positive step.
#[must_use]
pub fn exchange_interval(span: f64) -> f64 {
    if span > 0.0 {
        default_interval(Some(10f64.powf(span.log10().round_ties_even() - 3.0)), span)
    } else {
        1.0
    }
}

/// FMPy's `auto_interval(t)`: a round interval that divides `t` into
/// 500–1000 steps (`10^(round(log10 t) − 3)`, numpy's rounding half to
/// even, then scaled by the same steps FMPy takes).
#[must_use]
pub fn auto_interval(t: f64) -> f64 {
    let mut h = 10f64.powf(t.log10().round_ties_even() - 3.0);
    let n = t / h;
    if n >= 2500.0 {
        h *= 5.0;
    } else if n >= 2000.0 {
        h *= 4.0;
    } else if n >= 1000.0 {
        h *= 2.0;
    } else if n <= 200.0 {
        h /= 5.0;
    } else if n <= 250.0 {
        h /= 4.0;
    } else if n <= 500.0 {
        h /= 2.0;
    }
    h
}
