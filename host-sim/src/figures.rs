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

use crate::stats::{box_stats, BoxStats};
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// DejaVu Sans 2.37 from Debian's fonts-dejavu-core (licence next to it).
static FONT_DATA: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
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

/// A box plot of values grouped by x category and optionally by hue, with significance
/// brackets, as in the paper's result figures (seaborn + statannotations style).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxPlotSpec {
    /// Figure title.
    pub title: String,
    /// x axis label, e.g. "initial location spread (alpha)".
    pub x_label: String,
    /// y axis label; [`BoxPlotSpec::new`] sets "RMSE (normalised intensity)".
    pub y_label: String,
    /// x categories left to right; empty: order of first appearance in `data`.
    pub categories: Vec<String>,
    /// Hue sub-groups left to right within a category; empty: order of first appearance.
    pub hues: Vec<String>,
    /// Legend title for the hues, e.g. "N".
    pub hue_label: String,
    /// `(category, hue, value)`; hue is `None` for a plot without hues (all or none must
    /// have one). NaN and infinite values are left out.
    pub data: Vec<(String, Option<String>, f64)>,
    /// `(category a, category b, hue, text)`: a bracket between the boxes of `a` and `b`
    /// (of that hue, or the category centres for `None`) with `text` above, usually
    /// [`crate::stats::stars`] of the test's p-value.
    pub brackets: Vec<(String, String, Option<String>, String)>,
    /// Image size in pixels (both files).
    pub size: (u32, u32),
}

impl BoxPlotSpec {
    /// An empty spec with the study's y label and an 800 x 600 px size.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: "RMSE (normalised intensity)".into(),
            categories: Vec::new(),
            hues: Vec::new(),
            hue_label: String::new(),
            data: Vec::new(),
            brackets: Vec::new(),
            size: (800, 600),
        }
    }
}

/// One drawn box.
struct BoxGroup {
    x: f64,
    color: RGBColor,
    stats: BoxStats,
}

/// A bracket placed in data coordinates.
struct PlacedBracket {
    x0: f64,
    x1: f64,
    y: f64,
    tip: f64,
    text: String,
}

/// Everything computed from the spec before drawing, shared by both backends.
struct BoxLayout {
    categories: Vec<String>,
    hues: Vec<String>,
    half_width: f64,
    boxes: Vec<BoxGroup>,
    brackets: Vec<PlacedBracket>,
    y_range: (f64, f64),
}

const TITLE_H: u32 = 40;
const MARGIN: u32 = 15;
const X_LABEL_AREA: u32 = 55;
const Y_LABEL_AREA: u32 = 80;
const LEGEND_W: u32 = 110;
const TITLE_FONT: f64 = 22.0;
const LABEL_FONT: f64 = 18.0;
const TICK_FONT: f64 = 14.0;
const STARS_FONT: f64 = 18.0;
/// Bracket geometry in pixels: gap above the data, leg height, room for the text.
const BRACKET_GAP_PX: f64 = 10.0;
const BRACKET_TIP_PX: f64 = 6.0;
const BRACKET_TEXT_PX: f64 = 22.0;

fn order_of_appearance<'a>(
    given: &[String],
    found: impl Iterator<Item = &'a String>,
) -> Vec<String> {
    if !given.is_empty() {
        return given.to_vec();
    }
    let mut out: Vec<String> = Vec::new();
    for s in found {
        if !out.contains(s) {
            out.push(s.clone());
        }
    }
    out
}

fn index_of(list: &[String], s: &str, what: &str) -> Result<usize, FigureError> {
    list.iter()
        .position(|c| c == s)
        .ok_or_else(|| spec_err(format!("unknown {what} {s:?}")))
}

