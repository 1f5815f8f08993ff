//! The MCAP writer's cost per message (JSON + MCAP on the writer thread),
//! hence the largest rate it sustains without drops.
#![allow(
    missing_docs,
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "benchmark"
)]

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use trocar_msg::{JointState, Message};
use trocar_plugin_sink_logger::mcap_writer::{McapSink, Payload, Record};

fn bench(c: &mut Criterion) {
    let msg = JointState {
        time_ns: 0,
        position: vec![0.123_456_789; 7],
        velocity: vec![-0.987_654_321; 7],
    }
    .encode();
    let mut g = c.benchmark_group("sink-logger");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function(
        "MCAP write of a 7-joint JointState (queue + JSON + MCAP, per message)",
        |b| {
            b.iter_custom(|iters| {
                let dir = std::env::temp_dir()
                    .join(format!("trocar-logger-bench-{}", std::process::id()));
                std::fs::create_dir_all(&dir).unwrap();
                let mut sink = McapSink::open(
                    &dir.join("b.mcap"),
                    1 << 20,
                    BTreeMap::new(),
                    &[],
                    trocar_plugin_sink_logger::mcap_writer::Views::default(),
                    vec!["trocar/b/arm/joint_state".into()],
                    Some(mcap::Compression::Zstd),
                )
                .unwrap();
                let start = Instant::now();
                for i in 0..iters {
                    let mut b = sink.buffer();
                    b.extend_from_slice(&msg);
                    sink.send(Record {
                        topic: 0,
                        time_ns: i,
                        payload: Payload::Trocar(b),
                    });
                    // One step's batch of five messages, as in the camera workspace.
                    if i % 5 == 4 {
                        sink.flush();
                    }
                    // Keep below the queue's size so that nothing is dropped.
                    if i % 500_000 == 499_999 {
                        while sink.written.load(std::sync::atomic::Ordering::Relaxed) + 1000
                            < sink.sent
                        {
                            std::thread::yield_now();
                        }
                    }
                }
                sink.close().unwrap();
                let t = start.elapsed();
                assert_eq!(sink.dropped, 0);
                let _ = std::fs::remove_dir_all(&dir);
                t
            })
        },
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
