//! The bytes under the MAVLink link: UDP (datagrams), TCP and a serial port (byte
//! streams). A stream that drops (a TCP reset, the UART unplugged, the far end closed)
//! is reopened here, every [`REOPEN_S`], for as long as the flight lasts; the pilot sees
//! only the silence (the heartbeat-loss fault: hold, then resume or give up).
//!
//! Addresses, as the `mavlink` crate, MAVProxy and MAVSDK spell them:
//! * `udpin:HOST:PORT` listens (the autopilot sends to it; PX4 SITL's companion port
//!   `udpin:0.0.0.0:14540`) and replies to where the autopilot's heartbeats come from;
//! * `udpout:HOST:PORT` sends there from an ephemeral port;
//! * `tcpout:HOST:PORT` connects to the autopilot's TCP server (ArduPilot SITL's
//!   `tcp:127.0.0.1:5760`);
//! * `tcpin:HOST:PORT` listens for the autopilot (or a router) to connect; a newer
//!   connection replaces the older;
//! * `serial:PATH:BAUD` a UART (a flight controller's TELEM2 on `/dev/ttyAMA0` at
//!   921600 baud; 8 data bits, no parity, one stop bit, no flow control, raw).

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs, UdpSocket};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How often a dropped stream is tried again, s.
pub const REOPEN_S: f64 = 0.5;
/// How long one TCP connect may block the flight loop, ms (the link is down meanwhile).
const CONNECT_TIMEOUT_MS: u64 = 200;
/// Baud rates a serial link accepts (the standard ones Linux names).
pub const BAUD_RATES: [u32; 21] = [
    1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
    1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000,
];

/// Where the link is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// Listen here; reply to the autopilot's address.
    UdpIn(SocketAddr),
    /// Send there.
    UdpOut(SocketAddr),
    /// Connect to the autopilot's TCP server there.
    TcpOut(SocketAddr),
    /// Listen here for a TCP connection.
    TcpIn(SocketAddr),
    /// A serial port at a baud rate.
    Serial {
        /// The device (`/dev/ttyAMA0`, `/dev/ttyUSB0`, a pty).
        path: PathBuf,
        /// Bits per second.
        baud: u32,
    },
}

const ENDPOINT_FORMS: &str = "udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT, \
     tcpin:HOST:PORT or serial:PATH:BAUD (e.g. udpin:0.0.0.0:14540, tcpout:127.0.0.1:5760, \
     serial:/dev/ttyAMA0:921600)";

impl std::str::FromStr for Endpoint {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let resolve = |a: &str| {
            a.to_socket_addrs()
                .ok()
                .and_then(|mut it| it.next())
                .ok_or_else(|| format!("'{a}' is not HOST:PORT"))
        };
        let (kind, rest) = s.split_once(':').unwrap_or((s, ""));
        match kind {
            "udpin" => Ok(Endpoint::UdpIn(resolve(rest)?)),
            "udpout" => Ok(Endpoint::UdpOut(resolve(rest)?)),
            "tcpout" => Ok(Endpoint::TcpOut(resolve(rest)?)),
            "tcpin" => Ok(Endpoint::TcpIn(resolve(rest)?)),
            "serial" => {
                let bad =
                    || format!("'{s}': want serial:PATH:BAUD (e.g. serial:/dev/ttyAMA0:921600)");
                let (path, baud) = rest.rsplit_once(':').ok_or_else(bad)?;
                let baud: u32 = baud.parse().map_err(|_| bad())?;
                if path.is_empty() {
                    return Err(bad());
                }
                if !BAUD_RATES.contains(&baud) {
                    return Err(format!(
                        "'{s}': {baud} baud is not a standard rate (want one of {})",
                        BAUD_RATES.map(|b| b.to_string()).join(", ")
                    ));
                }
                Ok(Endpoint::Serial {
                    path: path.into(),
                    baud,
                })
            }
            _ => Err(format!("'{s}': want {ENDPOINT_FORMS}")),
        }
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::UdpIn(a) => write!(f, "udpin:{a}"),
            Endpoint::UdpOut(a) => write!(f, "udpout:{a}"),
            Endpoint::TcpOut(a) => write!(f, "tcpout:{a}"),
            Endpoint::TcpIn(a) => write!(f, "tcpin:{a}"),
            Endpoint::Serial { path, baud } => write!(f, "serial:{}:{baud}", path.display()),
        }
    }
}

impl Endpoint {
    /// Whether it carries a byte stream (TCP, serial) rather than datagrams.
    pub fn is_stream(&self) -> bool {
        !matches!(self, Endpoint::UdpIn(_) | Endpoint::UdpOut(_))
    }

