//! The paper's straight-line scraping as a [`Task`]: the reference along a line of any
//! incline, the observation (`observation.rs`), the reward (`reward.rs`), the
//! termination (`termination.rs`) and the episode's metrics. [`Episode`] is the
//! [`Environment`] of this task, built from a [`Scenario`].

use super::episode::{
    in_plant, in_section, Environment, StepInfo, StepResult, Task, TaskError, View,
};
use super::memo;
use super::metrics::{EpisodeMetrics, MetricsAccumulator};
use super::observation::{observe, surface_ahead, Observation, ObservationSource, SurfaceAhead};
use super::reference::{RefPoint, Reference};
use super::reward::{reward, reward_terms};
use super::scenario::{Contact, Scenario};
use crate::params::SoilParams;
use crate::plant::Plant;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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
pub type Episode = Environment<StraightLine>;

/// The straight-line task of a scenario: its reference, the controller-facing state the
/// observation carries (the integral of the piston errors, the previous command) and the
/// metrics of the steps so far.
#[derive(Debug, Clone)]
pub struct StraightLine {
    scenario: Scenario,
    reference: Reference,
    prev_u: [f64; 3],
    err_int: [f64; 3],
    metrics: MetricsAccumulator,
}

impl Task for StraightLine {
    /// The soil placed against the line (the scenario's `contact`: its point `depth_m`
    /// along the line's normal from the start, its incline the line's, its profile) and
    /// the plant at rest at the reference's first pose.
    fn initialize_episode(&mut self, plant: &mut Plant) -> Result<(), TaskError> {
        let reference = &self.reference;
        if let Contact::Scraping {
            soil,
            depth_m,
            profile_m,
        } = &self.scenario.contact
        {
            let n = reference.normal;
            let s = SoilParams {
                incline_rad: self.scenario.line.incline_deg.to_radians(),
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
        Ok(())
    }

    fn observe(&self, env: &View) -> Observation {
        observe(&ObservationSource {
            plant: env.plant,
            reference: &self.reference,
            k: env.k,
            meas: env.meas,
            prev_meas_q: env.prev_meas_q,
            err_int: &self.err_int,
            prev_u: &self.prev_u,
            duration_s: self.scenario.line.duration_s,
        })
    }

    fn after_step(
        &mut self,
        env: &View,
        u: &[f64; 3],
        plant_failure: Option<String>,
    ) -> StepResult {
        let plant = env.plant;
        let r = *self.reference.at(env.k);
        if plant_failure.is_none() {
            let dt = plant.control_period();
            for i in 0..3 {
                self.err_int[i] += (r.l[i] - env.meas.piston[i]) * dt;
            }
        }
        let mut termination = plant_failure;
        let q = plant.state().mech.q;
        // The true pins in the ground's frame (where the task's line is; the base may
        // pitch).
        let pins = plant.world_pins();
        let tip = pins.tip;
        let vertical = self.reference.normal_offset(tip);
        let joint_err = [r.q[0] - q[0], r.q[1] - q[1], r.q[2] - q[2]];
        let reward_terms =
            reward_terms(&self.scenario.reward, vertical, &joint_err, u, &self.prev_u);
        let reward = reward(&reward_terms);
        if termination.is_none() {
            termination =
                super::termination::termination(&self.scenario.limits, tip, r.tip, vertical);
        }
        self.prev_u = *u;
        self.metrics.push(vertical, joint_err, u, reward);
        let soil = plant.params().soil.as_ref().map(|soil| {
            let o = plant.outputs(u);
            let (sa, ca) = soil.incline_rad.sin_cos();
            let f = o.contact_force;
            let st = plant.state().soil;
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
        let truncated = !terminated && env.k + 1 >= self.reference.points.len();
        StepResult {
            obs: self.observe(env),
            surface_ahead: self.surface_ahead(env),
            reward,
            terminated,
            truncated,
            info: StepInfo {
                time_s: plant.state().time_s,
                vertical_error_m: vertical,
                joint_error_rad: joint_err,
                tip,
                pins,
                reference_tip: r.tip,
                reward_terms,
                termination,
                soil,
                base_pitch_deg: plant.state().base.pitch_rad.to_degrees(),
            },
        }
    }
}

impl StraightLine {
    /// The optional surface observation (`scenario.observation.surface_ahead`; `None`
    /// when it is off): the ground's height above the task line ahead of the tip,
    /// [`super::SURFACE_AHEAD_LAYOUT`].
    fn surface_ahead(&self, env: &View) -> Option<SurfaceAhead> {
        if !self.scenario.observation.surface_ahead {
            return None;
        }
        let depth = match &self.scenario.contact {
            Contact::Scraping { depth_m, .. } => *depth_m,
            Contact::FreeSpace {} => 0.0,
        };
        Some(surface_ahead(
            env.plant,
            &env.meas.q,
            self.reference.direction,
            depth,
        ))
    }
}

impl Environment<StraightLine> {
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
        let (plant, reference) = memo::plant_and_reference(&params, &inputs, || {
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
        let task = StraightLine {
            scenario,
            reference,
            prev_u: [0.0; 3],
            err_int: [0.0; 3],
            metrics: MetricsAccumulator::default(),
        };
        Self::with_task(plant, rng, seed, task)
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
        let (ep, obs) = Self::new(scenario.unwrap_or_else(|| self.task.scenario.clone()), seed)?;
        *self = ep;
        Ok(obs)
    }

    /// The optional surface observation now (`scenario.observation.surface_ahead`;
    /// `None` when it is off): the ground's height above the task line ahead of the tip,
    /// [`super::SURFACE_AHEAD_LAYOUT`].
    pub fn surface_ahead(&self) -> Option<SurfaceAhead> {
        self.task.surface_ahead(&View {
            plant: &self.plant,
            k: self.k,
            meas: &self.meas,
            prev_meas_q: &self.prev_meas_q,
        })
    }

    /// Metrics of the steps taken so far.
    pub fn metrics(&self) -> EpisodeMetrics {
        self.task.metrics.finish(1.0 / self.plant.control_period())
    }

    /// The reference trajectory.
    pub fn reference(&self) -> &Reference {
        &self.task.reference
    }

    /// Reference sample for the current time.
    pub fn current_reference(&self) -> &RefPoint {
        self.task.reference.at(self.k)
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.task.scenario
    }
}
