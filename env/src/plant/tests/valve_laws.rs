//! The oracle's own transcription of the holding valves' and the hysteresis' laws
//! (the production code: [`crate::hydraulics::play`], [`crate::hydraulics::HoldingShape`],
//! the pilot and valve stages), written plainly from their formulas.

use crate::params::topology::{Chamber, EXTEND};
use crate::params::{CircuitVariant, HoldingValveParams, PlantParams};
use crate::plant::index::{HOLDING_VALVE, PILOT_PRESSURE};
use crate::plant::N_STATES;

/// Which chamber a holding valve guards.
#[derive(Clone, Copy, PartialEq)]
pub enum Side {
    /// Head side (port A).
    Head,
    /// Rod side (port B).
    Rod,
}

impl Side {
    /// The topology's name of the chamber.
    fn chamber(self) -> Chamber {
        match self {
            Side::Head => Chamber::Head,
            Side::Rod => Chamber::Rod,
        }
    }
}

/// The holding valve on link `i`'s `side` with its state slot, if the circuit's topology
/// has one there (the production circuit's boom head and arm rod) and it is switched on.
fn valve(p: &PlantParams, i: usize, side: Side) -> Option<(&HoldingValveParams, usize)> {
    let t = p.hydraulics.circuit.topology();
    let k = t
        .holding
        .iter()
        .position(|h| h.is_some_and(|h| h.link == i && h.chamber == side.chamber()))?;
    let v = p.hydraulics.holding.slot(k);
    v.enabled.then_some((v, k))
}

/// The hysteresis half-widths (EPPR, spool): half the loop widths in the production
/// circuit, none in the paper's.
pub fn half_widths(p: &PlantParams) -> (f64, f64) {
    if p.hydraulics.circuit == CircuitVariant::Production {
        (
            0.5 * p.pilot.eppr_hysteresis,
            0.5 * p.pilot.spool_hysteresis,
        )
    } else {
        (0.0, 0.0)
    }
}

/// The rate-driving part of `e` outside the band `[-b, b]`.
pub fn play(e: f64, b: f64) -> f64 {
    if e > b {
        e - b
    } else if e < -b {
        e + b
    } else {
        0.0
    }
}

/// The loop's half-width at drive `v`: `half`, closing to zero at 0 and at full scale.
pub fn band(half: f64, v: f64) -> f64 {
    let a = v.abs();
    [half, a, 1.0 - a, f64::INFINITY]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
        .max(0.0)
}

/// The poppets' opening rates: first order towards the target of the lowering pilot
/// (boom down for the boom, arm in for the arm), linear from the cracking to the full
/// pilot pressure.
pub fn poppet_rates(p: &PlantParams, x: &[f64; N_STATES], dx: &mut [f64; N_STATES]) {
    let p_max = p.pilot.max_pilot_pressure_pa;
    for h in p.hydraulics.circuit.topology().holding.iter().flatten() {
        // Opened by the motion metering out of its chamber: boom down (negative), arm in
        // (positive).
        let (i, side) = match h.chamber {
            Chamber::Head => (h.link, Side::Head),
            Chamber::Rod => (h.link, Side::Rod),
        };
        let sign = if h.chamber.meter_out_dir() == EXTEND {
            1.0
        } else {
            -1.0
        };
        if let Some((v, k)) = valve(p, i, side) {
            let pilot = (sign * x[PILOT_PRESSURE + i] * p_max).max(0.0);
            let target = ((pilot - v.cracking_pilot_pa) / (v.full_pilot_pa - v.cracking_pilot_pa))
                .clamp(0.0, 1.0);
            dx[HOLDING_VALVE + k] = (target - x[HOLDING_VALVE + k]) / v.time_constant_s;
        }
    }
}

/// The area `a` (m^2) of a path out of link `i`'s `side` with that side's poppet, if
/// any, in series: `1 / A^2 = 1 / a^2 + 1 / (A_open o)^2`, closed at `o = 0`.
pub fn through_poppet(p: &PlantParams, i: usize, side: Side, x: &[f64; N_STATES], a: f64) -> f64 {
    match valve(p, i, side) {
        Some((v, k)) => {
            let ap = v.open_area_m2 * x[HOLDING_VALVE + k];
            if a <= 0.0 || ap <= 0.0 {
                0.0
            } else {
                (1.0 / (a * a) + 1.0 / (ap * ap)).powf(-0.5)
            }
        }
        None => a,
    }
}

/// The lands' leakage conductance of link `i`'s `side` at chamber pressure `pc` and pump
/// pressure `pp`: out of a guarded chamber (`2 pc > pp`: the spool-side node between
/// the lands drains it) the seat in series with the two lands, `g_s / (g_s + 2 g)`,
/// blended to the open lands' `g` with the opening `o`.
pub fn land_leak(
    p: &PlantParams,
    i: usize,
    side: Side,
    x: &[f64; N_STATES],
    g: f64,
    pc: f64,
    pp: f64,
) -> f64 {
    match valve(p, i, side) {
        Some((v, k)) if 2.0 * pc > pp => {
            let gs = v.seat_leakage_m3pspa;
            let seal = if gs + g > 0.0 {
                gs / (gs + 2.0 * g)
            } else {
                1.0
            };
            let o = x[HOLDING_VALVE + k].clamp(0.0, 1.0);
            g * (o + (1.0 - o) * seal)
        }
        _ => g,
    }
}
