//! Episodes of the scraping task: reset and step at 100 Hz, observation, reward,
//! termination and metrics. The episode owns time, the RNG and the reference; the plant
//! owns the physics.

use super::metrics::{EpisodeMetrics, MetricsAccumulator};
use super::reference::{RefPoint, Reference, ReferenceError};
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
}

/// Number of observation elements.
pub const OBS_DIM: usize = 37;

/// Steps ahead of the reference preview in the observation.
pub const PREVIEW_STEPS: [usize; 3] = [1, 5, 10];

/// Centimetres per metre: piston errors, previews and the vertical error are observed in
/// cm, so that typical values lie within +/-10.
const CM: f64 = 100.0;

/// Pressures are observed in units of 10 MPa (100 bar): 0-4.5 over the relief range.
const P_UNIT_PA: f64 = 1e7;

/// Layout of the observation: name, unit, lower bound, upper bound. Values are clipped to
/// the bounds. Errors are reference minus measurement. Units are chosen so that typical
/// values lie within about +/-10 without running statistics (cm for piston and tip
/// errors, 10 MPa for pressures).
pub const OBSERVATION_LAYOUT: [(&str, &str, f64, f64); OBS_DIM] = [
    ("q_boom", "rad (resolver)", -3.15, 3.15),
    ("q_arm", "rad (resolver)", -3.15, 3.15),
    ("q_bucket", "rad (resolver)", -3.15, 3.15),
    (
        "qd_boom",
        "rad/s (backward difference of resolver angles)",
        -5.0,
        5.0,
    ),
    ("qd_arm", "rad/s", -5.0, 5.0),
    ("qd_bucket", "rad/s", -5.0, 5.0),
    ("e_l_boom", "cm (l_d - l)", -200.0, 200.0),
    ("e_l_arm", "cm", -200.0, 200.0),
    ("e_l_bucket", "cm", -200.0, 200.0),
    ("int_e_l_boom", "cm s (integral of e_l)", -2000.0, 2000.0),
    ("int_e_l_arm", "cm s", -2000.0, 2000.0),
    ("int_e_l_bucket", "cm s", -2000.0, 2000.0),
    ("preview1_boom", "cm (l_d(t + 10 ms) - l)", -200.0, 200.0),
    ("preview1_arm", "cm", -200.0, 200.0),
    ("preview1_bucket", "cm", -200.0, 200.0),
    ("preview5_boom", "cm (l_d(t + 50 ms) - l)", -200.0, 200.0),
    ("preview5_arm", "cm", -200.0, 200.0),
    ("preview5_bucket", "cm", -200.0, 200.0),
    ("preview10_boom", "cm (l_d(t + 100 ms) - l)", -200.0, 200.0),
    ("preview10_arm", "cm", -200.0, 200.0),
    ("preview10_bucket", "cm", -200.0, 200.0),
    ("ld_boom", "m/s (reference piston velocity)", -1.0, 1.0),
    ("ld_arm", "m/s", -1.0, 1.0),
    ("ld_bucket", "m/s", -1.0, 1.0),
    ("p_pump1", "10 MPa", -0.01, 4.5),
    ("p_pump2", "10 MPa", -0.01, 4.5),
    ("p_head_boom", "10 MPa", -0.01, 4.5),
    ("p_head_arm", "10 MPa", -0.01, 4.5),
    ("p_head_bucket", "10 MPa", -0.01, 4.5),
    ("p_rod_boom", "10 MPa", -0.01, 4.5),
    ("p_rod_arm", "10 MPa", -0.01, 4.5),
    ("p_rod_bucket", "10 MPa", -0.01, 4.5),
    ("u_prev_boom", "1 (previous command)", -1.0, 1.0),
    ("u_prev_arm", "1", -1.0, 1.0),
    ("u_prev_bucket", "1", -1.0, 1.0),
    ("progress", "1 (t / motion duration, clipped)", 0.0, 1.0),
    (
        "vertical_error",
        "cm (tip above the task line, from resolver angles)",
        -200.0,
        200.0,
    ),
];

/// An observation vector laid out as [`OBSERVATION_LAYOUT`].
pub type Observation = [f64; OBS_DIM];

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
}

