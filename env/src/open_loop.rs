//! Open-loop figures of the plant that the parameters are identified against and the
//! tests check: stop-to-stop cycle times, the start lag, the pump rest pressure.

use crate::error::{ParamError, StepError};
use crate::params::PlantParams;
use crate::plant::Plant;
use thiserror::Error;

/// Why an open-loop figure could not be measured.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum OpenLoopError {
    /// The parameters or the start posture were rejected.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The plant diverged.
    #[error(transparent)]
    Step(#[from] StepError),
    /// The piston did not reach the other end within the time allowed.
    #[error("{link} did not reach the other end of its stroke within {seconds} s")]
    NotReached {
        /// Link name.
        link: &'static str,
        /// Time allowed, s.
        seconds: f64,
    },
}

/// Fraction of the stroke that counts as arrived at the other end stop (the last 1 %,
/// 11-15 mm, is where real cylinders' cushions act; they are not modelled).
pub const ARRIVED_FRACTION: f64 = 0.99;

/// Stop-to-stop cycle time of `link`, s: the piston starts at rest at the end of its
/// stroke opposite to the motion (retracted to extend, extended to retract), the other
/// joints at [`Plant::DEFAULT_POSTURE_DEG`], under gravity and no soil; the command steps
/// to full (+1 to extend: boom up, arm in, bucket curl; -1 to retract) at t = 0, and
/// the time is when the piston has covered [`ARRIVED_FRACTION`] of its stroke, the start
/// lag included (as a stopwatch from lever to stop, the CAT and Hyundai cylinder-speed
/// checks).
pub fn cycle_time(params: &PlantParams, link: usize, extend: bool) -> Result<f64, OpenLoopError> {
    let mut p = params.clone();
    p.soil = None;
    let mut plant = Plant::new(p)?;
    let stroke = plant.linkage().stroke(link);
    let mut posture = Plant::DEFAULT_POSTURE_DEG.map(f64::to_radians);
    posture[link] = plant
        .linkage()
        .joint_angle(link, if extend { 0.0 } else { stroke });
    plant.reset(posture)?;
    let mut u = [0.0; 3];
    u[link] = if extend { 1.0 } else { -1.0 };
    let limit = 20.0;
    let n = (limit / plant.control_period()).round() as usize;
    for _ in 0..n {
        plant.step(&u)?;
        let l = plant.outputs(&u).piston[link];
        let covered = if extend { l / stroke } else { 1.0 - l / stroke };
        if covered >= ARRIVED_FRACTION {
            return Ok(plant.state().time_s);
        }
    }
    Err(OpenLoopError::NotReached {
        link: crate::params::LINK_NAMES[link],
        seconds: limit,
    })
}

/// Simulated time after which `excavator bench plant`'s command mix restarts from the
/// default posture (so the front stays inside its strokes), s.
pub const BENCH_RESTART_S: f64 = 10.0;

/// `excavator bench plant`'s command mix at time `t` since the last restart: sines of 6,
/// 5 and 3 s on boom, arm and bucket at 0.9, 0.8 and 0.7 of full command. One definition
/// for the benchmark, the plant example and the cost guard, so that they run the same
/// steps.
pub fn bench_command(t: f64) -> [f64; 3] {
    let w = std::f64::consts::TAU;
    [
        0.9 * (w * t / 6.0).sin(),
        0.8 * (w * t / 5.0).sin(),
        0.7 * (w * t / 3.0).sin(),
    ]
}

/// Runs `steps` control steps of [`bench_command`] on `plant`, restarting from
/// [`Plant::DEFAULT_POSTURE_DEG`] every [`BENCH_RESTART_S`]; the number of restarts.
pub fn run_bench_mix(plant: &mut Plant, steps: u64) -> Result<u64, OpenLoopError> {
    let dt = plant.control_period();
    let per_restart = (BENCH_RESTART_S / dt) as u64;
    let posture = Plant::DEFAULT_POSTURE_DEG.map(f64::to_radians);
    let mut restarts = 0;
    for k in 0..steps {
        if k % per_restart == 0 && k > 0 {
            plant.reset(posture)?;
            restarts += 1;
        }
        plant.step(&bench_command((k % per_restart) as f64 * dt))?;
    }
    Ok(restarts)
}
