//! Capacities as types: how much room a drone has, chosen by the user at compile time.
//!
//! As `heapless` puts a collection's capacity in its type, a [`Drone`](crate::drone::Drone)
//! takes every capacity of what it owns (search-tree arenas, GP, objective raster, cell
//! cache, receive queue) from one type parameter `C: Capacity`. A *profile* is a unit
//! struct that implements [`Capacity`]; the crate ships three:
//!
//! * [`Paper`]: exactly the paper's settings (25 x 25 grid, 125 x 125 raster, 5 x 5
//!   camera, 14 x 11 features, depth 4, 100 queries, up to 3 quantiles, 8 drones), for
//!   the firmware;
//! * [`PaperLake`]: the paper's planner over lakes up to 200 x 200 cells (a 64-point
//!   summary and a 200 x 200-cell mask for `Drone::reset_lake`), for the firmware's
//!   larger lakes;
//! * [`Host`]: the roomy profile the simulator uses (larger grids, deeper and wider
//!   searches, up to 8 quantiles); the default type parameter everywhere.
//!
//! A profile fixes *storage*; the settings (lengthscale, features, stride, queries, ...)
//! stay runtime values. [`Drone::reset`](crate::drone::Drone::reset) refuses settings
//! that do not fit with [`CapacityError`] naming the capacity: never a panic, never a
//! silent truncation. Sizes never change numerics: a mission that fits two profiles of
//! the same [`Capacity::Real`] gives the same result in both, bit for bit. The scalar
//! does: the paper profile computes in `f32` (see [`crate::real`] and `core/README.md`
//! for what that changes, measured).
//!
//! # Your own profile
//! [`profile!`](crate::profile) writes the struct and its storage types from the numbers:
//!
//! ```
//! qipp_core::profile! {
//!     /// A smaller team on a 20 x 20 grid, 60 queries of depth 3.
//!     pub struct Small {
//!         real: f32,
//!         features_x: 12, features_y: 10, quantiles: 3,
//!         objective_points: 400, objective_side: 20, mj_window: 192,
//!         grid_side: 20, plan_cells: 25, depth: 3,
//!         action_nodes: 180, obs_nodes: 61, particles: 180, pending: 4,
//!         summary_points: 16, lake_side: 20,
//!     }
//! }
//! use qipp_core::drone::Drone;
//! let drone: Box<Drone<Small>> = Box::new(Drone::EMPTY);
//! println!("{} bytes", core::mem::size_of::<Drone<Small>>());
//! ```
//!
//! What each number bounds, and how to choose it, is on the [`Capacity`] constant of the
//! same name.

use crate::geometry::Cell;
use crate::gp::{SummaryPoint, MAX_AXIS};
use crate::ipp::IppState;
use crate::pomcpow::SearchTree;
use crate::quantile::MjWindow;
use crate::real::Real;
use crate::wire::ObservationFrame;

/// A value whose placeholder is known in `const` context (all zero bytes where it can
/// be, so that a `static` of it goes to `.bss`).
pub trait Zeroed: Sized {
    /// The placeholder.
    const ZERO: Self;
}

macro_rules! zeroed {
    ($($t:ty = $v:expr),* $(,)?) => { $(impl Zeroed for $t { const ZERO: Self = $v; })* };
}
zeroed!(f64 = 0.0, f32 = 0.0, u8 = 0, u16 = 0, u32 = 0, u64 = 0);

impl Zeroed for Cell {
    const ZERO: Self = Cell::new(0, 0);
}

/// Fixed-size storage of `T`: an array `[T; N]` whose length a profile chooses.
pub trait Storage<T>: Sized {
    /// Number of elements.
    const LEN: usize;
    /// Every element [`Zeroed::ZERO`].
    const ZERO: Self;
    /// The elements.
    fn as_slice(&self) -> &[T];
    /// The elements, mutable.
    fn as_mut_slice(&mut self) -> &mut [T];
}

impl<T: Zeroed, const N: usize> Storage<T> for [T; N] {
    const LEN: usize = N;
    const ZERO: Self = [T::ZERO; N];
    fn as_slice(&self) -> &[T] {
        self
    }
    fn as_mut_slice(&mut self) -> &mut [T] {
        self
    }
}

