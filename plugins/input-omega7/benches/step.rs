//! Per-cycle cost of the Omega 7 command layer (mapping, filter, viscous
//! force) at 4 kHz — a step's work apart from the SDK calls and the bus
//! writes.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use trocar_plugin_input_omega7::{Hand, Mapping, Sample};

fn bench(c: &mut Criterion) {
    let mut h = Hand::new(Mapping::default());
    let mut k = 0u32;
    c.bench_function("omega7: hand step (mapping + filter + force)", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let t = f64::from(k % 4000) / 4000.0;
            let s = Sample {
                p: [0.01 * t, 0.005 * t, 0.02 * t],
                grip: 0.1 * t,
                buttons: 1,
            };
            std::hint::black_box(h.step(std::hint::black_box(&s), 0.00025))
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
