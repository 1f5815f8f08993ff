//! The joystick's mapping, unplug and re-engage rules, on recorded events.

use super::*;

fn axis(number: u8, value: i16) -> Input {
    Input::Event(JsEvent {
        time_ms: 0,
        value,
        kind: JsKind::Axis,
        number,
        init: false,
    })
}
fn button(number: u8, down: bool) -> Input {
    Input::Event(JsEvent {
        time_ms: 0,
        value: i16::from(down),
        kind: JsKind::Button,
        number,
        init: false,
    })
}

#[test]
fn a_button_held_at_open_does_not_engage() {
    let mut j = Joystick::new(no_filter());
    j.feed(Input::Event(JsEvent {
        time_ms: 0,
        value: 1,
        kind: JsKind::Button,
        number: 0,
        init: true,
    }));
    j.feed(axis(0, 32767));
    assert!(!j.engaged());
    assert_eq!(j.tick(0.1), [0.0; 4]);
    j.feed(button(0, false));
    j.feed(button(0, true));
    assert!(j.engaged());
}

fn no_filter() -> Mapping {
    Mapping {
        tau: 0.0,
        ..Mapping::default()
    }
}

#[test]
fn deadband_is_continuous_and_full_scale_at_full_deflection() {
    assert_eq!(shaped(3000, 0.1), 0.0, "inside the deadband");
    assert_eq!(shaped(-3276, 0.1), 0.0);
    assert!(shaped(3300, 0.1) > 0.0 && shaped(3300, 0.1) < 0.001);
    assert!((shaped(32767, 0.1) - 1.0).abs() < 1e-15);
    assert!((shaped(-32768, 0.1) + 1.0).abs() < 1e-15, "clamped");
    assert!((shaped(16384, 0.0) - 0.5).abs() < 1e-4);
}

#[test]
fn direction_scale_and_clutch() {
    let mut j = Joystick::new(no_filter());
    assert_eq!(j.tick(0.01), [0.0; 4], "u = 0 at start");
    // Stick deflected but not engaged: nothing moves.
    j.feed(axis(0, 32767));
    assert_eq!(j.tick(0.01), [0.0; 4]);
    j.feed(button(0, true));
    for _ in 0..100 {
        j.tick(0.01);
    }
    // Full deflection of axis 0 (u_β) for 1 s at 20°/s.
    let u = j.u();
    assert!((u[1] - 20f64.to_radians()).abs() < 1e-12, "{u:?}");
    assert_eq!([u[0], u[2], u[3]], [0.0; 3]);
    // Release: the camera holds, no jump.
    j.feed(button(0, false));
    let held = j.tick(0.01);
    assert_eq!(held, u);
    // Negative deflection of axis 1 moves u_α down.
    j.feed(button(0, true));
    j.feed(axis(0, 0));
    j.feed(axis(1, -32767));
    j.tick(0.5);
    assert!((j.u()[0] + 10f64.to_radians()).abs() < 1e-12);
    // u_z stays within [0, max_depth].
    j.feed(axis(4, -32767));
    j.tick(1.0);
    assert_eq!(j.u()[3], 0.0);
}

#[test]
fn filter_has_no_jump() {
    let mut j = Joystick::new(Mapping::default());
    j.feed(button(0, true));
    j.feed(axis(0, 32767));
    let dt = 0.001;
    let full = 20f64.to_radians();
    let first = j.tick(dt)[1];
    // One step of a 50 ms filter reaches dt/(tau+dt) of the rate.
    assert!(
        (first - full * dt * dt / (0.05 + dt)).abs() < 1e-15,
        "{first}"
    );
    for _ in 0..1000 {
        j.tick(dt);
    }
    let u1 = j.u()[1];
    j.tick(dt);
    assert!(
        ((j.u()[1] - u1) / dt - full).abs() < 1e-6,
        "settled to full rate"
    );
}

#[test]
fn unplug_is_neutral_and_reconnect_needs_a_fresh_press() {
    let mut j = Joystick::new(no_filter());
    j.feed(button(0, true));
    j.feed(axis(3, 32767));
    let before = j.tick(0.1);
    assert!(before[2] > 0.0);
    let ev = j.feed(Input::Unplugged).expect("a fault event");
    assert_eq!(ev.0, EventKind::Fault);
    assert_eq!(j.tick(0.1), before, "neutral within one cycle");
    assert!(j.feed(Input::Unplugged).is_none(), "one event per unplug");
    assert_eq!(j.feed(Input::Reconnected).unwrap().0, EventKind::Info);
    // The driver's INIT events report the button still held: not enough.
    j.feed(button(0, true));
    j.feed(axis(3, 32767));
    assert_eq!(j.tick(0.1), before, "re-engage required");
    j.feed(button(0, false));
    j.feed(button(0, true));
    assert!(j.tick(0.1)[2] > before[2], "moves after a fresh press");
}

#[test]
fn config_errors_are_clear() {
    let text = |extra: &str| {
        format!(
            "recording = \"x.js\"\nengage_button = -1\ninvert_alpha = true\n{extra}\n\
             [run]\nworkspace = \"w\"\ninstance = \"i\"\nrate_hz = 100.0\n\
             dir = \"/tmp\"\nworkspace_dir = \"/tmp\"\n"
        )
    };
    let c: Config = parse(&text("deadband = 1.0")).unwrap();
    let e = mapping(&c).unwrap_err();
    assert!(e.contains("deadband"), "{e}");
    let c: Config = parse(&text("tau = -1.0")).unwrap();
    assert!(mapping(&c).unwrap_err().contains("tau"));
    let c: Config = parse(&text("")).unwrap();
    let m = mapping(&c).unwrap();
    assert_eq!(m.engage_button, None);
    assert_eq!(m.signs[0], -1.0);
    assert!(parse::<Config>(&text("axis_alpha = 300")).is_err());
    assert!(parse::<Config>(&text("axes = 1")).is_err(), "unknown key");
}

#[test]
fn the_device_reader_reports_events_unplug_and_reconnect() {
    let dir = std::env::temp_dir().join(format!("trocar-js-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("js0");
    let e = JsEvent {
        time_ms: 5,
        value: 1234,
        kind: JsKind::Axis,
        number: 2,
        init: false,
    };
    let mut bytes = js::encode(&e).to_vec();
    bytes.extend_from_slice(&[9, 9, 9, 9, 9, 9, 0x07, 9]); // unknown: skipped
    bytes.extend_from_slice(&[1, 2]); // partial: the device goes away
    std::fs::write(&path, &bytes).unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let p = path.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    std::thread::spawn(move || reader(p, &tx, &flag));
    let t = std::time::Duration::from_secs(10);
    assert_eq!(rx.recv_timeout(t).unwrap(), Input::Event(e));
    assert_eq!(rx.recv_timeout(t).unwrap(), Input::Unplugged);
    // The "device" is still there, so the reader reopens it.
    assert_eq!(rx.recv_timeout(t).unwrap(), Input::Reconnected);
    drop(rx);
    let (tx, rx) = std::sync::mpsc::channel();
    let missing = dir.join("js9");
    let stop2 = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop2);
    let h = std::thread::spawn(move || reader(missing, &tx, &flag));
    assert_eq!(
        rx.recv_timeout(t).unwrap(),
        Input::Unplugged,
        "absent at start"
    );
    // Stopping ends the polling thread (within one 0.5 s poll).
    stop2.store(true, Ordering::Relaxed);
    h.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    let _ = std::fs::remove_dir_all(&dir);
}
