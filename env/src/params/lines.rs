//! Flow-squared pressure losses of lines, hoses and the return line.

use super::check::{check, PASSAGE_AREA};
use super::constants::LINK_NAMES;
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Equivalent turbulent orifice area (discharge coefficient 0.65, oil 870 kg/m^3) of a
/// line with the Darcy-Weisbach loss of `length_m` of pipe and hose of inner diameter
/// `id_m` plus fittings of total loss coefficient `k_fittings`, at the reference flow
/// `q_ref` (m^3/s), m^2: `dp = (f L / D + K) rho v^2 / 2` with the Blasius friction
/// factor `f = 0.316 Re^-0.25` of ISO VG 46 oil at 50 C (30 cSt), matched by
/// `dp = rho Q^2 / (2 Cd^2 A^2)` there (the loss then grows with flow squared).
pub fn line_loss_area(length_m: f64, id_m: f64, k_fittings: f64, q_ref: f64) -> f64 {
    let (rho, nu, cd) = (870.0, 30e-6, 0.65);
    let a_pipe = std::f64::consts::PI * 0.25 * id_m * id_m;
    let v = q_ref / a_pipe;
    let re = v * id_m / nu;
    let f = 0.316 * re.powf(-0.25);
    let dp = (f * length_m / id_m + k_fittings) * 0.5 * rho * v * v;
    q_ref * (rho / (2.0 * dp)).sqrt() / cd
}

/// Flow-squared pressure losses of the lines between the valves and the cylinders and of
/// the return line to tank, as equivalent orifice areas in series with the metering
/// notches ([`line_loss_area`]). The return line (valve tank gallery, oil cooler, return
/// filter) is shared by all valves on the machine; here each valve's return path sees it
/// at its own flow (no common tank-line pressure state).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LineParams {
    /// Head-side line of each link (valve port to cylinder, all cylinders), m^2. Default
    /// (estimated with [`line_loss_area`]): boom 2 x (4 m of 1" line, K = 3) at 214.5
    /// L/min each (1.9 bar at the two-pump 429 L/min); arm 6 m of 1.25" line, K = 3, at
    /// 429 L/min (3.2 bar); bucket 9 m of 1" line along boom and arm, K = 4, at 214.5
    /// L/min (3.6 bar).
    pub head_area_m2: [f64; 3],
    /// Rod-side line of each link, m^2. Default as the head lines with the rod-side
    /// hoses: boom 2 x (4 m of 1", K = 3) (1.9 bar at 429 L/min), arm 6 m of 1", K = 3
    /// (2.5 bar at 214.5 L/min), bucket 9 m of 1", K = 4 (3.6 bar at 214.5 L/min).
    pub rod_area_m2: [f64; 3],
    /// Return line from the valve's tank gallery to tank (cooler and filter), m^2.
    /// Default: 3 bar at 429 L/min (estimated: cooler 1.5-2 bar and return filter
    /// 0.5-1 bar at rated flow in excavator manuals, plus the gallery).
    pub return_area_m2: f64,
}

impl Default for LineParams {
    fn default() -> Self {
        let q = 214.5e-3 / 60.0;
        // Two boom cylinders in parallel: twice the area of one line at half the flow.
        let boom = 2.0 * line_loss_area(4.0, 0.0254, 3.0, q);
        Self {
            head_area_m2: [
                boom,
                line_loss_area(6.0, 0.0318, 3.0, 2.0 * q),
                line_loss_area(9.0, 0.0254, 4.0, q),
            ],
            rod_area_m2: [
                boom,
                line_loss_area(6.0, 0.0254, 3.0, q),
                line_loss_area(9.0, 0.0254, 4.0, q),
            ],
            return_area_m2: 2.0 * q * (870.0 / (2.0 * 3e5_f64)).sqrt() / 0.65,
        }
    }
}

impl LineParams {
    /// Checks the section; fields are named `hydraulics.lines.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        for (i, name) in LINK_NAMES.iter().enumerate() {
            check(
                &format!("hydraulics.lines.head_area_m2[{i}] ({name})"),
                self.head_area_m2[i],
                PASSAGE_AREA,
            )?;
            check(
                &format!("hydraulics.lines.rod_area_m2[{i}] ({name})"),
                self.rod_area_m2[i],
                PASSAGE_AREA,
            )?;
        }
        check(
            "hydraulics.lines.return_area_m2",
            self.return_area_m2,
            PASSAGE_AREA,
        )
    }
}
