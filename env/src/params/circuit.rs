//! The circuit the valves form: the variant, and the production circuit's confluence
//! sections and regeneration passages.

use super::check::{check, Range, BYPASS_RESIDUAL, CIRCUIT_PRESSURE, PASSAGE_AREA};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// The circuit that the main valves form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CircuitVariant {
    /// The open-centre negative-flow-control circuit of a 21 t machine (Kawasaki
    /// KMX15-type valve as in the Hyundai R210LC-7/-9 and Komatsu PC200-8 service
    /// manuals): pump 1 feeds bucket, boom 1 and arm 2; pump 2 feeds arm 1 and boom 2.
    /// Boom up takes both pumps (boom 2 confluence), arm in takes both pumps (arm 2
    /// confluence) with regeneration from rod to head, boom down regenerates head to rod;
    /// boom up has priority over the arm 2 confluence on pump 1; total horsepower control.
    #[default]
    Production,
    /// The paper's Fig. 18: pump 1 feeds boom and bucket, pump 2 the arm; no confluence,
    /// no regeneration.
    Paper,
}

/// One confluence section (a second spool on the other pump, piloted with the main
/// spool's extend side: boom 2 on boom up, arm 2 on arm in). It shares the main spool's
/// overlap and area exponent (same pilot line, same notch style).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfluenceSection {
    /// Meter-in notch area at full stroke (other pump to the head side), m^2.
    pub meter_in_area_m2: f64,
    /// Parallel feed passage from the other pump's gallery, in series with the notch, m^2.
    pub parallel_feed_area_m2: f64,
    /// Centre-bypass land of this section in the other pump's open-centre chain, m^2.
    pub bypass_area_m2: f64,
    /// Fraction of that bypass left at the overlap edge, 1 (as
    /// [`ValveParams`](crate::params::ValveParams)).
    pub bypass_residual: f64,
}

/// Confluence sections of the production circuit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConfluenceParams {
    /// Boom 2 section on pump 2 (boom up only). Default: meter-in 1.15e-4 m^2 and feed
    /// 3e-4 m^2 like boom 1, so that each pump delivers its full flow at ~10 bar
    /// (estimated, same sizing as the main spools); bypass land as the main spools'.
    pub boom: ConfluenceSection,
    /// Arm 2 section on pump 1 (arm in only). Default as boom 2 (estimated).
    pub arm: ConfluenceSection,
    /// Boom priority on pump 1: fraction by which full boom-up pilot closes the arm 2
    /// confluence feed, 1 (0 = none, 1 = fully closed). Default 1: the Hyundai R210LC-7/-9
    /// and PC200-8 manuals describe boom-up pilot pressure cutting the arm 2 (arm-in
    /// confluence) spool in combined boom up and arm in, so pump 1 serves the boom.
    pub boom_priority: f64,
}

impl Default for ConfluenceParams {
    fn default() -> Self {
        let section = ConfluenceSection {
            meter_in_area_m2: 1.15e-4,
            parallel_feed_area_m2: 3e-4,
            bypass_area_m2: 1.5e-4,
            bypass_residual: 0.05,
        };
        Self {
            boom: section,
            arm: section,
            boom_priority: 1.0,
        }
    }
}

/// Regeneration passages (check valves inside the spools) of the production circuit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegenerationParams {
    /// Boom down: head-to-rod passage area at full stroke (opens with the meter-out
    /// notch, checked against reverse flow), m^2. Default 0.8e-4 (identified against the
    /// class's boom-down time with seal-only piston damping: 2.1 s stop to stop, the
    /// middle of CAT 323F 1.8 s and R300LC-9S 2.5 s; 0.4e-4 gives 2.5 s, 1.6e-4 2.0 s;
    /// see docs/model.md "The circuit").
    pub boom_area_m2: f64,
    /// Arm in: rod-to-head passage area at full stroke, m^2. Default 0.2e-4 (identified
    /// with the arm's restricted arm-in return notch, `extend_meter_out_fraction` 0.3,
    /// against the class's arm-in time with seal-only piston damping: 3.2 s stop to stop,
    /// CAT 323F 3.2 s, R300LC-9S 3.3 s).
    pub arm_area_m2: f64,
    /// Arm regeneration cut: head pressure at which the cut valve starts to open the arm's
    /// restricted arm-in return notch
    /// ([`ValveParams::extend_meter_out_fraction`](crate::params::ValveParams::extend_meter_out_fraction))
    /// to the full rod-to-tank passage, Pa. Default 12 MPa (estimated: Hyundai R210LC-7 manual,
    /// regeneration released when the arm head pressure rises in digging).
    pub arm_cut_pa: f64,
    /// Pressure span over which the cut valve opens fully, Pa. Default 3 MPa (estimated).
    pub arm_cut_span_pa: f64,
}

impl Default for RegenerationParams {
    fn default() -> Self {
        Self {
            boom_area_m2: 0.8e-4,
            arm_area_m2: 0.2e-4,
            arm_cut_pa: 12e6,
            arm_cut_span_pa: 3e6,
        }
    }
}

impl ConfluenceParams {
    /// Checks the section; fields are named `hydraulics.confluence.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        for (name, c) in [("boom", &self.boom), ("arm", &self.arm)] {
            let f = |s: &str| format!("hydraulics.confluence.{name}.{s}");
            check(&f("meter_in_area_m2"), c.meter_in_area_m2, PASSAGE_AREA)?;
            check(
                &f("parallel_feed_area_m2"),
                c.parallel_feed_area_m2,
                PASSAGE_AREA,
            )?;
            check(&f("bypass_area_m2"), c.bypass_area_m2, PASSAGE_AREA)?;
            check(&f("bypass_residual"), c.bypass_residual, BYPASS_RESIDUAL)?;
        }
        check(
            "hydraulics.confluence.boom_priority",
            self.boom_priority,
            Range::closed(
                0.0,
                1.0,
                "1",
                "admissible: a share of the boom's demand, 0 to all of it",
            ),
        )
    }
}

impl RegenerationParams {
    /// Checks the section; fields are named `hydraulics.regeneration.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        let f = |s: &str| format!("hydraulics.regeneration.{s}");
        check(&f("boom_area_m2"), self.boom_area_m2, PASSAGE_AREA)?;
        check(&f("arm_area_m2"), self.arm_area_m2, PASSAGE_AREA)?;
        check(&f("arm_cut_pa"), self.arm_cut_pa, CIRCUIT_PRESSURE)?;
        check(
            &f("arm_cut_span_pa"),
            self.arm_cut_span_pa,
            CIRCUIT_PRESSURE,
        )
    }
}
