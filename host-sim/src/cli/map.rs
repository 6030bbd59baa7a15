//! `qipp map`: a logged flight (x,y,value CSV) to a GP map (x,y,mean,variance CSV).
//!
//! A workspace no larger than `--window` is one sparse GP over the workspace (the
//! onboard belief). A larger one is mapped window by window: the output is cut into
//! blocks of half a window, and each block is predicted by a sparse GP over the window
//! centred on it (clamped to the workspace), built from the observations within it and
//! its halo (`WindowSettings::halo_m`, 6 m). A block's pixels are then at least a quarter window from an
//! inner edge of the GP that predicts them. The host keeps every observation, so each
//! window sees the raw pixels (the drone's `WindowedGp` sees its summary's moments).
//! Against the exact GP on a 400 m x 300 m flight of 9,150 pixels (three passes, 100 x 75
//! map): max |mean difference| 4.6e-3 where the exact variance is under 0.05, variance
//! within 2.2 %; far from every datum (exact variance above 0.97) up to 0.17, where the
//! exact GP feels thousands of pixels over 26 m away and a window does not.

use super::run::Model;
use super::{err, split_pair, CliError, CliResult, GpArgs};
use crate::output::{check_writable, write_atomic};
use crate::read_capped::read_capped_text;
use clap::Args;
use qipp_core::gp::{SparseGp, WindowSettings};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub(super) struct MapArgs {
    /// Observations: CSV with header x,y,value (metres; value nan = no-data).
    #[arg(long)]
    obs: PathBuf,
    #[command(flatten)]
    settings: MapSettings,
    /// Output CSV: x,y,mean,variance, one row per pixel centre.
    #[arg(long)]
    out: PathBuf,
}

/// The map's settings: its workspace, raster and GP.
#[derive(Args, Debug)]
pub struct MapSettings {
    /// Workspace size in metres, WxH.
    #[arg(long, default_value = "80x60")]
    workspace: String,
    /// Raster size in pixels, NXxNY [default: the paper's pixel, 0.64 m x 0.48 m: 125x125
    /// on 80x60, 1000x1000 on 640x480].
    #[arg(long)]
    raster: Option<String>,
    /// The sparse GP's window in metres, WxH: its features span it (so it must stay
    /// within about 85x66 m at the default 14 x 11 features and l = 12 m). A larger
    /// workspace is mapped window by window.
    #[arg(long, default_value = "80x60")]
    window: String,
    /// sparse (the onboard GP) or exact (dense f64 reference).
    #[arg(long, default_value = "sparse")]
    model: Model,
    #[command(flatten)]
    gp: GpArgs,
}

/// A map: the raster's size and, per pixel centre (`x` fastest, `y` from 0 up), its
/// `(x, y)` in metres and the GP's `(mean, variance)` there.
pub struct GpMap {
    /// Raster columns and rows.
    pub raster: (usize, usize),
    /// Pixel centres, metres.
    pub pixels: Vec<(f64, f64)>,
    /// Posterior mean and variance at each pixel centre.
    pub mean_var: Vec<(f64, f64)>,
}

/// `WxH` pair parser.
fn parse_pair<T: std::str::FromStr>(s: &str, what: &str) -> CliResult<(T, T)> {
    split_pair(s, 'x').ok_or_else(|| CliError(format!("--{what} '{s}': want WxH, e.g. 80x60")))
}

