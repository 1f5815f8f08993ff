//! A trocar registered in the room: the `trocar = { point = [x, y, z] }`
//! table of a workspace's robot, as `trocar register trocar --write` stores
//! it. One reading for everything that uses it (the RCM controller, the
//! supervisor, the tracker), so that they cannot disagree on what a table
//! means.

use crate::{Error, Result, SerialChain};

/// The default bound on how far a registered trocar point may be from the
/// effector at the robot's initial joints, mm (`trocar.max_offset_mm`).
pub const TROCAR_MAX_OFFSET_MM: f64 = 2.0;

/// A registered trocar point and how far from the start pose it may be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisteredTrocar {
    /// The point, m, in the room's frame (the frame the chain's FKM gives
    /// once the robot's `base` is applied).
    pub point: [f64; 3],
    /// The largest accepted distance from the effector at the initial
    /// joints, m.
    pub max_offset_m: f64,
}

fn number(v: &toml::Value) -> Option<f64> {
    #[allow(clippy::cast_precision_loss)]
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// The registered trocar of a robot's `trocar` table, if it has a `point`.
///
/// # Errors
/// [`Error::Trocar`]: a `point` that is not three finite numbers, a
/// `max_offset_mm` that is not a positive number.
pub fn registered_trocar(table: Option<&toml::Table>) -> Result<Option<RegisteredTrocar>> {
    let Some(t) = table else {
        return Ok(None);
    };
    let Some(p) = t.get("point") else {
        return Ok(None);
    };
    let v: Vec<f64> = p
        .as_array()
        .map(|a| a.iter().filter_map(number).collect())
        .unwrap_or_default();
    let three = p.as_array().is_some_and(|a| a.len() == 3);
    if !three || v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
        return Err(Error::Trocar(format!(
            "trocar.point = {p}: give three numbers [x, y, z] in metres (trocar register trocar --write stores it)"
        )));
    }
    let max_mm = match t.get("max_offset_mm") {
        None => TROCAR_MAX_OFFSET_MM,
        Some(m) => number(m)
            .filter(|m| m.is_finite() && *m > 0.0)
            .ok_or_else(|| {
                Error::Trocar(format!(
                    "trocar.max_offset_mm = {m}: give a positive number"
                ))
            })?,
    };
    Ok(Some(RegisteredTrocar {
        point: [v[0], v[1], v[2]],
        max_offset_m: max_mm / 1000.0,
    }))
}

impl RegisteredTrocar {
    /// How far the point is from `chain`'s effector at `q`, m.
    ///
    /// # Errors
    /// [`Error::Trocar`] when it is farther than [`Self::max_offset_m`]
    /// (naming both positions and the distance), and the FKM's errors.
    pub fn check_at(&self, chain: &SerialChain, q: &[f64]) -> Result<f64> {
        let start = chain.fkm(q)?.translation();
        let d = (0..3)
            .map(|i| (start[i] - self.point[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        if d.is_nan() || d > self.max_offset_m {
            return Err(Error::Trocar(format!(
                "the registered trocar [{:.4}, {:.4}, {:.4}] m is {:.2} mm from the effector at the initial joints [{:.4}, {:.4}, {:.4}] m (at most {:.2} mm, trocar.max_offset_mm): register again, or start the arm at the trocar",
                self.point[0],
                self.point[1],
                self.point[2],
                d * 1e3,
                start[0],
                start[1],
                start[2],
                self.max_offset_m * 1e3
            )));
        }
        Ok(d)
    }
}
