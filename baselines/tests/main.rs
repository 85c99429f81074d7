//! The integration tests of `excavator-baselines`, one test binary: each module below is one file
//! of this folder. One binary links the crate and its inlined hot path once, where a
//! binary per file linked it 5 times (`make test`'s build time); tests of
//! different files run side by side on the harness's threads. `tests/layout.rs` checks
//! that every file here is declared below (an undeclared file would never run).

mod closed_loop;
/// The guard on what a step costs (`cost/mod.rs`).
mod cost;
mod observation_bounds;
mod paper;
mod reward_scale;
mod soil_cut;
