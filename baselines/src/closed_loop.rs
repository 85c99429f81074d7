//! The closed loop, written once: an episode, a controller, and an optional residual
//! action on top of it. `excavator eval` (through [`crate::eval::run_episode`]) and the
//! server's sessions both step this type, so what is evaluated is what is served.
//!
//! Residual actions (three values in [-1, 1]) come in two kinds, [`Residual`]:
//!
//! - [`Residual::Reference`] (the default, a learned reference adjustment in the spirit of
//!   EfficientTrack, arXiv 2509.17387): the action shifts the path that the controller
//!   tracks. Element 0 moves the reference tooth tip along the task line's normal (up out of
//!   the soil is positive), element 1 along the line (positive = ahead, in the direction of
//!   motion), element 2 turns the bucket's attack angle (counter-clockwise positive). An
//!   action of +/-1 is `tip_normal_m`, `tip_tangent_m` and `attack_rad`: by default 2 cm,
//!   2 cm and 0.5 deg, an offset the baseline absorbs like any small reference error (see
//!   `tests/closed_loop.rs`: uniform random actions over whole episodes stay within 3 cm
//!   RMS; worst 1.7 cm). The sizes were set on the retuned plant, where 3 cm,
//!   3 cm and 2 deg took random actions to 3.4 cm RMS at -30 deg and white noise on the
//!   attack angle alone (1.5 deg) to 4.5 cm at 0 deg: the bucket cannot follow a reference
//!   that jumps its pin by l3 * dphi each period, so the attack channel got the least. The offset maps to piston references through the first-order (Jacobian)
//!   kinematics at the reference posture; over 2 cm on 5.7 and 2.9 m links its
//!   second-order error is below 0.2 mm. The feedforward `l_d'`, `l_d''` stay those of the
//!   unshifted path.
//! - [`Residual::Command`]: `scale * action` is added to the controller's valve command and
//!   clipped to [-1, 1] (the first residual mode; `scale` 0.2 made an action of 0.01 an
//!   acceleration demand of about 0.25 m/s^2 through TDC's `M_bar` = 0.008, so exploration
//!   noise wrecked the tracking). The controller is told the applied command
//!   ([`Controller::applied`]) so that its time-delay estimate does not cancel the residual.
//!
//! A zero action reproduces the controller alone bit for bit in both kinds.

use crate::{ControlInput, Controller, Diagnostics};
use excavator_env::task::{Episode, Observation, Scenario, StepResult, TaskError};
use excavator_env::{Command, Plant};
use serde::{Deserialize, Serialize};

/// How a residual action acts on the loop; the physical size of an action of +/-1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Residual {
    /// Shift the tracked reference: tip along the line's normal and along the line, and
    /// the attack angle.
    Reference {
        /// Tip offset along the line's normal for an action of 1, m. Default 0.02.
        tip_normal_m: f64,
        /// Tip offset along the line (direction of motion) for an action of 1, m. Default
        /// 0.02.
        tip_tangent_m: f64,
        /// Attack-angle offset for an action of 1, rad. Default 0.5 deg.
        attack_rad: f64,
    },
    /// Add `scale * action` to the valve command.
    Command {
        /// Command units per unit action, 1.
        scale: f64,
    },
}

impl Default for Residual {
    fn default() -> Self {
        Self::Reference {
            tip_normal_m: 0.02,
            tip_tangent_m: 0.02,
            attack_rad: 0.5f64.to_radians(),
        }
    }
}

impl Residual {
    /// Checks the sizes: finite, >= 0; the reference offsets at most 0.1 m and 10 deg,
    /// the command scale at most 1.
    pub fn validate(&self) -> Result<(), String> {
        let check = |name: &str, v: f64, max: f64| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(format!("residual.{name} = {v} must be in [0, {max}]"))
            }
        };
        match *self {
            Self::Reference {
                tip_normal_m,
                tip_tangent_m,
                attack_rad,
            } => {
                check("tip_normal_m", tip_normal_m, 0.1)?;
                check("tip_tangent_m", tip_tangent_m, 0.1)?;
                check("attack_rad", attack_rad, 10f64.to_radians())
            }
            Self::Command { scale } => check("scale", scale, 1.0),
        }
    }

    /// What an action of -1 and +1 means, per element: name, unit, and the physical value
    /// at -1 and +1 (the server's spec carries this).
    pub fn layout(&self) -> [(&'static str, &'static str, f64, f64); 3] {
        match *self {
            Self::Reference {
                tip_normal_m: n,
                tip_tangent_m: t,
                attack_rad: a,
            } => [
                (
                    "tip_normal_offset",
                    "m (reference tip along the line's normal, + = up out of the surface)",
                    -n,
                    n,
                ),
                (
                    "tip_tangent_offset",
                    "m (reference tip along the line, + = ahead in the direction of motion)",
                    -t,
                    t,
                ),
                (
                    "attack_offset",
                    "rad (reference attack angle, + = counter-clockwise)",
                    -a,
                    a,
                ),
            ],
            Self::Command { scale: s } => [
                (
                    "u_boom_residual",
                    "1 (added to the boom valve command)",
                    -s,
                    s,
                ),
                (
                    "u_arm_residual",
                    "1 (added to the arm valve command)",
                    -s,
                    s,
                ),
                (
                    "u_bucket_residual",
                    "1 (added to the bucket valve command)",
                    -s,
                    s,
                ),
            ],
        }
    }
}

