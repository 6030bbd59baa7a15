//! The crate's fixed limits, the same in every profile: what frames, the geometry and
//! the solver can express. What a drone *stores* (GP, objective raster, cell cache,
//! search tree, receive queue) is sized by its capacity profile instead
//! ([`crate::capacity`]).
//!
//! Exceeding a limit is never a panic: constructors return a typed error naming it. The
//! table in the crate README (`core/README.md`) lists the same numbers;
//! `tests/limits.rs` keeps the two in step.

/// Most planning-grid columns or rows (cells are addressed by `u8`).
/// The paper uses 25 x 25.
pub const MAX_GRID_SIDE: usize = 64;

/// Most cells along a side of a lake ([`crate::geometry::Lake`]): cells are addressed
/// by `u8`. A drone plans in a window of at most [`MAX_GRID_SIDE`] of them.
pub const MAX_LAKE_SIDE: usize = 255;

/// Most camera pixels along one axis of an image. The paper's camera is 5 x 5.
pub const MAX_CAMERA_SIDE: usize = 8;

/// Most pixels in one image (`MAX_CAMERA_SIDE^2`). A 25-pixel image is the paper's.
pub const MAX_IMAGE_PIXELS: usize = MAX_CAMERA_SIDE * MAX_CAMERA_SIDE;

/// Most pixel-raster columns or rows. The paper's raster X# is 125 x 125.
pub const MAX_RASTER_SIDE: usize = 128;

/// Most pixels in the raster (`MAX_RASTER_SIDE^2`), the size of the no-data mask.
pub const MAX_RASTER_PIXELS: usize = MAX_RASTER_SIDE * MAX_RASTER_SIDE;

/// Words of the no-data bit mask (32 pixels a word): 2 KiB.
pub const MASK_WORDS: usize = MAX_RASTER_PIXELS.div_ceil(32);

/// Most quantiles in a [`crate::quantile::QuantileSet`]; a profile may hold fewer
/// ([`crate::capacity::Capacity::QUANTILES`]). The paper's sets have 3.
pub const MAX_QUANTILES: usize = 8;

/// Most drones in a team that a receiver tracks (replay windows, frame sender ids).
pub const MAX_DRONES: usize = 16;

/// Deepest horizon the solver accepts (`PomcpowSettings::max_depth`); a profile may
/// cache fewer levels ([`crate::capacity::Capacity::DEPTH`]). The paper's is 4.
pub const MAX_DEPTH: usize = 6;
