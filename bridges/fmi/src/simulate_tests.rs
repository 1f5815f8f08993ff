//! Unit tests of [`super`] (simulate.rs).

use super::*;

#[test]
fn floats_print_like_python() {
    for (x, py) in [
        (1.0, "1.0"),
        (0.1, "0.1"),
        (1e-5, "1e-05"),
        (0.0001, "0.0001"),
        (123_456.789, "123456.789"),
        (1e16, "1e+16"),
        (1.5e16, "1.5e+16"),
        (-2.5e-7, "-2.5e-07"),
        (1e15, "1000000000000000.0"),
        (0.30000000000000004, "0.30000000000000004"),
        (-0.0, "-0.0"),
    ] {
        assert_eq!(python_float(x), py, "{x}");
    }
}

#[test]
fn inputs_interpolate_like_fmpy() {
    let t = InputTable {
        names: vec!["u".into()],
        time: vec![0.0, 1.0, 1.0, 2.0],
        columns: vec![vec![0.0, 1.0, 5.0, 7.0]],
    };
    assert_eq!(t.value(0, -1.0, false), 0.0);
    assert_eq!(t.value(0, 0.5, false), 0.5);
    assert_eq!(t.value(0, 1.0, false), 5.0, "after the event");
    assert_eq!(t.value(0, 1.5, false), 6.0);
    assert_eq!(t.value(0, 3.0, false), 7.0);
    assert_eq!(t.value(0, 0.5, true), 0.0);
    assert_eq!(t.value(0, 1.0, true), 5.0);
}

#[test]
fn a_given_step_doubles_to_at_most_1000_steps_as_fmpy_does() {
    // 10 s at 1 ms: 10 000 steps → 2, 4, 8, 16 ms (625 steps).
    assert_eq!(default_interval(Some(0.001), 10.0), 0.016);
    // Few enough steps: kept.
    assert_eq!(default_interval(Some(0.01), 2.0), 0.01);
    // None given: FMPy's automatic interval (1 s → 2 ms, 3 s → 5 ms).
    assert_eq!(default_interval(None, 1.0), 0.002);
    assert_eq!(default_interval(None, 3.0), 0.005);
    // A zero-length run records one row whatever the step.
    assert!(default_interval(None, 0.0) > 0.0);
}