/// Which capacity a setting does not fit (see [`Capacity`] for each).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum CapacityError {
    /// [`Capacity::FEATURES_X`] or [`Capacity::FEATURES_Y`].
    Features,
    /// [`Capacity::QUANTILES`].
    Quantiles,
    /// [`Capacity::OBJECTIVE_POINTS`].
    ObjectivePoints,
    /// [`Capacity::OBJECTIVE_SIDE`].
    ObjectiveSide,
    /// [`Capacity::MJ_WINDOW`].
    MjWindow,
    /// [`Capacity::GRID_SIDE`].
    GridSide,
    /// [`Capacity::PLAN_CELLS`].
    PlanCells,
    /// [`Capacity::DEPTH`].
    Depth,
    /// [`Capacity::ACTION_NODES`].
    ActionNodes,
    /// [`Capacity::OBS_NODES`].
    ObsNodes,
    /// [`Capacity::PARTICLES`].
    Particles,
    /// [`Capacity::LAKE_SIDE`].
    LakeSide,
}

impl core::fmt::Display for CapacityError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Features => "FEATURES_X / FEATURES_Y (inducing features along an axis)",
            Self::Quantiles => "QUANTILES (quantiles estimated at once)",
            Self::ObjectivePoints => "OBJECTIVE_POINTS (objective-raster points)",
            Self::ObjectiveSide => "OBJECTIVE_SIDE (objective-raster columns or rows)",
            Self::MjWindow => "MJ_WINDOW (Maritz-Jarrett weights per quantile)",
            Self::GridSide => "GRID_SIDE (planning-grid columns or rows)",
            Self::PlanCells => "PLAN_CELLS (cells a search of this depth reaches)",
            Self::Depth => "DEPTH (planning depth)",
            Self::ActionNodes => "ACTION_NODES (queries x depth)",
            Self::ObsNodes => "OBS_NODES (queries + 1)",
            Self::Particles => "PARTICLES (queries x depth)",
            Self::LakeSide => "LAKE_SIDE (lake columns or rows in the cell mask)",
        })
    }
}

