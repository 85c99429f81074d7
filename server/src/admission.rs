//! Admission control: every cost a scenario can ask for is bounded on arrival, before it
//! is spent (see `protocol/WIRE.md`, "Scenarios"). The checks run in the order WIRE.md's
//! "Which error wins" lists: the text's size, its parse, the parsed scenario's declared
//! costs, the episode's construction, the built plant's substeps.

use crate::reply::{error_reply, task_error};
use crate::scenario::parse_scenario;
use excavator_env::task::{Episode, Observation, Scenario, TaskError};
use excavator_protocol::{ErrorKind, ErrorReply};

/// The control period of every served session, s. Fixed, so that the spec's `dt` holds
/// for every session and a scenario cannot buy a cost per simulated second (1 ns: 10^7
/// control steps per second of episode) or per step (10,000 s: one step of millions of
/// substeps) that the other bounds would have to catch.
pub const CONTROL_PERIOD_S: f64 = 0.01;

/// Why a served scenario's `plant.integrator.control_period_s` is [`CONTROL_PERIOD_S`]:
/// the source of its range in the spec (`crate::ranges`) and the end of its refusal.
pub(crate) fn control_period_why() -> String {
    format!("served sessions run at the fixed {CONTROL_PERIOD_S} s control period (the spec's dt)")
}

/// The episode-length bound's source, in the spec and its refusal.
pub(crate) const EPISODE_WHY: &str =
    "must be at most admission.max_episode_s: a served episode's length bounds its steps and its memory";

/// The substep bound's source, in the spec and its refusal.
pub(crate) const SUBSTEPS_WHY: &str =
    "admission.max_substeps: the most plant substeps a served control period may take";

/// The angle noise's bound against the joint ranges, in the spec and its refusal.
pub(crate) const NOISE_WHY: &str =
    "at most 5 % of the narrowest joint range / 3: three standard deviations of the resolver noise within 5 % of the narrowest joint range, so that a noisy angle stays inside its stroke range";

/// The largest `angle_noise_rad` of a plant whose narrowest joint range is `narrowest`
/// rad ([`NOISE_WHY`]), rad.
pub(crate) fn noise_bound(narrowest: f64) -> f64 {
    0.05 * narrowest / 3.0
}

/// The narrowest joint range of `plant`, rad.
pub(crate) fn narrowest_joint_range(plant: &excavator_env::Plant) -> f64 {
    (0..3)
        .map(|i| {
            let [lo, hi] = plant.linkage().joint_range(i);
            hi - lo
        })
        .fold(f64::INFINITY, f64::min)
}

/// Bounds on what one scenario may cost, checked when a session is created or reset,
/// before the episode is built.
#[derive(Debug, Clone, PartialEq)]
pub struct AdmissionLimits {
    /// Longest `scenario_json`, bytes. Default 65,536 (a full scenario with every plant
    /// parameter written out is about 6 KB).
    pub max_scenario_bytes: usize,
    /// Longest scenario name, bytes (it is stored and echoed in every reset reply and
    /// session list). Default 128.
    pub max_name_bytes: usize,
    /// Longest episode, line duration plus settle time, s. Default 30 (the paper's lines
    /// take 8 s plus 1 s settle). This bounds the steps of an episode (3,000 at 10 ms)
    /// and so a session's memory: the reference holds one 184-byte point per step and
    /// the metrics one `f64` per step.
    pub max_episode_s: f64,
    /// Most plant substeps per control period, whether the plant chose them from its
    /// stiffest mode (`Plant::worst_case_substeps`) or the scenario set
    /// `plant.integrator.substeps`. Default 200 (the default plant's ceiling is 43; it takes
    /// ~7 on average): bounds the cost of a step at about 5x the default's ceiling. It is what bounds stiffness (bulk
    /// modulus, soil and end-stop stiffness, ...) without naming each parameter.
    pub max_substeps: u32,
}

impl Default for AdmissionLimits {
    fn default() -> Self {
        Self {
            max_scenario_bytes: 64 << 10,
            max_name_bytes: 128,
            max_episode_s: 30.0,
            max_substeps: 200,
        }
    }
}

