//! Sets of a lake's cells of any size: the cells a drone may enter, its Voronoi region.
//! The core's [`CellSet`] holds a planning window's (at most `MAX_GRID_SIDE` a side);
//! this holds a whole lake's.

use qipp_core::geometry::{Cell, Lake};
use qipp_core::ipp::CellSet;

/// One flag a cell of a `cols x rows` lake, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cells {
    cols: usize,
    rows: usize,
    on: Vec<bool>,
}

impl Cells {
    /// Every cell of `lake`.
    pub fn all(lake: &Lake) -> Self {
        Self::filled(lake, true)
    }

    /// No cell of `lake`.
    pub fn none(lake: &Lake) -> Self {
        Self::filled(lake, false)
    }

    fn filled(lake: &Lake, on: bool) -> Self {
        Self {
            cols: lake.cols,
            rows: lake.rows,
            on: vec![on; lake.cells()],
        }
    }

    /// Adds or removes `cell` (cells outside the lake are ignored).
    pub fn set(&mut self, cell: Cell, on: bool) {
        if let Some(k) = self.index(cell) {
            self.on[k] = on;
        }
    }

    /// True when `cell` is in the set (never outside the lake).
    pub fn contains(&self, cell: Cell) -> bool {
        self.index(cell).is_some_and(|k| self.on[k])
    }

    fn index(&self, cell: Cell) -> Option<usize> {
        let (c, r) = (cell.col as usize, cell.row as usize);
        (c < self.cols && r < self.rows).then_some(r * self.cols + c)
    }

    /// The same cells as the core's set (cells past its `MAX_GRID_SIDE` are left out:
    /// use it on lakes a workspace holds).
    pub fn to_cell_set(&self) -> CellSet {
        let mut set = CellSet::NONE;
        for r in 0..self.rows {
            for c in 0..self.cols {
                let cell = Cell::new(c as u8, r as u8);
                set.set(cell, self.contains(cell));
            }
        }
        set
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_a_lake_past_the_core_set() {
        let lake = Lake::new(640.0, 480.0, 200, 200, 5, 5).unwrap();
        let mut s = Cells::none(&lake);
        s.set(Cell::new(199, 150), true);
        s.set(Cell::new(200, 3), true);
        assert!(s.contains(Cell::new(199, 150)));
        assert!(!s.contains(Cell::new(200, 3)) && !s.contains(Cell::new(3, 3)));
        assert!(Cells::all(&lake).contains(Cell::new(0, 199)));
        let small = Lake::new(80.0, 60.0, 25, 25, 5, 5).unwrap();
        let mut t = Cells::none(&small);
        t.set(Cell::new(3, 4), true);
        let core = t.to_cell_set();
        assert!(core.contains(Cell::new(3, 4)) && !core.contains(Cell::new(4, 3)));
    }
}
