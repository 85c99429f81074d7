//! The environment of a task, as in dm_control: the [`Environment`] owns time (the
//! control step count), the plant and its sensing, and the RNG; a [`Task`] owns what the
//! episode is for (its reference, observation, reward and termination) and fills each
//! step's [`StepResult`], the one schema of what a step returns. The paper's straight
//! line is one task (`straight_line.rs`); the plant owns the physics.

use super::observation::SurfaceAhead;
pub use super::observation::{Observation, OBSERVATION_LAYOUT, OBS_DIM, PREVIEW_STEPS};
use super::reference::ReferenceError;
use super::scenario::ScenarioError;
use crate::command::Command;
use crate::error::{CommandError, ParamError};
use crate::plant::{Measurement, Plant};
use rand_chacha::ChaCha8Rng;

/// Why an episode call failed. The episode is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// The scenario itself is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The plant parameters are invalid.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The line cannot be followed.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The action has the wrong number of elements.
    #[error("action must have {expected} elements (boom, arm, bucket), got {got}")]
    ActionLength {
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// An action element is not finite or outside [-1, 1].
    #[error(transparent)]
    Action(#[from] CommandError),
    /// The episode has ended (terminated or truncated); call reset.
    #[error("the episode has ended; reset it before stepping")]
    EpisodeOver,
    /// A stage of the step (or of the episode's start) produced a value that is not
    /// finite. Nothing non-finite is returned: a step that meets one ends the episode
    /// (later steps get [`TaskError::EpisodeOver`]); a start that meets one is no episode.
    #[error(transparent)]
    NonFinite(#[from] crate::error::NonFiniteError),
}

/// A plant parameter's error with the field named from the scenario's root. A linkage
/// that does not close over its stroke (`actuators.linkage (arm)`) names the fields
/// that set that link's mounting.
pub(super) fn in_plant(e: ParamError) -> ParamError {
    match e {
        ParamError::NonPhysical {
            field,
            value,
            mut reason,
        } => {
            let mounting: &[&str] = match field.as_str() {
                "actuators.linkage (boom)" => &["boom_cyl_base_m", "boom_cyl_rod_m"],
                "actuators.linkage (arm)" => &["arm_cyl_base_m", "arm_cyl_rod_m"],
                "actuators.linkage (bucket)" => &[
                    "bucket_cyl_base_m",
                    "side_link_pivot_m",
                    "h_link_pin_m",
                    "side_link_length_m",
                    "h_link_length_m",
                ],
                _ => &[],
            };
            if !mounting.is_empty() {
                let link = field.trim_start_matches("actuators.linkage (");
                let link = link.trim_end_matches(')');
                let names: Vec<String> = mounting
                    .iter()
                    .map(|m| format!("plant.actuators.linkage.{m}"))
                    .collect();
                reason = format!(
                    "{reason}; set by {} and plant.actuators.{link}.stroke_m, retracted_length_m",
                    names.join(", ")
                );
            }
            ParamError::NonPhysical {
                field: format!("plant.{field}"),
                value,
                reason,
            }
        }
        other => other,
    }
}

/// `e` with its field prefixed by `prefix`.
pub(super) fn in_section(prefix: &str, e: ParamError) -> ParamError {
    match e {
        ParamError::NonPhysical {
            field,
            value,
            reason,
        } => ParamError::NonPhysical {
            field: format!("{prefix}{field}"),
            value,
            reason,
        },
        other => other,
    }
}

/// The first non-finite value of `values`, as `name[i] = v`.
fn first_non_finite(name: &str, values: &[f64]) -> Option<String> {
    values
        .iter()
        .position(|v| !v.is_finite())
        .map(|i| format!("{name}[{i}] = {}", values[i]))
}

/// Per-step details.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepInfo {
    /// Time after the step, s.
    pub time_s: f64,
    /// True tip distance above the task line, m.
    pub vertical_error_m: f64,
    /// Reference minus true joint angles, rad.
    pub joint_error_rad: [f64; 3],
    /// True tip position, m.
    pub tip: [f64; 2],
    /// True positions of the arm pin, the bucket pin and the tooth tip, m.
    pub pins: crate::mechanics::Pins,
    /// Reference tip position, m.
    pub reference_tip: [f64; 2],
    /// The reward's costs `[vertical, joint, command rate]` (reward = 1 - their sum).
    pub reward_terms: [f64; 3],
    /// Why the episode terminated, if it did.
    pub termination: Option<String>,
    /// The soil's forces and volumes after the step (scraping only).
    pub soil: Option<super::metrics::SoilStep>,
    // --- The base ---
    /// The base's pitch after the step, nose up positive, deg (0 with the base fixed).
    pub base_pitch_deg: f64,
}

/// Result of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// Observation after the step.
    pub obs: Observation,
    /// Reward of the step.
    pub reward: f64,
    /// Ended by failure (divergence, leaving the workspace, digging too deep).
    pub terminated: bool,
    /// Ended by time (trajectory plus settle time).
    pub truncated: bool,
    /// Details.
    pub info: StepInfo,
    /// The optional surface observation after the step (`scenario.observation.surface_ahead`;
    /// `None` when it is off), laid out as [`super::SURFACE_AHEAD_LAYOUT`].
    pub surface_ahead: Option<SurfaceAhead>,
}

