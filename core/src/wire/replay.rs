//! Replay protection: per sender, its newest boot epoch, the highest sequence number seen
//! in that epoch and a 64-frame sliding bitmap below it (the IPsec / DTLS anti-replay
//! window, RFC 4303 3.4.3, keyed on `(boot, seq)`).
//!
//! A frame from a newer boot epoch than the sender's last starts a new window (the
//! sender rebooted; its `seq` may have restarted). A frame from an older epoch is
//! [`WireError::OldBoot`]. Within the epoch, a frame is new if its `seq` is above the
//! highest (the window slides up), or within the 64 below it and not seen yet
//! (reordering on the radio is fine). Frames 64 or more below the highest are
//! [`WireError::TooOld`]; seen ones are [`WireError::Replayed`]. The first frame from a
//! sender is accepted whatever its epoch and `seq` (trust on first use).
//!
//! Record only frames that passed the MAC, or a forger can push a sender's window (its
//! epoch above all its real frames, for one) past its real frames. The sender's rule:
//! its `(boot, seq)` never repeats under one mission key: `boot` comes from persistent
//! storage and grows by one at each boot (`journal`), `seq` grows within a boot.

use crate::config::MAX_DRONES;

use super::WireError;

/// Frames a window remembers below the highest sequence number (bits of the bitmap).
pub const REPLAY_WINDOW: u32 = 64;

/// Per-sender anti-replay windows for [`MAX_DRONES`] senders: 224 bytes, fixed
/// (`MAX_DRONES` x (2-byte boot epoch + 4-byte highest `seq` + 8-byte bitmap)), no
/// allocation.
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReplayGuard {
    /// Boot epoch of the newest frame accepted, per sender.
    boot: [u16; MAX_DRONES],
    /// Highest `seq` accepted in that epoch, per sender.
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
            boot: [0; MAX_DRONES],
            highest: [0; MAX_DRONES],
            window: [0; MAX_DRONES],
        }
    }

    /// Accepts and records `(boot, seq)` from `sender` if it is new; otherwise
    /// [`WireError::OldBoot`] (an epoch before the sender's newest),
    /// [`WireError::Replayed`] (already seen), [`WireError::TooOld`] (below the window)
    /// or [`WireError::UnknownSender`] (`sender >= MAX_DRONES`). A rejected frame
    /// changes nothing.
    pub fn check_and_record(&mut self, sender: u8, boot: u16, seq: u32) -> Result<(), WireError> {
        let s = sender as usize;
        let (Some(newest), Some(highest), Some(window)) = (
            self.boot.get_mut(s),
            self.highest.get_mut(s),
            self.window.get_mut(s),
        ) else {
            return Err(WireError::UnknownSender);
        };
        if *window == 0 || boot > *newest {
            *newest = boot;
            *highest = seq;
            *window = 1;
            return Ok(());
        }
        if boot < *newest {
            return Err(WireError::OldBoot);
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

    /// The newest `(boot, seq)` accepted from `sender`, if any.
    pub fn highest(&self, sender: u8) -> Option<(u16, u32)> {
        let s = sender as usize;
        match self.window.get(s) {
            Some(&w) if w != 0 => Some((
                self.boot.get(s).copied().unwrap_or(0),
                self.highest.get(s).copied().unwrap_or(0),
            )),
            _ => None,
        }
    }

    /// Forgets `sender` (a sender known to have lost its boot epoch, say a replaced
    /// computer): its next frame is accepted as a first one. Out-of-range ids are
    /// ignored.
    pub fn forget(&mut self, sender: u8) {
        let s = sender as usize;
        if let Some(w) = self.window.get_mut(s) {
            *w = 0;
        }
        if let Some(h) = self.highest.get_mut(s) {
            *h = 0;
        }
        if let Some(b) = self.boot.get_mut(s) {
            *b = 0;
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
        assert_eq!(g.check_and_record(0, 0, 100), Ok(()));
        assert_eq!(g.check_and_record(0, 0, 100), Err(WireError::Replayed));
        assert_eq!(g.check_and_record(0, 0, 36), Err(WireError::TooOld)); // 64 below
        assert_eq!(g.check_and_record(0, 0, 37), Ok(())); // 63 below: in the window
        assert_eq!(g.check_and_record(0, 0, 37), Err(WireError::Replayed));
        assert_eq!(g.check_and_record(0, 0, 101), Ok(())); // slides by one
        assert_eq!(g.check_and_record(0, 0, 37), Err(WireError::TooOld));
        assert_eq!(g.check_and_record(0, 0, 200), Ok(()));
        assert_eq!(g.check_and_record(0, 0, 137), Ok(()));
        assert_eq!(g.check_and_record(0, 0, 136), Err(WireError::TooOld));
        assert_eq!(g.check_and_record(0, 0, 100), Err(WireError::TooOld));
        assert_eq!(g.highest(0), Some((0, 200)));
        assert_eq!(g.check_and_record(16, 0, 1), Err(WireError::UnknownSender));
        g.forget(0);
        assert_eq!(g.check_and_record(0, 0, 0), Ok(()));
    }

    #[test]
    fn a_new_boot_epoch_opens_a_new_window_and_closes_the_old() {
        let mut g = ReplayGuard::new();
        for seq in 0..10 {
            assert_eq!(g.check_and_record(3, 0, seq), Ok(()));
        }
        // Rebooted without its seq: restarts at 0 in epoch 1, accepted.
        assert_eq!(g.check_and_record(3, 1, 0), Ok(()));
        assert_eq!(g.highest(3), Some((1, 0)));
        // Every frame of epoch 0, new or replayed, is now refused.
        assert_eq!(g.check_and_record(3, 0, 9), Err(WireError::OldBoot));
        assert_eq!(g.check_and_record(3, 0, 500), Err(WireError::OldBoot));
        // Epoch 1 has its own window.
        assert_eq!(g.check_and_record(3, 1, 0), Err(WireError::Replayed));
        assert_eq!(g.check_and_record(3, 1, 1), Ok(()));
        // A jump of epochs is a reboot whose frames were all lost: accepted.
        assert_eq!(g.check_and_record(3, 7, 2), Ok(()));
        assert_eq!(g.check_and_record(3, 1, 2), Err(WireError::OldBoot));
        // Other senders are untouched.
        assert_eq!(g.highest(4), None);
        assert_eq!(g.check_and_record(4, 0, 0), Ok(()));
    }

    #[test]
    fn size_is_documented() {
        assert_eq!(core::mem::size_of::<ReplayGuard>(), 224);
    }
}
