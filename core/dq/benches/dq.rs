//! Cost of the basic dual quaternion operations.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use trocar_dq::{Quaternion, UnitDualQuaternion};

fn bench(c: &mut Criterion) {
    let a = UnitDualQuaternion::from_rotation_translation(
        Quaternion::from_axis_angle([0.3, -0.2, 0.9], 0.7),
        [0.1, -0.4, 0.25],
    );
    let b = UnitDualQuaternion::from_rotation_translation(
        Quaternion::from_axis_angle([-0.5, 0.1, 0.2], -1.3),
        [0.3, 0.2, -0.1],
    );
    c.bench_function("dq_product", |bench| {
        bench.iter(|| black_box(a) * black_box(b))
    });
    c.bench_function("dq_log", |bench| bench.iter(|| black_box(a).log()));
    c.bench_function("dq_pow", |bench| {
        bench.iter(|| black_box(a).pow(black_box(0.1)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
