#![doc = include_str!("../README.md")]

pub mod conn;
pub mod header;
pub mod message;
pub mod register;

pub use conn::{Connection, Limits, Server, Stats};
pub use header::Header;
pub use message::{Content, Image, Message};

/// What went wrong with OpenIGTLink.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The socket or the address.
    #[error("{0}")]
    Io(String),
    /// Something trocar was asked to send cannot be encoded.
    #[error("{0}")]
    Invalid(String),
    /// One received message was refused (its CRC, sizes or content); the
    /// stream is still in step.
    #[error("refused: {0}")]
    Refused(String),
    /// The stream cannot be trusted any more (a header of an unknown
    /// version, a body over the limit, a message that never completed).
    #[error("refused: {0}")]
    Protocol(String),
    /// The peer closed the connection.
    #[error("{0}: the connection was closed")]
    Closed(String),
    /// A registration's data is not enough or not good enough.
    #[error("{0}")]
    Registration(String),
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
