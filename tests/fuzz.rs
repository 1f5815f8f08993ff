//! A bounded mutation fuzzer, runnable in CI: the workspace parser, the
//! DH/MDH robot file parser, the URDF loading path, the wire decoder and the
//! FMI modelDescription.xml parser get
//! mutated seeds from `tests/fuzz/corpus/` (bit flips, byte edits,
//! insertions of tokens that break parsers — `nan`, `inf`, `1e309`, brackets,
//! quotes — deletions, duplications, splices between seeds, truncations) and
//! must never panic. Deterministic by default (a fixed seed and count);
//! `TROCAR_FUZZ_SECS=N` runs each target for N seconds instead,
//! `TROCAR_FUZZ_SEED` changes the seed. A crashing input is written to
//! `target/fuzz-crashes/` and fails the test; add it to the corpus once fixed.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_possible_truncation,
    reason = "tests: a panic is a failed test"
)]

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use trocar_integration_tests::repo_root;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // xorshift64*
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

const TOKENS: &[&[u8]] = &[
    b"nan",
    b"inf",
    b"-inf",
    b"1e309",
    b"-0",
    b"0x7fffffff",
    b"18446744073709551616",
    b"[",
    b"]",
    b"[[",
    b"]]",
    b"{",
    b"}",
    b"\"",
    b"'",
    b"=",
    b",",
    b"\n",
    b"#",
    b".",
    b"\xcf\x80",
    b"\xff",
    b"\0",
    b"<",
    b">",
    b"/>",
    b"</robot>",
    b"<joint",
    b"type=\"continuous\"",
    b"xyz=\"nan 0 0\"",
    b"[[robots]]",
    b"[[instances]]",
    b"[[bindings]]",
    b"supervisor/",
    b"safety = {",
    b"dh = [",
    b"1e-320",
    b"99999999999999999999",
    b"-1",
    b"true",
];

fn mutate(rng: &mut Rng, seeds: &[Vec<u8>], input: &mut Vec<u8>) {
    let rounds = 1 + rng.below(4);
    for _ in 0..rounds {
        let len = input.len();
        match rng.below(9) {
            0 if len > 0 => {
                let i = rng.below(len);
                input[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                input[i] = rng.next() as u8;
            }
            2 => {
                let t = TOKENS[rng.below(TOKENS.len())];
                let i = rng.below(len + 1);
                input.splice(i..i, t.iter().copied());
            }
            3 if len > 0 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(16)).min(len);
                input.drain(a..b);
            }
            4 if len > 0 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(32)).min(len);
                let chunk = input[a..b].to_vec();
                let i = rng.below(len + 1);
                input.splice(i..i, chunk);
            }
            5 => {
                let other = &seeds[rng.below(seeds.len())];
                if !other.is_empty() {
                    let a = rng.below(other.len());
                    let b = (a + 1 + rng.below(64)).min(other.len());
                    let i = rng.below(len + 1);
                    input.splice(i..i, other[a..b].iter().copied());
                }
            }
            6 if len > 0 => input.truncate(rng.below(len)),
            7 if len >= 8 => {
                // Binary: an interesting little-endian number somewhere.
                let v: [u8; 8] = match rng.below(5) {
                    0 => f64::NAN.to_le_bytes(),
                    1 => f64::INFINITY.to_le_bytes(),
                    2 => u64::MAX.to_le_bytes(),
                    3 => 1e308f64.to_le_bytes(),
                    _ => (rng.next() as u32 as u64).to_le_bytes(),
                };
                let i = rng.below(len - 7);
                input[i..i + 8].copy_from_slice(&v);
            }
            _ => {
                let i = rng.below(len + 1);
                input.insert(i, rng.next() as u8);
            }
        }
    }
}

