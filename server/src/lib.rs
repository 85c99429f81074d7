//! The excavator simulation server's request handling, independent of the transport:
//! a [`Sessions`] table and one handler per protocol request (like tokio-rs/mini-redis).
//! The zenoh transport (`excavator serve`) is built on top of [`Sessions::handle_bytes`].
//!
//! Status: the server issue is open: the session logic, the zenoh transport and a client
//! exist; `excavator serve`, the load, remote and authentication tests and `bench serve`
//! do not yet.
#![warn(missing_docs)]

pub mod sessions;
pub mod transport;

pub use sessions::{Limits, Sessions};
pub use transport::{run, Client, NetConfig, ServeConfig};
