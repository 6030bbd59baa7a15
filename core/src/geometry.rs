//! The workspace in metres, the planning grid G#, moves, the camera footprint and the
//! pixel raster X# that images can see.
//!
//! The raster tiles the workspace: pixel `(i, j)` (column `i`, row `j`) is centred at
//! `((i + 0.5) W / nx, (j + 0.5) H / ny)` metres. The grid tiles it the same way with
//! coarser cells, and the camera's footprint over cell `(c, r)` is the block of
//! `cam_x x cam_y` pixels `i in [c cam_x, (c + 1) cam_x)`, `j in [r cam_y, (r + 1) cam_y)`,
//! so footprints tile the raster exactly (the paper: 25 x 25 cells, 5 x 5 pixels an image,
//! 125 x 125 pixels).
//!
//! ```
//! use qipp_core::geometry::{Cell, Move, Workspace};
//! let ws = Workspace::paper();
//! assert_eq!(ws.raster.len(), 125 * 125);
//! let c = Cell::new(0, 0);
//! assert_eq!(ws.step(c, Move::PlusX), Some(Cell::new(1, 0)));
//! assert_eq!(ws.step(c, Move::MinusX), None); // would leave the grid
//! ```

use crate::config::{MASK_WORDS, MAX_CAMERA_SIDE, MAX_GRID_SIDE, MAX_LAKE_SIDE, MAX_RASTER_SIDE};

/// Why a geometry could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum GeometryError {
    /// Width or height not finite and positive.
    BadSize,
    /// Grid side zero or above [`MAX_GRID_SIDE`].
    GridTooLarge,
    /// Camera side zero or above [`MAX_CAMERA_SIDE`].
    CameraTooLarge,
    /// Raster side zero or above [`MAX_RASTER_SIDE`].
    RasterTooLarge,
    /// Lake side zero or above [`MAX_LAKE_SIDE`] cells, or a window that does not lie
    /// inside its lake.
    LakeTooLarge,
}

/// A planning-grid cell, by column (x) and row (y).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[derive(serde::Serialize, serde::Deserialize)]
pub struct Cell {
    /// Column, 0 at x = 0.
    pub col: u8,
    /// Row, 0 at y = 0.
    pub row: u8,
}

impl Cell {
    /// The cell at column `col`, row `row`.
    pub const fn new(col: u8, row: u8) -> Self {
        Self { col, row }
    }

    /// Manhattan distance in cells (the number of moves between two cells).
    pub fn manhattan(self, other: Cell) -> u16 {
        (self.col as i16 - other.col as i16).unsigned_abs()
            + (self.row as i16 - other.row as i16).unsigned_abs()
    }
}

/// One step of a drone on the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Move {
    /// +x (one column right).
    PlusX,
    /// -x.
    MinusX,
    /// +y (one row up).
    PlusY,
    /// -y.
    MinusY,
}

impl Move {
    /// The four moves, in the fixed order the planner tries them.
    pub const ALL: [Move; 4] = [Move::PlusX, Move::MinusX, Move::PlusY, Move::MinusY];
}

/// A rectangle of raster pixels: columns `i0..i0 + nx`, rows `j0..j0 + ny` (an image's
/// footprint, [`Workspace::footprint_rect`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// First column.
    pub i0: usize,
    /// First row.
    pub j0: usize,
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
}

/// The pixel raster X#: `nx x ny` pixel centres tiling a `width x height` metre area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Raster {
    /// Width of the area, metres.
    pub width_m: f64,
    /// Height of the area, metres.
    pub height_m: f64,
    /// Pixel columns.
    pub nx: usize,
    /// Pixel rows.
    pub ny: usize,
    /// x of the area's lower-left corner, metres: 0 for a lake's own raster, the window's
    /// offset for the window of a larger lake ([`Lake::window`]).
    pub x0_m: f64,
    /// y of the area's lower-left corner, metres.
    pub y0_m: f64,
}

impl Raster {
    /// An all-zero placeholder (no pixels).
    pub const ZERO: Self = Self {
        width_m: 0.0,
        height_m: 0.0,
        nx: 0,
        ny: 0,
        x0_m: 0.0,
        y0_m: 0.0,
    };