fn box_layout(spec: &BoxPlotSpec) -> Result<BoxLayout, FigureError> {
    let with_hue = spec.data.iter().filter(|d| d.1.is_some()).count();
    if with_hue != 0 && with_hue != spec.data.len() {
        return Err(spec_err("either every datum has a hue or none has"));
    }
    let categories = order_of_appearance(&spec.categories, spec.data.iter().map(|d| &d.0));
    let hues = order_of_appearance(&spec.hues, spec.data.iter().filter_map(|d| d.1.as_ref()));
    if categories.is_empty() {
        return Err(spec_err("no categories"));
    }
    let n_hues = hues.len();
    let slot = 0.8 / n_hues.max(1) as f64;
    let half_width = if n_hues == 0 { 0.3 } else { slot * 0.45 };
    let position = |ci: usize, hi: Option<usize>| match hi {
        Some(h) if n_hues > 0 => ci as f64 - 0.4 + (h as f64 + 0.5) * slot,
        _ => ci as f64,
    };

    // Group values by (category, hue) in the given order.
    let groups = n_hues.max(1);
    let mut values = vec![Vec::new(); categories.len() * groups];
    for (c, h, v) in &spec.data {
        let ci = index_of(&categories, c, "category")?;
        let hi = match h {
            Some(h) => index_of(&hues, h, "hue")?,
            None => 0,
        };
        if v.is_finite() {
            values[ci * groups + hi].push(*v);
        }
    }
    let mut boxes = Vec::new();
    for ci in 0..categories.len() {
        for hi in 0..groups {
            if let Some(stats) = box_stats(&values[ci * groups + hi]) {
                let (x, color) = if n_hues == 0 {
                    (position(ci, None), PALETTE[ci % PALETTE.len()])
                } else {
                    (position(ci, Some(hi)), PALETTE[hi % PALETTE.len()])
                };
                boxes.push(BoxGroup { x, color, stats });
            }
        }
    }
    if boxes.is_empty() {
        return Err(spec_err("no finite values to plot"));
    }
    let data_lo = boxes
        .iter()
        .map(|b| b.stats.min)
        .fold(f64::INFINITY, f64::min);
    let data_hi = boxes
        .iter()
        .map(|b| b.stats.max)
        .fold(f64::NEG_INFINITY, f64::max);
    let span = if data_hi > data_lo {
        data_hi - data_lo
    } else {
        data_hi.abs().max(1.0) * 0.1
    };
    let y_lo = data_lo - 0.05 * span;

    // Bracket end points; narrower brackets are placed first so wider ones stack above.
    let mut wanted = Vec::new();
    for (a, b, h, text) in &spec.brackets {
        let ha = match h {
            Some(h) => Some(index_of(&hues, h, "bracket hue")?),
            None => None,
        };
        let xa = position(index_of(&categories, a, "bracket category")?, ha);
        let xb = position(index_of(&categories, b, "bracket category")?, ha);
        wanted.push((xa.min(xb), xa.max(xb), text.clone()));
    }
    wanted.sort_by(|p, q| {
        (p.1 - p.0)
            .total_cmp(&(q.1 - q.0))
            .then(p.0.total_cmp(&q.0))
    });

    // The brackets' size is fixed in pixels, so the data range they need depends on the
    // range itself: iterate `per_px = range / plot height` to its fixed point.
    let plot_h = spec.size.1 as f64 - (TITLE_H + 2 * MARGIN + X_LABEL_AREA) as f64;
    let level_px = BRACKET_GAP_PX + BRACKET_TIP_PX + BRACKET_TEXT_PX;
    if plot_h < 100.0 || (wanted.len() as f64 * level_px) > 0.8 * plot_h {
        return Err(spec_err("too many brackets for the figure height"));
    }
    let mut y_hi = data_hi + 0.05 * span;
    let mut brackets = Vec::new();
    for _ in 0..200 {
        let per_px = (y_hi - y_lo) / plot_h;
        brackets.clear();
        let mut tops: Vec<(f64, f64, f64)> = Vec::new();
        for (x0, x1, text) in &wanted {
            let reach = half_width + 1e-9;
            let mut base = boxes
                .iter()
                .filter(|b| b.x >= x0 - reach && b.x <= x1 + reach)
                .map(|b| b.stats.max)
                .fold(f64::NEG_INFINITY, f64::max);
            for &(t0, t1, top) in &tops {
                if t0 <= x1 + 1e-9 && t1 >= x0 - 1e-9 {
                    base = base.max(top);
                }
            }
            if !base.is_finite() {
                base = data_hi;
            }
            let y = base + BRACKET_GAP_PX * per_px;
            let tip = BRACKET_TIP_PX * per_px;
            tops.push((*x0, *x1, y + tip + BRACKET_TEXT_PX * per_px));
            brackets.push(PlacedBracket {
                x0: *x0,
                x1: *x1,
                y,
                tip,
                text: text.clone(),
            });
        }
        let top = tops
            .iter()
            .map(|t| t.2)
            .fold(data_hi + 0.05 * span, f64::max);
        let converged = (top - y_hi).abs() <= 1e-12 * span;
        y_hi = top;
        if converged {
            break;
        }
    }
    Ok(BoxLayout {
        categories,
        hues,
        half_width,
        boxes,
        brackets,
        y_range: (y_lo, y_hi),
    })
}