    /// What it will do, in words (for `qipp fly --check`).
    pub fn describe(&self) -> String {
        match self {
            Endpoint::UdpIn(a) => format!("listen for the autopilot's UDP datagrams on {a}"),
            Endpoint::UdpOut(a) => format!("send UDP datagrams to the autopilot at {a}"),
            Endpoint::TcpOut(a) => format!("connect to the autopilot's TCP server at {a}"),
            Endpoint::TcpIn(a) => format!("listen for the autopilot's TCP connection on {a}"),
            Endpoint::Serial { path, baud } => {
                format!(
                    "open the serial port {} at {baud} baud, 8N1, raw",
                    path.display()
                )
            }
        }
    }
}

/// The open connection.
enum Conn {
    Udp {
        socket: UdpSocket,
        /// Where replies go (`udpin`: learnt from the autopilot).
        peer: Option<SocketAddr>,
    },
    TcpOut(Option<TcpStream>),
    TcpIn {
        listener: TcpListener,
        stream: Option<TcpStream>,
    },
    Serial(Option<std::fs::File>),
}

/// A transport: reads what is waiting, sends, and reopens a dropped stream.
pub struct Transport {
    endpoint: Endpoint,
    conn: Conn,
    /// When a dropped stream is next tried.
    retry_at: Instant,
    /// Streams dropped so far.
    pub drops: u64,
    /// Streams (re)opened after the first.
    pub reopens: u64,
    /// Bumped on every new stream: bytes of an older one are not part of its packets.
    pub epoch: u64,
    opened_once: bool,
    /// The read buffer (one largest datagram), kept between polls.
    buf: Vec<u8>,
}

/// What one read brought: the bytes and, for UDP, who sent them.
pub struct Chunk {
    /// The bytes (a whole datagram, or what a stream had).
    pub bytes: Vec<u8>,
    /// The UDP sender.
    pub from: Option<SocketAddr>,
}

fn open_serial(path: &std::path::Path, baud: u32) -> std::io::Result<std::fs::File> {
    #[cfg(unix)]
    {
        use rustix::fs::{Mode, OFlags};
        use rustix::termios::{tcgetattr, tcsetattr, OptionalActions};
        let fd = rustix::fs::open(
            path,
            OFlags::RDWR | OFlags::NOCTTY | OFlags::NONBLOCK | OFlags::CLOEXEC,
            Mode::empty(),
        )?;
        let mut t = tcgetattr(&fd)?;
        t.make_raw();
        t.set_speed(baud)?;
        tcsetattr(&fd, OptionalActions::Now, &t)?;
        Ok(std::fs::File::from(fd))
    }
    #[cfg(not(unix))]
    {
        let _ = (path, baud);
        Err(std::io::Error::other(
            "serial links need Linux or another Unix",
        ))
    }
}

impl Transport {
    /// Opens `endpoint`. A UDP socket or a TCP listener that cannot be bound, or a
    /// serial port not there at the start, is an error (a wrong address); a TCP server
    /// not up yet is tried again, and a stream lost later is reopened.
    pub fn open(endpoint: &Endpoint) -> std::io::Result<Self> {
        let conn = match endpoint {
            Endpoint::UdpIn(a) => Conn::Udp {
                socket: UdpSocket::bind(a)?,
                peer: None,
            },
            Endpoint::UdpOut(a) => {
                let any: SocketAddr = if a.is_ipv4() {
                    "0.0.0.0:0".parse().map_err(std::io::Error::other)?
                } else {
                    "[::]:0".parse().map_err(std::io::Error::other)?
                };
                Conn::Udp {
                    socket: UdpSocket::bind(any)?,
                    peer: Some(*a),
                }
            }
            // The autopilot may not be up yet (a companion that boots first): tried
            // again every REOPEN_S until it is.
            Endpoint::TcpOut(a) => Conn::TcpOut(connect(a).ok()),
            Endpoint::TcpIn(a) => {
                let listener = TcpListener::bind(a)?;
                listener.set_nonblocking(true)?;
                Conn::TcpIn {
                    listener,
                    stream: None,
                }
            }
            Endpoint::Serial { path, baud } => Conn::Serial(Some(open_serial(path, *baud)?)),
        };
        if let Conn::Udp { socket, .. } = &conn {
            socket.set_nonblocking(true)?;
        }
        Ok(Self {
            endpoint: endpoint.clone(),
            opened_once: matches!(
                conn,
                Conn::Udp { .. } | Conn::Serial(Some(_)) | Conn::TcpOut(Some(_))
            ),
            conn,
            retry_at: Instant::now(),
            drops: 0,
            reopens: 0,
            epoch: 0,
            buf: vec![0u8; 65_536],
        })
    }

