//! Example paths over the field (the paper's Figs. 7-8).
//!
//! The viridis table stays: plotters' `ViridisRGB` has 8 other stops (ending at
//! (254, 232, 37), not matplotlib's (253, 231, 37)), so the figures would change.

use super::*;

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