/// x axis of a box plot: category `i` at `x = i` on a continuous axis (hue boxes sit at
/// fractional offsets), ticks only at the category centres.
struct CategoryAxis {
    k: usize,
    range: RangedCoordf64,
}

impl CategoryAxis {
    fn new(k: usize) -> Self {
        Self {
            k,
            range: (-0.5..k as f64 - 0.5).into(),
        }
    }
}

impl Ranged for CategoryAxis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;
    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.range.map(value, limit)
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            (0..self.k).map(|i| i as f64).collect()
        }
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.range.range()
    }
}

impl ValueFormatter<f64> for CategoryAxis {
    fn format(value: &f64) -> String {
        format!("{value}")
    }
}

/// Writes `<path_stem>.svg` and `<path_stem>.png`: one box per (category, hue) with
/// median line, IQR box, 1.5 IQR whiskers and outlier circles (matplotlib's rule, see
/// [`crate::stats::box_stats`]), a hue legend on the right, and the spec's brackets.
pub fn box_plot(path_stem: &Path, spec: &BoxPlotSpec) -> Result<(), FigureError> {
    let layout = box_layout(spec)?;
    render_both(
        path_stem,
        spec.size,
        |root| draw_box_plot(root, spec, &layout),
        |root| draw_box_plot(root, spec, &layout),
    )
}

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