/// Reads `x,y,value` CSV; errors name the file and line. Split by hand: the csv crate
/// would unquote fields (`"1"` a number there, an error here) and not skip lines of blanks.
fn read_obs_csv(path: &Path) -> CliResult<Vec<(f64, f64, f64)>> {
    let name = path.display();
    let text = read_capped_text(path, MAX_OBS_BYTES, "an observations file")
        .map_err(|e| CliError(e.to_string()))?;
    let mut lines = text.lines().enumerate();
    let header = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((_, l)) => break l,
            None => return err(format!("{name}: empty file (want a header x,y,value)")),
        }
    };
    let cols: Vec<String> = header
        .split(',')
        .map(|s| s.trim().to_ascii_lowercase())
        .collect();
    if cols != ["x", "y", "value"] {
        return err(format!("{name}:1: header is '{header}', want 'x,y,value'"));
    }
    let mut out = Vec::new();
    for (k, line) in lines {
        let line_no = k + 1;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 3 {
            return err(format!(
                "{name}:{line_no}: {} fields, want 3 (x,y,value)",
                f.len()
            ));
        }
        let num = |s: &str, what: &str| -> CliResult<f64> {
            s.parse::<f64>()
                .map_err(|_| CliError(format!("{name}:{line_no}: {what} '{s}' is not a number")))
        };
        let (x, y, v) = (num(f[0], "x")?, num(f[1], "y")?, num(f[2], "value")?);
        if !x.is_finite() || !y.is_finite() {
            return err(format!("{name}:{line_no}: x and y must be finite"));
        }
        if v.is_infinite() {
            return err(format!(
                "{name}:{line_no}: value is infinite (use nan for no-data)"
            ));
        }
        out.push((x, y, v));
    }
    Ok(out)
}

/// Most pixels along a side of a map.
const MAX_MAP_SIDE: usize = 4096;

/// Most bytes an `--obs` file may hold (some 2 million observations).
const MAX_OBS_BYTES: u64 = 64 << 20;

/// The paper's pixel: 80 m / 125 by 60 m / 125.
const PAPER_PIXEL_M: (f64, f64) = (0.64, 0.48);

pub(super) fn map_cmd(a: &MapArgs) -> CliResult {
    let place = |k: usize| format!("{}:{}", a.obs.display(), k + 2);
    let map = map_values(
        &a.settings,
        || read_obs_csv(&a.obs),
        &place,
        || Ok(check_writable(&a.out)?),
    )?;
    let mut text = String::with_capacity(map.pixels.len() * 48);
    text.push_str("x,y,mean,variance\n");
    for (&(x, y), &(m, v)) in map.pixels.iter().zip(&map.mean_var) {
        text.push_str(&format!("{x},{y},{m},{v}\n"));
    }
    Ok(write_atomic(&a.out, text.as_bytes())?)
}

