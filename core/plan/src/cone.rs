//! The task sampled at a trocar: shaft directions in a cone about the
//! insertion axis, insertion depths and rotations about the shaft, each
//! written as the camera command `u = (α, β, γ, z)` of thesis Eq. 3.1 —
//! `x_d = x_rcm r_x(α) r_y(β) r_z(γ) t_z(z)` — which both RCM controllers
//! (camera and instrument) take.

use serde::Serialize;
use trocar_control::rcm::CameraCommand;
use trocar_runtime::plan_spec::PlanTask;

/// Rings of directions between the axis and the cone's edge (the axis
/// itself is one more direction).
pub const RINGS: usize = 3;
/// Directions per ring.
pub const AZIMUTHS: usize = 8;
/// Depths between the nearest and the farthest, both included.
pub const DEPTHS: usize = 3;
/// Rolls: −roll, 0, +roll.
pub const ROLLS: usize = 3;

/// One sample of the task, in the trocar frame (z: the insertion axis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Angle between the shaft and the insertion axis, rad.
    pub tilt_rad: f64,
    /// Direction of the tilt about the axis, from the trocar frame's x
    /// toward its y, rad.
    pub azimuth_rad: f64,
    /// Insertion past the trocar, m.
    pub depth_m: f64,
    /// Rotation about the shaft, rad.
    pub roll_rad: f64,
}

impl Sample {
    /// The shaft direction in the trocar frame.
    #[must_use]
    pub fn direction(&self) -> [f64; 3] {
        let (s, c) = self.tilt_rad.sin_cos();
        [s * self.azimuth_rad.cos(), s * self.azimuth_rad.sin(), c]
    }

    /// The camera command reaching it: `r_x(α) r_y(β)` turns z onto the
    /// direction `d` when `β = asin(d_x)` and `α = atan2(−d_y, d_z)`; `γ`
    /// is the roll and `z` the depth.
    #[must_use]
    pub fn command(&self) -> CameraCommand {
        let d = self.direction();
        CameraCommand {
            u_alpha: (-d[1]).atan2(d[2]),
            u_beta: d[0].clamp(-1.0, 1.0).asin(),
            u_gamma: self.roll_rad,
            u_z: self.depth_m,
        }
    }
}

/// The samples of `task`: the axis and [`RINGS`] rings of [`AZIMUTHS`]
/// directions out to the cone's half-angle, each at [`DEPTHS`] depths and
/// [`ROLLS`] rolls. Directions vary slowest, so one direction's depths and
/// rolls are neighbours.
#[must_use]
pub fn samples(task: &PlanTask) -> Vec<Sample> {
    let mut dirs = vec![(0.0, 0.0)];
    for ring in 1..=RINGS {
        #[allow(clippy::cast_precision_loss)]
        let tilt = task.cone_rad * ring as f64 / RINGS as f64;
        for k in 0..AZIMUTHS {
            #[allow(clippy::cast_precision_loss)]
            let az = std::f64::consts::TAU * k as f64 / AZIMUTHS as f64;
            dirs.push((tilt, az));
        }
    }
    let [d0, d1] = task.depth_m;
    let mut out = Vec::with_capacity(dirs.len() * DEPTHS * ROLLS);
    for (tilt, az) in dirs {
        for i in 0..DEPTHS {
            #[allow(clippy::cast_precision_loss)]
            let depth = d0 + (d1 - d0) * i as f64 / (DEPTHS - 1) as f64;
            for roll in [-task.roll_rad, 0.0, task.roll_rad] {
                out.push(Sample {
                    tilt_rad: tilt,
                    azimuth_rad: az,
                    depth_m: depth,
                    roll_rad: roll,
                });
            }
        }
    }
    out
}

/// A few samples of `task` that bound it: the cone's edge (its
/// [`AZIMUTHS`] directions) at the nearest and the farthest depth, and the
/// axis at the farthest, unrolled. `--suggest` drives these to rank
/// placements before planning the best in full.
#[must_use]
pub fn preview(task: &PlanTask) -> Vec<Sample> {
    let edge = 1 + (RINGS - 1) * AZIMUTHS..1 + RINGS * AZIMUTHS;
    let unrolled = ROLLS / 2;
    samples(task)
        .into_iter()
        .enumerate()
        .filter(|(n, _)| {
            let (dir, depth, roll) = (n / (DEPTHS * ROLLS), n / ROLLS % DEPTHS, n % ROLLS);
            let extreme = depth == 0 || depth == DEPTHS - 1;
            roll == unrolled
                && ((dir == 0 && depth == DEPTHS - 1) || (edge.contains(&dir) && extreme))
        })
        .map(|(_, s)| s)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_dq::UnitDualQuaternion;

    #[test]
    fn the_preview_is_among_the_samples_at_the_cone_edge_and_the_extreme_depths() {
        let task = trocar_runtime::plan_spec::PlanSpec::default()
            .resolve()
            .unwrap();
        let all = samples(&task);
        let few = preview(&task);
        assert_eq!(few.len(), 1 + 2 * AZIMUTHS);
        assert_eq!(few.iter().filter(|s| s.tilt_rad == 0.0).count(), 1);
        for s in &few {
            assert!(all.contains(s), "{s:?} is not a sample of the task");
            assert!(s.tilt_rad == 0.0 || (s.tilt_rad - task.cone_rad).abs() < 1e-12);
            assert!(
                (s.depth_m - task.depth_m[0]).abs() < 1e-12
                    || (s.depth_m - task.depth_m[1]).abs() < 1e-12
            );
            assert!(s.roll_rad == 0.0);
        }
    }

    #[test]
    fn the_command_points_the_shaft_along_the_sample() {
        let task = trocar_runtime::plan_spec::PlanSpec::default()
            .resolve()
            .unwrap();
        let all = samples(&task);
        assert_eq!(all.len(), (1 + RINGS * AZIMUTHS) * DEPTHS * ROLLS);
        for s in all {
            let x = (UnitDualQuaternion::IDENTITY * s.command().motion()).renormalize();
            let z = x.rotation().rotate([0.0, 0.0, 1.0]);
            let d = s.direction();
            for k in 0..3 {
                assert!((z[k] - d[k]).abs() < 1e-12, "{s:?}: z {z:?} vs {d:?}");
            }
            // The effector sits `depth` along that direction.
            let t = x.translation();
            for k in 0..3 {
                assert!((t[k] - s.depth_m * d[k]).abs() < 1e-12, "{s:?}");
            }
        }
    }
}
