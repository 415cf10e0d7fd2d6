//! `culturesim build --map FILE.png|FILE.svg`: a picture of the culture, as seen from above like
//! a micrograph — the adhesion map in grey (brighter = more adhesive), excitatory cells red,
//! inhibitory cells blue, a sample of connections in yellow, the electrodes with their sensing
//! radius and names, and a scale bar. Positions are in µm, scaled to the figure's pixels.

use std::path::Path;

use image::Rgb;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::{Figure, Format, LABEL_SIZE, PlotError, SMALL_SIZE, anchored, rgb};
use crate::culture::{AdhesionMap, CellKind, Culture};
use crate::io::plot;

/// Most connections drawn (a uniform sample beyond that).
pub const MAX_CONNECTIONS_DRAWN: usize = 3000;
/// Width of a saved map, pixels (PNG) or user units (SVG).
pub const MAP_PX: u32 = 1024;
/// Most adhesion sites drawn per side in an SVG: one rectangle each, so a fine map stays a
/// file of a few MB (it is resampled, nearest site, beyond that).
pub const SVG_MAX_SITES: usize = 256;

const EXC: Rgb<u8> = Rgb([235, 80, 60]);
const INH: Rgb<u8> = Rgb([70, 150, 255]);
const LINK: RGBColor = RGBColor(255, 220, 90);
const PAD: RGBColor = RGBColor(255, 255, 255);
const RADIUS: RGBColor = RGBColor(90, 230, 220);
/// Height of the title strip above the dish.
const TITLE_PX: u32 = 30;

/// The culture drawn over its adhesion map.
pub struct CultureMap<'a> {
    pub culture: &'a Culture,
    pub map: &'a AdhesionMap,
    /// Pixels across the dish (clamped to 64..=8192).
    pub px: u32,
    /// Most adhesion sites drawn per side (resampled beyond that).
    pub max_sites: usize,
}

/// The map as the file `path` names (PNG or SVG by its extension; not written): its bytes.
pub fn render(culture: &Culture, map: &AdhesionMap, path: &Path) -> Result<Vec<u8>, PlotError> {
    let max_sites = match Format::of(path)? {
        Format::Png => MAP_PX as usize,
        Format::Svg => SVG_MAX_SITES,
    };
    let figure = CultureMap {
        culture,
        map,
        px: MAP_PX,
        max_sites,
    };
    plot::render(&figure, path)
}

impl Figure for CultureMap<'_> {
    fn size(&self) -> (u32, u32) {
        let px = self.px.clamp(64, 8192);
        (px, px + TITLE_PX)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let culture = self.culture;
        let px = self.px.clamp(64, 8192);
        root.fill(&RGBColor(0, 0, 0))?;
        let (_, dish) = root.split_vertically(TITLE_PX);
        let scale = px as f64 / culture.dish_um.max(1.0) as f64;
        let to_px = |x_um: f32, y_um: f32| {
            (
                (x_um as f64 * scale).round() as i32,
                (y_um as f64 * scale).round() as i32,
            )
        };
        adhesion(&dish, culture, self.map, scale, self.max_sites)?;
        // A uniform sample of connections, translucent so dense tracts read as brighter.
        let s = &culture.synapses;
        let m = s.synapses();
        if m > 0 {
            let stride = m.div_ceil(MAX_CONNECTIONS_DRAWN).max(1);
            let mut pre = 0usize;
            let link = LINK.mix(0.45).stroke_width(1);
            for k in (0..m).step_by(stride) {
                while s.row_ptr[pre + 1] as usize <= k {
                    pre += 1;
                }
                let post = s.target[k] as usize;
                let a = to_px(culture.cells.pos_um[pre].x, culture.cells.pos_um[pre].y);
                let b = to_px(culture.cells.pos_um[post].x, culture.cells.pos_um[post].y);
                dish.draw(&PathElement::new(vec![a, b], link))?;
            }
        }
        // Cells: a soma is about 10 µm across, at least one pixel.
        let r = (5.0 * scale).round() as i32;
        for i in 0..culture.cells.len() {
            let c = to_px(culture.cells.pos_um[i].x, culture.cells.pos_um[i].y);
            let colour = rgb(match culture.cells.kind[i] {
                CellKind::Excitatory => EXC,
                CellKind::Inhibitory => INH,
            });
            if r <= 0 {
                dish.draw(&Rectangle::new([c, c], colour.filled()))?;
            } else {
                dish.draw(&Circle::new(c, r, colour.filled()))?;
            }
        }
        electrodes(&dish, culture, scale, px)?;
        scale_bar(&dish, culture.dish_um as f64, scale, px)?;
        let title = format!(
            "{} cells ({} E red, {} I blue), {} synapses ({} drawn), seed {}",
            culture.cells.len(),
            culture.cells.excitatory(),
            culture.cells.len() - culture.cells.excitatory(),
            m,
            m.min(MAX_CONNECTIONS_DRAWN),
            culture.seed
        );
        root.draw_text(
            &title,
            &anchored(LABEL_SIZE, PAD, HPos::Left, VPos::Center),
            (8, TITLE_PX as i32 / 2),
        )?;
        Ok(())
    }
}