/// One step of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStep {
    /// The episode's step.
    pub result: StepResult,
    /// The valve command applied.
    pub command: [f64; 3],
    /// The controller's diagnostics (default without a controller).
    pub diag: Diagnostics,
}

/// An episode driven by a controller (with an optional residual action), or directly by
/// valve commands when there is no controller.
pub struct ClosedLoop {
    episode: Episode,
    controller: Option<Box<dyn Controller>>,
    residual: Residual,
}

impl ClosedLoop {
    /// A new loop: the episode of `scenario` with `seed`, and its first observation. With
    /// `controller` = `None` actions are valve commands.
    pub fn new(
        scenario: Scenario,
        seed: u64,
        controller: Option<Box<dyn Controller>>,
        residual: Residual,
    ) -> Result<(Self, Observation), TaskError> {
        let (episode, obs) = Episode::new(scenario, seed)?;
        Ok((Self::with_episode(episode, controller, residual), obs))
    }

    /// A loop over an episode already built (the server admits an episode's costs before
    /// it runs it); the controller starts afresh.
    pub fn with_episode(
        episode: Episode,
        mut controller: Option<Box<dyn Controller>>,
        residual: Residual,
    ) -> Self {
        if let Some(c) = &mut controller {
            c.reset();
        }
        Self {
            episode,
            controller,
            residual,
        }
    }

    /// Replaces the episode with one already built; the controller forgets the old one.
    pub fn set_episode(&mut self, episode: Episode) {
        self.episode = episode;
        if let Some(c) = &mut self.controller {
            c.reset();
        }
    }

    /// A new episode (seed, and a new scenario if given); the controller forgets the old
    /// one. On error nothing changes.
    pub fn reset(
        &mut self,
        seed: u64,
        scenario: Option<Scenario>,
    ) -> Result<Observation, TaskError> {
        let obs = self.episode.reset(seed, scenario)?;
        if let Some(c) = &mut self.controller {
            c.reset();
        }
        Ok(obs)
    }

    /// One control period. With a controller `action` is the residual (zero: the
    /// controller alone, bit for bit), else the valve command. A wrong length, a
    /// non-finite or out-of-range element, or an ended episode is an error and changes
    /// nothing. A non-finite value inside the step (the controller's command, the plant,
    /// sensing, reward, observation) is [`TaskError::NonFinite`] naming its stage, and
    /// the episode is over.
    pub fn step(&mut self, action: &[f64]) -> Result<LoopStep, TaskError> {
        if action.len() != 3 {
            return Err(TaskError::ActionLength {
                expected: 3,
                got: action.len(),
            });
        }
        let a = [action[0], action[1], action[2]];
        let command = Command::new(a)?;
        if self.episode.ended() {
            return Err(TaskError::EpisodeOver);
        }
        let Some(c) = &mut self.controller else {
            let result = self.episode.step_command(&command)?;
            return Ok(LoopStep {
                result,
                command: a,
                diag: Diagnostics::default(),
            });
        };
        let ep = &self.episode;
        let r = *ep.current_reference();
        let dt = ep.plant().control_period();
        let mut input = ControlInput {
            t: ep.steps() as f64 * dt,
            l: ep.measurement().piston,
            l_d: r.l,
            ld_d: r.ld,
            ldd_d: r.ldd,
        };
        let out = match self.residual {
            Residual::Reference {
                tip_normal_m,
                tip_tangent_m,
                attack_rad,
            } => {
                // No shortcut for a zero action: it takes this same path, and the zero
                // shift reproduces the controller alone bit for bit (tests/closed_loop.rs).
                let rf = ep.reference();
                let (n, d) = (rf.normal, rf.direction);
                let tip = [
                    a[0] * tip_normal_m * n[0] + a[1] * tip_tangent_m * d[0],
                    a[0] * tip_normal_m * n[1] + a[1] * tip_tangent_m * d[1],
                ];
                input.l_d =
                    shifted_pistons(ep.plant(), &r, rf.bucket_angle, tip, a[2] * attack_rad);
                c.update(&input)
            }
            Residual::Command { scale } => {
                let mut out = c.update(&input);
                out.u = [0, 1, 2].map(|i| (out.u[i] + scale * a[i]).clamp(-1.0, 1.0));
                // The time-delay estimate uses the applied command, so the residual acts on
                // the plant instead of being cancelled at the next step.
                c.applied(out.u);
                out
            }
        };
        // The controller's own output is no action of the client's: a non-finite command
        // ends the episode as the controller's failure, not as a `NonFinite` action.
        if let Some(i) = out.u.iter().position(|v| !v.is_finite()) {
            let what = format!(
                "{} command for {} = {}",
                c.name(),
                excavator_env::params::LINK_NAMES[i],
                out.u[i]
            );
            return Err(self
                .episode
                .end_non_finite(excavator_env::error::Stage::Controller, what)
                .into());
        }
        let result = self.episode.step(&out.u)?;
        Ok(LoopStep {
            result,
            command: out.u,
            diag: out.diag,
        })
    }

