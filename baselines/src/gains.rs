//! Gains and compensator settings (the paper's eq. 30 parameters), with documented
//! defaults from one tuning procedure.
//!
//! Tuning procedure (one procedure, the same values for every scenario; nothing is tuned
//! per incline, contact or soil): `cargo run --release -p excavator-baselines --example
//! tune` repeats it. It runs on the training runs only ([`crate::eval::training_runs`]:
//! free-space lines at -20, -10, +10 and +20 deg and the training cuts, 5 and 15 cm into
//! loose sand and gravel; each with the nominal machine and on 8 randomised training
//! machines, [`crate::eval::training_ranges`], episode seeds 1001-1008). The paper's grid,
//! its robustness variations, the held-out set, the validation cuts and the judging seeds
//! of `excavator eval --seeds` (1 to 1000) are for evaluation only. A controller's
//! objective counts the worst case: its mean RMS vertical error over the 72 runs plus a
//! quarter of its worst max |error| over them. A gain shared by several controllers is
//! tuned on the sum of their objectives, so that no controller is favoured:
//! 1. `M_bar` and `omega` (critically damped, `zeta = 1`) by grid search with TDC (the
//!    desired error dynamics, identical for all three controllers as in the paper):
//!    `M_bar` 0.002-0.008, `omega` 6-16 1/s; chosen 0.005 and 8 1/s;
//! 2. `lambda = omega`, derived, not tuned: with `zeta = 1` the desired error polynomial
//!    is `(p + omega)^2`, so the PD surface `s = e' + omega e` satisfies
//!    `s' + omega s = e'' + Kv e' + Kp e`; both sliding surfaces then encode the same
//!    desired error dynamics (ISS: `s' = e'' + Kv e' + Kp e`);
//! 3. `Kw` and `phi` (the paper: "the switching gain of the TDCSA using an ISS is
//!    identical with that of the TDCSA using a PDSS") on the sum of the TDCSA-PDSS and
//!    TDCSA-ISS objectives, with the ISS integral under conditional integration
//!    ([`Gains::iss_conditional_integration`]): `Kw` 2e-5-5e-4, `phi` 0.05-1 m/s; chosen
//!    5e-5 and 0.05 m/s;
//! 4. the time-lag boost and its decay (compensators shared by all three) on the sum of
//!    the TDC, TDCSA-PDSS and TDCSA-ISS objectives: chosen 0.05 and 1 s.
//!
//! What the procedure found (its printout is in docs/task.md):
//! - With the class's EPPR and spool hysteresis (on by default since this tuning), the
//!   earlier gains (`M_bar` 0.003, `omega` 16, `Kw` 5e-4, `phi` 0.15, tuned on nominal
//!   machines without hysteresis) leave the training runs above 6 cm (TDC: 69 of 72,
//!   worst 44.7 cm): the pilot chain's play turns a stiff, fast loop into a limit cycle. A larger `M_bar` and half the
//!   bandwidth hold it.
//! - Step 3's objective is flat in `Kw` below 5e-4 (5.62-5.96 cm over the grid, within the
//!   spread the draws of the 8 machines give) and rises above it: the switching term, an
//!   integrator with gain `Kw / L` through the TDE's `u(t - L)`, adds hunting against the
//!   hysteresis. With `Kw` this small the three controllers differ little, and the paper's
//!   orderings between them are not reproduced (docs/results.md).
//! - Step 3's first run (`Kw` 1e-4-1.5e-3, `phi` 0.02-0.3) put the optimum on the grid's
//!   edge (1e-4, 0.3); the grid was moved to the one above, as the procedure's rule says.
//! - The valid range: on the heavy corners of the machine (front mass x1.2, 500 kg
//!   payload) with the bulk modulus x0.7, no (`M_bar`, `omega`) of step 1's grid holds
//!   6 cm with TDC (the best, 0.005 and 6 1/s, 6.35 cm; `examples/valid_range.rs grid`):
//!   a larger `M_bar` or `omega` sets the soft oil column oscillating, a smaller one
//!   leaves the hysteresis's error. With the bulk modulus x0.75 the tuned gains hold
//!   (TDCSA-ISS 5.80 cm on those corners). The judging preset of `eval --seeds`
//!   ([`crate::eval::machine_ranges`]) therefore varies the bulk modulus +/-25 %.
//!
//! The dead zone is the valve overlap plus the stroke the open-centre bypass needs before
//! the pump pressure lifts a typical load (0.33). Gravel (surface-line) runs are not used
//! for tuning.
//!
//! Scale note: because the valve makes the plant velocity-like, the TDE's `u(t - L)`
//! carries every previous switching term forward, so `Kw sat(s / phi)` acts as an
//! integrator with gain `Kw / L`. With the tuned `phi` = 0.05 m/s,
//! `Kw / (M_bar phi)` = 0.2 1/s.

