//! `trocar report`'s contact sheet: frames of a logged camera (the
//! simulated endoscope) tiled in one PNG, each labelled with its time, so
//! that a run's view can be looked at without a player.

use std::path::Path;

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use plotters::prelude::*;
use serde_json::Value;

use crate::Result;
use crate::plot::{PlotError, register_font};

/// Columns of the sheet.
const COLUMNS: usize = 4;
/// Frames on the sheet at most.
const FRAMES: usize = 12;
/// Width of a tile, px.
const TILE: u32 = 320;

/// One decoded frame.
struct Rgb {
    width: u32,
    height: u32,
    pixels: Vec<u8>,
}

fn decode(v: &Value) -> Option<Rgb> {
    let data = BASE64.decode(v["data"].as_str()?).ok()?;
    if v["format"].as_str() == Some("jpeg") {
        let img = image::load_from_memory_with_format(&data, image::ImageFormat::Jpeg).ok()?;
        let rgb = img.to_rgb8();
        return Some(Rgb {
            width: rgb.width(),
            height: rgb.height(),
            pixels: rgb.into_raw(),
        });
    }
    let (w, h) = (
        u32::try_from(v["width"].as_u64()?).ok()?,
        u32::try_from(v["height"].as_u64()?).ok()?,
    );
    (v["encoding"].as_str() == Some("rgb8") && data.len() == (w * h * 3) as usize).then_some(Rgb {
        width: w,
        height: h,
        pixels: data,
    })
}

/// Writes a sheet of up to 12 frames, evenly spread over `frames` (time s,
/// a `foxglove.CompressedImage` or `foxglove.RawImage`), to `file`;
/// `Ok(false)` when no frame decodes.
///
/// # Errors
/// When the PNG cannot be written.
pub fn write_sheet(frames: &[(f64, Value)], title: &str, file: &Path) -> Result<bool> {
    let n = frames.len().min(FRAMES);
    if n == 0 {
        return Ok(false);
    }
    let picked: Vec<(f64, Rgb)> = (0..n)
        .filter_map(|i| {
            let k = if n == 1 {
                0
            } else {
                i * (frames.len() - 1) / (n - 1)
            };
            let (t, v) = &frames[k];
            decode(v).map(|f| (*t, f))
        })
        .collect();
    let Some(first) = picked.first() else {
        return Ok(false);
    };
    let tile_h =
        (u64::from(TILE) * u64::from(first.1.height) / u64::from(first.1.width.max(1))) as u32;
    let rows = picked.len().div_ceil(COLUMNS) as u32;
    let cols = picked.len().min(COLUMNS) as u32;
    let (w, h) = (cols * TILE, 28 + rows * (tile_h + 22));
    let mut buf = vec![255u8; (w * h * 3) as usize];
    // The frames, scaled to the tile by nearest neighbour.
    for (i, (_, f)) in picked.iter().enumerate() {
        let (x0, y0) = (
            (i as u32 % COLUMNS as u32) * TILE,
            28 + (i as u32 / COLUMNS as u32) * (tile_h + 22) + 20,
        );
        for y in 0..tile_h {
            let sy = (u64::from(y) * u64::from(f.height) / u64::from(tile_h)) as u32;
            for x in 0..TILE {
                let sx = (u64::from(x) * u64::from(f.width) / u64::from(TILE)) as u32;
                let s = ((sy * f.width + sx) * 3) as usize;
                let d = (((y0 + y) * w + x0 + x) * 3) as usize;
                buf[d..d + 3].copy_from_slice(&f.pixels[s..s + 3]);
            }
        }
    }
    let mut captions = vec![(title.to_string(), (8, 6), 16)];
    for (i, (t, _)) in picked.iter().enumerate() {
        let (x0, y0) = (
            (i as u32 % COLUMNS as u32) * TILE,
            28 + (i as u32 / COLUMNS as u32) * (tile_h + 22),
        );
        captions.push((format!("t = {t:.2} s"), (x0 as i32 + 6, y0 as i32 + 3), 14));
    }
    save_captioned(file, &mut buf, (w, h), &captions)?;
    Ok(true)
}

/// Writes the RGB image `buf` of `size` to `file` as a PNG, with each
/// caption `(text, top-left, font size px)` drawn on it.
pub(crate) fn save_captioned(
    file: &Path,
    buf: &mut [u8],
    size: (u32, u32),
    captions: &[(String, (i32, i32), u32)],
) -> std::result::Result<(), PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: file.display().to_string(),
        message: e.to_string(),
    };
    {
        let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
        register_font();
        for (text, at, px) in captions {
            root.draw(&Text::new(text.clone(), *at, ("sans-serif", *px)))
                .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
    }
    image::save_buffer(file, buf, size.0, size.1, image::ColorType::Rgb8).map_err(|e| err(&e))
}