    /// A raster, checked against [`MAX_RASTER_SIDE`].
    pub fn new(width_m: f64, height_m: f64, nx: usize, ny: usize) -> Result<Self, GeometryError> {
        if !(width_m.is_finite() && width_m > 0.0 && height_m.is_finite() && height_m > 0.0) {
            return Err(GeometryError::BadSize);
        }
        if nx == 0 || ny == 0 || nx > MAX_RASTER_SIDE || ny > MAX_RASTER_SIDE {
            return Err(GeometryError::RasterTooLarge);
        }
        Ok(Self {
            width_m,
            height_m,
            nx,
            ny,
            x0_m: 0.0,
            y0_m: 0.0,
        })
    }

    /// Number of pixels.
    pub const fn len(&self) -> usize {
        self.nx * self.ny
    }

    /// True when the raster has no pixels (never, once built by [`Raster::new`]).
    pub const fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of pixel `(i, j)`: `j * nx + i`.
    pub const fn index(&self, i: usize, j: usize) -> usize {
        j * self.nx + i
    }

    /// x of the centre of pixel column `i`, metres.
    pub fn x_m(&self, i: usize) -> f64 {
        self.x0_m + (i as f64 + 0.5) * self.width_m / self.nx as f64
    }

    /// y of the centre of pixel row `j`, metres.
    pub fn y_m(&self, j: usize) -> f64 {
        self.y0_m + (j as f64 + 0.5) * self.height_m / self.ny as f64
    }

    /// The pixel whose area holds the point `(x, y)` metres, if it is inside the raster.
    pub fn pixel_at(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        let (x_m, y_m) = (x_m - self.x0_m, y_m - self.y0_m);
        if !(x_m >= 0.0 && y_m >= 0.0 && x_m <= self.width_m && y_m <= self.height_m) {
            return None;
        }
        let i = ((x_m / self.width_m) * self.nx as f64) as usize;
        let j = ((y_m / self.height_m) * self.ny as f64) as usize;
        Some((i.min(self.nx - 1), j.min(self.ny - 1)))
    }
}

/// The workspace: its raster, its planning grid and the camera that links them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// The pixel raster X# (`cols * cam_x` by `rows * cam_y` pixels).
    pub raster: Raster,
    /// Grid columns.
    pub cols: usize,
    /// Grid rows.
    pub rows: usize,
    /// Camera pixels along x in one image.
    pub cam_x: usize,
    /// Camera pixels along y in one image.
    pub cam_y: usize,
}

impl Workspace {
    /// An all-zero placeholder (no cells, no pixels) for const-initialised storage that
    /// is set before use; zero bytes keep a `static` out of flash.
    pub const ZERO: Self = Self {
        raster: Raster::ZERO,
        cols: 0,
        rows: 0,
        cam_x: 0,
        cam_y: 0,
    };

    /// A `width x height` metre workspace with a `cols x rows` grid and a `cam_x x cam_y`
    /// camera; the raster is `cols cam_x x rows cam_y` pixels.
    pub fn new(
        width_m: f64,
        height_m: f64,
        cols: usize,
        rows: usize,
        cam_x: usize,
        cam_y: usize,
    ) -> Result<Self, GeometryError> {
        if cols == 0 || rows == 0 || cols > MAX_GRID_SIDE || rows > MAX_GRID_SIDE {
            return Err(GeometryError::GridTooLarge);
        }
        if cam_x == 0 || cam_y == 0 || cam_x > MAX_CAMERA_SIDE || cam_y > MAX_CAMERA_SIDE {
            return Err(GeometryError::CameraTooLarge);
        }
        let raster = Raster::new(width_m, height_m, cols * cam_x, rows * cam_y)?;
        Ok(Self {
            raster,
            cols,
            rows,
            cam_x,
            cam_y,
        })
    }

    /// The paper's workspace: 80 m x 60 m, 25 x 25 cells, 5 x 5 pixel images, 125 x 125 raster.
    pub fn paper() -> Self {
        Self {
            raster: Raster {
                width_m: 80.0,
                height_m: 60.0,
                nx: 125,
                ny: 125,
                x0_m: 0.0,
                y0_m: 0.0,
            },
            cols: 25,
            rows: 25,
            cam_x: 5,
            cam_y: 5,
        }
    }