use serde::{Deserialize, Serialize};

/// Gains of TDC / TDCSA in piston-displacement space, per link (boom, arm, bucket).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    /// `M_bar`: constant diagonal inertia estimate mapping piston acceleration to command,
    /// s^2/m (command units per m/s^2).
    pub m_bar: [f64; 3],
    /// Damping ratio of the desired error dynamics, 1.
    pub zeta: [f64; 3],
    /// Natural frequency of the desired error dynamics, rad/s.
    pub omega: [f64; 3],
    /// Switching gain `Kw`, command units. Default 5e-5 from step 3 of the tuning
    /// procedure.
    pub kw: [f64; 3],
    /// Boundary-layer thickness `phi` of the sliding variable, m/s. Default 0.05 from
    /// step 3 of the tuning procedure.
    pub phi: [f64; 3],
    /// Slope `lambda` of the PD-type sliding surface `s = e' + lambda e`, 1/s. Default 8,
    /// equal to `omega` (step 2 of the tuning procedure: the PD surface is then a factor of
    /// the desired error dynamics); set it again if `omega` or `zeta` change.
    pub lambda: [f64; 3],
    /// Conditional integration (anti-windup) of the ISS integral, see
    /// [`crate::tdcsa_iss`]: hold `int e dt` while `|s| >= phi` and `s e > 0`. Default
    /// true (standard practice for integral action behind a saturating term; not in the
    /// paper, which does not say how its integral is implemented). TDC and TDCSA-PDSS have
    /// no integral term and ignore it.
    pub iss_conditional_integration: bool,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            m_bar: [0.005; 3],
            zeta: [1.0; 3],
            omega: [8.0; 3],
            kw: [0.00005; 3],
            phi: [0.05; 3],
            lambda: [8.0; 3],
            iss_conditional_integration: true,
        }
    }
}

impl Gains {
    /// `Kv = 2 zeta omega`, 1/s.
    pub fn kv(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| 2.0 * self.zeta[i] * self.omega[i])
    }
    /// `Kp = omega^2`, 1/s^2.
    pub fn kp(&self) -> [f64; 3] {
        self.omega.map(|w| w * w)
    }
}

/// Dead-zone (`u_comp1`, eq. 25) and time-lag (`u_comp2`, Fig. 7) compensators.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompensatorConfig {
    /// Apply `u_comp1`.
    pub dead_zone_on: bool,
    /// Dead zone per valve, command units. Default 0.33: the spool overlap (0.30) plus
    /// the extra stroke the open-centre bypass needs before the pump pressure lifts a
    /// typical load.
    pub dead_zone: [f64; 3],
    /// The dead-zone inverse is `d sat(u_law / eps)`: this `eps`, command units. Default
    /// 0.005 (a hard sign would make the valve chatter across the overlap).
    pub dead_zone_smoothing: f64,
    /// Apply `u_comp2`.
    pub time_lag_on: bool,
    /// Time-lag boost per valve (boom and arm only in the paper), command units, added in
    /// the direction of the reference motion until the link moves. Default 0.05, 0.05, 0.
    pub time_lag_boost: [f64; 3],
    /// Piston travel that counts as "the link has started to move", m. Default 2 mm.
    pub motion_threshold_m: f64,
    /// Time constant of the boost's decay once the link moves, s. Default 1.0 ("decreased
    /// slowly to zero").
    pub decay_s: f64,
}

