//! The excavator simulation server's request handling, independent of the transport:
//! a [`Sessions`] table and one handler per protocol request (like tokio-rs/mini-redis).
//! The zenoh transport (`excavator serve`) is built on top of [`Sessions::handle_bytes`].
//!
//! Status: the server issue is open; this crate holds the session logic and its tests.
#![warn(missing_docs)]

pub mod sessions;

pub use sessions::{Limits, Sessions};
