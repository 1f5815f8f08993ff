//! The plan's pictures (`trocar plan --plot DIR`): per robot, a map of
//! its cone coloured by reachability and by `σ_min(N)`; for the room, a
//! top view with the arms where two of them come closest.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use trocar_experiments::plot::{PlotError, color, register_font};

use crate::arm::Arm;
use crate::cone::{DEPTHS, ROLLS};
use crate::pairs::Body;
use crate::{ArmPlan, Error, Plan, Result};

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn err(path: &Path) -> impl Fn(String) -> PlotError + '_ {
    move |message| PlotError {
        path: path.display().to_string(),
        message,
    }
}

/// Writes `<robot>-cone.png` for every planned robot and `room-top.png`
/// into `dir` (created if needed); returns the files written.
///
/// # Errors
/// [`Error::PlotDir`] when `dir` cannot be created, [`Error::Plot`] when a
/// file cannot be written.
pub fn write_all(dir: &Path, arms: &[Arm], plan: &Plan) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|source| Error::PlotDir {
        path: dir.display().to_string(),
        source,
    })?;
    register_font();
    let mut files = Vec::new();
    for (arm, p) in arms.iter().zip(&plan.robots) {
        if p.outcomes.is_empty() {
            continue;
        }
        let f = dir.join(format!("{}-cone.png", arm.name));
        cone_map(&f, arm, p)?;
        files.push(f);
    }
    let f = dir.join("room-top.png");
    top_view(&f, arms, plan)?;
    files.push(f);
    Ok(files)
}

/// One direction of the cone: where it is drawn, how many of its rolls
/// were reached, its smallest σ_min(N).
struct Dot {
    xy: (f64, f64),
    reached: usize,
    sigma: f64,
}

fn dots(p: &ArmPlan, depth: usize) -> Vec<Dot> {
    p.outcomes
        .chunks(ROLLS)
        .skip(depth)
        .step_by(DEPTHS)
        .map(|rolls| {
            let s = rolls[0].sample;
            let t = s.tilt_rad.to_degrees();
            Dot {
                xy: (t * s.azimuth_rad.cos(), t * s.azimuth_rad.sin()),
                reached: rolls.iter().filter(|o| o.reached).count(),
                sigma: rolls
                    .iter()
                    .map(|o| o.min_sigma)
                    .fold(f64::INFINITY, f64::min),
            }
        })
        .collect()
}

/// A blue (high) to red (low) ramp for `v` in 0…1.
fn ramp(v: f64) -> RGBColor {
    let v = v.clamp(0.0, 1.0);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let c = |a: f64, b: f64| (a + (b - a) * v).round() as u8;
    RGBColor(c(214.0, 31.0), c(39.0, 119.0), c(40.0, 180.0))
}

fn cone_map(path: &Path, arm: &Arm, p: &ArmPlan) -> Result<()> {
    let e = err(path);
    let root = BitMapBackend::new(path, (360 * 3, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let title = format!(
        "{}: {:.1} % of the cone reached ({} samples, ±{:.0}°, rolls ±{:.0}°)",
        arm.name,
        (p.reachable_fraction * 1000.0).floor() / 10.0,
        p.outcomes.len(),
        arm.task.cone_rad.to_degrees(),
        arm.task.roll_rad.to_degrees()
    );
    let root = root
        .titled(&title, ("sans-serif", 20))
        .map_err(|x| e(x.to_string()))?;
    let rows = root.split_evenly((2, DEPTHS));
    let all_sigma: Vec<f64> = p
        .outcomes
        .iter()
        .map(|o| o.min_sigma)
        .filter(|s| s.is_finite())
        .collect();
    let lo = all_sigma.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all_sigma.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let r = arm.task.cone_rad.to_degrees() * 1.2 + 1.0;
    for d in 0..DEPTHS {
        let depth = p
            .outcomes
            .get(d * ROLLS)
            .map_or(0.0, |o| o.sample.depth_m * 1e3);
        let ds = dots(p, d);
        for (row, sigma) in [(0, false), (1, true)] {
            let area = &rows[row * DEPTHS + d];
            let caption = if sigma {
                format!("σ_min(N) at {depth:.0} mm ({lo:.2e} red … {hi:.2e} blue)")
            } else {
                format!("reached at depth {depth:.0} mm (green: every roll)")
            };
            draw_dots(area, &caption, r, &ds, |dot| {
                if sigma {
                    let v = if hi > lo {
                        (dot.sigma - lo) / (hi - lo)
                    } else {
                        1.0
                    };
                    ramp(v)
                } else {
                    match dot.reached {
                        n if n == ROLLS => RGBColor(44, 160, 44),
                        0 => RGBColor(214, 39, 40),
                        _ => RGBColor(255, 127, 14),
                    }
                }
            })
            .map_err(&e)?;
        }
    }
    root.present().map_err(|x| e(x.to_string()))?;
    Ok(())
}

fn draw_dots(
    area: &Area<'_>,
    caption: &str,
    r: f64,
    dots: &[Dot],
    fill: impl Fn(&Dot) -> RGBColor,
) -> std::result::Result<(), String> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 13))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(36)
        .build_cartesian_2d(-r..r, -r..r)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("tilt toward trocar x, °")
        .y_desc("toward y, °")
        .label_style(("sans-serif", 11))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(
            dots.iter()
                .map(|d| Circle::new(d.xy, 9, ShapeStyle::from(&fill(d)).filled())),
        )
        .map_err(|e| e.to_string())?;
    Ok(())
}

