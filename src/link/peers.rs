//! Ground-station endpoints and their peers.
//!
//! - `udpout:<host:port>`: we send to a fixed address (where QGroundControl and MAVProxy
//!   listen, 127.0.0.1:14550 by default) from an ephemeral port, and take replies on it.
//! - `udpin:<addr:port>`: we listen (0.0.0.0:14551 by default); a sender becomes a peer only
//!   once the daemon has seen a valid frame from it (valid CRC; valid signature when signing is
//!   on — see [`GcsLink::seen`]), until it has been silent for the peer timeout. A spray of junk
//!   from many ports therefore never enters the table; an untrusted (unsigned) peer never pushes
//!   a trusted one out.
//!
//! Every datagram first passes a per-source rate limit ([`GcsLink::allow`]): a token bucket per
//! peer, and one shared by all senders that are not peers.
//!
//! Everything we send to ground stations goes to every live peer of every endpoint, so several
//! ground stations see the same vehicle at once.

use std::fmt;
use std::net::{SocketAddr, ToSocketAddrs};
use std::str::FromStr;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use tokio::io::ReadBuf;
use tokio::net::UdpSocket;

/// A ground-station endpoint as given on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndpointSpec {
    /// Send to this address.
    UdpOut(SocketAddr),
    /// Listen on this address.
    UdpIn(SocketAddr),
}

impl EndpointSpec {
    /// QGroundControl's and MAVProxy's default: udpout 127.0.0.1:14550.
    pub const DEFAULT_OUT: &'static str = "udpout:127.0.0.1:14550";
    /// For clients that dial in: udpin 0.0.0.0:14551.
    pub const DEFAULT_IN: &'static str = "udpin:0.0.0.0:14551";
}

impl fmt::Display for EndpointSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EndpointSpec::UdpOut(a) => write!(f, "udpout:{a}"),
            EndpointSpec::UdpIn(a) => write!(f, "udpin:{a}"),
        }
    }
}

