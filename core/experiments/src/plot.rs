//! PNG line plots with panels (plotters, bitmap backend, an embedded font:
//! no system library needed).

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

/// One line of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// The legend label.
    pub label: String,
    /// The points `(x, y)`.
    pub points: Vec<(f64, f64)>,
}

/// Markers drawn on top of a panel's lines (e.g. "a new reference is sent").
#[derive(Debug, Clone)]
pub struct Markers {
    /// The legend label.
    pub label: String,
    /// The points `(x, y)`.
    pub points: Vec<(f64, f64)>,
}

/// One panel: axes, lines, optional horizontal guide lines.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Crosses on top of the lines.
    pub markers: Option<Markers>,
    /// Horizontal dashed guides (e.g. ± a velocity limit).
    pub guides: Vec<f64>,
    /// Logarithmic y axis (values ≤ 0 are left out).
    pub log_y: bool,
}

/// What went wrong drawing a plot.
#[derive(Debug, thiserror::Error)]
#[error("cannot write plot {path}: {message}")]
pub struct PlotError {
    /// The file.
    pub path: String,
    /// The drawing backend's message.
    pub message: String,
}

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Registers the embedded font as plotters' `sans-serif` (once per
/// process); call it before drawing text with plotters yourself.
pub fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in and known to parse; a failure would only
        // leave labels out, never break a plot.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// The `i`-th colour of the plots' palette (matplotlib's tab10 order).
#[must_use]
pub fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    C[i % C.len()]
}

fn bounds(panel: &Panel) -> (f64, f64, f64, f64) {
    let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
    let mut ys = (f64::INFINITY, f64::NEG_INFINITY);
    let marks = panel.markers.iter().flat_map(|m| m.points.iter());
    for &(x, y) in panel
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .chain(marks)
    {
        if !x.is_finite() || !y.is_finite() || (panel.log_y && y <= 0.0) {
            continue;
        }
        xs = (xs.0.min(x), xs.1.max(x));
        ys = (ys.0.min(y), ys.1.max(y));
    }
    for &g in &panel.guides {
        ys = (ys.0.min(g), ys.1.max(g));
    }
    if !xs.0.is_finite() {
        xs = (0.0, 1.0);
    }
    if !ys.0.is_finite() {
        ys = if panel.log_y {
            (1e-6, 1.0)
        } else {
            (-1.0, 1.0)
        };
    }
    if xs.1 <= xs.0 {
        xs.1 = xs.0 + 1.0;
    }
    if panel.log_y {
        (xs.0, xs.1, ys.0 / 1.5, ys.1 * 1.5)
    } else {
        let pad = ((ys.1 - ys.0) * 0.05).max(1e-12);
        (xs.0, xs.1, ys.0 - pad, ys.1 + pad)
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

macro_rules! draw_panel {
    ($area:expr, $panel:expr, $x:expr, $y:expr) => {{
        let panel: &Panel = $panel;
        let mut chart = ChartBuilder::on($area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d($x, $y)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| e.to_string())?;
        let (x0, x1, _, _) = bounds(panel);
        for &g in &panel.guides {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x0, g), (x1, g)],
                    6,
                    4,
                    BLACK.mix(0.5).stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
        }
        for (i, s) in panel.series.iter().enumerate() {
            let c = color(i);
            let pts = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && (!panel.log_y || *y > 0.0));
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
        }
        if let Some(m) = &panel.markers {
            let pts = m
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && (!panel.log_y || *y > 0.0));
            chart
                .draw_series(pts.map(|p| Cross::new(p, 4, BLUE.stroke_width(1))))
                .map_err(|e| e.to_string())?
                .label(m.label.as_str())
                .legend(|(x, y)| Cross::new((x + 8, y), 4, BLUE.stroke_width(1)));
        }
        if !panel.series.is_empty() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.4))
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok::<(), String>(())
    }};
}

fn draw(area: &Area<'_>, panel: &Panel) -> Result<(), String> {
    let (x0, x1, y0, y1) = bounds(panel);
    if panel.log_y {
        draw_panel!(area, panel, x0..x1, (y0..y1).log_scale())
    } else {
        draw_panel!(area, panel, x0..x1, y0..y1)
    }
}

/// Writes `panels` as a grid of `cols` columns into the PNG at `path`, each
/// panel `panel_size` pixels, under a `title`.
///
/// # Errors
/// [`PlotError`] when the file cannot be written.
pub fn write_panels(
    path: &Path,
    title: &str,
    panels: &[Panel],
    cols: usize,
    panel_size: (u32, u32),
) -> Result<(), PlotError> {
    register_font();
    let err = |message: String| PlotError {
        path: path.display().to_string(),
        message,
    };
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let (w, h) = panel_size;
    let (cols_u, rows_u) = (
        u32::try_from(cols).unwrap_or(1),
        u32::try_from(rows).unwrap_or(1),
    );
    let root = BitMapBackend::new(path, (w * cols_u, h * rows_u + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((rows, cols));
    for (area, panel) in areas.iter().zip(panels) {
        draw(area, panel).map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}
