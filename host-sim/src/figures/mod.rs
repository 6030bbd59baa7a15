//! The study's figures: box plots with significance brackets (the paper's Figs. 3-6) and
//! example paths over the field (Figs. 7-8).
//!
//! Every figure is written twice, `<stem>.svg` and `<stem>.png`, from the same drawing
//! code, so the two agree. Output is deterministic (no timestamps, no hash-map order).
//! Text uses DejaVu Sans embedded in the binary (`assets/DejaVuSans.ttf`, Bitstream Vera
//! licence, see `assets/DejaVuSans-LICENSE.txt`) and registered as plotters'
//! `"sans-serif"` family: the PNG rasteriser needs a font file and the machine may have
//! none. The SVG names the family `sans-serif`, so viewers use their own sans font, while
//! layout (label sizes) comes from the embedded one.

use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// DejaVu Sans 2.37 from Debian's fonts-dejavu-core (licence next to it).
static FONT_DATA: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// plotters' name for the generic sans family; also what the SVG asks the viewer for.
const FONT: &str = "sans-serif";

/// Why a figure could not be written.
#[derive(Debug)]
pub enum FigureError {
    /// The spec is inconsistent (unknown category, wrong raster size, ...).
    Spec(String),
    /// plotters failed while drawing or writing a file.
    Draw(String),
    /// The output folder could not be created.
    Io(std::io::Error),
    /// The embedded font could not be registered.
    Font,
}

impl fmt::Display for FigureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Spec(m) => write!(f, "figure spec: {m}"),
            Self::Draw(m) => write!(f, "drawing figure: {m}"),
            Self::Io(e) => write!(f, "figure output: {e}"),
            Self::Font => write!(f, "embedded font could not be registered"),
        }
    }
}

impl std::error::Error for FigureError {}

impl From<std::io::Error> for FigureError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

fn draw_err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> FigureError {
    FigureError::Draw(e.to_string())
}

fn spec_err(m: impl Into<String>) -> FigureError {
    FigureError::Spec(m.into())
}

/// Registers the embedded font once per process (plotters keeps a global font table).
fn ensure_font() -> Result<(), FigureError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_DATA).is_ok());
    if ok {
        Ok(())
    } else {
        Err(FigureError::Font)
    }
}

/// `<stem>.<ext>` without touching dots already in the stem (e.g. `alpha_0.66`).
fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Draws the same figure with the SVG and the bitmap backend.
fn render_both<F, G>(stem: &Path, size: (u32, u32), svg: F, png: G) -> Result<(), FigureError>
where
    F: FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), FigureError>,
    G: FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), FigureError>,
{
    ensure_font()?;
    if size.0 < 200 || size.1 < 200 {
        return Err(spec_err(format!(
            "figure size {size:?} is below 200 x 200 px"
        )));
    }
    if let Some(parent) = stem.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    let svg_path = with_suffix(stem, "svg");
    {
        let root = SVGBackend::new(&svg_path, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        svg(&root)?;
        root.present().map_err(draw_err)?;
    }
    let png_path = with_suffix(stem, "png");
    {
        let root = BitMapBackend::new(&png_path, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        png(&root)?;
        root.present().map_err(draw_err)?;
    }
    Ok(())
}

/// seaborn's "deep" palette, used for categories (no hue) or hues.
const PALETTE: [RGBColor; 10] = [
    RGBColor(76, 114, 176),
    RGBColor(221, 132, 82),
    RGBColor(85, 168, 104),
    RGBColor(196, 78, 82),
    RGBColor(129, 114, 179),
    RGBColor(147, 120, 96),
    RGBColor(218, 139, 195),
    RGBColor(140, 140, 140),
    RGBColor(204, 185, 116),
    RGBColor(100, 181, 205),
];
const EDGE: RGBColor = RGBColor(60, 60, 60);
const GRID: RGBColor = RGBColor(225, 225, 225);

mod boxplot;
mod paths;

pub use boxplot::{box_plot, BoxPlotSpec};
pub use paths::{path_plot, PathPlotSpec, RegionGrid};

const TITLE_H: u32 = 40;
const MARGIN: u32 = 15;
const X_LABEL_AREA: u32 = 55;
const Y_LABEL_AREA: u32 = 80;
const LEGEND_W: u32 = 110;
const TITLE_FONT: f64 = 22.0;
const LABEL_FONT: f64 = 18.0;
const TICK_FONT: f64 = 14.0;
const STARS_FONT: f64 = 18.0;
fn draw_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, FigureError> {
    let (top, rest) = root.split_vertically(TITLE_H);
    let (w, _) = top.dim_in_pixel();
    let style = TextStyle::from((FONT, TITLE_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Center));
    top.draw_text(title, &style, (w as i32 / 2, TITLE_H as i32 / 2 + 2))
        .map_err(draw_err)?;
    Ok(rest)
}

/// Axis tick in metres: no decimals for whole metres.
fn metres(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

/// Short tick text: 3 significant digits.
fn format_value(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e4).contains(&a) {
        format!("{v:.2e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}
