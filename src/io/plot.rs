//! Small PNG line plots (axes, ticks, labels, several series) drawn with `imageproc` and the
//! 8×8 bitmap font, so plots need no font files or system libraries. Used by
//! `culturesim neuron --plot`.

use std::path::Path;

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_line_segment_mut};
use imageproc::rect::Rect;

use crate::culture::map::draw_text;

const BG: Rgb<u8> = Rgb([255, 255, 255]);
const AXIS: Rgb<u8> = Rgb([40, 40, 40]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);
/// Series colours, in order.
pub const PALETTE: [Rgb<u8>; 6] = [
    Rgb([31, 119, 180]),
    Rgb([214, 39, 40]),
    Rgb([44, 160, 44]),
    Rgb([255, 127, 14]),
    Rgb([148, 103, 189]),
    Rgb([23, 190, 207]),
];

/// One series of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub colour: Rgb<u8>,
}

/// A line plot.
#[derive(Debug, Clone)]
pub struct LinePlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub width: u32,
    pub height: u32,
    /// Vertical marks (x positions), e.g. spike times.
    pub marks: Vec<f64>,
    /// Shaded x intervals (from, to, colour, label), e.g. stimulation epochs.
    pub bands: Vec<(f64, f64, Rgb<u8>, String)>,
}

impl LinePlot {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            width: 900,
            height: 420,
            marks: Vec::new(),
            bands: Vec::new(),
        }
    }

    pub fn add(&mut self, label: &str, points: Vec<(f64, f64)>) {
        let colour = PALETTE[self.series.len() % PALETTE.len()];
        self.series.push(Series {
            label: label.into(),
            points,
            colour,
        });
    }

    /// Draw the plot.
    pub fn render(&self) -> RgbImage {
        let (w, h) = (self.width.max(200), self.height.max(150));
        let mut img = RgbImage::from_pixel(w, h, BG);
        let (left, right, top, bottom) = (70i32, 20i32, 44i32, 45i32);
        let (pw, ph) = (w as i32 - left - right, h as i32 - top - bottom);
        let pts = self.series.iter().flat_map(|s| s.points.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in pts {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        if y1 <= y0 {
            y0 -= 0.5;
            y1 += 0.5;
        }
        let pad = 0.05 * (y1 - y0);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let sx = |x: f64| left as f32 + ((x - x0) / (x1 - x0)) as f32 * pw as f32;
        let sy = |y: f64| top as f32 + ph as f32 - ((y - y0) / (y1 - y0)) as f32 * ph as f32;
        // Bands under everything.
        for (a, b, colour, label) in &self.bands {
            let (xa, xb) = (sx(a.max(x0)), sx(b.min(x1)));
            if xb > xa {
                draw_filled_rect_mut(
                    &mut img,
                    Rect::at(xa as i32, top).of_size((xb - xa).max(1.0) as u32, ph as u32),
                    *colour,
                );
                draw_text(&mut img, xa as i32 + 3, top + 3, label, AXIS, 1);
            }
        }
        // Grid and ticks.
        for (k, v) in ticks(x0, x1, 8).into_iter().enumerate() {
            let x = sx(v);
            draw_line_segment_mut(&mut img, (x, top as f32), (x, (top + ph) as f32), GRID);
            let _ = k;
            let t = tick_label(v);
            draw_text(
                &mut img,
                x as i32 - 4 * t.len() as i32,
                top + ph + 6,
                &t,
                AXIS,
                1,
            );
        }
        for v in ticks(y0, y1, 6) {
            let y = sy(v);
            draw_line_segment_mut(&mut img, (left as f32, y), ((left + pw) as f32, y), GRID);
            let t = tick_label(v);
            draw_text(
                &mut img,
                left - 6 - 8 * t.len() as i32,
                y as i32 - 4,
                &t,
                AXIS,
                1,
            );
        }
        for &m in &self.marks {
            let x = sx(m);
            draw_line_segment_mut(
                &mut img,
                (x, top as f32),
                (x, (top + 8) as f32),
                Rgb([214, 39, 40]),
            );
        }
        // Axes.
        draw_line_segment_mut(
            &mut img,
            (left as f32, (top + ph) as f32),
            ((left + pw) as f32, (top + ph) as f32),
            AXIS,
        );
        draw_line_segment_mut(
            &mut img,
            (left as f32, top as f32),
            (left as f32, (top + ph) as f32),
            AXIS,
        );
        // Series.
        for s in &self.series {
            for pair in s.points.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                if a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite() {
                    draw_line_segment_mut(
                        &mut img,
                        (sx(a.0), sy(a.1)),
                        (sx(b.0), sy(b.1)),
                        s.colour,
                    );
                }
            }
        }
        // Labels and legend.
        draw_text(&mut img, left, 10, &self.title, AXIS, 1);
        let xl = &self.x_label;
        draw_text(
            &mut img,
            left + pw / 2 - 4 * xl.len() as i32,
            h as i32 - 16,
            xl,
            AXIS,
            1,
        );
        draw_text(&mut img, 4, top - 12, &self.y_label, AXIS, 1);
        // The legend sits in the margin above the plot, right-aligned, so it hides no data.
        let mut lx = left + pw;
        for s in self.series.iter().rev().filter(|s| !s.label.is_empty()) {
            lx -= 8 * s.label.len() as i32 + 16;
            draw_filled_rect_mut(&mut img, Rect::at(lx, top - 10).of_size(12, 4), s.colour);
            draw_text(&mut img, lx + 16, top - 12, &s.label, AXIS, 1);
            lx -= 16;
        }
        img
    }

    pub fn save(&self, path: &Path) -> Result<(), String> {
        self.render()
            .save(path)
            .map_err(|e| format!("cannot write plot {}: {e}", path.display()))
    }
}

