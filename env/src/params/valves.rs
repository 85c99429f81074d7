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

/// A holding valve (anti-drift, lock or drift-reduction valve) between a cylinder port
/// and its main spool: a poppet that seals the load-holding chamber while the spool is in
/// neutral, opened by the pilot pressure of the command that meters out of that chamber.
/// A selector spool, shifted by that pilot pressure against its spring, vents the
/// poppet's spring chamber; the chamber's own pressure then lifts the poppet (the
/// Caterpillar 320C boom and stick drift reduction valves, Systems Operation; the
/// "lock valves" of the boom head side and the arm rod side, pilot ports PbL and PaL, of
/// the Kawasaki KMX15-type main control valve in Hyundai service manuals, section 2,
/// group 2 "Main control valve", whose port list names them so).
/// Towards the cylinder it is a check that opens freely: it acts on the outflow of its
/// chamber only (the meter-out and regeneration paths, and the spool lands' leakage).
/// The port relief and make-up checks stay on the cylinder side.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HoldingValveParams {
    /// The switch: `false` takes the valve out, and the chamber's outflow passes the
    /// spool alone. Default `true`. Production circuit only: the paper's simplified
    /// circuit (`hydraulics.circuit = "paper"`, its Fig. 18) has no holding valves
    /// whatever this says.
    pub enabled: bool,
    /// Pilot pressure of the lowering command at which the selector spool starts to
    /// vent the poppet's spring chamber (its spring preload), Pa. Default 0.5 MPa
    /// (estimated: no figure is published for the class; a pilot selector spring of the
    /// order of the main spools' own preload, and below the 1.17 MPa, 30 % of the 3.9 MPa
    /// pilot, at which the main spool's metering lands open, so that the poppet is open
    /// before the spool meters, as the drift-reduction valve's spool is shifted to its
    /// stop by a lowering command in the 320C description).
    pub cracking_pilot_pa: f64,
    /// Pilot pressure at which the selector is fully shifted and the poppet's target
    /// opening is full, Pa. Default 1.0 MPa (estimated: a selector stroke over ~5 bar of
    /// pilot above its preload, still below the spool's metering start).
    pub full_pilot_pa: f64,
    /// Time constant of the poppet's opening and closing (its spring chamber venting or
    /// refilling through the selector's orifice), s. Default 0.02 (estimated: the 10-30
    /// ms switching of pilot-operated poppets and logic elements of this size).
    pub time_constant_s: f64,
    /// Flow area of the fully open poppet, m^2. Default 4e-4 (estimated: a 25 mm seat
    /// lifted ~5 mm, pi d h = 3.9 cm^2, sized for the boom head's ~400 L/min return with
    /// regeneration at ~3 bar).
    pub open_area_m2: f64,
    /// Leakage conductance of the closed poppet's seat, m^3/(s Pa). Default 1.6e-16
    /// (estimated: pilot-to-open poppet check cartridges are rated at a few drops, about
    /// 0.33 cm^3, per minute at 350 bar; the spool lands' 1.5e-14 is ~100x that).
    pub seat_leakage_m3pspa: f64,
}

/// The holding valves of the front.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HoldingValves {
    /// Boom holding valve on the boom cylinders' head side, opened by the boom-down
    /// pilot (KMX15 lock valve PbL; 320C boom drift reduction valve on the head end).
    pub boom: HoldingValveParams,
    /// Arm holding valve on the arm cylinder's rod side, opened by the arm-in pilot
    /// (KMX15 lock valve PaL "arm rod side"; 320C stick drift reduction valve on the rod
    /// end): the rod side holds the arm's weight when the arm hangs folded in.
    pub arm: HoldingValveParams,
}

impl Default for HoldingValveParams {
    fn default() -> Self {
        Self {
            enabled: true,
            cracking_pilot_pa: 0.5e6,
            full_pilot_pa: 1.0e6,
            time_constant_s: 0.02,
            open_area_m2: 4e-4,
            seat_leakage_m3pspa: 1.6e-16,
        }
    }
}

impl HoldingValves {
    /// Checks both valves; fields are named `hydraulics.holding.<link>.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        for (name, v) in [("boom", &self.boom), ("arm", &self.arm)] {
            let f = |s: &str| format!("hydraulics.holding.{name}.{s}");
            check(
                &f("cracking_pilot_pa"),
                v.cracking_pilot_pa,
                Range::closed(
                    0.0,
                    1e7,
                    "Pa",
                    "admissible: 0-100 bar of pilot; 5 bar estimated (the class's pilot is 39 bar)",
                ),
            )?;
            check(
                &f("full_pilot_pa"),
                v.full_pilot_pa,
                Range::closed(
                    1e3,
                    1e7,
                    "Pa",
                    "admissible: 10 mbar to 100 bar of pilot; 10 bar estimated",
                ),
            )?;
            check(
                &f("full_pilot_pa"),
                v.full_pilot_pa,
                Range::new(
                    End::Open(v.cracking_pilot_pa),
                    End::Unbounded,
                    "Pa",
                    "must be above cracking_pilot_pa",
                ),
            )?;
            check(
                &f("time_constant_s"),
                v.time_constant_s,
                Range::closed(1e-3, 1.0, "s", "admissible: 1 ms to 1 s; 20 ms estimated"),
            )?;
            check(&f("open_area_m2"), v.open_area_m2, PASSAGE_AREA)?;
            check(
                &f("seat_leakage_m3pspa"),
                v.seat_leakage_m3pspa,
                Range::up_to(
                    1e-9,
                    "m^3/(s Pa)",
                    "admissible: up to 60 L/min at 1 MPa; 1.6e-16 estimated (a few drops per minute at 350 bar)",
                ),
            )?;
        }
        Ok(())
    }
}