    /// Number of grid cells.
    pub const fn cells(&self) -> usize {
        self.cols * self.rows
    }

    /// Pixels in one image.
    pub const fn image_pixels(&self) -> usize {
        self.cam_x * self.cam_y
    }

    /// True when `cell` is inside the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        (cell.col as usize) < self.cols && (cell.row as usize) < self.rows
    }

    /// Row-major index of a cell: `row * cols + col`.
    pub fn cell_index(&self, cell: Cell) -> usize {
        Lake::of_workspace(self).cell_index(cell)
    }

    /// The cell of a row-major index, if inside the grid.
    pub fn cell_of_index(&self, index: usize) -> Option<Cell> {
        Lake::of_workspace(self).cell_of_index(index)
    }

    /// The centre of a cell, metres.
    pub fn cell_centre_m(&self, cell: Cell) -> (f64, f64) {
        (
            self.raster.x0_m + (cell.col as f64 + 0.5) * self.raster.width_m / self.cols as f64,
            self.raster.y0_m + (cell.row as f64 + 0.5) * self.raster.height_m / self.rows as f64,
        )
    }

    /// The cell holding the point `(x, y)` metres, if inside the workspace.
    pub fn cell_at(&self, x_m: f64, y_m: f64) -> Option<Cell> {
        let (i, j) = self.raster.pixel_at(x_m, y_m)?;
        Some(Cell::new((i / self.cam_x) as u8, (j / self.cam_y) as u8))
    }

    /// The cell one move away, or `None` if that leaves the grid.
    pub fn step(&self, cell: Cell, mv: Move) -> Option<Cell> {
        neighbour(self.cols, self.rows, cell, mv)
    }

    /// The pixel rectangle the image over `cell` sees.
    pub fn footprint_rect(&self, cell: Cell) -> PixelRect {
        PixelRect {
            i0: cell.col as usize * self.cam_x,
            j0: cell.row as usize * self.cam_y,
            nx: self.cam_x,
            ny: self.cam_y,
        }
    }

    /// The pixels `(i, j)` of the image taken over `cell`, row by row from its lower-left
    /// corner; `k`-th pixel is `(c cam_x + k % cam_x, r cam_y + k / cam_x)`.
    pub fn footprint(&self, cell: Cell) -> impl Iterator<Item = (usize, usize)> + Clone + '_ {
        let i0 = cell.col as usize * self.cam_x;
        let j0 = cell.row as usize * self.cam_y;
        (0..self.image_pixels()).map(move |k| (i0 + k % self.cam_x, j0 + k / self.cam_x))
    }

    /// The image taken over `cell` as points `(x m, y m, value)`, the values in
    /// [`Workspace::footprint`] order (NaN = no-data): what [`crate::gp::SparseGp::absorb_points`]
    /// takes.
    pub fn image_points<'a>(
        &'a self,
        cell: Cell,
        values: impl IntoIterator<Item = f64> + 'a,
    ) -> impl Iterator<Item = (f64, f64, f64)> + 'a {
        let r = self.raster;
        self.footprint(cell)
            .zip(values)
            .map(move |((i, j), v)| (r.x_m(i), r.y_m(j), v))
    }
}

/// The cell one move from `cell` on a `cols x rows` grid, if inside it.
fn neighbour(cols: usize, rows: usize, cell: Cell, mv: Move) -> Option<Cell> {
    let (c, r) = (cell.col as i32, cell.row as i32);
    let (c, r) = match mv {
        Move::PlusX => (c + 1, r),
        Move::MinusX => (c - 1, r),
        Move::PlusY => (c, r + 1),
        Move::MinusY => (c, r - 1),
    };
    if c < 0 || r < 0 || c as usize >= cols || r as usize >= rows {
        return None;
    }
    Some(Cell::new(c as u8, r as u8))
}

