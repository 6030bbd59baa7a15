//! Box plots with significance brackets (the paper's Figs. 3-6).

use super::*;
use crate::stats::{box_stats, BoxStats};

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
