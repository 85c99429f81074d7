//! Episodes of the scraping task: reset and step at 100 Hz. The episode owns time (the
//! control step count), the RNG and the reference, and assembles each step from the
//! observation (`observation.rs`), the reward (`reward.rs`) and the termination
//! (`termination.rs`); the plant owns the physics.

use super::memo;
use super::metrics::{EpisodeMetrics, MetricsAccumulator};
use super::observation::{observe, surface_ahead, ObservationSource, SurfaceAhead};
pub use super::observation::{Observation, OBSERVATION_LAYOUT, OBS_DIM, PREVIEW_STEPS};
use super::reference::{RefPoint, Reference, ReferenceError};
use super::reward::{reward, reward_terms};
use super::scenario::{Contact, Scenario, ScenarioError};
use crate::command::Command;
use crate::error::{CommandError, ParamError};
use crate::params::SoilParams;
use crate::plant::{Measurement, Plant};
use rand::SeedableRng;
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
fn in_plant(e: ParamError) -> ParamError {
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
fn in_section(prefix: &str, e: ParamError) -> ParamError {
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
    // --- The base (issue 18, item 6) ---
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

/// One episode of the straight-line scraping task.
///
/// Reward per step, in [0, 1]: `1 - w_v g(e_v / s_v) - w_q mean_i g(e_qi / s_q)
/// - w_u g(|u - u_prev| / s_u)` with `g(x) = x^2 / (1 + x^2)`, the true vertical error
/// `e_v` (tip above the line), joint errors `e_q` and the weights and scales of
/// [`super::reward::RewardWeights`] (weights summing to at most 1; their defaults are
/// those of the scenario's `reward.kind`, see [`super::reward::RewardKind`]). Positive, so ending
/// an episode early loses reward. Terminated on divergence, when the tip is
/// farther than `limits.max_tracking_error_m` from its reference, or deeper than
/// `limits.max_dig_depth_m` below the line; truncated after the motion plus `settle_s`.
#[derive(Debug, Clone)]
pub struct Episode {
    scenario: Scenario,
    seed: u64,
    plant: Plant,
    reference: Reference,
    rng: ChaCha8Rng,
    k: usize,
    meas: Measurement,
    prev_meas_q: [f64; 3],
    prev_u: [f64; 3],
    err_int: [f64; 3],
    metrics: MetricsAccumulator,
    ended: bool,
}

impl Episode {
    /// Builds an episode of `scenario` with `seed` (randomisation and sensor noise).
    pub fn new(scenario: Scenario, seed: u64) -> Result<(Self, Observation), TaskError> {
        let params = Self::validate_scenario(&scenario)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let params = scenario.randomization.apply(&params, &mut rng);
        let margin = scenario.joint_margin_deg.to_radians();
        let inputs = memo::ReferenceInputs {
            line: &scenario.line,
            settle_s: scenario.settle_s,
            margin_rad: margin,
        };
        let (mut plant, reference) = memo::plant_and_reference(&params, &inputs, || {
            let plant = Plant::new(params.clone()).map_err(in_plant)?;
            let reference = Reference::new(
                &scenario.line,
                plant.front(),
                plant.linkage(),
                plant.control_period(),
                scenario.settle_s,
                margin,
            )?;
            Ok::<_, TaskError>((plant, reference))
        })?;
        if let Contact::Scraping {
            soil,
            depth_m,
            profile_m,
        } = &scenario.contact
        {
            let n = reference.normal;
            let s = SoilParams {
                incline_rad: scenario.line.incline_deg.to_radians(),
                point_m: [
                    reference.start[0] + depth_m * n[0],
                    reference.start[1] + depth_m * n[1],
                ],
                ..*soil
            };
            // The soil's fields are the scenario's `contact.soil.*`.
            plant
                .set_soil(Some(s))
                .map_err(|e| in_section("contact.", e))?;
            if !profile_m.is_empty() {
                plant
                    .set_profile(profile_m)
                    .map_err(|e| in_section("contact.", e))?;
            }
        }
        plant.reset(reference.points[0].q)?;
        let meas = plant.measure(&mut rng);
        let ep = Self {
            scenario,
            seed,
            plant,
            reference,
            rng,
            k: 0,
            meas,
            prev_meas_q: meas.q,
            prev_u: [0.0; 3],
            err_int: [0.0; 3],
            metrics: MetricsAccumulator::default(),
            ended: false,
        };
        let obs = ep.observe();
        ep.check_finite(&obs, None)?;
        Ok((ep, obs))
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

    /// Checks every field of `scenario` against its declared range (the scenario's own
    /// fields, its line, and its plant's parameters with the scenario's payload and sensor
    /// noise in them), without building anything; returns the plant parameters before
    /// randomisation. The error names the field from the scenario's root
    /// (`plant.mechanics.gravity_mps2`) and its range. [`Self::new`] runs it first.
    pub fn validate_scenario(scenario: &Scenario) -> Result<crate::PlantParams, TaskError> {
        scenario.validate()?;
        let mut params = scenario.plant.clone();
        params.mechanics.payload_kg += scenario.payload_kg;
        params.sensors.angle_noise_rad = scenario.angle_noise_rad;
        params.sensors.pressure_noise_pa = scenario.pressure_noise_pa;
        params.soil = None;
        // The plant's fields are named from the scenario's root (`plant.mechanics...`).
        params.validate().map_err(in_plant)?;
        if let Contact::Scraping {
            soil, profile_m, ..
        } = &scenario.contact
        {
            soil.validate().map_err(|e| in_section("contact.", e))?;
            crate::terrain::validate_profile(profile_m).map_err(|e| in_section("contact.", e))?;
        }
        Ok(params)
    }

    /// Starts a new episode with `seed` and, if given, a new scenario (else the current
    /// one). On error the current episode is unchanged.
    pub fn reset(
        &mut self,
        seed: u64,
        scenario: Option<Scenario>,
    ) -> Result<Observation, TaskError> {
        let (ep, obs) = Self::new(scenario.unwrap_or_else(|| self.scenario.clone()), seed)?;
        *self = ep;
        Ok(obs)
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
        let mut termination = None;
        match self.plant.step_command(command) {
            Ok(()) => {
                self.k += 1;
                self.prev_meas_q = self.meas.q;
                self.meas = self.plant.measure(&mut self.rng);
                let r = *self.reference.at(self.k);
                let dt = self.plant.control_period();
                for i in 0..3 {
                    self.err_int[i] += (r.l[i] - self.meas.piston[i]) * dt;
                }
            }
            Err(e) => termination = Some(format!("plant: {e}")),
        }
        let r = *self.reference.at(self.k);
        let q = self.plant.state().mech.q;
        // The true pins in the ground's frame (where the task's line is; the base may
        // pitch).
        let pins = self.plant.world_pins();
        let tip = pins.tip;
        let vertical = self.reference.normal_offset(tip);
        let joint_err = [r.q[0] - q[0], r.q[1] - q[1], r.q[2] - q[2]];
        let reward_terms = reward_terms(
            &self.scenario.reward,
            vertical,
            &joint_err,
            &u,
            &self.prev_u,
        );
        let reward = reward(&reward_terms);
        if termination.is_none() {
            termination =
                super::termination::termination(&self.scenario.limits, tip, r.tip, vertical);
        }
        self.prev_u = u;
        self.metrics.push(vertical, joint_err, &u, reward);
        let soil = self.plant.params().soil.as_ref().map(|soil| {
            let o = self.plant.outputs(&u);
            let (sa, ca) = soil.incline_rad.sin_cos();
            let f = o.contact_force;
            let st = self.plant.state().soil;
            super::metrics::SoilStep {
                tangential_force_n: (ca * f[0] + sa * f[1]).abs(),
                normal_force_n: (-sa * f[0] + ca * f[1]).abs(),
                penetration_m: o.penetration,
                cut_m3: st.cut_m3,
                carried_m3: st.carried_m3,
                pile_m3: st.pile_m3,
                spilt_m3: st.spilt_m3,
            }
        });
        if let Some(s) = &soil {
            self.metrics.push_soil(s);
        }
        let terminated = termination.is_some();
        let truncated = !terminated && self.k + 1 >= self.reference.points.len();
        self.ended = terminated || truncated;
        let result = StepResult {
            obs: self.observe(),
            surface_ahead: self.surface_ahead(),
            reward,
            terminated,
            truncated,
            info: StepInfo {
                time_s: self.plant.state().time_s,
                vertical_error_m: vertical,
                joint_error_rad: joint_err,
                tip,
                pins,
                reference_tip: r.tip,
                reward_terms,
                termination,
                soil,
                base_pitch_deg: self.plant.state().base.pitch_rad.to_degrees(),
            },
        };
        // The surface observation is finite by construction (heights of the terrain's
        // finite cells, 0 at a position that is not a number).
        if let Err(e) = self.check_finite(&result.obs, Some((&result.info, result.reward))) {
            // No value of this step is returned: the episode is over, and says why.
            self.ended = true;
            return Err(e.into());
        }
        Ok(result)
    }

    /// The observation after the latest step.
    /// The optional surface observation now (`scenario.observation.surface_ahead`;
    /// `None` when it is off): the ground's height above the task line ahead of the tip,
    /// [`super::SURFACE_AHEAD_LAYOUT`].
    pub fn surface_ahead(&self) -> Option<SurfaceAhead> {
        if !self.scenario.observation.surface_ahead {
            return None;
        }
        let depth = match &self.scenario.contact {
            Contact::Scraping { depth_m, .. } => *depth_m,
            Contact::FreeSpace {} => 0.0,
        };
        Some(surface_ahead(
            &self.plant,
            &self.meas.q,
            self.reference.direction,
            depth,
        ))
    }

    fn observe(&self) -> Observation {
        observe(&ObservationSource {
            plant: &self.plant,
            reference: &self.reference,
            k: self.k,
            meas: &self.meas,
            prev_meas_q: &self.prev_meas_q,
            err_int: &self.err_int,
            prev_u: &self.prev_u,
            duration_s: self.scenario.line.duration_s,
        })
    }

    /// Metrics of the steps taken so far.
    pub fn metrics(&self) -> EpisodeMetrics {
        self.metrics.finish(1.0 / self.plant.control_period())
    }

    /// The reference trajectory.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// Reference sample for the current time.
    pub fn current_reference(&self) -> &RefPoint {
        self.reference.at(self.k)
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

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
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