    /// The episode.
    pub fn episode(&self) -> &Episode {
        &self.episode
    }

    /// The controller's name, if there is one.
    pub fn controller_name(&self) -> Option<&'static str> {
        self.controller.as_ref().map(|c| c.name())
    }

    /// The residual's kind and size.
    pub fn residual(&self) -> Residual {
        self.residual
    }
}

/// Piston references for the reference point `r` with its tip moved by `dtip` (m) and its
/// bucket-line angle turned by `dphi` (rad), to first order: the bucket pin moves by
/// `dtip + l3 dphi (sin phi3, -cos phi3)`; boom and arm angles from the two-link pin
/// kinematics (the reference's own Jacobian), the bucket angle `q3 = phi2 - phi3`, and
/// each piston by its moment arm `dl/dq`.
fn shifted_pistons(
    plant: &Plant,
    r: &excavator_env::task::RefPoint,
    phi3: f64,
    dtip: [f64; 2],
    dphi: f64,
) -> [f64; 3] {
    let [l1, l2, l3] = plant.front().lengths();
    let (s3, c3) = phi3.sin_cos();
    let dpin = [dtip[0] + l3 * dphi * s3, dtip[1] - l3 * dphi * c3];
    let (p1, p2) = (r.q[0], r.q[0] - r.q[1]);
    let (s1, c1) = p1.sin_cos();
    let (s2, c2) = p2.sin_cos();
    let m = [[-l1 * s1, -l2 * s2], [l1 * c1, l2 * c2]];
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    // Feasible references keep det well away from 0 (Reference::new checks it).
    let w1 = (dpin[0] * m[1][1] - m[0][1] * dpin[1]) / det;
    let w2 = (m[0][0] * dpin[1] - m[1][0] * dpin[0]) / det;
    let dq = [w1, w1 - w2, w2 - dphi];
    let mut l = r.l;
    for (i, li) in l.iter_mut().enumerate() {
        let j = plant.linkage().piston_geom(i, r.q[i]).map_or(0.0, |g| g.1);
        *li += j * dq[i];
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ControlOutput;
    use excavator_env::error::Stage;

    /// A controller whose command turns NaN at its third update.
    struct FailsAtThird(u32);

    impl Controller for FailsAtThird {
        fn name(&self) -> &'static str {
            "fails-at-third"
        }
        fn reset(&mut self) {
            self.0 = 0;
        }
        fn update(&mut self, _input: &ControlInput) -> ControlOutput {
            self.0 += 1;
            let v = if self.0 >= 3 { f64::NAN } else { 0.0 };
            ControlOutput {
                u: [0.0, v, 0.0],
                ..ControlOutput::default()
            }
        }
    }

    #[test]
    fn a_non_finite_controller_command_ends_the_episode_as_the_controllers_failure() {
        for residual in [Residual::default(), Residual::Command { scale: 0.2 }] {
            let (mut lp, _) = ClosedLoop::new(
                Scenario::default(),
                0,
                Some(Box::new(FailsAtThird(0))),
                residual,
            )
            .unwrap();
            lp.step(&[0.0; 3]).unwrap();
            lp.step(&[0.0; 3]).unwrap();
            match lp.step(&[0.0; 3]) {
                Err(TaskError::NonFinite(e)) => {
                    assert_eq!(e.stage, Stage::Controller);
                    assert!(e.what.contains("fails-at-third command for arm = NaN"));
                }
                other => panic!("{residual:?}: {other:?}"),
            }
            // The episode is over; a zero action is no client error.
            assert_eq!(lp.step(&[0.0; 3]), Err(TaskError::EpisodeOver));
            assert!(lp.episode().ended());
        }
    }
}