    /// The local address (UDP and TCP).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.conn {
            Conn::Udp { socket, .. } => socket.local_addr().ok(),
            Conn::TcpIn { listener, .. } => listener.local_addr().ok(),
            Conn::TcpOut(s) => s.as_ref().and_then(|s| s.local_addr().ok()),
            Conn::Serial(_) => None,
        }
    }

    /// Whether a packet can be sent now (a UDP peer is known, a stream is open).
    pub fn can_send(&self) -> bool {
        match &self.conn {
            Conn::Udp { peer, .. } => peer.is_some(),
            Conn::TcpOut(s) | Conn::TcpIn { stream: s, .. } => s.is_some(),
            Conn::Serial(f) => f.is_some(),
        }
    }

    /// `udpin`: reply to `to` from now on (the autopilot's address).
    pub fn reply_to(&mut self, to: SocketAddr) {
        if let (Conn::Udp { peer, .. }, Endpoint::UdpIn(_)) = (&mut self.conn, &self.endpoint) {
            *peer = Some(to);
        }
    }

    /// Everything waiting to be read; reopens a dropped stream when it is time.
    pub fn poll(&mut self) -> Vec<Chunk> {
        let mut out = Vec::new();
        let mut buf = std::mem::take(&mut self.buf);
        self.reopen_if_due();
        let mut dropped = false;
        match &mut self.conn {
            Conn::Udp { socket, .. } => {
                while let Ok((n, from)) = socket.recv_from(&mut buf) {
                    out.push(Chunk {
                        bytes: buf[..n].to_vec(),
                        from: Some(from),
                    });
                }
            }
            Conn::TcpIn { listener, stream } => {
                // The newest connection wins (the autopilot or router reconnected).
                while let Ok((s, _)) = listener.accept() {
                    if s.set_nonblocking(true).is_ok() {
                        let _ = s.set_nodelay(true);
                        *stream = Some(s);
                        self.epoch += 1;
                        if self.opened_once {
                            self.reopens += 1;
                        }
                        self.opened_once = true;
                    }
                }
                if let Some(s) = stream {
                    dropped = read_stream(s, &mut buf, &mut out);
                    if dropped {
                        *stream = None;
                    }
                }
            }
            Conn::TcpOut(stream) => {
                if let Some(s) = stream {
                    dropped = read_stream(s, &mut buf, &mut out);
                    if dropped {
                        *stream = None;
                    }
                }
            }
            Conn::Serial(file) => {
                if let Some(f) = file {
                    dropped = read_stream(f, &mut buf, &mut out);
                    if dropped {
                        *file = None;
                    }
                }
            }
        }
        if dropped {
            self.drops += 1;
            self.retry_at = Instant::now() + Duration::from_secs_f64(REOPEN_S);
        }
        self.buf = buf;
        out
    }

    fn reopen_if_due(&mut self) {
        if Instant::now() < self.retry_at {
            return;
        }
        let reopened = match (&mut self.conn, &self.endpoint) {
            (Conn::TcpOut(s @ None), Endpoint::TcpOut(a)) => {
                *s = connect(a).ok();
                s.is_some()
            }
            (Conn::Serial(f @ None), Endpoint::Serial { path, baud }) => {
                *f = open_serial(path, *baud).ok();
                f.is_some()
            }
            _ => return,
        };
        if reopened {
            if self.opened_once {
                self.reopens += 1;
            }
            self.opened_once = true;
            self.epoch += 1;
        } else {
            self.retry_at = Instant::now() + Duration::from_secs_f64(REOPEN_S);
        }
    }

    /// Sends one packet; false when it could not (no peer, no stream, a full buffer or
    /// an error: a stream with an error is dropped and reopened).
    pub fn send(&mut self, bytes: &[u8]) -> bool {
        let result = match &mut self.conn {
            Conn::Udp {
                socket,
                peer: Some(p),
            } => socket.send_to(bytes, *p).map(|_| ()),
            Conn::TcpOut(Some(s))
            | Conn::TcpIn {
                stream: Some(s), ..
            } => s.write_all(bytes),
            Conn::Serial(Some(f)) => f.write_all(bytes),
            _ => return false,
        };
        match result {
            Ok(()) => true,
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                false
            }
            Err(_) => {
                let dropped = match &mut self.conn {
                    Conn::Udp { .. } => false,
                    Conn::TcpOut(s) | Conn::TcpIn { stream: s, .. } => s.take().is_some(),
                    Conn::Serial(f) => f.take().is_some(),
                };
                if dropped {
                    self.drops += 1;
                    self.retry_at = Instant::now() + Duration::from_secs_f64(REOPEN_S);
                }
                false
            }
        }
    }
}

fn connect(a: &SocketAddr) -> std::io::Result<TcpStream> {
    let s = TcpStream::connect_timeout(a, Duration::from_millis(CONNECT_TIMEOUT_MS))?;
    s.set_nonblocking(true)?;
    let _ = s.set_nodelay(true);
    Ok(s)
}

