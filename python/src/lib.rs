//! `qipp._qipp`: the native half of the Python package. Each function calls the CLI's own
//! code through [`qipp_sim::cli::embed`] (settings as the commands' flags, so every value
//! means what it means on the command line and a bad one gets the CLI's message), with
//! the GIL released for the work. Arrays cross as bytes of native-endian `f64`; the
//! Python half (`qipp/__init__.py`) turns them into numpy arrays and pandas frames.
#![forbid(unsafe_code)]

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use qipp_sim::cli::embed::{self, Grid};
use qipp_sim::cli::CliError;
use qipp_sim::study::Control;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How often a running study looks for Ctrl-C and reports progress.
const POLL: Duration = Duration::from_millis(100);

fn value_error(e: CliError) -> PyErr {
    PyValueError::new_err(e.0)
}

/// Native-endian `f64`s from bytes (`what` names them in the error).
fn floats(bytes: &[u8], what: &str) -> PyResult<Vec<f64>> {
    if !bytes.len().is_multiple_of(8) {
        return Err(PyValueError::new_err(format!(
            "{what}: {} bytes is not a whole number of float64 values",
            bytes.len()
        )));
    }
    Ok(bytes
        .chunks_exact(8)
        .map(|c| f64::from_ne_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect())
}

fn to_bytes<'py>(py: Python<'py>, values: impl Iterator<Item = f64>) -> Bound<'py, PyBytes> {
    let b: Vec<u8> = values.flat_map(f64::to_ne_bytes).collect();
    PyBytes::new(py, &b)
}

/// A grid from Python: (float64 bytes, rows, cols, stored as float32, name).
type PyGrid<'a> = (&'a [u8], usize, usize, bool, String);

fn grid(g: Option<PyGrid<'_>>) -> PyResult<Option<Grid>> {
    g.map(|(bytes, rows, cols, stored_f32, name)| {
        let values = floats(bytes, &name)?;
        if Some(values.len()) != rows.checked_mul(cols) {
            return Err(PyValueError::new_err(format!(
                "{name}: {} values for a {rows} x {cols} grid",
                values.len()
            )));
        }
        Ok(Grid {
            values,
            rows,
            cols,
            stored_f32,
            name,
        })
    })
    .transpose()
}

/// RUN.json's text of `qipp run FLAGS`, over `grid` instead of `--dataset` when given.
#[pyfunction]
#[pyo3(signature = (flags, grid=None))]
fn run_json(py: Python<'_>, flags: Vec<String>, grid: Option<PyGrid<'_>>) -> PyResult<String> {
    let g = self::grid(grid)?;
    let json = py.detach(|| embed::run(&flags, g)).map_err(value_error)?;
    serde_json::to_string(&json).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The field of `qipp run FLAGS` (dataset and lake flags): (values bytes in raster
/// order, x fastest and y from 0 up; nx; ny; name; source).
#[pyfunction]
#[pyo3(signature = (flags, grid=None))]
fn load<'py>(
    py: Python<'py>,
    flags: Vec<String>,
    grid: Option<PyGrid<'_>>,
) -> PyResult<(Bound<'py, PyBytes>, usize, usize, String, String)> {
    let g = self::grid(grid)?;
    let f = py.detach(|| embed::load(&flags, g)).map_err(value_error)?;
    Ok((
        to_bytes(py, f.values.iter().copied()),
        f.nx,
        f.ny,
        f.name,
        f.source,
    ))
}

/// `qipp map FLAGS` of observations x, y, value (float64 bytes each): (nx, ny, mean
/// bytes, variance bytes) in raster order (x fastest, y from 0 up).
#[pyfunction]
fn gp_map<'py>(
    py: Python<'py>,
    flags: Vec<String>,
    x: &[u8],
    y: &[u8],
    values: &[u8],
) -> PyResult<(usize, usize, Bound<'py, PyBytes>, Bound<'py, PyBytes>)> {
    let (x, y, v) = (floats(x, "x")?, floats(y, "y")?, floats(values, "values")?);
    if x.len() != y.len() || x.len() != v.len() {
        return Err(PyValueError::new_err(format!(
            "x, y and values differ in length ({}, {}, {})",
            x.len(),
            y.len(),
            v.len()
        )));
    }
    let obs: Vec<(f64, f64, f64)> = x
        .into_iter()
        .zip(y)
        .zip(v)
        .map(|((x, y), v)| (x, y, v))
        .collect();
    let m = py
        .detach(|| embed::map(&flags, &obs, "observation"))
        .map_err(value_error)?;
    Ok((
        m.raster.0,
        m.raster.1,
        to_bytes(py, m.mean_var.iter().map(|p| p.0)),
        to_bytes(py, m.mean_var.iter().map(|p| p.1)),
    ))
}

