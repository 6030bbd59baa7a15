//! Every capacity of the crate in one place, with its default and why.
//!
//! Capacities are compile-time upper bounds on storage; the *settings* (workspace size,
//! lengthscale, number of inducing features, ...) are runtime values that must fit
//! inside them. Exceeding a capacity is never a panic: constructors return a typed error
//! naming the limit. The table in the crate README (`core/README.md`) lists the same
//! numbers; `tests/limits.rs` keeps the two in step.

/// Most planning-grid columns or rows (cells are addressed by `u8`).
/// The paper uses 25 x 25.
pub const MAX_GRID_SIDE: usize = 64;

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

/// Most inducing features along x. With the paper's 80 m x 60 m workspace and
/// lengthscale 12 m the default uses all 14 (spacing 80/13 = 6.2 m, about l/2), which
/// keeps the posterior mean within 0.01 of the exact GP after 120 images.
pub const MAX_FEATURES_X: usize = 14;

/// Most inducing features along y (default 11: spacing 60/10 = 6 m).
pub const MAX_FEATURES_Y: usize = 11;

/// Most inducing features in all (`MAX_FEATURES_X * MAX_FEATURES_Y` = 154).
pub const MAX_FEATURES: usize = MAX_FEATURES_X * MAX_FEATURES_Y;

/// Length of the packed lower-triangular Cholesky factor of the GP's information
/// matrix: `MAX_FEATURES * (MAX_FEATURES + 1) / 2` = 11,935 `f64`, 95,480 bytes. This is
/// the belief's dominant memory, and it does not grow with the images absorbed.
pub const PACKED_FEATURES: usize = MAX_FEATURES * (MAX_FEATURES + 1) / 2;

/// Most quantiles estimated at once. The paper's sets have 3.
pub const MAX_QUANTILES: usize = 8;

/// Most points of the objective raster (the subsampled X# on which the planner
/// evaluates quantile standard errors). Default stride 5 on 125 x 125 gives 625.
pub const MAX_OBJECTIVE_POINTS: usize = 1024;

/// Maritz-Jarrett weights kept per quantile on the planner's hot path: the ranks
/// around `m = floor(p n + 0.5)` that carry all but a negligible tail of the weight.
/// For n = 625 the weight beyond +-160 ranks of m is below 1e-15.
pub const MJ_WINDOW: usize = 384;

/// Most drones in a team that a receiver tracks (replay windows, frame sender ids).
pub const MAX_DRONES: usize = 16;

/// Most cells one planning step caches (1,240 bytes each). Depth `d` can reach a diamond
/// of `2 d^2 + 2 d + 1` cells around the drone: 41 for the paper's depth 4, so all of
/// them fit. Deeper searches visit more only if they wander: an imagined image at a
/// cell beyond the cache earns no reward (defined, tested behaviour at capacity).
pub const MAX_PLAN_CELLS: usize = 48;

/// Deepest planning horizon (the paper's is 4).
pub const MAX_DEPTH: usize = 6;
