//! Plots as PNG or SVG, chosen by the file extension.
//!
//! Text uses the DejaVu Sans font embedded in the binary (through plotters'
//! `ab_glyph` backend), so plotting needs nothing from the system: no
//! fontconfig, no installed fonts. Figures are drawn into memory and written
//! atomically.

use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
static INIT: Once = Once::new();

/// Registers the embedded font under the family names plotters uses.
pub fn init_fonts() {
    INIT.call_once(|| {
        for family in ["sans-serif", "serif", "monospace"] {
            for style in [
                FontStyle::Normal,
                FontStyle::Bold,
                FontStyle::Italic,
                FontStyle::Oblique,
            ] {
                // The font is valid TrueType, embedded at compile time.
                let _ = plotters::style::register_font(family, style, FONT);
            }
        }
    });
}

/// The error type drawing code returns, erased to a message.
pub type DrawResult = std::result::Result<(), String>;

/// Converts any plotters error into the message of a [`DrawResult`].
pub fn de<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Something that can draw itself on any plotters backend.
pub trait Figure {
    /// Draws the figure on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult;
}

/// Draws `figure` into `path` (`.png` or `.svg`), `width_px` x `height_px`.
pub fn save<F: Figure>(
    path: impl AsRef<Path>,
    width_px: u32,
    height_px: u32,
    figure: &F,
) -> Result<()> {
    init_fonts();
    let path = path.as_ref();
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let plot_err = |msg: String| Error::Plot {
        path: path.to_path_buf(),
        msg,
    };
    match ext.as_str() {
        "png" => {
            let mut buf = vec![255u8; (width_px * height_px * 3) as usize];
            {
                let root =
                    BitMapBackend::with_buffer(&mut buf, (width_px, height_px)).into_drawing_area();
                root.fill(&WHITE).map_err(|e| plot_err(de(e)))?;
                figure.draw(&root).map_err(plot_err)?;
                root.present().map_err(|e| plot_err(de(e)))?;
            }
            let mut bytes = Vec::new();
            image::codecs::png::PngEncoder::new(&mut bytes)
                .write_image(&buf, width_px, height_px, image::ExtendedColorType::Rgb8)
                .map_err(|e| plot_err(e.to_string()))?;
            crate::io::write_atomic(path, &bytes)
        }
        "svg" => {
            let mut text = String::new();
            {
                let root =
                    SVGBackend::with_string(&mut text, (width_px, height_px)).into_drawing_area();
                root.fill(&WHITE).map_err(|e| plot_err(de(e)))?;
                figure.draw(&root).map_err(plot_err)?;
                root.present().map_err(|e| plot_err(de(e)))?;
            }
            crate::io::write_atomic(path, text.as_bytes())
        }
        _ => Err(plot_err(format!(
            "unknown plot format `{ext}`: expected a file name ending in .png or .svg"
        ))),
    }
}

use image::ImageEncoder;

pub mod sim;

/// One line of a [`LineChart`]: (name, colour index, points).
pub type Series = (String, usize, Vec<(f64, f64)>);

/// A plain x-y line chart: several named series on shared axes.
pub struct LineChart {
    /// Caption above the chart.
    pub title: String,
    /// x-axis label (with its unit).
    pub x_label: String,
    /// y-axis label (with its unit).
    pub y_label: String,
    /// The lines, drawn in order.
    pub series: Vec<Series>,
    /// Draw points as well as lines.
    pub markers: bool,
}

/// A colour from a fixed, colour-blind-friendly palette.
pub fn palette(i: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(0, 114, 178),
        RGBColor(213, 94, 0),
        RGBColor(0, 158, 115),
        RGBColor(204, 121, 167),
        RGBColor(230, 159, 0),
        RGBColor(86, 180, 233),
        RGBColor(100, 100, 100),
        RGBColor(240, 228, 66),
    ];
    P[i % P.len()]
}

/// The range of the values, padded by 5 %, never empty.
pub fn padded_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        lo.abs().max(1.0) * 0.05
    };
    (lo - pad)..(hi + pad)
}

impl Figure for LineChart {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let xr = padded_range(self.series.iter().flat_map(|s| s.2.iter().map(|p| p.0)));
        let yr = padded_range(self.series.iter().flat_map(|s| s.2.iter().map(|p| p.1)));
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(xr, yr)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(de)?;
        for (name, colour, pts) in &self.series {
            let c = palette(*colour);
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(de)?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            if self.markers {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(de)?;
            }
        }
        if self.series.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(de)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_and_svg_are_written() {
        let dir = tempfile::tempdir().unwrap();
        let chart = LineChart {
            title: "test".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![("a".into(), 0, vec![(0.0, 0.0), (1.0, 1.0)])],
            markers: true,
        };
        save(dir.path().join("a.png"), 320, 240, &chart).unwrap();
        save(dir.path().join("a.svg"), 320, 240, &chart).unwrap();
        let png = std::fs::read(dir.path().join("a.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let svg = std::fs::read_to_string(dir.path().join("a.svg")).unwrap();
        assert!(svg.contains("<svg"));
        assert!(save(dir.path().join("a.gif"), 10, 10, &chart).is_err());
    }
}
