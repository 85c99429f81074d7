//! The main spool valves and the relief and make-up valves.

use super::check::{check, End, Range, BYPASS_RESIDUAL, CIRCUIT_PRESSURE, PASSAGE_AREA};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// One 4-way main spool valve (open centre).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveParams {
    /// Spool overlap as a fraction of the one-sided spool stroke: the metering lands stay
    /// closed for |x| below it, 1. Default 0.30 (the paper: ~30 % dead zone).
    pub overlap: f64,
    /// Meter-in (P to cylinder) area at full stroke, m^2. Default 1.15e-4 for boom and
    /// arm: full pump flow (214.5 L/min) at a 10 bar drop with Cd 0.65 (estimated, typical
    /// sizing of excavator main spools); 0.95e-4 for the bucket (estimated).
    pub meter_in_area_m2: f64,
    /// Meter-out (cylinder to tank) area at full stroke, m^2. Default 1.3 x meter-in:
    /// return notches are larger so the retracting head side does not throttle
    /// (estimated).
    pub meter_out_area_m2: f64,
    /// Exponent of the metering area in the normalised opening beyond the overlap,
    /// A = A_max s^n, 1. Default 2: V-shaped metering notches open an area growing with
    /// the square of the opening, the progressive, nonlinear valve characteristic of the
    /// paper's Fig. 4 (estimated).
    pub area_exponent: f64,
    /// Centre-bypass passage area at neutral, m^2. Default 1.5e-4 (estimated: ~5 bar of
    /// neutral loss at full pump flow).
    pub bypass_area_m2: f64,
    /// Fraction of the neutral bypass area left open at the edge of the overlap, 1.
    /// Default 0.05 (estimated). Over the overlap the bypass closes quadratically from
    /// full to this fraction, so the pump pressure rises before the metering lands open
    /// (standby flow through 5 % of the bypass makes ~100 bar, about the boom's holding
    /// pressure); beyond the overlap it tapers linearly to zero at full stroke, the
    /// bleed-off metering of an open-centre valve with negative flow control.
    pub bypass_residual: f64,
    /// Area of the parallel feed passage from the pump gallery to this valve's meter-in
    /// (through its load check), in series with the meter-in notch, m^2. Default 3e-4 for
    /// boom and arm (no restriction to speak of) and 5e-5 for the bucket (estimated:
    /// excavator valves restrict the bucket's parallel feed so that in combined boom-up and
    /// bucket operation the pump pressure rises to the boom's load and both move; full
    /// pump flow to the bucket alone then needs ~70 bar over its load).
    pub parallel_feed_area_m2: f64,
    /// Meter-out (rod-to-tank) area when extending, as a fraction of `meter_out_area_m2`,
    /// 1 (in (0, 1]). Default 1 for boom and bucket; 0.3 for the arm (identified, see
    /// docs/model.md "The circuit": the paper circuit's arm in from the out stop then takes
    /// 6.6 s, no faster than its pump fills the head side, 6.4 s; 0.5 would let the arm's
    /// weight overrun it to 5.9 s with seal-only damping): the arm-in return notch of excavator arm spools is
    /// restricted, because from the out stop the arm's weight overruns the arm-in motion;
    /// the restriction holds it back so the pumps can fill the head side (without it the
    /// arm falls in at ~1.3 m/s with its head side cavitating) and, in the production
    /// circuit, raises the rod pressure into the regeneration check.
    pub extend_meter_out_fraction: f64,
    /// Leakage conductance of each closed land (P-A, P-B, A-T, B-T), m^3/(s Pa). Default
    /// 1.5e-14: ~9 mL/min at 100 bar, which gives 3 mm of boom drift in 5 min, inside the
    /// < 10 mm per 5 min of the R300LC-9S spec (estimated from that figure).
    pub leakage_m3pspa: f64,
}

/// Port (line) relief and anti-cavitation make-up valves of one cylinder's two ports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReliefParams {
    /// Cracking pressure, Pa.
    pub cracking_pa: f64,
    /// Flow gain above cracking, m^3/(s Pa).
    pub gain_m3pspa: f64,
}

impl ValveParams {
    /// Checks one main spool; `prefix` names it (`hydraulics.valves.boom`).
    pub(crate) fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let f = |s: &str| format!("{prefix}.{s}");
        check(
            &f("overlap"),
            self.overlap,
            Range::new(
                End::Open(0.0),
                End::Open(1.0),
                "1",
                "admissible: the dead band as a fraction of the spool travel; the paper's ~0.3",
            ),
        )?;
        check(&f("meter_in_area_m2"), self.meter_in_area_m2, PASSAGE_AREA)?;
        check(
            &f("meter_out_area_m2"),
            self.meter_out_area_m2,
            PASSAGE_AREA,
        )?;
        check(
            &f("extend_meter_out_fraction"),
            self.extend_meter_out_fraction,
            Range::new(
                End::Open(0.0),
                End::Closed(1.0),
                "1",
                "admissible: a fraction of the meter-out area",
            ),
        )?;
        check(
            &f("parallel_feed_area_m2"),
            self.parallel_feed_area_m2,
            PASSAGE_AREA,
        )?;
        check(
            &f("area_exponent"),
            self.area_exponent,
            Range::closed(
                0.1,
                10.0,
                "1",
                "admissible: 0.1-10; 2 for the class's notches",
            ),
        )?;
        check(&f("bypass_area_m2"), self.bypass_area_m2, PASSAGE_AREA)?;
        check(&f("bypass_residual"), self.bypass_residual, BYPASS_RESIDUAL)?;
        check(
            &f("leakage_m3pspa"),
            self.leakage_m3pspa,
            Range::up_to(
                1e-9,
                "m^3/(s Pa)",
                "admissible: up to 60 L/min at 1 MPa; 1.5e-14 estimated",
            ),
        )
    }
}

impl ReliefParams {
    /// Checks one relief or make-up valve; `prefix` names it (`hydraulics.main_relief`).
    pub(crate) fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check(
            &format!("{prefix}.cracking_pa"),
            self.cracking_pa,
            CIRCUIT_PRESSURE,
        )?;
        check(
            &format!("{prefix}.gain_m3pspa"),
            self.gain_m3pspa,
            Range::closed(
                1e-14,
                1e-6,
                "m^3/(s Pa)",
                "admissible: up to 60 m^3/s at 1 bar; the class's 1e-9 to 3.6e-9",
            ),
        )
    }
}