/// About `n` round tick values covering [lo, hi].
pub fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = hi - lo;
    if span.is_nan() || span <= 0.0 || !span.is_finite() {
        return vec![lo];
    }
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|&s| s >= raw)
        .unwrap_or(10.0 * mag);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while v <= hi + 1e-9 * span && out.len() < 50 {
        out.push(if v.abs() < 1e-12 * span { 0.0 } else { v });
        v += step;
    }
    out
}

fn tick_label(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A spike raster: one row per channel, a tick per spike.
pub fn raster_png(
    title: &str,
    names: &[String],
    spikes: &[(f64, usize)],
    t_max: f64,
    bands: &[(f64, f64, Rgb<u8>, String)],
) -> RgbImage {
    let rows = names.len().max(1) as i32;
    let (left, right, top, bottom) = (40i32, 20i32, 30i32, 40i32);
    let row_h = 8i32;
    let (w, h) = (1000u32, (top + bottom + rows * row_h) as u32);
    let pw = w as i32 - left - right;
    let mut img = RgbImage::from_pixel(w, h, BG);
    let t_max = if t_max > 0.0 { t_max } else { 1.0 };
    let sx = |t: f64| left + ((t / t_max) * pw as f64) as i32;
    for (a, b, colour, label) in bands {
        let (xa, xb) = (sx(a.max(0.0)), sx(b.min(t_max)));
        if xb > xa {
            draw_filled_rect_mut(
                &mut img,
                Rect::at(xa, top).of_size((xb - xa) as u32, (rows * row_h) as u32),
                *colour,
            );
            draw_text(&mut img, xa + 3, top - 12, label, AXIS, 1);
        }
    }
    for (i, name) in names.iter().enumerate() {
        if i % 4 == 0 {
            draw_text(&mut img, 4, top + i as i32 * row_h, name, AXIS, 1);
        }
    }
    for &(t, c) in spikes {
        let x = sx(t);
        let y = top + c as i32 * row_h;
        if x >= left && x < left + pw {
            draw_line_segment_mut(
                &mut img,
                (x as f32, y as f32 + 1.0),
                (x as f32, (y + row_h - 2) as f32),
                Rgb([20, 20, 20]),
            );
        }
    }
    for v in ticks(0.0, t_max, 10) {
        let x = sx(v);
        let t = tick_label(v);
        draw_text(
            &mut img,
            x - 4 * t.len() as i32,
            top + rows * row_h + 6,
            &t,
            AXIS,
            1,
        );
    }
    draw_text(&mut img, left, 8, title, AXIS, 1);
    draw_text(
        &mut img,
        left + pw / 2 - 32,
        h as i32 - 14,
        "time (s)",
        AXIS,
        1,
    );
    img
}

/// A grid of small trace panels (min/max envelope per bin), one per channel, placed at
/// `(col, row)` cells.
pub fn trace_grid_png(
    title: &str,
    cells: &[(usize, usize, String)],
    envelope: &[Vec<(f64, f64)>],
    cols: usize,
    rows: usize,
) -> RgbImage {
    let (cw, ch, top) = (150i32, 90i32, 24i32);
    let (w, h) = ((cols as i32 * cw) as u32, (top + rows as i32 * ch) as u32);
    let mut img = RgbImage::from_pixel(w.max(200), h.max(100), BG);
    draw_text(&mut img, 6, 8, title, AXIS, 1);
    let bins = envelope.len().max(1);
    for (k, (col, row, name)) in cells.iter().enumerate() {
        let (x0, y0) = (*col as i32 * cw, top + *row as i32 * ch);
        draw_line_segment_mut(
            &mut img,
            (x0 as f32, y0 as f32),
            ((x0 + cw - 4) as f32, y0 as f32),
            GRID,
        );
        draw_text(&mut img, x0 + 4, y0 + 4, name, AXIS, 1);
        let (lo, hi) = envelope
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), b| {
                b.get(k).map_or((lo, hi), |&(a, z)| (lo.min(a), hi.max(z)))
            });
        if !(lo.is_finite() && hi.is_finite()) {
            continue;
        }
        let span = if hi > lo { hi - lo } else { 1.0 };
        let py = |v: f64| (y0 + ch - 6) as f32 - ((v - lo) / span) as f32 * (ch - 18) as f32;
        for (b, bin) in envelope.iter().enumerate() {
            if let Some(&(a, z)) = bin.get(k) {
                let x = (x0 + 4) as f32 + b as f32 / bins as f32 * (cw - 10) as f32;
                draw_line_segment_mut(&mut img, (x, py(a)), (x, py(z)), PALETTE[0]);
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = ticks(-73.2, 31.0, 6);
        assert!(t.first().unwrap() >= &-73.2 && t.last().unwrap() <= &31.0);
        assert!(t.contains(&0.0));
    }
}
