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