/// What a task sees of the environment: the plant, the control steps taken, and the
/// latest and previous sensor readings.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The plant, after the latest step.
    pub plant: &'a Plant,
    /// Control steps taken.
    pub k: usize,
    /// The latest sensor readings.
    pub meas: &'a Measurement,
    /// The joint angles of the readings before them, rad.
    pub prev_meas_q: &'a [f64; 3],
}

/// A task on the plant (dm_control's `Task`): it sets up each episode on the plant the
/// environment built, observes, and turns each plant step into a [`StepResult`] (reward,
/// termination, truncation and the step's details). It holds no physics and no time of
/// its own: the [`Environment`] steps the plant and counts the steps.
pub trait Task {
    /// The task's part of an episode's start, on the plant built from the scenario's
    /// (randomised) parameters: place what the task defines (the soil against its line,
    /// the initial pose). The environment measures after it.
    fn initialize_episode(&mut self, plant: &mut Plant) -> Result<(), TaskError>;

    /// The observation now.
    fn observe(&self, env: &View) -> Observation;

    /// The task's part of a step after the plant's: `plant_failure` says why the plant
    /// could not step, if it could not (the environment then kept its readings); `u` is
    /// the command applied.
    fn after_step(&mut self, env: &View, u: &[f64; 3], plant_failure: Option<String>)
        -> StepResult;
}

/// The environment of one episode of a [`Task`]: the plant, time and the RNG (sensor
/// noise; the scenario's randomisation drew from it first).
#[derive(Debug, Clone)]
pub struct Environment<T> {
    pub(super) seed: u64,
    pub(super) plant: Plant,
    pub(super) rng: ChaCha8Rng,
    pub(super) k: usize,
    pub(super) meas: Measurement,
    pub(super) prev_meas_q: [f64; 3],
    pub(super) ended: bool,
    pub(super) task: T,
}

impl<T: Task> Environment<T> {
    /// The environment of `task` on `plant` with the RNG `rng` (drawn from `seed`): the
    /// task sets the episode up ([`Task::initialize_episode`]), the plant is measured, and
    /// the first observation returned.
    pub fn with_task(
        mut plant: Plant,
        mut rng: ChaCha8Rng,
        seed: u64,
        mut task: T,
    ) -> Result<(Self, Observation), TaskError> {
        task.initialize_episode(&mut plant)?;
        let meas = plant.measure(&mut rng);
        let env = Self {
            seed,
            plant,
            rng,
            k: 0,
            meas,
            prev_meas_q: meas.q,
            ended: false,
            task,
        };
        let obs = env.task.observe(&env.view());
        env.check_finite(&obs, None)?;
        Ok((env, obs))
    }