/// One episode of the straight-line scraping task.
///
/// Reward per step, in [0, 1]: `1 - w_v g(e_v / s_v) - w_q mean_i g(e_qi / s_q)
/// - w_u g(|u - u_prev| / s_u)` with `g(x) = x^2 / (1 + x^2)`, the true vertical error
/// `e_v` (tip above the line), joint errors `e_q` and the weights and scales of
/// [`super::scenario::RewardWeights`] (weights summing to at most 1). Positive, so ending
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
        scenario.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut params = scenario.plant.clone();
        params.mechanics.payload_kg += scenario.payload_kg;
        params.sensors.angle_noise_rad = scenario.angle_noise_rad;
        params.sensors.pressure_noise_pa = scenario.pressure_noise_pa;
        params.soil = None;
        params.validate()?;
        let params = scenario.randomization.apply(&params, &mut rng);
        let mut plant = Plant::new(params.clone())?;
        let margin = scenario.joint_margin_deg.to_radians();
        let reference = Reference::new(
            &scenario.line,
            plant.front(),
            plant.linkage(),
            plant.control_period(),
            scenario.settle_s,
            margin,
        )?;
        if let Contact::Scraping { soil, depth_m } = &scenario.contact {
            let n = reference.normal;
            let s = SoilParams {
                incline_rad: scenario.line.incline_deg.to_radians(),
                point_m: [
                    reference.start[0] + depth_m * n[0],
                    reference.start[1] + depth_m * n[1],
                ],
                ..*soil
            };
            plant.set_soil(Some(s))?;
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
        Ok((ep, obs))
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
        let pins = self.plant.front().pins(&q);
        let tip = pins.tip;
        let vertical = self.reference.normal_offset(tip);
        let joint_err = [r.q[0] - q[0], r.q[1] - q[1], r.q[2] - q[2]];
        let reward_terms = self.reward_terms(vertical, &joint_err, &u);
        let reward = 1.0 - reward_terms.iter().sum::<f64>();
        let lim = &self.scenario.limits;
        let dist = ((tip[0] - r.tip[0]).powi(2) + (tip[1] - r.tip[1]).powi(2)).sqrt();
        if termination.is_none() && dist > lim.max_tracking_error_m {
            termination = Some(format!(
                "tip {dist:.3} m from its reference (limit {} m)",
                lim.max_tracking_error_m
            ));
        }
        if termination.is_none() && vertical < -lim.max_dig_depth_m {
            termination = Some(format!(
                "tip {:.3} m below the task line (limit {} m)",
                -vertical, lim.max_dig_depth_m
            ));
        }
        self.prev_u = u;
        self.metrics.push(vertical, joint_err, &u, reward);
        let terminated = termination.is_some();
        let truncated = !terminated && self.k + 1 >= self.reference.points.len();
        self.ended = terminated || truncated;
        Ok(StepResult {
            obs: self.observe(),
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
            },
        })
    }

    /// The weighted costs `[vertical, joint, command rate]` of a step, each
    /// `weight * g(error / scale)` with `g(x) = x^2 / (1 + x^2)`.
    fn reward_terms(&self, vertical: f64, joint_err: &[f64; 3], u: &[f64; 3]) -> [f64; 3] {
        let w = &self.scenario.reward;
        let g = |x: f64| {
            let x2 = x * x;
            x2 / (1.0 + x2)
        };
        let js = w.joint_scale_deg.to_radians();
        let du = (0..3)
            .map(|i| (u[i] - self.prev_u[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        [
            w.vertical_weight * g(vertical / w.vertical_scale_m),
            w.joint_weight * joint_err.iter().map(|e| g(e / js)).sum::<f64>() / 3.0,
            w.command_rate_weight * g(du / w.command_rate_scale),
        ]
    }

    fn observe(&self) -> Observation {
        let m = &self.meas;
        let dt = self.plant.control_period();
        let r = self.reference.at(self.k);
        let s = self.plant.state();
        let mut o = [0.0; OBS_DIM];
        for i in 0..3 {
            o[i] = m.q[i];
            o[3 + i] = (m.q[i] - self.prev_meas_q[i]) / dt;
            o[6 + i] = (r.l[i] - m.piston[i]) * CM;
            o[9 + i] = self.err_int[i] * CM;
            for (j, &ahead) in PREVIEW_STEPS.iter().enumerate() {
                o[12 + 3 * j + i] = (self.reference.at(self.k + ahead).l[i] - m.piston[i]) * CM;
            }
            o[21 + i] = r.ld[i];
            o[26 + i] = m.p_head[i] / P_UNIT_PA;
            o[29 + i] = m.p_rod[i] / P_UNIT_PA;
            o[32 + i] = self.prev_u[i];
        }
        o[24] = m.p_pump[0] / P_UNIT_PA;
        o[25] = m.p_pump[1] / P_UNIT_PA;
        o[35] = (s.time_s / self.scenario.line.duration_s).clamp(0.0, 1.0);
        let tip = self.plant.front().pins(&m.q).tip;
        o[36] = self.reference.normal_offset(tip) * CM;
        for (v, (_, _, lo, hi)) in o.iter_mut().zip(OBSERVATION_LAYOUT.iter()) {
            *v = v.clamp(*lo, *hi);
        }
        o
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