/// The adhesion map, one grey rectangle per site (runs of equal grey in a row merged), the grid
/// centred in the dish.
fn adhesion<DB: DrawingBackend>(
    dish: &DrawingArea<DB, Shift>,
    culture: &Culture,
    map: &AdhesionMap,
    scale: f64,
    max_sites: usize,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let grey = |v: f32| {
        let g = (25.0 + 95.0 * v.clamp(0.0, 1.0)).round() as u8;
        RGBColor(g, g, g)
    };
    let (w, h) = dish.dim_in_pixel();
    dish.draw(&Rectangle::new(
        [(0, 0), (w as i32, h as i32)],
        grey(0.0).filled(),
    ))?;
    let n = map.n;
    if n == 0 || map.p.len() < n * n {
        return Ok(());
    }
    let site_um = culture.site_um as f64;
    let grid_um = n as f64 * site_um;
    let offset = (culture.dish_um as f64 - grid_um) / 2.0;
    // Drawn cells per side: every site, or a nearest-site resampling of a finer map.
    let k = n.min(max_sites.max(1));
    let cell_um = grid_um / k as f64;
    let edge = |i: usize| ((offset + i as f64 * cell_um) * scale).round() as i32;
    let site = |i: usize| ((i as f64 + 0.5) * n as f64 / k as f64) as usize;
    for row in 0..k {
        let r = site(row).min(n - 1);
        let mut col = 0;
        while col < k {
            let g = grey(map.p[r * n + site(col).min(n - 1)]);
            let mut end = col + 1;
            while end < k && grey(map.p[r * n + site(end).min(n - 1)]) == g {
                end += 1;
            }
            dish.draw(&Rectangle::new(
                [(edge(col), edge(row)), (edge(end), edge(row + 1))],
                g.filled(),
            ))?;
            col = end;
        }
    }
    Ok(())
}

/// Each electrode: its sensing radius, the pad, and its name below right.
fn electrodes<DB: DrawingBackend>(
    dish: &DrawingArea<DB, Shift>,
    culture: &Culture,
    scale: f64,
    px: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let size = if px >= 1500 { LABEL_SIZE } else { SMALL_SIZE };
    let radius = ((culture.array.radius_um as f64 * scale) as i32).max(2);
    for e in &culture.array.electrodes {
        let c = (
            (e.pos_um.x as f64 * scale).round() as i32,
            (e.pos_um.y as f64 * scale).round() as i32,
        );
        dish.draw(&Circle::new(c, radius, RADIUS.stroke_width(1)))?;
        let pad = ((e.diameter_um as f64 / 2.0 * scale) as i32).max(1);
        dish.draw(&Circle::new(c, pad, PAD.filled()))?;
        let off = radius / 2 + 2;
        dish.draw_text(
            &e.name,
            &anchored(size, PAD, HPos::Left, VPos::Top),
            (c.0 + off, c.1 + off),
        )?;
    }
    Ok(())
}

/// A white scale bar at the bottom left: the round length nearest a fifth of the dish.
fn scale_bar<DB: DrawingBackend>(
    dish: &DrawingArea<DB, Shift>,
    dish_um: f64,
    scale: f64,
    px: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let target = dish_um / 5.0;
    let Some(len_um) = [
        10.0, 20.0, 50.0, 100.0, 200.0, 250.0, 500.0, 1000.0, 2000.0, 5000.0,
    ]
    .into_iter()
    .rev()
    .find(|&l| l <= target) else {
        return Ok(());
    };
    let len = (len_um * scale).round() as i32;
    let (x, y) = (16, px as i32 - 18);
    dish.draw(&Rectangle::new([(x, y), (x + len, y + 5)], PAD.filled()))?;
    dish.draw_text(
        &format!("{len_um} µm"),
        &anchored(LABEL_SIZE, PAD, HPos::Center, VPos::Bottom),
        (x + len / 2, y - 4),
    )?;
    Ok(())
}
