//! The integration tests of `excavator-protocol`, one test binary: each module below is one file
//! of this folder. One binary links the crate and its inlined hot path once, where a
//! binary per file linked it 2 times (`make test`'s build time); tests of
//! different files run side by side on the harness's threads. `tests/layout.rs` checks
//! that every file here is declared below (an undeclared file would never run).

mod kinds;
mod schema;
mod wire;