fn draw_box_plot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &BoxPlotSpec,
    layout: &BoxLayout,
) -> Result<(), FigureError> {
    let body = draw_title(root, &spec.title)?;
    let (w, _) = body.dim_in_pixel();
    let (plot_area, legend_area) = if layout.hues.is_empty() {
        (body, None)
    } else {
        let (p, l) = body.split_horizontally(w.saturating_sub(LEGEND_W));
        (p, Some(l))
    };
    let k = layout.categories.len();
    let (y_lo, y_hi) = layout.y_range;
    let mut chart = ChartBuilder::on(&plot_area)
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(CategoryAxis::new(k), y_lo..y_hi)
        .map_err(draw_err)?;
    let cats = &layout.categories;
    let x_fmt = |x: &f64| {
        let i = x.round();
        if i >= 0.0 && (i as usize) < cats.len() {
            cats[i as usize].clone()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_label_formatter(&x_fmt)
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .axis_style(EDGE)
        .x_desc(spec.x_label.as_str())
        .y_desc(spec.y_label.as_str())
        .label_style((FONT, TICK_FONT))
        .axis_desc_style((FONT, LABEL_FONT))
        .draw()
        .map_err(draw_err)?;

    let hw = layout.half_width;
    let edge = ShapeStyle::from(&EDGE).stroke_width(1);
    for b in &layout.boxes {
        let s = &b.stats;
        let x = b.x;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x - hw, s.q1), (x + hw, s.q3)],
                b.color.filled(),
            )))
            .map_err(draw_err)?;
        let lines = [
            vec![
                (x - hw, s.q1),
                (x + hw, s.q1),
                (x + hw, s.q3),
                (x - hw, s.q3),
                (x - hw, s.q1),
            ],
            vec![(x, s.q3), (x, s.whisker_hi)],
            vec![(x, s.q1), (x, s.whisker_lo)],
            vec![(x - hw / 2.0, s.whisker_hi), (x + hw / 2.0, s.whisker_hi)],
            vec![(x - hw / 2.0, s.whisker_lo), (x + hw / 2.0, s.whisker_lo)],
        ];
        chart
            .draw_series(lines.into_iter().map(|l| PathElement::new(l, edge)))
            .map_err(draw_err)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x - hw, s.median), (x + hw, s.median)],
                ShapeStyle::from(&EDGE).stroke_width(2),
            )))
            .map_err(draw_err)?;
        chart
            .draw_series(s.outliers.iter().map(|&v| Circle::new((x, v), 3, edge)))
            .map_err(draw_err)?;
    }

    let text_style = TextStyle::from((FONT, STARS_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Bottom));
    let bracket_style = ShapeStyle::from(&BLACK).stroke_width(1);
    for br in &layout.brackets {
        let top = br.y + br.tip;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(br.x0, br.y), (br.x0, top), (br.x1, top), (br.x1, br.y)],
                bracket_style,
            )))
            .map_err(draw_err)?;
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(((br.x0 + br.x1) / 2.0, top))
                    + Text::new(br.text.clone(), (0, -2), text_style.clone()),
            ))
            .map_err(draw_err)?;
    }

    if let Some(legend) = legend_area {
        let title_style = TextStyle::from((FONT, LABEL_FONT).into_font()).color(&BLACK);
        let label_style = TextStyle::from((FONT, TICK_FONT).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Center));
        let y0 = MARGIN as i32 + 10;
        legend
            .draw_text(&spec.hue_label, &title_style, (10, y0))
            .map_err(draw_err)?;
        for (i, hue) in layout.hues.iter().enumerate() {
            let y = y0 + 34 + 26 * i as i32;
            let color = PALETTE[i % PALETTE.len()];
            legend
                .draw(&Rectangle::new([(10, y - 8), (28, y + 8)], color.filled()))
                .map_err(draw_err)?;
            legend
                .draw(&Rectangle::new([(10, y - 8), (28, y + 8)], edge))
                .map_err(draw_err)?;
            legend
                .draw_text(hue, &label_style, (36, y))
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

/// Region ids of the cells of a `cols x rows` grid over the workspace (row-major, row 0
/// at `y = 0`), e.g. a partition of the planning grid among the drones.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RegionGrid {
    /// Cells along x.
    pub cols: usize,
    /// Cells along y.
    pub rows: usize,
    /// `ids[row * cols + col]`.
    pub ids: Vec<u32>,
}

/// Drone paths over the field, as the paper's example-plan figures.
#[derive(Debug, Clone, PartialEq)]
pub struct PathPlotSpec {
    /// Figure title.
    pub title: String,
    /// Raster columns (along x).
    pub nx: usize,
    /// Raster rows (along y).
    pub ny: usize,
    /// `field[j * nx + i]` is the value of column `i`, row `j`; row 0 is at `y = 0` (the
    /// bottom of the figure). NaN cells are land and drawn in a land colour.
    pub field: Vec<f64>,
    /// Workspace `(W, H)` in metres; the raster covers `[0, W] x [0, H]`.
    pub workspace: (f64, f64),
    /// One path per drone, points in metres (cell centres), start first.
    pub paths: Vec<Vec<(f64, f64)>>,
    /// Legend entries per path; empty: "drone 1", "drone 2", ...
    pub path_labels: Vec<String>,
    /// Partition to outline in white, if the drones were partitioned.
    pub regions: Option<RegionGrid>,
    /// Colour-bar label.
    pub value_label: String,
    /// Colour scale `(low, high)`; `None`: the field's finite min and max.
    pub value_range: Option<(f64, f64)>,
    /// Image size in pixels (both files).
    pub size: (u32, u32),
}