/// Every capacity of one drone. Implement it with [`profile!`](crate::profile), which
/// derives the storage types from the constants; a hand-written implementation must
/// give each storage type the length its doc states (checked by
/// [`Capacity::CONSISTENT`] when a drone is built).
pub trait Capacity: Sized + Copy + core::fmt::Debug + PartialEq + 'static {
    /// The profile's name, for logs and reports.
    const NAME: &'static str;
    /// Inducing features along x (the GP's `Dx`, at most [`MAX_AXIS`]). Paper: 14.
    const FEATURES_X: usize;
    /// Inducing features along y (`Dy`, at most [`MAX_AXIS`]). Paper: 11.
    const FEATURES_Y: usize;
    /// Quantiles estimated at once (at most [`crate::config::MAX_QUANTILES`]). Paper: 3.
    const QUANTILES: usize;
    /// Points of the objective raster (data pixels on the stride). Paper: 625.
    const OBJECTIVE_POINTS: usize;
    /// Columns or rows of the objective raster. Paper: 25.
    const OBJECTIVE_SIDE: usize;
    /// Maritz-Jarrett weights kept per quantile: at least the window the objective's
    /// size needs (n = 625: 207 ranks at the median).
    const MJ_WINDOW: usize;
    /// Planning-grid columns or rows (at most [`crate::config::MAX_GRID_SIDE`]).
    /// Paper: 25.
    const GRID_SIDE: usize;
    /// Cells one planning step caches: depth `d` reaches `2 d^2 + 2 d + 1` (41 at 4).
    const PLAN_CELLS: usize;
    /// Deepest planning horizon (at most [`crate::config::MAX_DEPTH`]). Paper: 4.
    const DEPTH: usize;
    /// Search-tree action nodes: a query adds at most one per level, so
    /// `queries x depth` (400) never fills it.
    const ACTION_NODES: usize;
    /// Observation nodes (root included): a query adds at most one, so `queries + 1`.
    const OBS_NODES: usize;
    /// Belief particles: at most one per level of a query, so `queries x depth`.
    const PARTICLES: usize;
    /// Received frames queued before absorption (a full queue is absorbed early; a
    /// team of `N` sends `N - 1` frames a round).
    const PENDING: usize;
    /// Points of the windowed belief's summary ([`crate::gp::ObservationSummary`]):
    /// what the drone keeps of the images outside its planning window on a lake larger
    /// than [`GRID_SIDE`](Self::GRID_SIDE) cells; 72 bytes each. Unused on a lake the
    /// window covers.
    const SUMMARY_POINTS: usize;
    /// Cells along a side of the largest lake the drone flies (at most
    /// [`crate::config::MAX_LAKE_SIDE`]): its cell mask holds one bit a cell.
    const LAKE_SIDE: usize;

    /// The objective may evaluate its raster column by column
    /// ([`crate::gp::GridOrder::Columns`]), and does when that costs fewer multiply-adds
    /// (`nx Dx Dy + nx ny Dy < ny Dx Dy + nx ny Dx`: the paper's 25 x 25 points and
    /// 14 x 11 features, 15 % fewer per imagined image). The same sums in another
    /// order: on for the `f32` profiles, off for `f64` ones, whose results keep the bits
    /// they were first computed with.
    const OBJECTIVE_BY_COLUMNS: bool = <Self::Real as Real>::BITS == 32;

    /// The scalar of the hot loops ([`crate::real`]): `f64` on the host, `f32` on the
    /// paper profile.
    type Real: Real;
    /// `[Real; FEATURES_X * FEATURES_Y]`.
    type Features: Storage<Self::Real> + Clone;
    /// `[Real; D (D + 1) / 2]`, `D = FEATURES_X * FEATURES_Y`: the packed Cholesky factor.
    type Packed: Storage<Self::Real> + Clone;
    /// `[Real; OBJECTIVE_SIDE * MAX_AXIS]`: one objective axis table.
    type ObjectiveAxis: Storage<Self::Real> + Clone;
    /// `[u16; OBJECTIVE_POINTS]`.
    type PointsU16: Storage<u16> + Clone;
    /// `[u32; OBJECTIVE_SIDE]`: per objective-raster row, the blocks holding data.
    type ObjectiveRows: Storage<u32> + Clone;
    /// `[Real; OBJECTIVE_POINTS]`.
    type PointsReal: Storage<Self::Real> + Clone;
    /// `[Real::Key; OBJECTIVE_POINTS]`: sort keys.
    type PointsKey: Storage<<Self::Real as Real>::Key> + Clone;
    /// `MjWeights<MJ_WINDOW, Real>`.
    type Mj: MjWindow<Self::Real> + Zeroed + Clone;
    /// `[Self::Mj; QUANTILES]`.
    type MjWindows: Storage<Self::Mj> + Clone;
    /// `[f64; QUANTILES]`.
    type QuantilesF64: Storage<f64> + Copy;
    /// `[f32; QUANTILES]`.
    type QuantilesF32: Storage<f32> + Copy + core::fmt::Debug + PartialEq;
    /// `[u8; DEPTH]`: the cache slots of an imagined path's cells.
    type PathSlots: Storage<u8> + Copy + core::fmt::Debug + PartialEq;
    /// `[f32; DEPTH]`: the standard-normal draws of an imagined path's images.
    type PathDraws: Storage<f32> + Copy + core::fmt::Debug + PartialEq;
    /// `[Real; GRID_SIDE * MAX_AXIS]`: one per-cell axis table.
    type GridAxis: Storage<Self::Real> + Clone;
    /// `[u8; (2 DEPTH + 1)^2]`: cache slot of each cell a search can reach.
    type Slots: Storage<u8> + Clone;
    /// `[u16; PLAN_CELLS]`.
    type CellCounts: Storage<u16> + Clone;
    /// `[f32; PLAN_CELLS * D]`: `A^-1 a` of each cached cell.
    type CellVectors: Storage<f32> + Clone;
    /// `[Real; PLAN_CELLS (PLAN_CELLS + 1) / 2]`: the cached cells' footprint-mean
    /// covariances `a_i^T A^-1 a_j`, packed lower-triangular.
    type CellGram: Storage<Self::Real> + Clone;
    /// `[ObservationFrame; PENDING]`.
    type Pending: Storage<ObservationFrame> + Clone;
    /// `[SummaryPoint; SUMMARY_POINTS]`.
    type Summary: Storage<SummaryPoint> + Clone;
    /// `[u32; ceil(LAKE_SIDE^2 / 32)]`: the lake's cell mask, one bit a cell.
    type LakeCells: Storage<u32> + Clone;
    /// The search tree: `Tree<IppState<Self>, Cell, f32, ACTION_NODES, OBS_NODES,
    /// PARTICLES>`.
    type Tree: SearchTree<IppState<Self>, Cell, f32>;

    /// Inducing features in all, `D`.
    const FEATURES: usize = Self::FEATURES_X * Self::FEATURES_Y;

    /// True when every storage type has the length the constants say (always, for a
    /// profile written by [`profile!`](crate::profile)).
    const CONSISTENT: bool = Self::FEATURES_X <= MAX_AXIS
        && Self::FEATURES_Y <= MAX_AXIS
        && Self::QUANTILES <= crate::config::MAX_QUANTILES
        && Self::GRID_SIDE <= crate::config::MAX_GRID_SIDE
        && Self::DEPTH <= crate::config::MAX_DEPTH
        && Self::OBJECTIVE_POINTS <= u16::MAX as usize + 1
        && Self::PLAN_CELLS < u8::MAX as usize
        && <Self::Features as Storage<Self::Real>>::LEN == Self::FEATURES
        && <Self::Packed as Storage<Self::Real>>::LEN == Self::FEATURES * (Self::FEATURES + 1) / 2
        && <Self::ObjectiveAxis as Storage<Self::Real>>::LEN == Self::OBJECTIVE_SIDE * MAX_AXIS
        && <Self::PointsU16 as Storage<u16>>::LEN == Self::OBJECTIVE_POINTS
        && <Self::ObjectiveRows as Storage<u32>>::LEN == Self::OBJECTIVE_SIDE
        && <Self::PointsReal as Storage<Self::Real>>::LEN == Self::OBJECTIVE_POINTS
        && <Self::PointsKey as Storage<<Self::Real as Real>::Key>>::LEN == Self::OBJECTIVE_POINTS
        && <Self::Mj as MjWindow<Self::Real>>::WINDOW == Self::MJ_WINDOW
        && <Self::MjWindows as Storage<Self::Mj>>::LEN == Self::QUANTILES
        && <Self::QuantilesF64 as Storage<f64>>::LEN == Self::QUANTILES
        && <Self::QuantilesF32 as Storage<f32>>::LEN == Self::QUANTILES
        && <Self::PathSlots as Storage<u8>>::LEN == Self::DEPTH
        && <Self::PathDraws as Storage<f32>>::LEN == Self::DEPTH
        && <Self::GridAxis as Storage<Self::Real>>::LEN == Self::GRID_SIDE * MAX_AXIS
        && <Self::Slots as Storage<u8>>::LEN == (2 * Self::DEPTH + 1) * (2 * Self::DEPTH + 1)
        && <Self::CellCounts as Storage<u16>>::LEN == Self::PLAN_CELLS
        && <Self::CellVectors as Storage<f32>>::LEN == Self::PLAN_CELLS * Self::FEATURES
        && <Self::CellGram as Storage<Self::Real>>::LEN
            == Self::PLAN_CELLS * (Self::PLAN_CELLS + 1) / 2
        && <Self::Pending as Storage<ObservationFrame>>::LEN == Self::PENDING
        && <Self::Summary as Storage<SummaryPoint>>::LEN == Self::SUMMARY_POINTS
        && Self::LAKE_SIDE <= crate::config::MAX_LAKE_SIDE
        && <Self::LakeCells as Storage<u32>>::LEN
            == (Self::LAKE_SIDE * Self::LAKE_SIDE).div_ceil(32)
        && <Self::Tree as SearchTree<IppState<Self>, Cell, f32>>::CAPACITY.0 == Self::ACTION_NODES
        && <Self::Tree as SearchTree<IppState<Self>, Cell, f32>>::CAPACITY.1 == Self::OBS_NODES
        && <Self::Tree as SearchTree<IppState<Self>, Cell, f32>>::CAPACITY.2 == Self::PARTICLES;
}

