//! NOR flash in host memory, for the drones' journals in the simulator (`--reboot`):
//! the core's [`RamFlash`] on a heap buffer of any size.

use qipp_core::observation_log::RamFlash;

/// Bytes an erase sector takes (a common NOR sector).
pub const SECTOR: usize = 4096;

/// A heap NOR flash of 4-byte words and [`SECTOR`]-byte sectors.
pub type HeapFlash = RamFlash<Vec<u8>, 4, SECTOR>;

/// `sectors` erased sectors.
pub fn erased(sectors: usize) -> HeapFlash {
    RamFlash::new(vec![0xFF; sectors * SECTOR])
}