impl PathPlotSpec {
    /// A spec with no paths and no partition, 900 x 700 px.
    pub fn new(
        title: impl Into<String>,
        nx: usize,
        ny: usize,
        field: Vec<f64>,
        workspace: (f64, f64),
    ) -> Self {
        Self {
            title: title.into(),
            nx,
            ny,
            field,
            workspace,
            paths: Vec::new(),
            path_labels: Vec::new(),
            regions: None,
            value_label: "normalised intensity".into(),
            value_range: None,
            size: (900, 700),
        }
    }
}

/// Colours for the drones: saturated hues that stand out on viridis; black and white are
/// kept for start cells and partition lines.
const DRONE_COLORS: [RGBColor; 8] = [
    RGBColor(228, 26, 28),
    RGBColor(255, 127, 0),
    RGBColor(247, 104, 191),
    RGBColor(0, 215, 255),
    RGBColor(166, 86, 40),
    RGBColor(200, 200, 200),
    RGBColor(255, 190, 120),
    RGBColor(170, 120, 255),
];
const LAND: RGBColor = RGBColor(205, 190, 150);
const PANEL_W: u32 = 170;

/// viridis sampled at 0, 1/8, ..., 1 (matplotlib's colormap), linearly interpolated.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (0x44, 0x01, 0x54),
    (0x47, 0x2d, 0x7b),
    (0x3b, 0x52, 0x8b),
    (0x2c, 0x72, 0x8e),
    (0x21, 0x90, 0x8c),
    (0x27, 0xad, 0x81),
    (0x5d, 0xc8, 0x63),
    (0xaa, 0xdc, 0x32),
    (0xfd, 0xe7, 0x25),
];

/// viridis colour of `t` in `[0, 1]` (clamped).
fn viridis(t: f64) -> RGBColor {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let s = t * (VIRIDIS.len() - 1) as f64;
    let i = (s.floor() as usize).min(VIRIDIS.len() - 2);
    let f = s - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn check_path_spec(spec: &PathPlotSpec) -> Result<(f64, f64), FigureError> {
    if spec.nx == 0 || spec.ny == 0 || spec.field.len() != spec.nx * spec.ny {
        return Err(spec_err(format!(
            "field has {} values for a {} x {} raster",
            spec.field.len(),
            spec.nx,
            spec.ny
        )));
    }
    let (w, h) = spec.workspace;
    if !(w > 0.0 && h > 0.0 && w.is_finite() && h.is_finite()) {
        return Err(spec_err("workspace must be positive and finite"));
    }
    if let Some(r) = &spec.regions {
        if r.cols == 0 || r.rows == 0 || r.ids.len() != r.cols * r.rows {
            return Err(spec_err("region grid size does not match its ids"));
        }
    }
    if !spec.path_labels.is_empty() && spec.path_labels.len() != spec.paths.len() {
        return Err(spec_err("path_labels must be empty or one per path"));
    }
    if spec
        .paths
        .iter()
        .flatten()
        .any(|p| !(p.0.is_finite() && p.1.is_finite()))
    {
        return Err(spec_err("path points must be finite"));
    }
    let (lo, hi) = match spec.value_range {
        Some(r) => r,
        None => spec
            .field
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            }),
    };
    if !(lo.is_finite() && hi.is_finite()) {
        // All land: any scale will do.
        return Ok((0.0, 1.0));
    }
    Ok(if hi > lo { (lo, hi) } else { (lo, lo + 1.0) })
}

/// Writes `<path_stem>.svg` and `<path_stem>.png`: the field as a viridis heat map (NaN
/// as land), each drone's path as connected crosses in its own colour, start cells in
/// black, partition boundaries in white, with a colour bar and legend on the right.
pub fn path_plot(path_stem: &Path, spec: &PathPlotSpec) -> Result<(), FigureError> {
    let range = check_path_spec(spec)?;
    render_both(
        path_stem,
        spec.size,
        |root| draw_path_plot(root, spec, range),
        |root| draw_path_plot(root, spec, range),
    )
}

