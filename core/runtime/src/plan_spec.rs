//! A robot's `[robots.plan]` table: the task `trocar plan` samples at its
//! trocar (docs/operating-room.md#planning-a-room). Every key has a
//! default; the table is checked here, with the file's line and column, so
//! `trocar check` reports a bad value as it reports every other.

use serde::Deserialize;

/// Default half-angle of the cone of shaft directions, degrees.
pub const DEFAULT_CONE_DEG: f64 = 30.0;
/// Default insertion depths past the trocar, nearest and farthest, mm.
pub const DEFAULT_DEPTH_MM: [f64; 2] = [20.0, 120.0];
/// Default rotation about the shaft, ± degrees.
pub const DEFAULT_ROLL_DEG: f64 = 45.0;
/// Default tip tolerance of a reached sample, mm.
pub const DEFAULT_TOLERANCE_MM: f64 = 1.0;
/// Default time the controller is given per sample, s (simulated).
pub const DEFAULT_TIME_S: f64 = 5.0;

/// The `[robots.plan]` table as written; [`PlanSpec::resolve`] fills in
/// the defaults.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanSpec {
    /// Half-angle of the cone of directions about the insertion axis, °.
    pub cone_deg: Option<f64>,
    /// Insertion depths past the trocar `[nearest, farthest]`, mm.
    pub depth_mm: Option<[f64; 2]>,
    /// Rotations about the shaft, ± this many degrees.
    pub roll_deg: Option<f64>,
    /// A sample is reached when the tip is this close to it (and its
    /// orientation within 1°), mm.
    pub tolerance_mm: Option<f64>,
    /// Simulated time the controller gets to reach one sample, s (default
    /// 5 s, and at least 500 control periods: 500 s at 1 Hz).
    pub time_s: Option<f64>,
    /// Where `trocar plan --suggest` may put the base on the floor: the
    /// room-frame rectangle `[[x_min, y_min], [x_max, y_max]]`, m (default:
    /// 1 m around the trocar).
    pub area_m: Option<[[f64; 2]; 2]>,
}

/// A resolved plan task, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanTask {
    /// Half-angle of the cone, rad.
    pub cone_rad: f64,
    /// Depths past the trocar, m.
    pub depth_m: [f64; 2],
    /// Roll about the shaft, ± rad.
    pub roll_rad: f64,
    /// Tip tolerance, m.
    pub tolerance_m: f64,
    /// Time per sample, s.
    pub time_s: f64,
    /// The base area for suggestions, m, if given.
    pub area_m: Option<[[f64; 2]; 2]>,
}

impl PlanSpec {
    /// The task with defaults filled in, or what is wrong with each value
    /// (the key named, and the range it must be in).
    ///
    /// # Errors
    /// One message per bad value.
    pub fn resolve(&self) -> Result<PlanTask, Vec<String>> {
        let mut problems = Vec::new();
        let mut within = |name: &str, v: f64, lo: f64, hi: f64, unit: &str| {
            if !(v.is_finite() && v >= lo && v <= hi) {
                problems.push(format!("plan.{name} = {v}: give {lo} … {hi} {unit}"));
            }
            v
        };
        let cone = within(
            "cone_deg",
            self.cone_deg.unwrap_or(DEFAULT_CONE_DEG),
            0.0,
            80.0,
            "degrees (the half-angle of the cone about the insertion axis)",
        );
        let [d0, d1] = self.depth_mm.unwrap_or(DEFAULT_DEPTH_MM);
        let d0 = within("depth_mm[0]", d0, 0.0, 1000.0, "mm past the trocar");
        let d1 = within("depth_mm[1]", d1, 0.0, 1000.0, "mm past the trocar");
        let roll = within(
            "roll_deg",
            self.roll_deg.unwrap_or(DEFAULT_ROLL_DEG),
            0.0,
            180.0,
            "degrees about the shaft",
        );
        let tol = within(
            "tolerance_mm",
            self.tolerance_mm.unwrap_or(DEFAULT_TOLERANCE_MM),
            1e-3,
            100.0,
            "mm",
        );
        let time = within(
            "time_s",
            self.time_s.unwrap_or(DEFAULT_TIME_S),
            1e-3,
            600.0,
            "simulated seconds per sample",
        );
        if d0 > d1 {
            problems.push(format!(
                "plan.depth_mm = [{d0}, {d1}]: the nearest depth comes first"
            ));
        }
        if let Some([[x0, y0], [x1, y1]]) = self.area_m {
            let finite = [x0, y0, x1, y1].iter().all(|v| v.is_finite());
            if !finite || x0 >= x1 || y0 >= y1 {
                problems.push(format!(
                    "plan.area_m = [[{x0}, {y0}], [{x1}, {y1}]]: give [[x_min, y_min], [x_max, y_max]] in metres, min below max"
                ));
            }
        }
        if !problems.is_empty() {
            return Err(problems);
        }
        Ok(PlanTask {
            cone_rad: cone.to_radians(),
            depth_m: [d0 / 1000.0, d1 / 1000.0],
            roll_rad: roll.to_radians(),
            tolerance_m: tol / 1000.0,
            time_s: time,
            area_m: self.area_m,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_resolve_to_si_units() {
        let t = PlanSpec::default().resolve().unwrap();
        assert!((t.cone_rad - 30f64.to_radians()).abs() < 1e-15);
        assert_eq!(t.depth_m, [0.02, 0.12]);
        assert!((t.tolerance_m - 0.001).abs() < 1e-15);
    }

    #[test]
    fn bad_values_are_each_named() {
        let spec = PlanSpec {
            cone_deg: Some(f64::NAN),
            depth_mm: Some([90.0, 10.0]),
            area_m: Some([[1.0, 0.0], [0.0, 1.0]]),
            ..PlanSpec::default()
        };
        let e = spec.resolve().unwrap_err();
        assert_eq!(e.len(), 3, "{e:?}");
        assert!(e[0].starts_with("plan.cone_deg = NaN"), "{e:?}");
        assert!(e[1].contains("nearest depth comes first"), "{e:?}");
        assert!(e[2].starts_with("plan.area_m"), "{e:?}");
    }
}
