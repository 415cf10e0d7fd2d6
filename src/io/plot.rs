//! Figures, drawn with `plotters` to PNG (bitmap) or SVG (vector, for papers): the backend is
//! chosen from the file extension by [`save`]. Text is laid out and rasterised with DejaVu Sans,
//! embedded in the binary ([`FONT_TTF`]), so no font files or system font libraries are needed
//! at build or run time. This module owns the shared pieces — [`Figure`], [`PlotError`], the
//! colours and text sizes, shaded [`Band`]s — and [`LinePlot`], a time series with shaded bands
//! and marks (`culturesim neuron --plot`, total motion, activation, tracking); [`panels`] holds
//! the spike [`Raster`] and the [`TraceGrid`] of small panels, [`bursts`] the burst figures'
//! [`PositionRaster`] and [`PsthGrid`]. The figures themselves, each drawn here and nowhere else
//! from data the other layers produce: [`session`] (`--plots DIR` of `run`, `replay` and
//! `loop`, from the [`PlotData`] a session collects, [`data`]), [`analysis`] (the burst
//! figures, from an [`crate::analysis::Analysis`]) and [`map`] (`build --map`). Axes are in
//! the data's units; figure sizes are in pixels (PNG) or SVG user units, the same numbers.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use image::Rgb;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::files::write_atomically;