/// Reads a stream until it would block; true when it ended or failed (dropped).
fn read_stream(s: &mut impl Read, buf: &mut [u8], out: &mut Vec<Chunk>) -> bool {
    loop {
        match s.read(buf) {
            Ok(0) => return true,
            Ok(n) => out.push(Chunk {
                bytes: buf[..n].to_vec(),
                from: None,
            }),
            Err(e) if e.kind() == ErrorKind::WouldBlock => return false,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(_) => return true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_parse_and_refuse_with_an_example() {
        assert_eq!(
            "udpin:0.0.0.0:14540".parse::<Endpoint>(),
            Ok(Endpoint::UdpIn("0.0.0.0:14540".parse().unwrap()))
        );
        assert!(matches!(
            "udpout:127.0.0.1:14550".parse::<Endpoint>(),
            Ok(Endpoint::UdpOut(_))
        ));
        assert_eq!(
            "tcpout:127.0.0.1:5760".parse::<Endpoint>(),
            Ok(Endpoint::TcpOut("127.0.0.1:5760".parse().unwrap()))
        );
        assert!(matches!(
            "tcpin:127.0.0.1:5760".parse::<Endpoint>(),
            Ok(Endpoint::TcpIn(_))
        ));
        assert_eq!(
            "serial:/dev/ttyAMA0:921600".parse::<Endpoint>(),
            Ok(Endpoint::Serial {
                path: "/dev/ttyAMA0".into(),
                baud: 921600
            })
        );
        let e = "serial:/dev/ttyAMA0:921601"
            .parse::<Endpoint>()
            .unwrap_err();
        assert!(e.contains("not a standard rate"), "{e}");
        let e = "serial:/dev/ttyAMA0".parse::<Endpoint>().unwrap_err();
        assert!(e.contains("serial:PATH:BAUD"), "{e}");
        let e = "tcp:1.2.3.4:5".parse::<Endpoint>().unwrap_err();
        assert!(e.contains("tcpout:") && e.contains("serial:"), "{e}");
        assert!("udpin:nowhere"
            .parse::<Endpoint>()
            .unwrap_err()
            .contains("HOST:PORT"));
        for s in [
            "udpin:127.0.0.1:14540",
            "tcpout:127.0.0.1:5760",
            "serial:/dev/ttyS0:57600",
        ] {
            assert_eq!(s.parse::<Endpoint>().unwrap().to_string(), s);
        }
    }

    #[test]
    fn a_tcp_link_reads_and_is_reopened_after_a_reset() {
        let server = TcpListener::bind("127.0.0.1:0").unwrap();
        let at = server.local_addr().unwrap();
        let mut t = Transport::open(&Endpoint::TcpOut(at)).unwrap();
        let (mut peer, _) = server.accept().unwrap();
        peer.write_all(b"abc").unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let got: Vec<u8> = t.poll().into_iter().flat_map(|c| c.bytes).collect();
        assert_eq!(got, b"abc");
        assert!(t.send(b"xy"));
        let mut two = [0u8; 2];
        peer.read_exact(&mut two).unwrap();
        assert_eq!(&two, b"xy");
        // The server closes: the link drops and connects again.
        drop(peer);
        std::thread::sleep(Duration::from_millis(20));
        t.poll();
        assert_eq!(t.drops, 1);
        assert!(!t.can_send());
        std::thread::sleep(Duration::from_secs_f64(REOPEN_S + 0.05));
        t.poll();
        let (mut again, _) = server.accept().unwrap();
        assert_eq!((t.reopens, t.epoch), (1, 1));
        again.write_all(b"d").unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let got: Vec<u8> = t.poll().into_iter().flat_map(|c| c.bytes).collect();
        assert_eq!(got, b"d");
    }

    #[test]
    fn a_tcp_listener_takes_the_newest_connection() {
        let mut t = Transport::open(&Endpoint::TcpIn("127.0.0.1:0".parse().unwrap())).unwrap();
        let at = t.local_addr().unwrap();
        assert!(!t.can_send());
        let mut a = TcpStream::connect(at).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        t.poll();
        assert!(t.can_send());
        drop(a);
        std::thread::sleep(Duration::from_millis(20));
        t.poll();
        assert_eq!(t.drops, 1);
        a = TcpStream::connect(at).unwrap();
        a.write_all(b"z").unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let got: Vec<u8> = t.poll().into_iter().flat_map(|c| c.bytes).collect();
        assert_eq!(got, b"z");
        assert_eq!(t.reopens, 1);
    }

    #[test]
    fn a_serial_port_that_is_not_there_is_an_error() {
        let e = Transport::open(&Endpoint::Serial {
            path: "/nonexistent/tty".into(),
            baud: 57600,
        })
        .err()
        .unwrap();
        assert_eq!(e.kind(), ErrorKind::NotFound);
    }
}