/// A lake of up to [`MAX_LAKE_SIDE`] cells a side: its grid and camera, without the
/// per-pixel storage a [`Workspace`] holds, so that it may be larger than any planning
/// workspace. Its cells and pixels tile it as a workspace's do: pixel `(i, j)` of the
/// lake is centred at `((i + 0.5) W / (cols cam_x), (j + 0.5) H / (rows cam_y))` metres.
/// A drone plans in a [`Lake::window`] of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lake {
    /// Width, metres.
    pub width_m: f64,
    /// Height, metres.
    pub height_m: f64,
    /// Grid columns.
    pub cols: usize,
    /// Grid rows.
    pub rows: usize,
    /// Camera pixels along x in one image.
    pub cam_x: usize,
    /// Camera pixels along y in one image.
    pub cam_y: usize,
}

impl Lake {
    /// An all-zero placeholder.
    pub const ZERO: Self = Self {
        width_m: 0.0,
        height_m: 0.0,
        cols: 0,
        rows: 0,
        cam_x: 0,
        cam_y: 0,
    };

    /// A `width x height` metre lake with a `cols x rows` grid and a `cam_x x cam_y`
    /// camera.
    pub fn new(
        width_m: f64,
        height_m: f64,
        cols: usize,
        rows: usize,
        cam_x: usize,
        cam_y: usize,
    ) -> Result<Self, GeometryError> {
        if !(width_m.is_finite() && width_m > 0.0 && height_m.is_finite() && height_m > 0.0) {
            return Err(GeometryError::BadSize);
        }
        if cols == 0 || rows == 0 || cols > MAX_LAKE_SIDE || rows > MAX_LAKE_SIDE {
            return Err(GeometryError::LakeTooLarge);
        }
        if cam_x == 0 || cam_y == 0 || cam_x > MAX_CAMERA_SIDE || cam_y > MAX_CAMERA_SIDE {
            return Err(GeometryError::CameraTooLarge);
        }
        Ok(Self {
            width_m,
            height_m,
            cols,
            rows,
            cam_x,
            cam_y,
        })
    }

    /// The lake of a workspace (the same grid, camera and metres).
    pub fn of_workspace(ws: &Workspace) -> Self {
        Self {
            width_m: ws.raster.width_m,
            height_m: ws.raster.height_m,
            cols: ws.cols,
            rows: ws.rows,
            cam_x: ws.cam_x,
            cam_y: ws.cam_y,
        }
    }

