//! FKM + pose Jacobian of the shipped 7-DOF robots (issue goal: ≤ 0.35 µs).
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]
#![allow(missing_docs)]

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use trocar_kinematics::{Matrix8xX, load_robot};

fn robots_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots")
}

fn bench(c: &mut Criterion) {
    let cases = [
        ("lwa3 (DH)", "schunk-lwa3.toml", None, None),
        (
            "lwa3-endoscope (DH)",
            "schunk-lwa3-endoscope.toml",
            None,
            None,
        ),
        ("panda (MDH)", "franka-panda.toml", None, None),
        (
            "panda (URDF)",
            "panda/panda.urdf",
            Some("panda_link0"),
            Some("panda_hand"),
        ),
    ];
    let q = [0.3, -0.5, 0.7, -1.2, 0.4, 1.1, -0.6];
    for (label, file, base, tip) in cases {
        let chain = match load_robot(&robots_dir().join(file), base, tip) {
            Ok(c) => c,
            Err(e) => panic!("{label}: {e}"),
        };
        let mut jac = Matrix8xX::zeros(chain.dof());
        c.bench_function(&format!("fkm+pose_jacobian {label}"), |b| {
            b.iter(|| {
                chain
                    .pose_jacobian_into(black_box(&q), &mut jac)
                    .map(black_box)
            })
        });
        c.bench_function(&format!("fkm {label}"), |b| {
            b.iter(|| chain.fkm(black_box(&q)))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