impl AdmissionLimits {
    /// Checks what can be checked from the text alone: its size.
    pub(crate) fn check_text(&self, text: &str) -> Result<(), ErrorReply> {
        if text.len() > self.max_scenario_bytes {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!(
                    "scenario of {} bytes exceeds the {}-byte limit",
                    text.len(),
                    self.max_scenario_bytes
                ),
            ));
        }
        Ok(())
    }

    /// Checks a parsed scenario's declared costs, then every field against its declared
    /// range ([`Episode::validate_scenario`]), before its episode is built.
    pub(crate) fn check_scenario(&self, sc: &Scenario) -> Result<(), ErrorReply> {
        if sc.name.len() > self.max_name_bytes {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!(
                    "scenario name of {} bytes exceeds the {}-byte limit",
                    sc.name.len(),
                    self.max_name_bytes
                ),
            ));
        }
        let dt = sc.plant.integrator.control_period_s;
        if dt != CONTROL_PERIOD_S {
            return Err(error_reply(
                ErrorKind::InvalidScenario,
                format!(
                    "plant.integrator.control_period_s = {dt} s: {}",
                    control_period_why()
                ),
            ));
        }
        let len = sc.line.duration_s + sc.settle_s;
        if !(len.is_finite() && len <= self.max_episode_s) {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!(
                    "episode of {len} s (line.duration_s {} + settle_s {}) exceeds the {} s limit ({EPISODE_WHY})",
                    sc.line.duration_s, sc.settle_s, self.max_episode_s
                ),
            ));
        }
        if sc.plant.integrator.substeps > self.max_substeps {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!(
                    "plant.integrator.substeps = {} exceeds the limit of {} ({SUBSTEPS_WHY})",
                    sc.plant.integrator.substeps, self.max_substeps
                ),
            ));
        }
        // Every field against its declared range, before anything is built.
        Episode::validate_scenario(sc).map_err(task_error)?;
        Ok(())
    }

    /// Checks the built episode's plant (its substeps follow from every stiffness,
    /// randomised with the seed).
    ///
    /// Before the substeps, the derived quantities the numerics rest on: every stiffness
    /// of the substep rule's bound finite and positive (a NaN bound would give one
    /// substep), the front's mass finite and its joint mass matrix (with the base free,
    /// the coupled mass matrix of base and front) positive definite at the start, and the
    /// resolver noise small against the joint ranges (a noisy angle beyond a stroke end
    /// has no piston position).
    pub(crate) fn check_episode(&self, e: &Episode) -> Result<(), ErrorReply> {
        let plant = e.plant();
        let invalid = |m: String| Err(error_reply(ErrorKind::InvalidScenario, m));
        for (mode, lam) in plant.stiffness_report() {
            if !(lam.is_finite() && lam >= 0.0) {
                return invalid(format!("the plant's stiffness bound of the mode \"{mode}\" is {lam} 1/s, not a finite rate: a parameter of the scenario's plant leaves the model's physical range"));
            }
        }
        let mass = plant.front().total_mass();
        let q = plant.state().mech.q;
        let m = plant.front().joint_mass_matrix(&q);
        let mut definite = m.iter().all(|v| v.is_finite()) && m.cholesky().is_some();
        // With the base free: the coupled mass matrix of base and front.
        if let Some(base) = plant.base() {
            let pitch = plant.state().base.pitch_rad;
            let m = plant.front().coupled_mass_matrix(base, &q, pitch);
            definite &= m.iter().all(|v| v.is_finite()) && m.cholesky().is_some();
        }
        if !(mass.is_finite() && mass > 0.0 && definite) {
            return invalid(format!("the front's mass ({mass} kg) or its joint mass matrix at the start posture is not physical (finite, positive definite): check plant.mechanics"));
        }
        let sigma = plant.params().sensors.angle_noise_rad;
        let narrowest = narrowest_joint_range(plant);
        let bound = noise_bound(narrowest);
        // Not `sigma > bound`: a NaN is refused too.
        let within = sigma <= bound;
        if !within {
            return invalid(format!("angle_noise_rad = {sigma} rad: must be at most {bound} rad for this plant's narrowest joint range of {narrowest:.4} rad ({NOISE_WHY})"));
        }
        let n = plant.substep_ceiling();
        if n > self.max_substeps {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!("the plant needs {n} substeps per control period for a stable integration (its stiffest mode), more than the limit of {}: lower the stiffness (e.g. hydraulics bulk modulus)", self.max_substeps),
            ));
        }
        Ok(())
    }

    /// Parses and admits `text`.
    pub(crate) fn scenario(&self, text: &str) -> Result<Scenario, ErrorReply> {
        self.check_text(text)?;
        let sc = parse_scenario(text)?;
        self.check_scenario(&sc)?;
        Ok(sc)
    }

    /// Builds an admitted episode.
    pub(crate) fn episode(
        &self,
        sc: Scenario,
        seed: u64,
    ) -> Result<(Episode, Observation), ErrorReply> {
        self.check_scenario(&sc)?;
        // A non-finite first observation is the scenario's fault: no episode, refused.
        let (e, obs) = Episode::new(sc, seed).map_err(|e| match e {
            TaskError::NonFinite(_) => error_reply(ErrorKind::InvalidScenario, e.to_string()),
            other => task_error(other),
        })?;
        self.check_episode(&e)?;
        Ok((e, obs))
    }
}