    /// True when `cell` is inside the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        (cell.col as usize) < self.cols && (cell.row as usize) < self.rows
    }

    /// Pixels in one image.
    pub const fn image_pixels(&self) -> usize {
        self.cam_x * self.cam_y
    }

    /// The cell one move away, or `None` if that leaves the lake.
    pub fn step(&self, cell: Cell, mv: Move) -> Option<Cell> {
        neighbour(self.cols, self.rows, cell, mv)
    }

    /// Number of grid cells.
    pub const fn cells(&self) -> usize {
        self.cols * self.rows
    }

    /// Pixel columns and rows of the lake's raster (`cols cam_x x rows cam_y`).
    pub const fn pixels(&self) -> (usize, usize) {
        (self.cols * self.cam_x, self.rows * self.cam_y)
    }

    /// Row-major index of a cell: `row * cols + col`.
    pub fn cell_index(&self, cell: Cell) -> usize {
        cell.row as usize * self.cols + cell.col as usize
    }

    /// The cell of a row-major index, if inside the grid.
    pub fn cell_of_index(&self, index: usize) -> Option<Cell> {
        if index >= self.cells() {
            return None;
        }
        Some(Cell::new(
            (index % self.cols) as u8,
            (index / self.cols) as u8,
        ))
    }

    /// The cell holding the point `(x, y)` metres, if inside the lake (as
    /// [`Workspace::cell_at`]: through the pixel holding it).
    pub fn cell_at(&self, x_m: f64, y_m: f64) -> Option<Cell> {
        let inside = x_m >= 0.0 && y_m >= 0.0 && x_m <= self.width_m && y_m <= self.height_m;
        if !inside || self.cam_x == 0 || self.cam_y == 0 {
            return None;
        }
        let (nx, ny) = self.pixels();
        let i = (((x_m / self.width_m) * nx as f64) as usize).min(nx.saturating_sub(1));
        let j = (((y_m / self.height_m) * ny as f64) as usize).min(ny.saturating_sub(1));
        Some(Cell::new((i / self.cam_x) as u8, (j / self.cam_y) as u8))
    }

    /// The lake pixels `(i, j)` of the image over `cell`, in [`Workspace::footprint`]
    /// order.
    pub fn footprint(&self, cell: Cell) -> impl Iterator<Item = (usize, usize)> + Clone + '_ {
        let i0 = cell.col as usize * self.cam_x;
        let j0 = cell.row as usize * self.cam_y;
        (0..self.image_pixels()).map(move |k| (i0 + k % self.cam_x, j0 + k / self.cam_x))
    }

    /// x of the centre of the lake's pixel column `i`, metres.
    pub fn x_m(&self, i: usize) -> f64 {
        (i as f64 + 0.5) * self.width_m / (self.cols * self.cam_x) as f64
    }

    /// y of the centre of the lake's pixel row `j`, metres.
    pub fn y_m(&self, j: usize) -> f64 {
        (j as f64 + 0.5) * self.height_m / (self.rows * self.cam_y) as f64
    }

    /// The centre of a cell, metres.
    pub fn cell_centre_m(&self, cell: Cell) -> (f64, f64) {
        (
            (cell.col as f64 + 0.5) * self.width_m / self.cols as f64,
            (cell.row as f64 + 0.5) * self.height_m / self.rows as f64,
        )
    }

    /// A cell's width and height, metres.
    pub fn cell_m(&self) -> (f64, f64) {
        (
            self.width_m / self.cols as f64,
            self.height_m / self.rows as f64,
        )
    }

    /// The image over `cell` as points `(x m, y m, value)`, `values` in
    /// [`Workspace::footprint`] order (row by row from the lower-left pixel).
    pub fn image_points<'a>(
        &'a self,
        cell: Cell,
        values: impl Iterator<Item = f64> + Clone + 'a,
    ) -> impl Iterator<Item = (f64, f64, f64)> + Clone + 'a {
        self.footprint(cell)
            .zip(values)
            .map(move |((i, j), v)| (self.x_m(i), self.y_m(j), v))
    }

    /// The planning workspace of the `cols x rows` cells from `(col0, row0)`: its cells
    /// and pixels numbered from the window's corner, its raster at the window's origin
    /// in the lake's metres. The window that is the whole lake is the lake's own
    /// workspace, bit for bit. Errors: a window outside the lake
    /// ([`GeometryError::LakeTooLarge`]) or beyond a workspace's limits.
    pub fn window(
        &self,
        col0: usize,
        row0: usize,
        cols: usize,
        rows: usize,
    ) -> Result<Workspace, GeometryError> {
        if col0 + cols > self.cols || row0 + rows > self.rows {
            return Err(GeometryError::LakeTooLarge);
        }
        // Along an axis the window covers, its metres are the lake's own.
        let span = |total: f64, n0: usize, n: usize, all: usize| {
            if n0 == 0 && n == all {
                (0.0, total)
            } else {
                (
                    total * n0 as f64 / all as f64,
                    total * n as f64 / all as f64,
                )
            }
        };
        let (x0, w) = span(self.width_m, col0, cols, self.cols);
        let (y0, h) = span(self.height_m, row0, rows, self.rows);
        let mut ws = Workspace::new(w, h, cols, rows, self.cam_x, self.cam_y)?;
        ws.raster.x0_m = x0;
        ws.raster.y0_m = y0;
        Ok(ws)
    }
}

/// Which raster pixels are no-data (land, masked). Measuring one yields nothing and it is
/// left out of every quantile. A bit set means no-data. 2 KiB, fixed.
#[derive(Clone, PartialEq, Eq)]
pub struct Mask {
    words: [u32; MASK_WORDS],
    len: usize,
}

impl core::fmt::Debug for Mask {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "Mask {{ len: {}, no_data: {} }}",
            self.len,
            self.no_data_count()
        )
    }
}

impl Mask {
    /// A mask of no pixels.
    pub const EMPTY: Self = Self {
        words: [0; MASK_WORDS],
        len: 0,
    };

