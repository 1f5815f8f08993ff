//! `trocar bench`: `driver-mujoco`'s physics, timed as the driver runs it —
//! the LWA3 + endoscope with its abdominal wall, 1 kHz physics, 5 steps per
//! control cycle (200 Hz), the controls set and the state read each cycle.

use std::hint::black_box;

use trocar_kinematics::SerialChain;
use trocar_mujoco::{Library, ModelOptions, Sim, Wall, find_library, generate};

use crate::bench::{Figure, measure};

/// The §3.3 start.
const START: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

/// The driver's cycle (5 steps of 1 ms) and one `mj_step`; `Err` names why
/// MuJoCo is not there (the figures are then left out, not failed).
///
/// # Errors
/// No MuJoCo library, or a model it refuses.
pub(crate) fn mujoco_figures(
    endo: &SerialChain,
    batches: usize,
    scale: u64,
) -> Result<Vec<Figure>, String> {
    let lib = Library::open(&find_library(None, None).map_err(|e| e.to_string())?)
        .map_err(|e| e.to_string())?;
    let mut opts = ModelOptions::defaults(endo.dof());
    opts.wall = Some(Wall {
        point: endo.fkm(&START).map_err(|e| e.to_string())?.translation(),
        stiffness: trocar_mujoco::mjcf::DEFAULT_WALL_STIFFNESS,
        damping: trocar_mujoco::mjcf::DEFAULT_WALL_DAMPING,
    });
    let model = generate(endo, &START, &opts).map_err(|e| e.to_string())?;
    let file = std::env::temp_dir().join(format!("trocar-bench-{}.mjcf.xml", std::process::id()));
    std::fs::write(&file, &model.xml).map_err(|e| format!("{}: {e}", file.display()))?;
    let sim = Sim::load(&lib, &file, Some("initial"));
    let _ = std::fs::remove_file(&file);
    let mut sim = sim.map_err(|e| e.to_string())?;
    // A slow sway about the start, as a controller's targets would move.
    let mut target = START;
    let (mut qpos, mut qvel) = (Vec::new(), Vec::new());
    let mut k = 0u64;
    let cycle = || {
        k += 1;
        #[allow(clippy::cast_precision_loss)]
        let s = (k as f64 * 0.005).sin() * 0.05;
        target[0] = START[0] + s;
        target[5] = START[5] - s;
        let _ = sim.set_ctrl(black_box(&target));
        for _ in 0..5 {
            sim.step();
        }
        sim.qpos_into(&mut qpos);
        sim.qvel_into(&mut qvel);
        black_box((&qpos, &qvel));
    };
    let mut figures = vec![measure(
        &format!(
            "driver-mujoco cycle: 5 × mj_step at 1 kHz + state (LWA3 + wall, MuJoCo {})",
            lib.version()
        ),
        batches,
        200 * scale,
        cycle,
    )];
    figures.push(measure(
        "mj_step, LWA3 + endoscope + abdominal wall (10 DOF, 1 connect)",
        batches,
        1000 * scale,
        || sim.step(),
    ));
    Ok(figures)
}
