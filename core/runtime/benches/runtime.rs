//! The runtime's costs: a plugin step through the ABI, a bus hop, and the
//! main workspace's cycle. Goals: ≤ 50 ns ABI overhead, ≤ 1 µs bus
//! publish → deliver, ≥ 1000× real time at 100 Hz.
//!
//! Needs the plugins built: `cargo build --release --workspace`.
#![allow(
    missing_docs,
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "benchmark"
)]

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use trocar_msg::{CameraCommandMsg, Message};
use trocar_runtime::bus::{Bus, Ports};
use trocar_runtime::{
    PluginInstance, PluginLibrary, RunOptions, Workspace, check, plugin_search_path, prepare,
};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lib(name: &str) -> std::sync::Arc<PluginLibrary> {
    let path = trocar_runtime::find_plugin(name, &plugin_search_path(&[]))
        .expect("run cargo build --release --workspace first");
    PluginLibrary::load(&path).unwrap()
}

const RUN: &str = "[run]\nworkspace = \"b\"\ninstance = \"b\"\nrate_hz = 100.0\ndir = \"/tmp\"\nworkspace_dir = \"/tmp\"\n";

fn bench(c: &mut Criterion) {
    // The test-homing plugin returns at once without a joint state: its
    // step is the ABI boundary itself (call, panic guard, one host read
    // callback).
    let homing = lib("test-homing");
    let mut noop = PluginInstance::create_unbound(
        &homing,
        "noop",
        &format!("target = [0.0]\nspeed = 1.0\n{RUN}"),
    )
    .unwrap();
    c.bench_function(
        "plugin step through the ABI (no-op step, one read callback)",
        |b| b.iter(|| black_box(noop.step(black_box(0)))),
    );
    fn direct_noop(x: u64) -> i32 {
        i32::from(x == u64::MAX)
    }
    c.bench_function("direct call of a no-op step", |b| {
        b.iter(|| black_box(direct_noop(black_box(0))))
    });

    let mut bus = Bus::default();
    let slot = bus.slot("trocar/b/x/camera_command");
    let mut ports = Ports::default();
    ports.add_input("in", Some(slot));
    let msg = CameraCommandMsg {
        time_ns: 1,
        u_alpha: 0.1,
        u_beta: 0.2,
        u_gamma: 0.0,
        u_z: 0.05,
        buttons: 0,
    }
    .encode();
    c.bench_function("bus publish → deliver (52-byte CameraCommand)", |b| {
        b.iter(|| {
            bus.publish(slot, black_box(&msg));
            ports.pull(&bus);
        })
    });

    let mut group = c.benchmark_group("main workspace");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    group.bench_function("lwa3-camera, 1000 cycles (per cycle = time / 1000)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for i in 0..iters {
                let dir =
                    std::env::temp_dir().join(format!("trocar-bench-{}-{i}", std::process::id()));
                let ws = Workspace::load(&repo().join("workspaces/lwa3-camera.toml")).unwrap();
                let prepared = prepare(check(ws).unwrap(), &dir).unwrap();
                let report = prepared.run(
                    &RunOptions {
                        duration_s: Some(1000.0),
                        realtime: false,
                        run_dir: dir.clone(),
                        stop: None,
                        replay: Default::default(),
                        record: false,
                        profile: false,
                    },
                    |_| {},
                );
                total += Duration::from_secs_f64(report.wall_s);
                let _ = std::fs::remove_dir_all(&dir);
            }
            total
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
