//! The team radio: each own observation frame (the signed bytes of `core::wire`, one
//! frame a datagram) is sent by UDP to every address in `send_to`, typically the
//! subnet's broadcast address or each teammate's address;
//! datagrams arriving on `bind` are handed, unread, to the drone's authenticated
//! receive path. A drone's own frames coming back off a broadcast are dropped here by
//! their sender byte and counted apart, so they do not show up as unknown senders.

use qipp_core::wire::MAX_FRAME_LEN;
use std::net::{SocketAddr, UdpSocket};

/// The radio's settings.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RadioSettings {
    /// Where teammates' frames arrive.
    pub bind: SocketAddr,
    /// Where own frames go (broadcast addresses allowed).
    pub send_to: Vec<SocketAddr>,
}

/// What went over the radio.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RadioCounters {
    /// Datagrams sent (one per frame per address).
    pub sent: u64,
    /// Sends that failed (counted, the flight goes on).
    pub send_errors: u64,
    /// Datagrams received.
    pub received: u64,
    /// Of those, own frames echoed back (dropped).
    pub own_echoes: u64,
}

/// A UDP radio.
pub struct UdpRadio {
    socket: UdpSocket,
    send_to: Vec<SocketAddr>,
    own_id: u8,
    counters: RadioCounters,
}

impl UdpRadio {
    /// Binds the radio for drone `own_id` (non-blocking; broadcast allowed).
    pub fn open(settings: &RadioSettings, own_id: u8) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(settings.bind)?;
        socket.set_nonblocking(true)?;
        socket.set_broadcast(true)?;
        Ok(Self {
            socket,
            send_to: settings.send_to.clone(),
            own_id,
            counters: RadioCounters::default(),
        })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Sends one frame to every destination.
    pub fn send(&mut self, frame: &[u8]) {
        for to in &self.send_to {
            match self.socket.send_to(frame, to) {
                Ok(_) => self.counters.sent += 1,
                Err(_) => self.counters.send_errors += 1,
            }
        }
    }

    /// Every datagram waiting, own echoes dropped.
    pub fn receive(&mut self) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        // One byte more than the longest frame, so an over-long datagram stays
        // over-long and the receive path refuses it.
        let mut buf = [0u8; MAX_FRAME_LEN + 1];
        while let Ok((n, _)) = self.socket.recv_from(&mut buf) {
            self.counters.received += 1;
            let bytes = &buf[..n];
            // Byte 2 is the sender (docs/wire-format.md).
            if bytes.get(2) == Some(&self.own_id) && n > 2 {
                self.counters.own_echoes += 1;
                continue;
            }
            out.push(bytes.to_vec());
        }
        out
    }

    /// Its counters.
    pub fn counters(&self) -> RadioCounters {
        self.counters
    }
}
