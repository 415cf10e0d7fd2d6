//! `culturesim build --map FILE.png`: a picture of the culture — the adhesion map in grey
//! (brighter = more adhesive), excitatory cells red, inhibitory cells blue, a sample of
//! connections in yellow, the electrodes with their sensing radius and names.

use std::path::Path;

use font8x8::UnicodeFonts;
use image::{Rgb, RgbImage};
use imageproc::drawing::{
    draw_antialiased_line_segment_mut, draw_filled_circle_mut, draw_hollow_circle_mut,
};

use super::{AdhesionMap, CellKind, Culture};

/// Most connections drawn (a uniform sample beyond that).
pub const MAX_CONNECTIONS_DRAWN: usize = 3000;

const EXC: Rgb<u8> = Rgb([235, 80, 60]);
const INH: Rgb<u8> = Rgb([70, 150, 255]);
const LINK: Rgb<u8> = Rgb([255, 220, 90]);
const PAD: Rgb<u8> = Rgb([255, 255, 255]);
const RADIUS: Rgb<u8> = Rgb([90, 230, 220]);

/// Draw `culture` over `map` at `px` pixels across the dish.
pub fn render(culture: &Culture, map: &AdhesionMap, px: u32) -> RgbImage {
    let px = px.clamp(64, 8192);
    let margin = 24u32;
    let mut img = RgbImage::new(px, px + margin);
    let scale = px as f32 / culture.dish_um.max(1.0);
    // Adhesion map, nearest site per pixel, below a title strip.
    let n = map.n.max(1);
    let grid_um = n as f32 * culture.site_um;
    let offset = (culture.dish_um - grid_um) / 2.0;
    for y in 0..px {
        for x in 0..px {
            let (ux, uy) = (
                (x as f32 + 0.5) / scale - offset,
                (y as f32 + 0.5) / scale - offset,
            );
            let v = if ux >= 0.0 && uy >= 0.0 && ux < grid_um && uy < grid_um && !map.p.is_empty() {
                let (c, r) = (
                    (ux / culture.site_um) as usize,
                    (uy / culture.site_um) as usize,
                );
                map.p[r.min(n - 1) * n + c.min(n - 1)]
            } else {
                0.0
            };
            let g = (25.0 + 95.0 * v) as u8;
            img.put_pixel(x, y + margin, Rgb([g, g, g]));
        }
    }
    let to_px = |x_um: f32, y_um: f32| (x_um * scale, y_um * scale + margin as f32);
    // A uniform sample of connections.
    let s = &culture.synapses;
    let m = s.synapses();
    if m > 0 {
        let stride = m.div_ceil(MAX_CONNECTIONS_DRAWN).max(1);
        let mut pre = 0usize;
        for k in (0..m).step_by(stride) {
            while s.row_ptr[pre + 1] as usize <= k {
                pre += 1;
            }
            let post = s.target[k] as usize;
            let a = to_px(culture.cells.pos_um[pre].x, culture.cells.pos_um[pre].y);
            let b = to_px(culture.cells.pos_um[post].x, culture.cells.pos_um[post].y);
            draw_antialiased_line_segment_mut(
                &mut img,
                (a.0 as i32, a.1 as i32),
                (b.0 as i32, b.1 as i32),
                LINK,
                |line: Rgb<u8>, under: Rgb<u8>, w: f32| blend(under, line, 0.45 * w),
            );
        }
    }
    // Cells: a soma is about 10 µm across, at least one pixel.
    let r = ((5.0 * scale).round() as i32).max(0);
    for i in 0..culture.cells.len() {
        let (x, y) = to_px(culture.cells.pos_um[i].x, culture.cells.pos_um[i].y);
        let colour = match culture.cells.kind[i] {
            CellKind::Excitatory => EXC,
            CellKind::Inhibitory => INH,
        };
        if r == 0 {
            if x >= 0.0 && y >= 0.0 && (x as u32) < px && (y as u32) < px + margin {
                img.put_pixel(x as u32, y as u32, colour);
            }
        } else {
            draw_filled_circle_mut(&mut img, (x as i32, y as i32), r, colour);
        }
    }
    // Electrodes.
    let text_scale = if px >= 1500 { 2 } else { 1 };
    for e in &culture.layout.electrodes {
        let (x, y) = to_px(e.pos_um.x, e.pos_um.y);
        let c = (x as i32, y as i32);
        draw_hollow_circle_mut(
            &mut img,
            c,
            ((culture.layout.radius_um * scale) as i32).max(2),
            RADIUS,
        );
        draw_filled_circle_mut(
            &mut img,
            c,
            ((e.diameter_um / 2.0 * scale) as i32).max(1),
            PAD,
        );
        let off = (culture.layout.radius_um * scale) as i32 / 2 + 2;
        draw_text(&mut img, c.0 + off, c.1 + off, &e.name, PAD, text_scale);
    }
    let title = format!(
        "{} cells ({} E red, {} I blue), {} synapses ({} drawn), seed {}",
        culture.cells.len(),
        culture.cells.excitatory(),
        culture.cells.len() - culture.cells.excitatory(),
        m,
        m.min(MAX_CONNECTIONS_DRAWN),
        culture.seed
    );
    draw_text(&mut img, 6, 8, &title, PAD, 1);
    img
}

/// Render and save as PNG.
pub fn save_png(culture: &Culture, map: &AdhesionMap, path: &Path) -> Result<(), String> {
    render(culture, map, 1024)
        .save(path)
        .map_err(|e| format!("cannot write map {}: {e}", path.display()))
}

fn blend(under: Rgb<u8>, over: Rgb<u8>, alpha: f32) -> Rgb<u8> {
    let a = alpha.clamp(0.0, 1.0);
    let mix = |u: u8, o: u8| (u as f32 * (1.0 - a) + o as f32 * a).round() as u8;
    Rgb([
        mix(under.0[0], over.0[0]),
        mix(under.0[1], over.0[1]),
        mix(under.0[2], over.0[2]),
    ])
}

/// 8×8 bitmap text (ASCII), `scale` pixels per font pixel.
pub fn draw_text(img: &mut RgbImage, x: i32, y: i32, text: &str, colour: Rgb<u8>, scale: i32) {
    let (w, h) = (img.width() as i32, img.height() as i32);
    for (ci, ch) in text.chars().enumerate() {
        let Some(glyph) = font8x8::BASIC_FONTS.get(ch) else {
            continue;
        };
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let px = x + (ci as i32 * 8 + col) * scale + dx;
                        let py = y + row as i32 * scale + dy;
                        if px >= 0 && py >= 0 && px < w && py < h {
                            img.put_pixel(px as u32, py as u32, colour);
                        }
                    }
                }
            }
        }
    }
}