    /// A mask of `len` pixels, all with data (`len` capped at the capacity).
    pub fn all_data(len: usize) -> Self {
        Self {
            words: [0; MASK_WORDS],
            len: len.min(MASK_WORDS * 32),
        }
    }

    /// Makes this mask [`Mask::all_data`] of `len` pixels in place (no 2 KiB temporary).
    pub fn set_all_data(&mut self, len: usize) {
        self.words.fill(0);
        self.len = len.min(MASK_WORDS * 32);
    }

    /// Pixels covered.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no pixel is covered.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Mark pixel `index` no-data (`true`) or data; out-of-range indices are ignored.
    pub fn set_no_data(&mut self, index: usize, no_data: bool) {
        if index >= self.len {
            return;
        }
        let (w, b) = (index / 32, index % 32);
        if no_data {
            self.words[w] |= 1 << b;
        } else {
            self.words[w] &= !(1 << b);
        }
    }

    /// True when pixel `index` is no-data; out-of-range indices count as no-data.
    pub fn is_no_data(&self, index: usize) -> bool {
        if index >= self.len {
            return true;
        }
        self.words[index / 32] & (1 << (index % 32)) != 0
    }

    /// Number of no-data pixels.
    pub fn no_data_count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Number of data pixels.
    pub fn data_count(&self) -> usize {
        self.len - self.no_data_count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprints_tile_the_raster() {
        let ws = Workspace::paper();
        let mut seen = [0u8; 125 * 125];
        for r in 0..25 {
            for c in 0..25 {
                for (i, j) in ws.footprint(Cell::new(c, r)) {
                    seen[ws.raster.index(i, j)] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
    }

    #[test]
    fn image_points_pair_each_pixel_with_its_value() {
        let ws = Workspace::paper();
        let cell = Cell::new(3, 7);
        let values = (0..25).map(|k| k as f64);
        let mut n = 0;
        for (k, ((x, y, v), (i, j))) in ws
            .image_points(cell, values)
            .zip(ws.footprint(cell))
            .enumerate()
        {
            assert_eq!((x, y, v), (ws.raster.x_m(i), ws.raster.y_m(j), k as f64));
            n += 1;
        }
        assert_eq!(n, ws.image_pixels());
        // Fewer values than pixels: as many points as values.
        assert_eq!(ws.image_points(cell, [0.5, 0.25]).count(), 2);
    }

    #[test]
    fn centres_and_lookups_agree() {
        let ws = Workspace::paper();
        assert_eq!(ws.raster.x_m(0), 0.32);
        assert_eq!(ws.cell_centre_m(Cell::new(0, 0)), (1.6, 1.2));
        assert_eq!(ws.cell_at(1.6, 1.2), Some(Cell::new(0, 0)));
        assert_eq!(ws.cell_at(80.0, 60.0), Some(Cell::new(24, 24)));
        assert_eq!(ws.cell_at(-0.1, 3.0), None);
        assert_eq!(ws.cell_at(f64::NAN, 3.0), None);
    }

    #[test]
    fn capacities_are_errors() {
        assert_eq!(
            Workspace::new(80.0, 60.0, 65, 25, 5, 5),
            Err(GeometryError::GridTooLarge)
        );
        assert_eq!(
            Workspace::new(80.0, 60.0, 25, 25, 9, 5),
            Err(GeometryError::CameraTooLarge)
        );
        assert_eq!(
            Workspace::new(80.0, 60.0, 26, 25, 5, 5),
            Err(GeometryError::RasterTooLarge)
        );
        assert_eq!(
            Workspace::new(-1.0, 60.0, 25, 25, 5, 5),
            Err(GeometryError::BadSize)
        );
        assert_eq!(
            Workspace::new(80.0, 60.0, 25, 25, 5, 5),
            Ok(Workspace::paper())
        );
    }

    #[test]
    fn mask_counts() {
        let mut m = Mask::all_data(100);
        m.set_no_data(3, true);
        m.set_no_data(99, true);
        m.set_no_data(100, true);
        assert_eq!(m.no_data_count(), 2);
        assert!(m.is_no_data(100));
        m.set_no_data(3, false);
        assert_eq!(m.data_count(), 99);
    }
}