fn top_view(path: &Path, arms: &[Arm], plan: &Plan) -> Result<()> {
    let e = err(path);
    // The pair that comes closest, at that moment; everyone else at start.
    let worst = plan
        .pairs
        .iter()
        .min_by(|a, b| a.bodies.distance_m.total_cmp(&b.bodies.distance_m));
    let mut configs: Vec<Vec<f64>> = plan.robots.iter().map(|r| r.start.q.clone()).collect();
    let mut title = "the room from above, as set up".to_string();
    let mut closest = None;
    if let Some(w) = worst {
        for (k, name) in [&w.a, &w.b].into_iter().enumerate() {
            if let Some(i) = plan.robots.iter().position(|r| &r.name == name) {
                configs[i].clone_from(&w.bodies.q[k]);
            }
        }
        title = format!(
            "from above: {} and {} closest, {:.0} mm{}",
            w.a,
            w.b,
            w.bodies.distance_m * 1e3,
            w.bodies
                .moving
                .as_ref()
                .map_or(String::new(), |m| format!(" ({m} moving)"))
        );
        closest = Some(w.bodies.points);
    }
    let drawn: Vec<(usize, Vec<crate::pairs::Capsule>)> = arms
        .iter()
        .zip(&configs)
        .enumerate()
        .map(|(i, (a, q))| (i, Body::of(a).at(a, q)))
        .collect();
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for (_, caps) in &drawn {
        for c in caps {
            for p in [c.axis.a, c.axis.b] {
                xs.push(p[0]);
                ys.push(p[1]);
            }
        }
    }
    let span = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() {
            (lo, hi)
        } else {
            (-1.0, 1.0)
        }
    };
    let ((x0, x1), (y0, y1)) = (span(&xs), span(&ys));
    let half = ((x1 - x0).max(y1 - y0) / 2.0 + 0.15).max(0.3);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let size = 900u32;
    let root = BitMapBackend::new(path, (size, size)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(&title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
        .map_err(|x| e(x.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("room x, m")
        .y_desc("room y, m")
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|x| e(x.to_string()))?;
    let px_per_m = f64::from(size - 80) / (2.0 * half);
    for (i, caps) in &drawn {
        let c = color(*i);
        let mut first = true;
        for cap in caps {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let width = ((2.0 * cap.radius * px_per_m).round() as u32).max(2);
            let style = ShapeStyle::from(&c.mix(0.75)).stroke_width(width);
            let line = PathElement::new(
                vec![
                    (cap.axis.a[0], cap.axis.a[1]),
                    (cap.axis.b[0], cap.axis.b[1]),
                ],
                style,
            );
            let s = chart
                .draw_series(std::iter::once(line))
                .map_err(|x| e(x.to_string()))?;
            if first {
                s.label(arms[*i].name.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(6))
                });
                first = false;
            }
        }
        let t = arms[*i].trocar.translation();
        chart
            .draw_series(std::iter::once(Cross::new(
                (t[0], t[1]),
                6,
                BLACK.stroke_width(2),
            )))
            .map_err(|x| e(x.to_string()))?;
    }
    if let Some([a, b]) = closest {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(a[0], a[1]), (b[0], b[1])],
                RED.stroke_width(3),
            )))
            .map_err(|x| e(x.to_string()))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))?;
    Ok(())
}