    /// What the task sees now.
    fn view(&self) -> View<'_> {
        View {
            plant: &self.plant,
            k: self.k,
            meas: &self.meas,
            prev_meas_q: &self.prev_meas_q,
        }
    }

    /// The stage that produced a non-finite value among the latest measurement, the
    /// true state's derived values, the reward (if a step was taken) and the observation.
    fn check_finite(
        &self,
        obs: &Observation,
        step: Option<(&StepInfo, f64)>,
    ) -> Result<(), crate::error::NonFiniteError> {
        use crate::error::{NonFiniteError, Stage};
        let m = &self.meas;
        let sensing = first_non_finite("q", &m.q)
            .or_else(|| first_non_finite("piston", &m.piston))
            .or_else(|| first_non_finite("p_head", &m.p_head))
            .or_else(|| first_non_finite("p_rod", &m.p_rod))
            .or_else(|| first_non_finite("p_pump", &m.p_pump));
        let found = sensing.map(|w| (Stage::Sensing, w)).or_else(|| {
            let (info, reward) = step?;
            let p = &info.pins;
            first_non_finite("joint_error_rad", &info.joint_error_rad)
                .or_else(|| first_non_finite("arm_pin", &p.arm_pin))
                .or_else(|| first_non_finite("bucket_pin", &p.bucket_pin))
                .or_else(|| first_non_finite("tip", &p.tip))
                .or_else(|| first_non_finite("vertical_error_m", &[info.vertical_error_m]))
                .map(|w| (Stage::Plant, w))
                .or_else(|| {
                    first_non_finite("reward_terms", &info.reward_terms)
                        .or_else(|| first_non_finite("reward", &[reward]))
                        .map(|w| (Stage::Reward, w))
                })
        });
        let found = found.or_else(|| {
            first_non_finite("observation", obs.as_slice()).map(|w| (Stage::Observation, w))
        });
        match found {
            None => Ok(()),
            Some((stage, what)) => Err(NonFiniteError {
                stage,
                time_s: self.plant.state().time_s,
                what,
            }),
        }
    }

    /// Ends the episode because a stage outside it (a controller driving it) produced a
    /// non-finite value: later steps get [`TaskError::EpisodeOver`]. Returns the error
    /// that says so.
    pub fn end_non_finite(
        &mut self,
        stage: crate::error::Stage,
        what: String,
    ) -> crate::error::NonFiniteError {
        self.ended = true;
        crate::error::NonFiniteError {
            stage,
            time_s: self.plant.state().time_s,
            what,
        }
    }

    /// Applies valve commands `u` (boom, arm, bucket in [-1, 1]) for one control period.
    /// Invalid actions return an error and change nothing.
    pub fn step(&mut self, u: &[f64]) -> Result<StepResult, TaskError> {
        if u.len() != 3 {
            return Err(TaskError::ActionLength {
                expected: 3,
                got: u.len(),
            });
        }
        let command = Command::new([u[0], u[1], u[2]])?;
        self.step_command(&command)
    }

    /// Applies a validated command for one control period: [`Self::step`] after its
    /// checks of the action. An ended episode returns an error and changes nothing.
    pub fn step_command(&mut self, command: &Command) -> Result<StepResult, TaskError> {
        let u = *command.values();
        if self.ended {
            return Err(TaskError::EpisodeOver);
        }
        let plant_failure = match self.plant.step_command(command) {
            Ok(()) => {
                self.k += 1;
                self.prev_meas_q = self.meas.q;
                self.meas = self.plant.measure(&mut self.rng);
                None
            }
            Err(e) => Some(format!("plant: {e}")),
        };
        let view = View {
            plant: &self.plant,
            k: self.k,
            meas: &self.meas,
            prev_meas_q: &self.prev_meas_q,
        };
        let result = self.task.after_step(&view, &u, plant_failure);
        self.ended = result.terminated || result.truncated;
        // The surface observation is finite by construction (heights of the terrain's
        // finite cells, 0 at a position that is not a number).
        if let Err(e) = self.check_finite(&result.obs, Some((&result.info, result.reward))) {
            // No value of this step is returned: the episode is over, and says why.
            self.ended = true;
            return Err(e.into());
        }
        Ok(result)
    }

    /// The task.
    pub fn task(&self) -> &T {
        &self.task
    }

    /// Latest sensor readings.
    pub fn measurement(&self) -> &Measurement {
        &self.meas
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Control steps taken.
    pub fn steps(&self) -> usize {
        self.k
    }

    /// The seed of this episode.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Whether the episode has ended.
    pub fn ended(&self) -> bool {
        self.ended
    }
}
