//! The paper's straight-line scraping task, apart from the physics (like dm_control):
//! reference trajectories and inverse kinematics, scenarios, episodes with observation,
//! reward and termination, and metrics.
//!
//! An [`Environment`] (`episode.rs`) owns time, the plant and the RNG and steps the
//! plant; a [`Task`] owns what the episode is for. The straight line
//! (`straight_line.rs`, [`StraightLine`]; [`Episode`] is its environment) owns the
//! reference (`reference.rs`), the observation (`observation.rs`), the reward
//! (`reward.rs`) and the termination (`termination.rs`); a scenario (`scenario.rs`) is read
//! from its JSON document (`document.rs`); `memo.rs` keeps the plants and references of
//! recent episodes' parameters for the next reset.

mod document;
pub mod episode;
mod memo;
pub mod metrics;
mod observation;
pub mod reference;
pub mod reward;
pub mod scenario;
pub mod straight_line;
mod termination;

pub use episode::{Environment, StepInfo, StepResult, Task, TaskError, View};
pub use metrics::{welch_psd, EpisodeMetrics, SoilMetrics, SoilStep};
pub use observation::{
    Observation, SurfaceAhead, OBSERVATION_LAYOUT, OBS_DIM, SURFACE_AHEAD_DIM,
    SURFACE_AHEAD_LAYOUT, SURFACE_AHEAD_M,
};
pub use reference::{
    default_attack, default_start, inverse_kinematics, FlowDemand, LineSpec, RefPoint, Reference,
    ReferenceError, PLACEMENTS,
};
pub use reward::{RewardKind, RewardWeights};
pub use scenario::{Contact, ObservationOptions, Scenario, ScenarioError, SCENARIO_RANGES};
pub use straight_line::{Episode, StraightLine};