/// The GP map under `a` of the observations `obs` gives once the settings are checked
/// (`x, y, value`, metres; value NaN = no-data); `place(k)` names observation `k` in
/// errors, and `ready` runs once they are checked, before the GP's work (the CLI checks
/// its output there).
pub(crate) fn map_values(
    a: &MapSettings,
    obs: impl FnOnce() -> CliResult<Vec<(f64, f64, f64)>>,
    place: &dyn Fn(usize) -> String,
    ready: impl FnOnce() -> CliResult<()>,
) -> CliResult<GpMap> {
    let (w, h) = parse_pair::<f64>(&a.workspace, "workspace")?;
    if !(w.is_finite() && w > 0.0 && h.is_finite() && h > 0.0) {
        return err(format!("--workspace {}: sizes must be > 0", a.workspace));
    }
    let (nx, ny) = match &a.raster {
        Some(r) => parse_pair::<usize>(r, "raster")?,
        None => (
            (w / PAPER_PIXEL_M.0).round().max(1.0) as usize,
            (h / PAPER_PIXEL_M.1).round().max(1.0) as usize,
        ),
    };
    if nx == 0 || ny == 0 || nx > MAX_MAP_SIDE || ny > MAX_MAP_SIDE {
        return err(format!(
            "--raster {nx}x{ny}: sides must be 1..={MAX_MAP_SIDE} (on --workspace {})",
            a.workspace
        ));
    }
    let (ww, wh) = parse_pair::<f64>(&a.window, "window")?;
    let gs = a.gp.settings()?;
    // At least a lengthscale: a smaller window holds no feature spacing worth having,
    // and its blocks would be numberless.
    if !(ww.is_finite() && wh.is_finite() && ww >= gs.lengthscale_m && wh >= gs.lengthscale_m) {
        return err(format!(
            "--window {}: sides must be finite and at least the lengthscale ({} m)",
            a.window, gs.lengthscale_m
        ));
    }
    let obs = obs()?;
    for (k, &(x, y, _)) in obs.iter().enumerate() {
        if x < 0.0 || y < 0.0 || x > w || y > h {
            return err(format!(
                "{}: point ({x}, {y}) is outside the {w} x {h} m workspace",
                place(k)
            ));
        }
    }
    ready()?;
    let x_m = |i: usize| (i as f64 + 0.5) * w / nx as f64;
    let y_m = |j: usize| (j as f64 + 0.5) * h / ny as f64;
    let pixels: Vec<(f64, f64)> = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| (x_m(i), y_m(j)))
        .collect();
    let mv: Vec<(f64, f64)> = if a.model == Model::Exact {
        use crate::reference::exact_gp::{ExactGp, ExactGpSettings};
        let mut gp = ExactGp::new(ExactGpSettings::from(&gs))
            .map_err(|e| CliError(format!("exact GP: {e}")))?;
        gp.add_many(obs.iter().copied());
        gp.predict_many(&pixels)
            .map_err(|e| CliError(format!("exact GP: {e}")))?
    } else {
        let window = (ww.min(w), wh.min(h));
        let mut gp = Box::new(<SparseGp>::EMPTY);
        let build = |gp: &mut SparseGp, origin: (f64, f64)| -> CliResult {
            gp.reset_window(gs, origin, window).map_err(|e| {
                CliError(format!(
                    "sparse GP over the --window {}: {} (a window of at most about 85x66 m at \
                     14 x 11 features and l = 12 m)",
                    a.window,
                    crate::core_words::gp(e)
                ))
            })?;
            // The drone's halo: data far outside would be fitted by the edge features
            // (a halo of 3 l put 0.14 of error beside the data, measured).
            let halo = WindowSettings::default().halo_m;
            let near = obs.iter().copied().filter(|&(x, y, _)| {
                x >= origin.0 - halo
                    && x <= origin.0 + window.0 + halo
                    && y >= origin.1 - halo
                    && y <= origin.1 + window.1 + halo
            });
            gp.absorb_iter(near)
                .map_err(|e| CliError(format!("sparse GP: {}", crate::core_words::gp(e))))?;
            Ok(())
        };
        let mut mv = vec![(0.0, 0.0); pixels.len()];
        // Blocks of half a window (the whole workspace when it fits the window).
        let fits = window.0 >= w && window.1 >= h;
        let block = if fits {
            (w, h)
        } else {
            (window.0 / 2.0, window.1 / 2.0)
        };
        let (bx, by) = ((w / block.0).ceil() as usize, (h / block.1).ceil() as usize);
        // Each pixel's block, so that each block visits its own pixels only.
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); bx * by];
        for (k, &(x, y)) in pixels.iter().enumerate() {
            let bi = ((x / block.0) as usize).min(bx - 1);
            let bj = ((y / block.1) as usize).min(by - 1);
            members[bj * bx + bi].push(k);
        }
        for bj in 0..by {
            for bi in 0..bx {
                let ks = &members[bj * bx + bi];
                if ks.is_empty() {
                    continue;
                }
                let centre = ((bi as f64 + 0.5) * block.0, (bj as f64 + 0.5) * block.1);
                let origin = (
                    (centre.0 - window.0 / 2.0).clamp(0.0, w - window.0),
                    (centre.1 - window.1 / 2.0).clamp(0.0, h - window.1),
                );
                build(&mut gp, if fits { (0.0, 0.0) } else { origin })?;
                for &k in ks {
                    let (x, y) = pixels[k];
                    mv[k] = (gp.mean_at(x, y), gp.variance_at(x, y));
                }
            }
        }
        mv
    };
    Ok(GpMap {
        raster: (nx, ny),
        pixels,
        mean_var: mv,
    })
}
