//! `qipp map`: a logged flight (x,y,value CSV) to a GP map (x,y,mean,variance CSV).

use super::run::Model;
use super::{err, split_pair, CliError, CliResult, GpArgs};
use crate::output::{check_writable, write_atomic};
use clap::Args;
use qipp_core::geometry::Raster;
use qipp_core::gp::SparseGp;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub(super) struct MapArgs {
    /// Observations: CSV with header x,y,value (metres; value nan = no-data).
    #[arg(long)]
    obs: PathBuf,
    /// Workspace size in metres, WxH.
    #[arg(long, default_value = "80x60")]
    workspace: String,
    /// Raster size in pixels, NXxNY.
    #[arg(long, default_value = "125x125")]
    raster: String,
    /// sparse (the onboard GP) or exact (dense f64 reference).
    #[arg(long, default_value = "sparse")]
    model: Model,
    #[command(flatten)]
    gp: GpArgs,
    /// Output CSV: x,y,mean,variance, one row per pixel centre.
    #[arg(long)]
    out: PathBuf,
}

/// `WxH` pair parser.
fn parse_pair<T: std::str::FromStr>(s: &str, what: &str) -> CliResult<(T, T)> {
    split_pair(s, 'x').ok_or_else(|| CliError(format!("--{what} '{s}': want WxH, e.g. 80x60")))
}

/// Reads `x,y,value` CSV; errors name the file and line. Split by hand: the csv crate
/// would unquote fields (`"1"` a number there, an error here) and not skip lines of blanks.
fn read_obs_csv(path: &Path) -> CliResult<Vec<(f64, f64, f64)>> {
    let name = path.display();
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError(format!("{name}: cannot read: {e}")))?;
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

pub(super) fn map_cmd(a: &MapArgs) -> CliResult {
    let (w, h) = parse_pair::<f64>(&a.workspace, "workspace")?;
    let (nx, ny) = parse_pair::<usize>(&a.raster, "raster")?;
    let raster = Raster::new(w, h, nx, ny).map_err(|e| {
        CliError(format!(
            "--workspace {} / --raster {}: {e:?} (sizes > 0, raster sides 1..={})",
            a.workspace,
            a.raster,
            qipp_core::config::MAX_RASTER_SIDE
        ))
    })?;
    let obs = read_obs_csv(&a.obs)?;
    for (k, &(x, y, _)) in obs.iter().enumerate() {
        if x < 0.0 || y < 0.0 || x > w || y > h {
            return err(format!(
                "{}:{}: point ({x}, {y}) is outside the {w} x {h} m workspace",
                a.obs.display(),
                k + 2
            ));
        }
    }
    let gs = a.gp.settings()?;
    check_writable(&a.out)?;
    let pixels: Vec<(f64, f64)> = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| (raster.x_m(i), raster.y_m(j)))
        .collect();
    let mv: Vec<(f64, f64)> = if a.model == Model::Exact {
        use crate::reference::exact_gp::{ExactGp, ExactGpSettings};
        let mut gp = ExactGp::new(ExactGpSettings {
            lengthscale_m: gs.lengthscale_m,
            signal_var: gs.signal_var,
            noise_sd: gs.noise_sd,
            prior_mean: gs.prior_mean,
        })
        .map_err(|e| CliError(format!("exact GP: {e}")))?;
        gp.add_many(obs.iter().copied());
        gp.predict_many(&pixels)
            .map_err(|e| CliError(format!("exact GP: {e}")))?
    } else {
        let mut gp = Box::new(<SparseGp>::EMPTY);
        gp.reset(gs, w, h).map_err(|e| {
            CliError(format!(
                "sparse GP: {e:?} (the inducing grid must be finer than the lengthscale)"
            ))
        })?;
        gp.absorb_points(&obs)
            .map_err(|e| CliError(format!("sparse GP: {e:?}")))?;
        pixels
            .iter()
            .map(|&(x, y)| (gp.mean_at(x, y), gp.variance_at(x, y)))
            .collect()
    };
    let mut text = String::with_capacity(pixels.len() * 48);
    text.push_str("x,y,mean,variance\n");
    for (&(x, y), &(m, v)) in pixels.iter().zip(&mv) {
        text.push_str(&format!("{x},{y},{m},{v}\n"));
    }
    Ok(write_atomic(&a.out, text.as_bytes())?)
}
