//! Per-cycle cost of the joystick command layer: two axis events decoded
//! from bytes and fed, then one tick (the work of one `step` apart from
//! the bus writes, which the runtime bench measures).
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use trocar_plugin_input_joystick::js::{self, JsEvent, JsKind};
use trocar_plugin_input_joystick::{Input, Joystick, Mapping};

fn bench(c: &mut Criterion) {
    let mut j = Joystick::new(Mapping {
        engage_button: None,
        ..Mapping::default()
    });
    let mut k: i16 = 0;
    c.bench_function("joystick: decode + feed 2 events + tick", |b| {
        b.iter(|| {
            k = k.wrapping_add(97);
            for number in [0u8, 1] {
                let bytes = js::encode(&JsEvent {
                    time_ms: 0,
                    value: k,
                    kind: JsKind::Axis,
                    number,
                    init: false,
                });
                if let Some(e) = js::decode(std::hint::black_box(&bytes)) {
                    j.feed(Input::Event(e));
                }
            }
            std::hint::black_box(j.tick(0.00025))
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
