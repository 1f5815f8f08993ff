//! The tool a robot holds: an endoscope or an instrument, as the `[tool]`
//! table of a robot file describes it (docs/robot-files.md#tool). The
//! kinematics do not need it — the effector frame is the shaft's trocar
//! mark, z along the shaft — but drawing the robot and rendering the
//! endoscope's image do: the shaft's length and diameter, where its tip is,
//! and the optics.

use std::path::Path;

use serde::Deserialize;

use crate::robot_file::Num;
use crate::{Error, Result};

/// What the robot holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ToolKind {
    /// A rigid endoscope: a camera at the tip looking along the shaft (or
    /// at the optics angle from it).
    Endoscope,
    /// A rigid instrument (grasper, scissors): a shaft with jaws at the tip.
    Instrument,
}

/// A straight shaft along the effector frame's z axis.
///
/// In effector coordinates the shaft runs from `z = tip − length` (the
/// proximal end, at the robot's flange) to `z = tip` (the distal tip inside
/// the patient); the effector origin, `z = 0`, is the trocar mark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tool {
    /// Endoscope or instrument.
    pub kind: ToolKind,
    /// Shaft length, proximal end to tip, m (default 0.30).
    pub length: f64,
    /// From the trocar mark to the tip along z, m (default 0.10).
    pub tip: f64,
    /// Shaft diameter, m (default 0.010).
    pub diameter: f64,
    /// Endoscope optics: the angle between the shaft and the viewing
    /// direction, rad (0° or 30° on most laparoscopes; default 0). The view
    /// tilts towards the image's "down" (−y of the effector frame).
    pub optics: f64,
    /// Endoscope horizontal field of view, rad (default 70°).
    pub fov: f64,
}

impl Tool {
    /// The default tool of `kind` (a 10 mm, 0.30 m shaft whose tip is
    /// 0.10 m past the trocar mark; 0° optics, 70° field of view).
    #[must_use]
    pub fn new(kind: ToolKind) -> Self {
        Self {
            kind,
            length: 0.30,
            tip: 0.10,
            diameter: 0.010,
            optics: 0.0,
            fov: 70f64.to_radians(),
        }
    }

    /// The shaft's proximal end and tip in effector coordinates (z values).
    #[must_use]
    pub fn shaft_z(&self) -> (f64, f64) {
        (self.tip - self.length, self.tip)
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ToolSpec {
    kind: ToolKind,
    length: Option<Num>,
    tip: Option<Num>,
    diameter: Option<Num>,
    optics: Option<Num>,
    fov: Option<Num>,
}

impl ToolSpec {
    /// The tool, or what is wrong with it.
    pub(crate) fn tool(&self) -> std::result::Result<Tool, String> {
        let mut t = Tool::new(self.kind);
        let take = |v: Option<Num>, d: f64| v.map_or(d, |n| n.0);
        t.length = take(self.length, t.length);
        t.tip = take(self.tip, t.tip);
        t.diameter = take(self.diameter, t.diameter);
        t.optics = take(self.optics, t.optics);
        t.fov = take(self.fov, t.fov);
        if !(t.length.is_finite() && t.length > 0.0 && t.length <= 2.0) {
            return Err(format!(
                "tool length = {} m: a shaft is longer than 0 and at most 2 m",
                t.length
            ));
        }
        if !(t.tip.is_finite() && t.tip <= t.length && t.tip > -t.length) {
            return Err(format!(
                "tool tip = {} m: the tip lies on the shaft, at most `length` ({} m) past the trocar mark",
                t.tip, t.length
            ));
        }
        if !(t.diameter.is_finite() && t.diameter > 0.0 && t.diameter <= 0.05) {
            return Err(format!(
                "tool diameter = {} m: laparoscopic shafts are 0 to 0.05 m across (write metres: 0.010 for 10 mm)",
                t.diameter
            ));
        }
        if !(t.optics.is_finite() && (0.0..std::f64::consts::FRAC_PI_2).contains(&t.optics)) {
            return Err(format!(
                "tool optics = {}°: an optics angle is 0° or more and less than 90° (e.g. \"30deg\")",
                t.optics.to_degrees()
            ));
        }
        if !(t.fov.is_finite() && t.fov > 0.0 && t.fov < 170f64.to_radians()) {
            return Err(format!(
                "tool fov = {}°: a field of view is between 0° and 170° (e.g. \"70deg\")",
                t.fov.to_degrees()
            ));
        }
        Ok(t)
    }
}

/// The `[tool]` of a robot file, or `None` when it has none (a bare arm,
/// a URDF file). Reads the file again: the kinematics never need it.
///
/// # Errors
/// [`Error::Io`] when the file cannot be read; [`Error::RobotFile`] for a
/// malformed `[tool]` table.
pub fn load_tool(path: &Path) -> Result<Option<Tool>> {
    let ext = path.extension().and_then(|e| e.to_str());
    if matches!(ext, Some("urdf" | "xml" | "URDF" | "XML")) {
        return Ok(None);
    }
    let src = crate::read_model(path)?;
    // The robot file parser checks the whole file (and this table's keys);
    // here only the tool is read.
    crate::robot_file::parse_robot_file(path, &src)?;
    #[derive(Deserialize)]
    struct Wrap {
        tool: Option<toml::Spanned<ToolSpec>>,
    }
    let w: Wrap = toml::from_str(&src).map_err(|e| Error::RobotFile {
        path: path.to_path_buf(),
        line: 1,
        column: 1,
        message: e.message().to_string(),
    })?;
    let Some(spec) = w.tool else {
        return Ok(None);
    };
    spec.get_ref().tool().map(Some).map_err(|message| {
        let (line, column) = crate::robot_file::line_col(&src, spec.span().start);
        Error::RobotFile {
            path: path.to_path_buf(),
            line,
            column,
            message,
        }
    })
}
