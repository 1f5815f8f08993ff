//! OpenIGTLink over TCP: a connection that sends and receives whole
//! messages, never blocking longer than its read timeout, refusing (and
//! counting) what is malformed, and a listening server.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use crate::header::{HEADER_SIZE, Header};
use crate::message::Message;
use crate::{Error, Result};

/// What a connection accepts.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// The largest body accepted, bytes (default 64 MiB: a 1920×1080 RGB
    /// image is 6 MiB). A header announcing more ends the connection
    /// before any of the body is read.
    pub max_body: u64,
    /// How long a started message may take to arrive whole.
    pub message_timeout: Duration,
    /// How long one [`Connection::receive`] waits for data.
    pub poll: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_body: 64 << 20,
            message_timeout: Duration::from_secs(5),
            poll: Duration::from_millis(50),
        }
    }
}

/// Counters of one connection.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Stats {
    /// Messages received whole and valid.
    pub received: u64,
    /// Messages refused (bad CRC, malformed content, oversized, bad header).
    pub refused: u64,
    /// Messages sent.
    pub sent: u64,
    /// Why the last one was refused.
    pub last_refusal: Option<String>,
}

/// One OpenIGTLink connection.
#[derive(Debug)]
pub struct Connection {
    stream: TcpStream,
    limits: Limits,
    buf: Vec<u8>,
    header: Option<(Header, Instant)>,
    stats: Stats,
    peer: String,
}

impl Connection {
    /// Connects to an OpenIGTLink server (a tracker, PLUS, 3D Slicer).
    ///
    /// # Errors
    /// The address does not resolve, or nothing accepts within `timeout`.
    pub fn connect(addr: &str, timeout: Duration, limits: Limits) -> Result<Self> {
        let io = |e: std::io::Error| Error::Io(format!("{addr}: {e}"));
        let mut last = None;
        for a in addr.to_socket_addrs().map_err(io)? {
            match TcpStream::connect_timeout(&a, timeout) {
                Ok(s) => return Self::from_stream(s, limits),
                Err(e) => last = Some(e),
            }
        }
        Err(Error::Io(format!(
            "{addr}: cannot connect ({}); is the OpenIGTLink server running and listening there?",
            last.map_or_else(|| "no address".to_string(), |e| e.to_string())
        )))
    }

    /// Wraps an accepted or connected stream.
    ///
    /// # Errors
    /// The socket options cannot be set.
    pub fn from_stream(stream: TcpStream, limits: Limits) -> Result<Self> {
        let peer = stream
            .peer_addr()
            .map_or_else(|_| "?".to_string(), |a| a.to_string());
        stream
            .set_read_timeout(Some(limits.poll.max(Duration::from_millis(1))))
            .map_err(|e| Error::Io(e.to_string()))?;
        let _ = stream.set_nodelay(true);
        Ok(Self {
            stream,
            limits,
            buf: Vec::new(),
            header: None,
            stats: Stats::default(),
            peer,
        })
    }

    /// The peer's address.
    #[must_use]
    pub fn peer(&self) -> &str {
        &self.peer
    }

    /// The counters so far.
    #[must_use]
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// Sends one message.
    ///
    /// # Errors
    /// A message that cannot be encoded, or the socket's error.
    pub fn send(&mut self, m: &Message) -> Result<()> {
        let bytes = m.encode()?;
        self.stream
            .write_all(&bytes)
            .map_err(|e| Error::Io(format!("{}: {e}", self.peer)))?;
        self.stats.sent += 1;
        Ok(())
    }

    fn refuse(&mut self, e: Error) -> Error {
        self.stats.refused += 1;
        self.stats.last_refusal = Some(e.to_string());
        e
    }