/// `qipp quantiles` of values (float64 bytes) at probabilities `q` (`--q` text):
/// [(q, value, standard error)].
#[pyfunction]
fn quantiles(py: Python<'_>, values: &[u8], q: String) -> PyResult<Vec<(f64, f64, f64)>> {
    let v = floats(values, "values")?;
    py.detach(|| embed::quantiles(&v, &q, "values"))
        .map_err(value_error)
}

/// The built-in datasets: [(name, description)].
#[pyfunction]
fn datasets() -> Vec<(String, String)> {
    embed::datasets()
}

/// Runs `qipp study FLAGS` (spec from `--spec`, or `spec` = (name, TOML text)) with the
/// GIL released, calling `progress(done, total)` as missions finish; returns its folder.
/// Ctrl-C (checked every 0.1 s) stops it: missions in flight finish and are journaled,
/// then `KeyboardInterrupt` is raised (run it again to finish).
#[pyfunction]
#[pyo3(signature = (flags, spec=None, progress=None))]
fn study(
    py: Python<'_>,
    flags: Vec<String>,
    spec: Option<(String, String)>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let counts = Arc::new((AtomicUsize::new(0), AtomicUsize::new(0)));
    let control = Control {
        stop: Arc::new(AtomicBool::new(false)),
        progress: Some(counts.clone()),
    };
    let mut interrupted: Option<PyErr> = None;
    let mut shown = (usize::MAX, usize::MAX);
    let result = std::thread::scope(|s| {
        let worker = s.spawn(|| embed::study(&flags, spec, &control));
        loop {
            let finished = py.detach(|| {
                let until = std::time::Instant::now() + POLL;
                while !worker.is_finished() && std::time::Instant::now() < until {
                    std::thread::sleep(Duration::from_millis(5));
                }
                worker.is_finished()
            });
            let now = (
                counts.1.load(Ordering::SeqCst),
                counts.0.load(Ordering::SeqCst),
            );
            if let (Some(p), None) = (&progress, &interrupted) {
                if now != shown {
                    shown = now;
                    if let Err(e) = p.call1(now) {
                        control.stop.store(true, Ordering::SeqCst);
                        interrupted = Some(e);
                    }
                }
            }
            if finished {
                break;
            }
            if interrupted.is_none() {
                if let Err(e) = py.check_signals() {
                    control.stop.store(true, Ordering::SeqCst);
                    interrupted = Some(e);
                }
            }
        }
        worker.join()
    });
    if let Some(e) = interrupted {
        return Err(e);
    }
    match result {
        Ok(r) => r.map(|p| p.display().to_string()).map_err(value_error),
        Err(_) => Err(PyValueError::new_err("the study's worker panicked")),
    }
}

/// stats.csv's text of one comparison over a runs.csv text: `pairs` of the axis'
/// values, `by` settings, `filter` (setting, kept values), per cell or not.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (runs, experiment, axis, pairs, by, filter, cells, name=None))]
fn stats(
    py: Python<'_>,
    runs: String,
    experiment: String,
    axis: String,
    pairs: Vec<(String, String)>,
    by: Vec<String>,
    filter: Vec<(String, Vec<String>)>,
    cells: bool,
    name: Option<String>,
) -> PyResult<String> {
    let c = embed::CompareRequest {
        experiment,
        name,
        axis,
        pairs,
        by,
        filter,
        cells,
    };
    py.detach(|| embed::stats(&runs, &c)).map_err(value_error)
}

/// The native module.
#[pymodule]
fn _qipp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run_json, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(gp_map, m)?)?;
    m.add_function(wrap_pyfunction!(quantiles, m)?)?;
    m.add_function(wrap_pyfunction!(datasets, m)?)?;
    m.add_function(wrap_pyfunction!(study, m)?)?;
    m.add_function(wrap_pyfunction!(stats, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