fn draw_path_plot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &PathPlotSpec,
    (lo, hi): (f64, f64),
) -> Result<(), FigureError> {
    let body = draw_title(root, &spec.title)?;
    let (bw, bh) = body.dim_in_pixel();
    let (plot_area, panel) = body.split_horizontally(bw.saturating_sub(PANEL_W));
    let (w_m, h_m) = spec.workspace;

    // Keep metres square: pad the chart so the plotting area has the workspace's aspect.
    let x_area = 45u32;
    let y_area = 60u32;
    let avail_w = (bw.saturating_sub(PANEL_W) as f64 - (2 * MARGIN + y_area) as f64).max(10.0);
    let avail_h = (bh as f64 - (2 * MARGIN + x_area) as f64).max(10.0);
    let scale = (avail_w / w_m).min(avail_h / h_m);
    let pad_x = ((avail_w - w_m * scale) / 2.0).max(0.0) as u32;
    let pad_y = ((avail_h - h_m * scale) / 2.0).max(0.0) as u32;
    let mut chart = ChartBuilder::on(&plot_area)
        .margin_left(MARGIN + pad_x)
        .margin_right(MARGIN + pad_x)
        .margin_top(MARGIN + pad_y)
        .margin_bottom(MARGIN + pad_y)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(0.0..w_m, 0.0..h_m)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .axis_style(EDGE)
        .x_label_formatter(&metres)
        .y_label_formatter(&metres)
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FONT, TICK_FONT))
        .axis_desc_style((FONT, LABEL_FONT))
        .draw()
        .map_err(draw_err)?;

    // Raster: runs of equal colour along a row become one rectangle (smaller SVG).
    let (nx, ny) = (spec.nx, spec.ny);
    let (cw, ch) = (w_m / nx as f64, h_m / ny as f64);
    let color_of = |v: f64| {
        if v.is_nan() {
            LAND
        } else {
            viridis((v - lo) / (hi - lo))
        }
    };
    let mut cells = Vec::new();
    for j in 0..ny {
        let mut i = 0;
        while i < nx {
            let c = color_of(spec.field[j * nx + i]);
            let mut e = i + 1;
            while e < nx && color_of(spec.field[j * nx + e]) == c {
                e += 1;
            }
            cells.push(Rectangle::new(
                [
                    (i as f64 * cw, j as f64 * ch),
                    (e as f64 * cw, (j + 1) as f64 * ch),
                ],
                c.filled(),
            ));
            i = e;
        }
    }
    chart.draw_series(cells).map_err(draw_err)?;

    // Partition boundaries between cells of different regions.
    if let Some(r) = &spec.regions {
        let (rw, rh) = (w_m / r.cols as f64, h_m / r.rows as f64);
        let id = |c: usize, row: usize| r.ids[row * r.cols + c];
        let mut segs = Vec::new();
        for row in 0..r.rows {
            for c in 0..r.cols {
                if c + 1 < r.cols && id(c, row) != id(c + 1, row) {
                    let x = (c + 1) as f64 * rw;
                    segs.push(vec![(x, row as f64 * rh), (x, (row + 1) as f64 * rh)]);
                }
                if row + 1 < r.rows && id(c, row) != id(c, row + 1) {
                    let y = (row + 1) as f64 * rh;
                    segs.push(vec![(c as f64 * rw, y), ((c + 1) as f64 * rw, y)]);
                }
            }
        }
        let white = ShapeStyle::from(&WHITE).stroke_width(3);
        chart
            .draw_series(segs.into_iter().map(|s| PathElement::new(s, white)))
            .map_err(draw_err)?;
    }

    for (k, path) in spec.paths.iter().enumerate() {
        let color = DRONE_COLORS[k % DRONE_COLORS.len()];
        let style = ShapeStyle::from(&color).stroke_width(2);
        chart
            .draw_series(std::iter::once(PathElement::new(path.clone(), style)))
            .map_err(draw_err)?;
        chart
            .draw_series(path.iter().map(|&p| Cross::new(p, 5, style)))
            .map_err(draw_err)?;
    }
    // Starts last so they stay visible where paths cross them.
    chart
        .draw_series(spec.paths.iter().filter_map(|p| p.first()).map(|&p| {
            EmptyElement::at(p)
                + Circle::new((0, 0), 7, WHITE.filled())
                + Circle::new((0, 0), 5, BLACK.filled())
        }))
        .map_err(draw_err)?;

    draw_path_panel(&panel, spec, (lo, hi))
}

