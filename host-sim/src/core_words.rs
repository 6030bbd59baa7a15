//! The core's errors in a user's words: what is wrong and which setting to change,
//! never the core's type names. The core's types stay small (`no_std`, `defmt`); the
//! words live here, where the flags and keys are known.

use qipp_core::config::{MAX_CAMERA_SIDE, MAX_GRID_SIDE, MAX_LAKE_SIDE, MAX_RASTER_SIDE};
use qipp_core::drone::DroneError;
use qipp_core::geometry::GeometryError;
use qipp_core::gp::GpError;
use qipp_core::ipp::IppError;
use qipp_core::objective::ObjectiveError;
use qipp_core::quantile::QuantileError;

/// A workspace that could not be built (size, grid, camera, raster).
pub fn geometry(e: GeometryError) -> String {
    match e {
        GeometryError::BadSize => "the width and height must be finite and > 0 m".into(),
        GeometryError::GridTooLarge => format!(
            "the grid must have 1 to {MAX_GRID_SIDE} cells a side (the most one planning \
             window holds)"
        ),
        GeometryError::CameraTooLarge => {
            format!("the camera must have 1 to {MAX_CAMERA_SIDE} pixels a side")
        }
        GeometryError::RasterTooLarge => format!(
            "the raster (cells times camera pixels) must be 1 to {MAX_RASTER_SIDE} pixels a \
             side in a planning window"
        ),
        GeometryError::LakeTooLarge => format!(
            "the lake must be 1 to {MAX_LAKE_SIDE} cells a side, and the planning window \
             inside it"
        ),
    }
}

/// The GP's settings or inputs.
pub fn gp(e: GpError) -> String {
    match e {
        GpError::BadSettings => "the lengthscale, signal variance and noise must be finite \
                                 and > 0, the prior mean finite"
            .into(),
        GpError::TooManyFeatures => "the planning window needs more inducing features than \
                                     the capacity profile holds (a smaller --window or \
                                     another --profile)"
            .into(),
        GpError::SpacingTooCoarse => "the lengthscale is shorter than the inducing \
                                      features' spacing, which cannot represent it (a longer \
                                      --lengthscale, or a smaller --window)"
            .into(),
        GpError::IllConditioned => "the GP's kernel matrix cannot be factorised (a larger \
                                    --noise or a shorter --lengthscale)"
            .into(),
        GpError::NotFinite => "a position or measured value is not a finite number".into(),
        GpError::OutOfRange => "a position or measured value is too large in magnitude \
                                (--normalise the values)"
            .into(),
        GpError::BufferTooSmall => "an internal buffer was too small (please report)".into(),
    }
}

/// Quantiles and their standard errors.
pub fn quantile(e: QuantileError) -> String {
    match e {
        QuantileError::Empty => "no values".into(),
        QuantileError::BadProbability => "a quantile level must be a number in (0, 1)".into(),
        QuantileError::WindowTooSmall { needed } => format!(
            "the standard error needs {needed} ranks, more than the capacity profile keeps \
             (fewer objective points: a larger --stride, or another --profile)"
        ),
        QuantileError::NotFinite => {
            "a value is not a finite number, or its square overflows (--normalise the \
             values)"
                .into()
        }
        QuantileError::TooManyQuantiles => format!(
            "at most {} quantile levels at once",
            qipp_core::config::MAX_QUANTILES
        ),
        QuantileError::LengthMismatch { expected, got } => {
            format!("expected {expected} values, got {got} (please report)")
        }
    }
}

/// The objective (the quantile standard errors over the raster).
pub fn objective(e: ObjectiveError) -> String {
    match e {
        ObjectiveError::TooManyPoints => {
            "the --stride must be >= 1 and the strided raster at most 65535 points".into()
        }
        ObjectiveError::Capacity(c) => capacity(c),
        ObjectiveError::NoData => "no water pixel on the objective raster".into(),
        ObjectiveError::OutsideRaster => "an image falls outside the raster".into(),
        ObjectiveError::Gp(g) => gp(g),
        ObjectiveError::Quantile(q) => quantile(q),
    }
}

/// The posterior estimate's draws.
pub fn posterior(e: qipp_core::estimate::posterior::PosteriorError) -> String {
    use qipp_core::estimate::posterior::PosteriorError as P;
    match e {
        P::Draws { asked, capacity } => {
            format!("the posterior estimate: {asked} draws asked, the buffer holds 1 to {capacity}")
        }
        P::Quantiles { asked, capacity } => format!(
            "the posterior estimate: {asked} quantiles asked, it holds {capacity} (fewer quantiles)"
        ),
        P::Gp(g) => gp(g),
        P::Objective(o) => objective(o),
        P::Quantile(q) => quantile(q),
    }
}

fn capacity(c: qipp_core::capacity::CapacityError) -> String {
    format!("the settings do not fit the capacity profile's {c} (another --profile)")
}

/// A drone call: settings, a step, a frame.
pub fn drone(e: DroneError) -> String {
    match e {
        DroneError::Gp(g) => gp(g),
        DroneError::Objective(o) => objective(o),
        DroneError::Ipp(IppError::TooDeep) => {
            "the --depth must be 1 to the capacity profile's planning depth".into()
        }
        DroneError::Ipp(IppError::Capacity(c)) | DroneError::Capacity(c) => capacity(c),
        DroneError::Ipp(IppError::Objective(o)) => objective(o),
        DroneError::Search(s) => format!("the planner: {s}"),
        DroneError::Wire(w) => format!("a frame: {w}"),
        DroneError::NotReset => "the drone was not set up (please report)".into(),
        DroneError::BadStart => "the start cell is outside the lake".into(),
        DroneError::BadMove => "a move that is not to a neighbouring lake cell".into(),
        DroneError::BudgetSpent => "the budget is spent".into(),
        DroneError::BadImage => "an image of the wrong size for the camera".into(),
        DroneError::MeasuredOnWindow => "--objective measured needs a lake no larger than \
                                         the --window"
            .into(),
        DroneError::WindowTooSmall => "the --window is too small for the lake: it must be \
                                       at least 2 margins plus 1 cell along each axis where \
                                       the lake is larger"
            .into(),
        DroneError::Posterior(p) => posterior(p),
        DroneError::WindowTooLarge => format!(
            "the --window's raster (its cells times the camera's pixels) is past \
             {MAX_RASTER_SIDE} pixels a side: a smaller --window"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// No message names a type or variant of the core.
    #[test]
    fn words_not_type_names() {
        let all = [
            drone(DroneError::Gp(GpError::SpacingTooCoarse)),
            drone(DroneError::WindowTooSmall),
            geometry(GeometryError::CameraTooLarge),
            geometry(GeometryError::GridTooLarge),
            quantile(QuantileError::WindowTooSmall { needed: 9 }),
        ];
        for m in all {
            for bad in ["Gp(", "Spacing", "WindowTooSmall", "TooLarge", "Error"] {
                assert!(!m.contains(bad), "{m}");
            }
        }
    }
}