fn seeds(dir: &str, extra: &[PathBuf]) -> Vec<Vec<u8>> {
    let d = repo_root().join("tests/fuzz/corpus").join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&d)
        .unwrap_or_else(|e| panic!("{}: {e}", d.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files.extend_from_slice(extra);
    let out: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
    assert!(!out.is_empty(), "no seeds in {}", d.display());
    out
}

struct Outcome {
    cases: u64,
    accepted: u64,
    crashes: Vec<Vec<u8>>,
}

/// Runs `target` on the seeds and their mutations; `target` returns whether
/// the input was accepted (so the figure shows the fuzzer gets past the
/// first error sometimes).
fn fuzz(name: &str, seeds: &[Vec<u8>], target: &Target) -> Outcome {
    let seed = std::env::var("TROCAR_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x07E0_CA12_u64);
    let budget = std::env::var("TROCAR_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok());
    let count: u64 = 20_000;
    let mut rng = Rng(seed ^ name.len() as u64 ^ 0x9E37_79B9_7F4A_7C15);
    let start = Instant::now();
    let mut out = Outcome {
        cases: 0,
        accepted: 0,
        crashes: Vec::new(),
    };
    let mut input = Vec::new();
    loop {
        let done = match budget {
            Some(s) => start.elapsed() >= Duration::from_secs_f64(s),
            None => out.cases >= count,
        };
        if done {
            break;
        }
        let k = out.cases as usize;
        input.clear();
        input.extend_from_slice(&seeds[k % seeds.len()]);
        if k >= seeds.len() {
            mutate(&mut rng, seeds, &mut input);
        }
        out.cases += 1;
        match catch_unwind(AssertUnwindSafe(|| target(&input))) {
            Ok(true) => out.accepted += 1,
            Ok(false) => {}
            Err(_) => out.crashes.push(input.clone()),
        }
    }
    out
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn workspace(b: &[u8]) -> bool {
    trocar_runtime::Workspace::parse(Path::new("fuzz.toml"), &text(b)).is_ok()
}

fn exercise(chain: &trocar_kinematics::SerialChain) {
    let q: Vec<f64> = chain
        .joints()
        .iter()
        .map(|j| {
            let (lo, hi) = (j.limits.lower, j.limits.upper);
            if lo.is_finite() && hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                0.1
            }
        })
        .collect();
    let _ = chain.fkm(&q);
    let _ = chain.pose_jacobian(&q);
    let _ = chain.check_within_limits(&q);
    let _ =
        trocar_runtime::safety::resolve(&trocar_runtime::workspace::SafetySpec::default(), chain);
}

fn robot_file(b: &[u8]) -> bool {
    match trocar_kinematics::parse_robot_file(Path::new("fuzz.toml"), &text(b)) {
        Ok(chain) => {
            exercise(&chain);
            true
        }
        Err(_) => false,
    }
}

fn urdf(b: &[u8]) -> bool {
    match trocar_kinematics::parse_urdf(Path::new("fuzz.urdf"), &text(b), None, None) {
        Ok(chain) => {
            exercise(&chain);
            true
        }
        Err(_) => false,
    }
}

fn wire(b: &[u8]) -> bool {
    use trocar_msg::*;
    let _ = JointState::decode(b);
    let _ = JointCommand::decode(b);
    let _ = PoseMsg::decode(b);
    let _ = CameraCommandMsg::decode(b);
    let _ = Event::decode(b);
    let _ = Metrics::decode(b);
    let _ = SafetyCommand::decode(b);
    let _ = ToolCommand::decode(b);
    match validate(b) {
        Ok(t) => {
            let v = json::to_json(b).expect("a valid message has JSON");
            let back = json::from_json(t, &v).expect("its JSON reads back");
            let mut fast = String::new();
            json::write_json(b, &mut fast).expect("the fast writer takes it");
            // Metrics may repeat names, which JSON objects merge.
            assert!(
                t == Metrics::TYPE_ID || back == b,
                "JSON round trip changes a valid message"
            );
            true
        }
        Err(_) => false,
    }
}

fn model_description(b: &[u8]) -> bool {
    let Ok(md) = trocar_fmi::ModelDescription::parse(&text(b)) else {
        return false;
    };
    // What trocar does with a description it accepted.
    for v in &md.variables {
        let _ = (v.settable_in_instantiated(), v.settable_in_initialization());
        if let Some(start) = &v.start {
            let _ = trocar_fmi::model::parse_value(v.ty, &start.to_string());
        }
    }
    let _ = md.require("no such variable");
    true
}

/// A fuzz target: takes the bytes, says whether they were accepted.
type Target = dyn Fn(&[u8]) -> bool;

#[test]
fn parsers_and_decoder_never_panic_on_mutated_input() {
    let panda = repo_root().join("workspaces/robots/panda/panda.urdf");
    let targets: [(&str, Vec<Vec<u8>>, &Target); 5] = [
        ("workspace", seeds("workspace", &[]), &workspace),
        ("robot_file", seeds("robot", &[]), &robot_file),
        ("urdf", seeds("urdf", &[panda]), &urdf),
        ("wire", seeds("wire", &[]), &wire),
        (
            "fmi_model_description",
            seeds("fmi", &[]),
            &model_description,
        ),
    ];
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let results: Vec<(&str, Outcome)> = targets
        .iter()
        .map(|(name, seeds, target)| (*name, fuzz(name, seeds, *target)))
        .collect();
    std::panic::set_hook(hook);
    let crash_dir = repo_root().join("target/fuzz-crashes");
    let mut failed = Vec::new();
    for (name, o) in &results {
        println!(
            "fuzz_{name} cases={} accepted={} crashes={}",
            o.cases,
            o.accepted,
            o.crashes.len()
        );
        if !o.crashes.is_empty() {
            std::fs::create_dir_all(&crash_dir).unwrap();
            for (i, c) in o.crashes.iter().take(20).enumerate() {
                let p = crash_dir.join(format!("{name}-{i}"));
                std::fs::write(&p, c).unwrap();
                failed.push(p.display().to_string());
            }
        }
        assert!(o.accepted > 0, "{name}: not even the seeds were accepted");
    }
    assert!(
        failed.is_empty(),
        "crashing inputs written to: {}",
        failed.join(", ")
    );
}