/// Colour bar and legend on the right of a path plot (pixel coordinates).
fn draw_path_panel<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    spec: &PathPlotSpec,
    (lo, hi): (f64, f64),
) -> Result<(), FigureError> {
    let text = TextStyle::from((FONT, TICK_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let top = MARGIN as i32 + 30;
    panel
        .draw_text(&spec.value_label, &text, (8, top - 18))
        .map_err(draw_err)?;
    let (x0, x1, bar_h) = (10, 32, 200);
    let steps = 100;
    for s in 0..steps {
        let t = 1.0 - (s as f64 + 0.5) / steps as f64;
        let y = top + s * bar_h / steps;
        let y2 = top + (s + 1) * bar_h / steps;
        panel
            .draw(&Rectangle::new([(x0, y), (x1, y2)], viridis(t).filled()))
            .map_err(draw_err)?;
    }
    panel
        .draw(&Rectangle::new([(x0, top), (x1, top + bar_h)], EDGE))
        .map_err(draw_err)?;
    for (t, v) in [(0.0, lo), (0.5, (lo + hi) / 2.0), (1.0, hi)] {
        let y = top + ((1.0 - t) * bar_h as f64) as i32;
        panel
            .draw(&PathElement::new(vec![(x1, y), (x1 + 5, y)], EDGE))
            .map_err(draw_err)?;
        panel
            .draw_text(&format_value(v), &text, (x1 + 9, y))
            .map_err(draw_err)?;
    }

    let mut y = top + bar_h + 40;
    let has_land = spec.field.iter().any(|v| v.is_nan());
    if has_land {
        panel
            .draw(&Rectangle::new([(x0, y - 7), (x1, y + 7)], LAND.filled()))
            .map_err(draw_err)?;
        panel
            .draw_text("land", &text, (x1 + 9, y))
            .map_err(draw_err)?;
        y += 26;
    }
    for k in 0..spec.paths.len() {
        let color = DRONE_COLORS[k % DRONE_COLORS.len()];
        let style = ShapeStyle::from(&color).stroke_width(2);
        let cy = y;
        panel
            .draw(&PathElement::new(vec![(x0, cy), (x1, cy)], style))
            .map_err(draw_err)?;
        panel
            .draw(&Cross::new((x0, cy), 5, style))
            .map_err(draw_err)?;
        panel
            .draw(&Cross::new((x1, cy), 5, style))
            .map_err(draw_err)?;
        let label = match spec.path_labels.get(k) {
            Some(l) => l.clone(),
            None => format!("drone {}", k + 1),
        };
        panel
            .draw_text(&label, &text, (x1 + 9, cy))
            .map_err(draw_err)?;
        y += 24;
    }
    if !spec.paths.is_empty() {
        let c = ((x0 + x1) / 2, y);
        panel
            .draw(&(EmptyElement::at(c) + Circle::new((0, 0), 5, BLACK.filled())))
            .map_err(draw_err)?;
        panel
            .draw_text("start", &text, (x1 + 9, y))
            .map_err(draw_err)?;
        y += 24;
    }
    if spec.regions.is_some() {
        panel
            .draw(&Rectangle::new(
                [(x0 - 2, y - 8), (x1 + 2, y + 8)],
                RGBColor(90, 90, 90).filled(),
            ))
            .map_err(draw_err)?;
        panel
            .draw(&PathElement::new(
                vec![(x0, y), (x1, y)],
                WHITE.stroke_width(3),
            ))
            .map_err(draw_err)?;
        panel
            .draw_text("partition", &text, (x1 + 9, y))
            .map_err(draw_err)?;
    }
    Ok(())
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