/// Defines a capacity profile: a unit struct implementing [`Capacity`], its storage
/// types derived from the numbers (see the [module docs](crate::capacity)).
#[macro_export]
macro_rules! profile {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            real: $real:ty,
            features_x: $fx:expr, features_y: $fy:expr, quantiles: $q:expr,
            objective_points: $p:expr, objective_side: $s:expr, mj_window: $w:expr,
            grid_side: $g:expr, plan_cells: $cells:expr, depth: $depth:expr,
            action_nodes: $na:expr, obs_nodes: $no:expr, particles: $np:expr,
            pending: $pending:expr, summary_points: $k:expr, lake_side: $lake:expr $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        $vis struct $name;

        impl $crate::capacity::Capacity for $name {
            const NAME: &'static str = stringify!($name);
            const FEATURES_X: usize = $fx;
            const FEATURES_Y: usize = $fy;
            const QUANTILES: usize = $q;
            const OBJECTIVE_POINTS: usize = $p;
            const OBJECTIVE_SIDE: usize = $s;
            const MJ_WINDOW: usize = $w;
            const GRID_SIDE: usize = $g;
            const PLAN_CELLS: usize = $cells;
            const DEPTH: usize = $depth;
            const ACTION_NODES: usize = $na;
            const OBS_NODES: usize = $no;
            const PARTICLES: usize = $np;
            const PENDING: usize = $pending;
            const SUMMARY_POINTS: usize = $k;
            const LAKE_SIDE: usize = $lake;
            type Real = $real;
            type Features = [$real; $fx * $fy];
            type Packed = [$real; $fx * $fy * ($fx * $fy + 1) / 2];
            type ObjectiveAxis = [$real; $s * $crate::gp::MAX_AXIS];
            type PointsU16 = [u16; $p];
            type ObjectiveRows = [u32; $s];
            type PointsReal = [$real; $p];
            type PointsKey = [<$real as $crate::real::Real>::Key; $p];
            type Mj = $crate::quantile::MjWeights<$w, $real>;
            type MjWindows = [$crate::quantile::MjWeights<$w, $real>; $q];
            type QuantilesF64 = [f64; $q];
            type QuantilesF32 = [f32; $q];
            type PathSlots = [u8; $depth];
            type PathDraws = [f32; $depth];
            type GridAxis = [$real; $g * $crate::gp::MAX_AXIS];
            type Slots = [u8; (2 * $depth + 1) * (2 * $depth + 1)];
            type CellCounts = [u16; $cells];
            type CellVectors = [f32; $cells * $fx * $fy];
            type CellGram = [$real; $cells * ($cells + 1) / 2];
            type Pending = [$crate::wire::ObservationFrame; $pending];
            type Summary = [$crate::gp::SummaryPoint; $k];
            type LakeCells = [u32; ($lake * $lake as usize).div_ceil(32)];
            type Tree = $crate::pomcpow::Tree<
                $crate::ipp::IppState<$name>,
                $crate::geometry::Cell,
                f32,
                $na,
                $no,
                $np,
            >;
        }
    };
}