impl FromStr for EndpointSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (kind, addr) =
            s.split_once(':').ok_or_else(|| format!("{s:?}: expected udpout:<host:port> or udpin:<addr:port>"))?;
        let resolved = addr
            .to_socket_addrs()
            .map_err(|e| format!("{s:?}: bad address {addr:?}: {e}"))?
            .next()
            .ok_or_else(|| format!("{s:?}: {addr:?} resolves to nothing"))?;
        match kind {
            "udpout" | "udp-out" => Ok(EndpointSpec::UdpOut(resolved)),
            "udpin" | "udp-in" | "udp" => Ok(EndpointSpec::UdpIn(resolved)),
            other => Err(format!("{s:?}: unknown endpoint kind {other:?} (udpout or udpin)")),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Peer {
    socket: usize,
    addr: SocketAddr,
    last_seen: Instant,
    permanent: bool,
    /// Signed (or signing off): never evicted by an untrusted peer.
    trusted: bool,
    bucket: Bucket,
}

/// A token bucket: `rate` datagrams per second, bursts of `burst`.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

impl Bucket {
    fn full(now: Instant, burst: f64) -> Self {
        Bucket { tokens: burst, at: now }
    }

    fn take(&mut self, now: Instant, rate: f64, burst: f64) -> bool {
        let dt = now.saturating_duration_since(self.at).as_secs_f64();
        self.tokens = (self.tokens + dt * rate).min(burst);
        self.at = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// Datagrams per second a peer may send (bursts of [`PEER_BURST`]).
pub const PEER_RATE: f64 = 2000.0;
/// Burst of a peer.
pub const PEER_BURST: f64 = 500.0;
/// Datagrams per second all non-peers together may send (bursts of [`STRANGER_BURST`]).
pub const STRANGER_RATE: f64 = 2000.0;
/// Burst of all non-peers together.
pub const STRANGER_BURST: f64 = 200.0;

/// The bound ground-station sockets and their peers.
#[derive(Debug)]
pub struct GcsLink {
    sockets: Vec<(UdpSocket, EndpointSpec)>,
    peers: Vec<Peer>,
    strangers: Bucket,
    /// Peers silent this long are dropped (udpout targets never are).
    pub peer_timeout: Duration,
    /// Send errors so far (the link carries on).
    pub send_errors: u64,
}

/// Most peers kept at once; a new one beyond that replaces the longest silent peer it may
/// replace (an untrusted one never replaces a trusted one).
pub const MAX_PEERS: usize = 32;

impl GcsLink {
    /// Binds every endpoint (udpout from an ephemeral port on the matching address family).
    pub async fn bind(specs: &[EndpointSpec], now: Instant) -> std::io::Result<Self> {
        let mut sockets = Vec::with_capacity(specs.len());
        let mut peers = Vec::new();
        for spec in specs {
            let named = |e: std::io::Error, addr: &SocketAddr| {
                std::io::Error::new(e.kind(), format!("ground station {spec}: cannot bind {addr}: {e}"))
            };
            let socket = match spec {
                EndpointSpec::UdpOut(target) => {
                    let local: SocketAddr =
                        if target.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { ([0u16; 8], 0).into() };
                    let s = UdpSocket::bind(local).await.map_err(|e| named(e, &local))?;
                    peers.push(Peer {
                        socket: sockets.len(),
                        addr: *target,
                        last_seen: now,
                        permanent: true,
                        trusted: true,
                        bucket: Bucket::full(now, PEER_BURST),
                    });
                    s
                }
                EndpointSpec::UdpIn(addr) => UdpSocket::bind(addr).await.map_err(|e| named(e, addr))?,
            };
            sockets.push((socket, *spec));
        }
        Ok(GcsLink {
            sockets,
            peers,
            strangers: Bucket::full(now, STRANGER_BURST),
            peer_timeout: Duration::from_secs(10),
            send_errors: 0,
        })
    }

    /// The bound local addresses, with their specs.
    pub fn local_addrs(&self) -> Vec<(EndpointSpec, std::io::Result<SocketAddr>)> {
        self.sockets.iter().map(|(s, spec)| (*spec, s.local_addr())).collect()
    }

    /// Live peers.
    pub fn peer_count(&self) -> usize {
        self.peers.len()
    }

    /// Polls every socket for a datagram: (socket index, length, sender).
    pub fn poll_recv(
        &self,
        cx: &mut Context<'_>,
        buf: &mut [u8],
    ) -> Poll<(usize, std::io::Result<(usize, SocketAddr)>)> {
        for (i, (s, _)) in self.sockets.iter().enumerate() {
            let mut rb = ReadBuf::new(buf);
            if let Poll::Ready(r) = s.poll_recv_from(cx, &mut rb) {
                return Poll::Ready((i, r.map(|from| (rb.filled().len(), from))));
            }
        }
        Poll::Pending
    }

    /// Waits for the next datagram on any socket.
    pub async fn recv(&self, buf: &mut [u8]) -> (usize, std::io::Result<(usize, SocketAddr)>) {
        std::future::poll_fn(|cx| self.poll_recv(cx, buf)).await
    }

    /// The per-source rate limit: true if the datagram `from` sent on `socket` at `now` may be
    /// looked at (a peer's own bucket; one bucket shared by everyone else).
    pub fn allow(&mut self, socket: usize, from: SocketAddr, now: Instant) -> bool {
        match self.peers.iter_mut().find(|p| p.socket == socket && p.addr == from) {
            Some(p) => p.bucket.take(now, PEER_RATE, PEER_BURST),
            None => self.strangers.take(now, STRANGER_RATE, STRANGER_BURST),
        }
    }

    /// Notes that `from` sent a valid frame on socket `socket` at `now` (a new peer is added;
    /// `trusted`: its signature verified, or signing is off). A full table makes room by dropping
    /// the longest silent non-permanent peer, never a trusted one for an untrusted newcomer.
    pub fn seen(&mut self, socket: usize, from: SocketAddr, now: Instant, trusted: bool) {
        if let Some(p) = self.peers.iter_mut().find(|p| p.socket == socket && p.addr == from) {
            p.last_seen = now;
            p.trusted |= trusted;
            return;
        }
        if self.peers.len() >= MAX_PEERS {
            let evictable = |p: &Peer| !p.permanent && (trusted || !p.trusted);
            match (0..self.peers.len()).filter(|&i| evictable(&self.peers[i])).min_by_key(|&i| self.peers[i].last_seen)
            {
                Some(i) => {
                    self.peers.swap_remove(i);
                }
                None => return,
            }
        }
        tracing::info!("ground station {from} joined ({})", self.sockets[socket].1);
        self.peers.push(Peer {
            socket,
            addr: from,
            last_seen: now,
            permanent: false,
            trusted,
            bucket: Bucket::full(now, PEER_BURST),
        });
    }

    /// Drops peers silent for longer than the peer timeout.
    pub fn expire(&mut self, now: Instant) {
        let timeout = self.peer_timeout;
        self.peers.retain(|p| {
            let keep = p.permanent || now.duration_since(p.last_seen) <= timeout;
            if !keep {
                tracing::info!("ground station {} timed out", p.addr);
            }
            keep
        });
    }

    /// Sends `packet` to `to` on socket `socket` only: a reply to the ground station that asked
    /// (errors are counted, not returned).
    pub async fn send_to(&mut self, socket: usize, to: SocketAddr, packet: &[u8]) {
        let Some((s, _)) = self.sockets.get(socket) else { return };
        if s.send_to(packet, to).await.is_err() {
            self.send_errors += 1;
        }
    }

    /// Sends `packet` to every live peer (errors are counted, not returned).
    pub async fn broadcast(&mut self, packet: &[u8]) {
        for p in &self.peers {
            if self.sockets[p.socket].0.send_to(packet, p.addr).await.is_err() {
                self.send_errors += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_parse_and_bad_ones_say_why() {
        assert_eq!(
            "udpout:127.0.0.1:14550".parse::<EndpointSpec>(),
            Ok(EndpointSpec::UdpOut("127.0.0.1:14550".parse().expect("addr")))
        );
        assert_eq!(
            "udpin:0.0.0.0:14551".parse::<EndpointSpec>(),
            Ok(EndpointSpec::UdpIn("0.0.0.0:14551".parse().expect("addr")))
        );
        assert!("tcp:1.2.3.4:5".parse::<EndpointSpec>().expect_err("tcp").contains("unknown endpoint kind"));
        assert!("udpout:nohost".parse::<EndpointSpec>().expect_err("no port").contains("bad address"));
        assert!("14550".parse::<EndpointSpec>().expect_err("bare").contains("expected udpout"));
    }

    #[tokio::test(flavor = "current_thread")]
    async fn peers_join_get_broadcasts_and_time_out() {
        let t0 = Instant::now();
        let target = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let specs = [
            EndpointSpec::UdpOut(target.local_addr().expect("addr")),
            EndpointSpec::UdpIn("127.0.0.1:0".parse().expect("addr")),
        ];
        let mut link = GcsLink::bind(&specs, t0).await.expect("bind link");
        let in_addr = link.local_addrs()[1].1.as_ref().copied().expect("udpin addr");
        let client = UdpSocket::bind("127.0.0.1:0").await.expect("client");
        client.send_to(b"hello", in_addr).await.expect("send");
        let mut buf = [0u8; 64];
        let (i, r) = link.recv(&mut buf).await;
        let (n, from) = r.expect("recv");
        assert_eq!((i, &buf[..n]), (1, &b"hello"[..]));
        assert!(link.allow(i, from, t0));
        link.seen(i, from, t0, true);
        assert_eq!(link.peer_count(), 2);
        link.broadcast(b"telemetry").await;
        for s in [&target, &client] {
            let n = s.recv(&mut buf).await.expect("broadcast");
            assert_eq!(&buf[..n], b"telemetry");
        }
        // A reply goes to the one that asked.
        link.send_to(i, from, b"reply").await;
        let n = client.recv(&mut buf).await.expect("reply");
        assert_eq!(&buf[..n], b"reply");
        link.broadcast(b"next").await;
        let n = target.recv(&mut buf).await.expect("broadcast");
        assert_eq!(&buf[..n], b"next", "the udpout target did not get the reply");
        link.expire(t0 + Duration::from_secs(11));
        assert_eq!(link.peer_count(), 1, "the udpin client timed out, the udpout target stays");
    }

    #[tokio::test(flavor = "current_thread")]
    async fn untrusted_peers_never_evict_trusted_ones_and_strangers_share_one_bucket() {
        let t0 = Instant::now();
        let mut link =
            GcsLink::bind(&[EndpointSpec::UdpIn("127.0.0.1:0".parse().expect("addr"))], t0).await.expect("bind");
        let addr = |port: u16| SocketAddr::from(([127, 0, 0, 1], port));
        link.seen(0, addr(1), t0, true);
        for port in 2..200 {
            link.seen(0, addr(port), t0 + Duration::from_millis(u64::from(port)), false);
        }
        assert_eq!(link.peer_count(), MAX_PEERS);
        assert!(link.peers.iter().any(|p| p.addr == addr(1)), "the trusted peer stayed");
        // strangers: one burst between them, then the rate
        let passed = (0..1000u16).filter(|i| link.allow(0, addr(10_000 + i % 40), t0)).count();
        assert_eq!(passed, STRANGER_BURST as usize);
        // the trusted peer has its own bucket
        assert!(link.allow(0, addr(1), t0));
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_bind_error_names_the_address() {
        let taken = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        let addr = taken.local_addr().expect("addr");
        let e = GcsLink::bind(&[EndpointSpec::UdpIn(addr)], Instant::now()).await.expect_err("in use");
        assert!(e.to_string().contains(&addr.to_string()), "{e}");
    }
}