    /// The next message, waiting at most the poll time for data: `Ok(None)`
    /// if none is complete yet.
    ///
    /// # Errors
    /// [`Error::Refused`] for one bad message (counted; the stream stays
    /// usable), [`Error::Protocol`] when the stream cannot be trusted any
    /// more (an unknown header version, a body over the limit, a message
    /// that does not arrive in time: drop the connection), [`Error::Closed`]
    /// when the peer closed it.
    pub fn receive(&mut self) -> Result<Option<Message>> {
        loop {
            if let Some(m) = self.parse()? {
                return Ok(Some(m));
            }
            let mut chunk = [0u8; 64 * 1024];
            let want = match &self.header {
                #[allow(clippy::cast_possible_truncation, reason = "bounded by max_body")]
                Some((h, _)) => (h.body_size as usize)
                    .saturating_sub(self.buf.len())
                    .min(chunk.len()),
                None => HEADER_SIZE - self.buf.len(),
            };
            match self.stream.read(&mut chunk[..want.max(1)]) {
                Ok(0) => return Err(Error::Closed(self.peer.clone())),
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    if let Some((h, since)) = &self.header
                        && since.elapsed() > self.limits.message_timeout
                    {
                        let e = Error::Protocol(format!(
                            "{} from \"{}\": {} of its {} bytes arrived in {:?}; the connection is dropped",
                            h.type_name,
                            h.device,
                            self.buf.len(),
                            h.body_size,
                            self.limits.message_timeout
                        ));
                        return Err(self.refuse(e));
                    }
                    return Ok(None);
                }
                Err(e) => return Err(Error::Io(format!("{}: {e}", self.peer))),
            }
        }
    }

    /// A whole message out of the buffer, if there is one.
    fn parse(&mut self) -> Result<Option<Message>> {
        if self.header.is_none() {
            if self.buf.len() < HEADER_SIZE {
                return Ok(None);
            }
            let mut h = [0u8; HEADER_SIZE];
            h.copy_from_slice(&self.buf[..HEADER_SIZE]);
            self.buf.drain(..HEADER_SIZE);
            let header = match Header::decode(&h) {
                Ok(x) => x,
                Err(e) => return Err(self.refuse(Error::Protocol(e.to_string()))),
            };
            if header.body_size > self.limits.max_body {
                let e = Error::Protocol(format!(
                    "{} from \"{}\" announces a body of {} bytes, over the limit of {}; the connection is dropped",
                    header.type_name, header.device, header.body_size, self.limits.max_body
                ));
                return Err(self.refuse(e));
            }
            self.header = Some((header, Instant::now()));
        }
        let Some((h, _)) = &self.header else {
            return Ok(None);
        };
        #[allow(clippy::cast_possible_truncation, reason = "bounded by max_body")]
        let size = h.body_size as usize;
        if self.buf.len() < size {
            return Ok(None);
        }
        let body: Vec<u8> = self.buf.drain(..size).collect();
        let Some((h, _)) = self.header.take() else {
            return Ok(None);
        };
        match Message::decode(&h, &body) {
            Ok(m) => {
                self.stats.received += 1;
                Ok(Some(m))
            }
            Err(e) => Err(self.refuse(e)),
        }
    }
}

/// A listening OpenIGTLink server (the role PLUS and 3D Slicer's
/// OpenIGTLinkIF take; trocar listens for `sink-igtl`'s clients).
#[derive(Debug)]
pub struct Server {
    listener: TcpListener,
    limits: Limits,
}

impl Server {
    /// Listens on `addr` (e.g. `127.0.0.1:18944`, OpenIGTLink's port).
    ///
    /// # Errors
    /// The address is taken or not valid.
    pub fn bind(addr: &str, limits: Limits) -> Result<Self> {
        let listener = TcpListener::bind(addr)
            .map_err(|e| Error::Io(format!("{addr}: cannot listen: {e}")))?;
        Ok(Self { listener, limits })
    }

    /// The address listened on.
    ///
    /// # Errors
    /// The socket's error.
    pub fn local_addr(&self) -> Result<std::net::SocketAddr> {
        self.listener
            .local_addr()
            .map_err(|e| Error::Io(e.to_string()))
    }

    /// Waits for the next client.
    ///
    /// # Errors
    /// The socket's error.
    pub fn accept(&self) -> Result<Connection> {
        let (s, _) = self
            .listener
            .accept()
            .map_err(|e| Error::Io(e.to_string()))?;
        Connection::from_stream(s, self.limits)
    }
}