profile! {
    /// Exactly the paper's settings: 25 x 25 grid of 5 x 5-pixel images (125 x 125
    /// raster, objective stride 5: 625 points), 14 x 11 features (l = 12 m on 80 m x 60 m),
    /// 100 queries of depth 4 (so 400 / 101 / 400 tree nodes, particles: never full),
    /// up to 3 quantiles, teams of up to 8 (7 frames a round), lakes the 25 x 25 window
    /// covers (a token 4-point summary). For the firmware.
    pub struct Paper {
        real: f32,
        features_x: 14, features_y: 11, quantiles: 3,
        objective_points: 625, objective_side: 25, mj_window: 208,
        grid_side: 25, plan_cells: 41, depth: 4,
        action_nodes: 400, obs_nodes: 101, particles: 400,
        pending: 8, summary_points: 4, lake_side: 25,
    }
}

profile! {
    /// The paper's planner over lakes up to 200 x 200 cells (640 m x 480 m at the
    /// paper's cell): [`Paper`] with a 64-point summary (4.6 KB) and a 200 x 200-cell
    /// mask (5,000 B) for `Drone::reset_lake`. About 9 KB more than `Paper`: on an
    /// STM32F405 the drone and the stack fit its 128 KiB SRAM with the tree in the
    /// 64 KiB core-coupled RAM, the regions the paper's drone uses there.
    pub struct PaperLake {
        real: f32,
        features_x: 14, features_y: 11, quantiles: 3,
        objective_points: 625, objective_side: 25, mj_window: 208,
        grid_side: 25, plan_cells: 41, depth: 4,
        action_nodes: 400, obs_nodes: 101, particles: 400,
        pending: 8, summary_points: 64, lake_side: 200,
    }
}

profile! {
    /// The simulator's roomy profile: up to 14 x 14 features, grids up to 64 x 64,
    /// objective rasters up to 1,024
    /// points (stride >= 4 on the paper's raster), up to 8 quantiles, depth up to 6
    /// (all 85 cells it reaches cached), up to 256 queries at depth 4, lakes up to
    /// 255 x 255 cells (816 m x 612 m at the paper's cell) with a 256-point summary.
    pub struct Host {
        real: f64,
        features_x: 14, features_y: 14, quantiles: 8,
        objective_points: 1024, objective_side: 64, mj_window: 384,
        grid_side: 64, plan_cells: 85, depth: 6,
        action_nodes: 1024, obs_nodes: 512, particles: 1024,
        pending: 16, summary_points: 256, lake_side: 255,
    }
}