pub mod analysis;
pub mod bursts;
pub mod data;
pub mod map;
pub mod panels;
pub mod session;
pub mod text;
pub use bursts::{PositionRaster, PsthGrid};
pub use data::PlotData;
pub use panels::{Raster, TraceGrid};

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`): free, and it has
/// the µ, °, Δ, ·, × and ± that axis labels need.
pub const FONT_TTF: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// The family name the embedded font is registered under. It is written verbatim into SVG
/// `font-family` attributes, so it is a CSS list: a viewer with DejaVu Sans shows exactly the
/// layout computed here, any other falls back to its own sans-serif.
pub const FONT_FAMILY: &str = "DejaVu Sans, sans-serif";
/// The extensions [`save`] accepts.
pub const EXTENSIONS: &str = ".png, .svg";

/// Text sizes (plotters' units: the font's full height in pixels, about 1.2 em).
pub const TITLE_SIZE: f64 = 20.0;
pub const LABEL_SIZE: f64 = 16.0;
pub const TICK_SIZE: f64 = 14.0;
pub const SMALL_SIZE: f64 = 12.0;

pub const BG: RGBColor = WHITE;
pub const INK: RGBColor = RGBColor(30, 30, 30);
pub const MUTED: RGBColor = RGBColor(110, 110, 110);
pub const GRID: RGBColor = RGBColor(232, 232, 232);
/// Spike marks of `neuron --plot`.
pub const MARK: RGBColor = RGBColor(214, 39, 40);
/// Series colours, in order (matplotlib's "tab10", familiar to readers of papers).
pub const PALETTE: [Rgb<u8>; 6] = [
    Rgb([31, 119, 180]),
    Rgb([214, 39, 40]),
    Rgb([44, 160, 44]),
    Rgb([255, 127, 14]),
    Rgb([148, 103, 189]),
    Rgb([23, 190, 207]),
];

/// A shaded x interval: from, to (x units), fill colour, label (e.g. a stimulation epoch).
pub type Band = (f64, f64, Rgb<u8>, String);

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{path}: cannot tell the figure format from the extension; use one of {accepted}")]
    UnknownFormat {
        path: PathBuf,
        accepted: &'static str,
    },
    #[error("the embedded font cannot be read by plotters (a corrupt assets/fonts/DejaVuSans.ttf)")]
    Font,
    #[error("{path}: cannot draw the figure: {error}")]
    Draw {
        path: PathBuf,
        error: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("{path}: cannot encode the figure as PNG: {error}")]
    Png {
        path: PathBuf,
        error: image::ImageError,
    },
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
}

/// The file formats a figure is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Png,
    Svg,
}

impl Format {
    /// The format `path`'s extension names (case-insensitive).
    pub fn of(path: &Path) -> Result<Format, PlotError> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("png") => Ok(Format::Png),
            Some("svg") => Ok(Format::Svg),
            _ => Err(PlotError::UnknownFormat {
                path: path.to_path_buf(),
                accepted: EXTENSIONS,
            }),
        }
    }
}

/// Something drawable on any plotters backend: the same code draws the PNG and the SVG.
pub trait Figure {
    /// Width and height in pixels (PNG) or user units (SVG).
    fn size(&self) -> (u32, u32);
    /// Draw on `root`, which is already filled with [`BG`].
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>;
}

/// Draw `figure` and write it to `path`, as PNG or SVG by the extension, atomically.
pub fn save(figure: &impl Figure, path: &Path) -> Result<(), PlotError> {
    let bytes = render(figure, path)?;
    write_atomically(path, |out| out.write_all(&bytes)).map_err(|e| PlotError::Io {
        path: path.to_path_buf(),
        error: e,
    })
}

/// Draw `figure` as the file `path` names (PNG or SVG by the extension; `path` is not
/// written, and names the figure in messages): the file's bytes.
pub fn render(figure: &impl Figure, path: &Path) -> Result<Vec<u8>, PlotError> {
    let format = Format::of(path)?;
    register_font()?;
    let font = text::font().ok_or(PlotError::Font)?;
    let (w, h) = figure.size();
    let (w, h) = (w.max(1), h.max(1));
    let draw_error = |e: Box<dyn std::error::Error + Send + Sync>| PlotError::Draw {
        path: path.to_path_buf(),
        error: e,
    };
    match format {
        Format::Png => {
            let mut buf = vec![0u8; w as usize * h as usize * 3];
            {
                let inner = BitMapBackend::with_buffer(&mut buf, (w, h));
                let root = text::Typeset { inner, font }.into_drawing_area();
                paint(figure, &root).map_err(|e| draw_error(Box::new(e)))?;
            }
            // `image` (already a dependency) encodes, so plotters needs no encoder of its own.
            let img = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| {
                draw_error("the bitmap buffer does not match the figure's size".into())
            })?;
            let mut png = std::io::Cursor::new(Vec::new());
            img.write_to(&mut png, image::ImageFormat::Png)
                .map_err(|e| PlotError::Png {
                    path: path.to_path_buf(),
                    error: e,
                })?;
            Ok(png.into_inner())
        }
        Format::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
                paint(figure, &root).map_err(|e| draw_error(Box::new(e)))?;
            }
            Ok(svg.into_bytes())
        }
    }
}

fn paint<DB: DrawingBackend>(
    figure: &impl Figure,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&BG)?;
    figure.draw(root)?;
    root.present()
}

/// Register [`FONT_TTF`] with plotters once per process.
fn register_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_TTF).is_ok()
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

/// The embedded font at `size`, in `colour`.
pub fn text(size: f64, colour: RGBColor) -> TextStyle<'static> {
    (FontFamily::Name(FONT_FAMILY), size)
        .into_font()
        .color(&colour)
}

/// `text` anchored at (`h`, `v`) of the string.
pub fn anchored(size: f64, colour: RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    text(size, colour).pos(Pos::new(h, v))
}

/// An `image` colour as a plotters one.
pub fn rgb(c: Rgb<u8>) -> RGBColor {
    RGBColor(c.0[0], c.0[1], c.0[2])
}

/// Draw `title` at the top left of `area` and a legend of `(label, colour)` right-aligned on the
/// same line, so neither hides any data. Returns the height used.
pub fn title_and_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    legend: &[(&str, RGBColor)],
    left: i32,
    right: i32,
) -> Result<i32, DrawingAreaErrorKind<DB::ErrorType>> {
    let y = 16;
    area.draw_text(
        title,
        &anchored(TITLE_SIZE, INK, HPos::Left, VPos::Center),
        (left, y),
    )?;
    let (w, _) = area.dim_in_pixel();
    let style = anchored(LABEL_SIZE, INK, HPos::Left, VPos::Center);
    let mut x = w as i32 - right;
    for (label, colour) in legend.iter().rev() {
        let (tw, _) = area.estimate_text_size(label, &style)?;
        x -= tw as i32;
        area.draw_text(label, &style, (x, y))?;
        x -= 28;
        area.draw(&PathElement::new(
            vec![(x, y), (x + 22, y)],
            colour.stroke_width(3),
        ))?;
        x -= 18;
    }
    Ok(34)
}

/// Shade `bands` on a chart with an x range in the bands' units. Labels sit just above the
/// frame at each band's left edge, so they hide no data; one with no room before the next is
/// left out rather than printed over it. Charts leave `BAND_LABEL_ROOM` above the frame.
pub fn shade_bands<DB: DrawingBackend>(
    chart: &mut ChartContext<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    bands: &[Band],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (x, y) = (chart.x_range(), chart.y_range());
    let area = chart.plotting_area().strip_coord_spec();
    let base = chart.plotting_area().get_base_pixel();
    let style = anchored(SMALL_SIZE, MUTED, HPos::Left, VPos::Bottom);
    let mut free_from = i32::MIN;
    for (a, b, colour, label) in bands {
        let (a, b) = (a.max(x.start), b.min(x.end));
        if b <= a {
            continue;
        }
        chart.draw_series(std::iter::once(Rectangle::new(
            [(a, y.start), (b, y.end)],
            rgb(*colour).filled(),
        )))?;
        let at = chart.backend_coord(&(a, y.end));
        let (lx, ly) = (at.0 - base.0 + 2, at.1 - base.1 - 3);
        if label.is_empty() || lx < free_from {
            continue;
        }
        let (w, _) = area.estimate_text_size(label, &style)?;
        area.draw_text(label, &style, (lx, ly))?;
        free_from = lx + w as i32 + 6;
    }
    Ok(())
}

/// Room above a chart's frame for band labels, pixels.
pub const BAND_LABEL_ROOM: i32 = 18;

/// Tick labels: plain decimals, no trailing zeros, scientific only for very large or small.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// The finite (min, max) of `values`, widened to a non-empty span; (0, 1) when none is finite.
pub fn finite_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi <= lo {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    }
}

/// One series of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub colour: Rgb<u8>,
}

/// A line plot: series over shaded bands, with optional vertical marks along the top.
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
    /// Shaded x intervals, e.g. stimulation epochs.
    pub bands: Vec<Band>,
    /// Width of the series' lines, px (2; 1 for dense series, whose thick joins overshoot).
    pub line_width: u32,
}

impl LinePlot {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            width: 960,
            height: 440,
            marks: Vec::new(),
            bands: Vec::new(),
            line_width: 2,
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

    /// Write the plot as PNG or SVG, by `path`'s extension.
    pub fn save(&self, path: &Path) -> Result<(), PlotError> {
        save(self, path)
    }

    /// Write `DIR/STEM.png` and `DIR/STEM.svg`; returns both paths.
    pub fn save_both(&self, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
        save_both(self, dir, stem)
    }
}

/// Write `figure` as `DIR/STEM.png` and `DIR/STEM.svg`; returns both paths.
pub fn save_both(figure: &impl Figure, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    let mut out = Vec::new();
    for ext in ["png", "svg"] {
        let p = dir.join(format!("{stem}.{ext}"));
        save(figure, &p)?;
        out.push(p);
    }
    Ok(out)
}

impl Figure for LinePlot {
    fn size(&self) -> (u32, u32) {
        (self.width.max(320), self.height.max(200))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let pts = || self.series.iter().flat_map(|s| s.points.iter());
        let (x0, x1) = finite_range(pts().filter(|p| p.1.is_finite()).map(|p| p.0));
        let (y0, y1) = finite_range(pts().filter(|p| p.0.is_finite()).map(|p| p.1));
        // Room above and below the data so the line never touches the frame.
        let pad = 0.05 * (y1 - y0);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let legend: Vec<(&str, RGBColor)> = self
            .series
            .iter()
            .filter(|s| !s.label.is_empty())
            .map(|s| (s.label.as_str(), rgb(s.colour)))
            .collect();
        let top = title_and_legend(root, &self.title, &legend, 12, 24)?;
        let (_, body) = root.split_vertically(top);
        let mut chart = ChartBuilder::on(&body)
            .margin_right(24)
            .margin_left(8)
            .margin_top(BAND_LABEL_ROOM)
            .x_label_area_size(48)
            .y_label_area_size(76)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_labels(10)
            .y_labels(7)
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_label(*v))
            .label_style(text(TICK_SIZE, INK))
            .axis_desc_style(text(LABEL_SIZE, INK))
            .axis_style(INK)
            .bold_line_style(GRID)
            .light_line_style(TRANSPARENT)
            .draw()?;
        shade_bands(&mut chart, &self.bands)?;
        // Marks are short ticks hanging from the top of the frame, clear of the trace.
        let tick = 0.03 * (y1 - y0);
        chart.draw_series(
            self.marks
                .iter()
                .filter(|m| m.is_finite() && (x0..=x1).contains(*m))
                .map(|&m| PathElement::new(vec![(m, y1), (m, y1 - tick)], MARK.stroke_width(2))),
        )?;
        for s in &self.series {
            // A NaN breaks the line rather than joining across it.
            let mut run = Vec::new();
            for &(x, y) in s
                .points
                .iter()
                .chain(std::iter::once(&(f64::NAN, f64::NAN)))
            {
                if x.is_finite() && y.is_finite() {
                    run.push((x, y));
                } else if !run.is_empty() {
                    chart.draw_series(LineSeries::new(
                        std::mem::take(&mut run),
                        rgb(s.colour).stroke_width(self.line_width.max(1)),
                    ))?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_extension_chooses_the_format() {
        assert_eq!(Format::of(Path::new("a/b.png")).unwrap(), Format::Png);
        assert_eq!(Format::of(Path::new("b.SVG")).unwrap(), Format::Svg);
        let e = Format::of(Path::new("plot.jpg")).unwrap_err().to_string();
        assert!(e.contains("plot.jpg") && e.contains(".png, .svg"), "{e}");
        assert!(Format::of(Path::new("plot")).is_err());
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(2.5), "2.5");
        assert_eq!(tick_label(-70.0), "-70");
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(2e6), "2.0e6");
    }

    #[test]
    fn a_line_plot_is_written_as_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = LinePlot::new("v(t) of a µ-neuron, Δ = 2 ms", "time (ms)", "v (mV)");
        p.add(
            "v",
            (0..100).map(|k| (k as f64, (k as f64).sin())).collect(),
        );
        p.marks = vec![10.0, 50.0];
        p.bands = vec![(20.0, 30.0, Rgb([255, 228, 228]), "stim".into())];
        let paths = p.save_both(dir.path(), "v").unwrap();
        let img = image::open(&paths[0]).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), (960, 440));
        // The series colour and the band colour are both drawn.
        assert!(img.pixels().any(|q| q.0 == PALETTE[0].0));
        assert!(img.pixels().any(|q| q.0 == [255, 228, 228]));
        let svg = std::fs::read_to_string(&paths[1]).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("time (ms)") && svg.contains("µ-neuron"));
    }
}
