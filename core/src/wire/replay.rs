//! Replay protection: per sender, the highest sequence number seen and a 64-frame
//! sliding bitmap below it (the IPsec / DTLS anti-replay window, RFC 4303 3.4.3).
//!
//! A frame is new if its `seq` is above the sender's highest (the window slides up), or
//! within the 64 below it and not seen yet (reordering on the radio is fine). Frames
//! 64 or more below the highest are [`WireError::TooOld`]; seen ones are
//! [`WireError::Replayed`]. The first frame from a sender is accepted whatever its
//! `seq` (trust on first use: authenticate before you record).
//!
//! Record only frames that passed the MAC, or a forger can push a sender's window past
//! its real frames. A sender must not restart its `seq` under the same mission key:
//! after a reboot it resumes above the last value it used, or the team re-keys (or the
//! receivers [`ReplayGuard::forget`] it).

use crate::config::MAX_DRONES;

use super::WireError;

/// Frames a window remembers below the highest sequence number (bits of the bitmap).
pub const REPLAY_WINDOW: u32 = 64;

/// Per-sender anti-replay windows for [`MAX_DRONES`] senders: 192 bytes, fixed
/// (`MAX_DRONES` x (4-byte highest `seq` + 8-byte bitmap)), no allocation.
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReplayGuard {
    /// Highest `seq` accepted, per sender.
    highest: [u32; MAX_DRONES],
    /// Bit `d` set: `highest - d` was accepted. Zero: nothing from this sender yet
    /// (after any accept bit 0 is set).
    window: [u64; MAX_DRONES],
}

impl Default for ReplayGuard {
    fn default() -> Self {
        Self::new()
    }
}

impl ReplayGuard {
    /// A guard that has seen nothing.
    pub const fn new() -> Self {
        Self {
            highest: [0; MAX_DRONES],
            window: [0; MAX_DRONES],
        }
    }

    /// Accepts and records `seq` from `sender` if it is new; otherwise
    /// [`WireError::Replayed`] (already seen), [`WireError::TooOld`] (below the window)
    /// or [`WireError::UnknownSender`] (`sender >= MAX_DRONES`). A rejected frame
    /// changes nothing.
    pub fn check_and_record(&mut self, sender: u8, seq: u32) -> Result<(), WireError> {
        let s = sender as usize;
        let (Some(highest), Some(window)) = (self.highest.get_mut(s), self.window.get_mut(s))
        else {
            return Err(WireError::UnknownSender);
        };
        if *window == 0 {
            *highest = seq;
            *window = 1;
            return Ok(());
        }
        if seq > *highest {
            let shift = seq - *highest;
            *window = if shift >= REPLAY_WINDOW {
                1
            } else {
                (*window << shift) | 1
            };
            *highest = seq;
            return Ok(());
        }
        let age = *highest - seq;
        if age >= REPLAY_WINDOW {
            return Err(WireError::TooOld);
        }
        let bit = 1u64 << age;
        if *window & bit != 0 {
            return Err(WireError::Replayed);
        }
        *window |= bit;
        Ok(())
    }

    /// The highest `seq` accepted from `sender`, if any.
    pub fn highest(&self, sender: u8) -> Option<u32> {
        let s = sender as usize;
        match self.window.get(s) {
            Some(&w) if w != 0 => self.highest.get(s).copied(),
            _ => None,
        }
    }

    /// Forgets `sender` (a known reboot that restarted its `seq`): its next frame is
    /// accepted as a first one. Out-of-range ids are ignored.
    pub fn forget(&mut self, sender: u8) {
        if let Some(w) = self.window.get_mut(sender as usize) {
            *w = 0;
        }
        if let Some(h) = self.highest.get_mut(sender as usize) {
            *h = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slides_and_remembers() {
        let mut g = ReplayGuard::new();
        assert_eq!(g.highest(0), None);
        assert_eq!(g.check_and_record(0, 100), Ok(()));
        assert_eq!(g.check_and_record(0, 100), Err(WireError::Replayed));
        assert_eq!(g.check_and_record(0, 36), Err(WireError::TooOld)); // 64 below
        assert_eq!(g.check_and_record(0, 37), Ok(())); // 63 below: in the window
        assert_eq!(g.check_and_record(0, 37), Err(WireError::Replayed));
        assert_eq!(g.check_and_record(0, 101), Ok(())); // slides by one
        assert_eq!(g.check_and_record(0, 37), Err(WireError::TooOld));
        assert_eq!(g.check_and_record(0, 200), Ok(()));
        assert_eq!(g.check_and_record(0, 137), Ok(()));
        assert_eq!(g.check_and_record(0, 136), Err(WireError::TooOld));
        assert_eq!(g.check_and_record(0, 100), Err(WireError::TooOld));
        assert_eq!(g.highest(0), Some(200));
        assert_eq!(g.check_and_record(16, 1), Err(WireError::UnknownSender));
        g.forget(0);
        assert_eq!(g.check_and_record(0, 0), Ok(()));
    }

    #[test]
    fn size_is_documented() {
        assert_eq!(core::mem::size_of::<ReplayGuard>(), 192);
    }
}