impl Default for CompensatorConfig {
    fn default() -> Self {
        Self {
            dead_zone_on: true,
            dead_zone: [0.33; 3],
            dead_zone_smoothing: 0.005,
            time_lag_on: true,
            time_lag_boost: [0.05, 0.05, 0.0],
            motion_threshold_m: 0.002,
            decay_s: 1.0,
        }
    }
}

/// PID gains (a plain reference controller), per link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidGains {
    /// Proportional gain, 1/m.
    pub kp: [f64; 3],
    /// Integral gain, 1/(m s).
    pub ki: [f64; 3],
    /// Derivative gain, s/m.
    pub kd: [f64; 3],
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            kp: [8.0; 3],
            ki: [4.0; 3],
            kd: [0.0; 3],
        }
    }
}

/// Everything a baseline needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct BaselineConfig {
    /// TDC / TDCSA gains.
    pub gains: Gains,
    /// Compensators.
    pub compensators: CompensatorConfig,
    /// PID gains.
    pub pid: PidGains,
}

/// A configuration that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Unreadable or malformed file.
    #[error("controller config {path}: {message}")]
    File {
        /// Path.
        path: String,
        /// Parser message (names the field).
        message: String,
    },
    /// A gain outside its range.
    #[error("controller config `{field}` = {value}: {reason}")]
    Field {
        /// Field.
        field: String,
        /// Value.
        value: f64,
        /// Constraint.
        reason: &'static str,
    },
}

impl BaselineConfig {
    /// Reads a JSON (`.json`) or TOML file; missing fields default; validated.
    pub fn from_file(path: &std::path::Path) -> Result<Self, ConfigError> {
        let c: Self = excavator_env::config_file::read(path).map_err(|e| ConfigError::File {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Checks every gain: finite, positive where a division or stability needs it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let g = &self.gains;
        let check = |name: &str, v: &[f64; 3], strictly: bool| -> Result<(), ConfigError> {
            for (i, &x) in v.iter().enumerate() {
                let ok = x.is_finite() && if strictly { x > 0.0 } else { x >= 0.0 };
                if !ok {
                    return Err(ConfigError::Field {
                        field: format!("{name}[{i}]"),
                        value: x,
                        reason: if strictly {
                            "must be finite and > 0"
                        } else {
                            "must be finite and >= 0"
                        },
                    });
                }
            }
            Ok(())
        };
        check("gains.m_bar", &g.m_bar, true)?;
        check("gains.zeta", &g.zeta, true)?;
        check("gains.omega", &g.omega, true)?;
        check("gains.kw", &g.kw, false)?;
        check("gains.phi", &g.phi, true)?;
        check("gains.lambda", &g.lambda, true)?;
        let c = &self.compensators;
        check("compensators.dead_zone", &c.dead_zone, false)?;
        check("compensators.time_lag_boost", &c.time_lag_boost, false)?;
        check(
            "compensators.dead_zone_smoothing",
            &[c.dead_zone_smoothing; 3],
            true,
        )?;
        check(
            "compensators.motion_threshold_m",
            &[c.motion_threshold_m; 3],
            true,
        )?;
        check("compensators.decay_s", &[c.decay_s; 3], true)?;
        check("pid.kp", &self.pid.kp, false)?;
        check("pid.ki", &self.pid.ki, false)?;
        check("pid.kd", &self.pid.kd, false)?;
        Ok(())
    }
}
