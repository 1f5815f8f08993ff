//! Per-cycle cost of the voice command layer: one tick of the ramps, and
//! one sentence heard (parsed and applied) — a step's work apart from the
//! bus writes, which the runtime bench measures.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use trocar_plugin_input_voice::{Settings, Voice};

fn bench(c: &mut Criterion) {
    let mut v = Voice::new(Settings::default());
    v.hear("left 10 degrees");
    c.bench_function("voice: tick", |b| {
        b.iter(|| std::hint::black_box(v.tick(0.00025)));
    });
    c.bench_function("voice: hear \"zoom in 2 centimetres\" + \"stop\"", |b| {
        b.iter(|| {
            std::hint::black_box(v.hear(std::hint::black_box("zoom in 2 centimetres")));
            std::hint::black_box(v.hear("stop"))
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
