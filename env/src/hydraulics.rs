//! Hydraulic elements: orifice law, effective bulk modulus, spool valve areas, pump
//! regulation, reliefs. Pure functions of pressures and positions; the plant assembles
//! them into the production circuit or the paper's Fig. 18
//! ([`crate::params::CircuitVariant`]).

use crate::params::topology::{Chamber, LAYOUT};
use crate::params::{HoldingValveParams, HydraulicParams, ReliefParams, ValveParams, P_ATM};

/// Precomputed constants of the circuit.
#[derive(Debug, Clone)]
pub struct Circuit {
    /// `Cd sqrt(2 / rho)`, m^1.5 kg^-0.5.
    pub k_orifice: f64,
    /// Laminar transition pressure squared, Pa^2.
    pub p_lam2: f64,
    /// `1 / beta_oil`, 1/Pa.
    inv_beta: f64,
    /// `x_air p_atm`, Pa.
    air_term: f64,
    /// Lowest absolute pressure (vapour pressure), Pa.
    p_abs_min: f64,
    /// `1 / (p_destroke - p_full)`, 1/Pa.
    inv_nfc_span: f64,
    /// `P_total / Q_max`, Pa.
    power_pressure: f64,
    /// Flow of the negative-control orifice alone at the relief setting,
    /// `Cd A_nc sqrt(2 p_relief / rho)`, m^3/s: the least flow with the relief open.
    q_nc_crack: f64,
    /// Standby displacement fraction.
    standby: f64,
    /// `1 / A_nc^2` of the negative-control orifice, 1/m^4.
    inv_nc_area2: f64,
    /// `1 / (Cd A_nc sqrt(2/rho))`.
    inv_k_nc: f64,
    /// Parameters.
    pub p: HydraulicParams,
}

impl Circuit {
    /// Prepares the constants.
    pub fn new(p: &HydraulicParams) -> Self {
        Self {
            k_orifice: p.discharge_coefficient * (2.0 / p.density_kgpm3).sqrt(),
            p_lam2: p.laminar_pressure_pa * p.laminar_pressure_pa,
            inv_beta: 1.0 / p.bulk_modulus_pa,
            air_term: p.air_fraction * P_ATM,
            p_abs_min: P_ATM + p.vapour_pressure_pa,
            inv_nfc_span: 1.0 / (p.negative_control_destroke_pa - p.negative_control_full_pa),
            power_pressure: p.pump_total_power_w / p.pump_max_flow_m3ps,
            q_nc_crack: p.discharge_coefficient
                * p.negative_control_orifice_m2
                * (2.0 * p.negative_control_relief_pa / p.density_kgpm3).sqrt(),
            standby: p.pump_standby_flow_m3ps / p.pump_max_flow_m3ps,
            inv_nc_area2: 1.0 / (p.negative_control_orifice_m2 * p.negative_control_orifice_m2),
            inv_k_nc: 1.0
                / (p.discharge_coefficient
                    * (2.0 / p.density_kgpm3).sqrt()
                    * p.negative_control_orifice_m2),
            p: p.clone(),
        }
    }

    /// Orifice flow, m^3/s, through area `a` (m^2) under pressure drop `dp` (Pa):
    /// `Q = Cd A sqrt(2/rho) dp / (dp^2 + p_lam^2)^(1/4)`: turbulent `Cd A sqrt(2 dp / rho)`
    /// for |dp| >> p_lam, linear (laminar) near zero, smooth and odd in `dp`.
    #[inline(always)]
    pub fn orifice(&self, a: f64, dp: f64) -> f64 {
        if a <= 0.0 {
            return 0.0;
        }
        self.k_orifice * a * dp / (dp * dp + self.p_lam2).sqrt().sqrt()
    }

    /// [`Self::orifice`] split for batched evaluation: `(num, den4)` with the flow
    /// `num / den4^(1/4)` (`num = Cd A sqrt(2/rho) dp`, `den4 = dp^2 + p_lam^2 > 0`), so
    /// the roots and the division of several orifices can be done together
    /// ([`crate::lanes`]).
    #[inline(always)]
    pub fn orifice_split(&self, a: f64, dp: f64) -> (f64, f64) {
        (self.k_orifice * a * dp, dp * dp + self.p_lam2)
    }

    /// As [`Self::orifice_split`] for two orifices in series, areas `a1` and `a2 > 0`
    /// (equivalent area `a1 a2 / sqrt(a1^2 + a2^2)`): `num = Cd sqrt(2/rho) a1 a2 dp`,
    /// `den4 = (a1^2 + a2^2)^2 (dp^2 + p_lam^2)`.
    #[inline(always)]
    pub fn series_orifice_split(&self, a1: f64, a2: f64, dp: f64) -> (f64, f64) {
        let g = a1 * a1 + a2 * a2;
        (
            self.k_orifice * a1 * a2 * dp,
            g * g * (dp * dp + self.p_lam2),
        )
    }

    /// As [`Self::orifice_split`] for the orifice of area `1 / sqrt(inv_a2)` (passages in
    /// series add their `1 / A^2`): `num = Cd sqrt(2/rho) dp`,
    /// `den4 = inv_a2^2 (dp^2 + p_lam^2)`. A closed passage (`inv_a2 = inf`) gives
    /// `den4 = inf`, zero flow.
    #[inline(always)]
    pub fn inverse_area_orifice_split(&self, inv_a2: f64, dp: f64) -> (f64, f64) {
        (
            self.k_orifice * dp,
            inv_a2 * inv_a2 * (dp * dp + self.p_lam2),
        )
    }

    /// As [`Self::orifice_split`] for a metering notch of area `a1` in series with
    /// passages whose `1 / A^2` add up to `inv_a2` (the lines and a holding valve's
    /// poppet): the equivalent area `a1 / sqrt(1 + a1^2 inv_a2)`, so `num = Cd sqrt(2/rho)
    /// a1 dp`, `den4 = (1 + a1^2 inv_a2)^2 (dp^2 + p_lam^2)`. `inv_a2` must be finite
    /// (a closed poppet passes nothing: the caller gives no flow).
    #[inline(always)]
    pub fn notch_series_split(&self, a1: f64, inv_a2: f64, dp: f64) -> (f64, f64) {
        let g = 1.0 + a1 * a1 * inv_a2;
        (self.k_orifice * a1 * dp, g * g * (dp * dp + self.p_lam2))
    }

    /// [`Self::pressure_rate`] split as `num / den` for batched division.
    #[inline(always)]
    pub fn pressure_rate_split(&self, p: f64, v: f64, q: f64) -> (f64, f64) {
        let pa = (p + P_ATM).max(self.p_abs_min);
        let pa2 = pa * pa;
        (q * pa2, v * (pa2 * self.inv_beta + self.air_term))
    }

    /// `1 / A_nc^2` of the negative-control orifice, 1/m^4.
    #[inline(always)]
    pub fn negative_control_inv_area2(&self) -> f64 {
        self.inv_nc_area2
    }

    /// Completes [`Self::bypass`] from the flow `q` through the bypass passages (whose
    /// `1 / A^2` is `inv_a2_bypass`) in series with the negative-control orifice at pump
    /// pressure `p_pump`: the negative-control pressure, and the flow again if that
    /// pressure opens the negative-control relief.
    ///
    /// With the relief open the node sits at the relief setting and the flow is that of
    /// the bypass over `p_pump - p_relief`, but never less than the orifice alone passes
    /// at the relief setting (a relief passes no negative flow). Without that floor the
    /// laminar band of the orifice law, applied to the ~1 bar bypass drop alone, cut the
    /// flow from 51.8 to 30.5 L/min as the relief opened: a second rest state of the
    /// pumps at 31.5 bar (the class retune). With it the flow is continuous and non-decreasing in
    /// the pump pressure, so the rest state is unique.
    #[inline(always)]
    pub fn bypass_finish(&self, q: f64, inv_a2_bypass: f64, p_pump: f64) -> (f64, f64) {
        let r = q * self.inv_k_nc;
        let p_nc = r * r.abs();
        if p_nc > self.p.negative_control_relief_pa {
            let p_nc = self.p.negative_control_relief_pa;
            let (num, den4) = self.inverse_area_orifice_split(inv_a2_bypass, p_pump - p_nc);
            ((num / den4.sqrt().sqrt()).max(self.q_nc_crack), p_nc)
        } else {
            (q, p_nc)
        }
    }

    /// Largest conductance dQ/dp of the orifice law for area `a`, m^3/(s Pa) (at dp = 0).
    pub fn max_conductance(&self, a: f64) -> f64 {
        self.k_orifice * a / self.p.laminar_pressure_pa.sqrt()
    }

    /// Effective bulk modulus at gauge pressure `p`, Pa: oil with hoses in series with
    /// isothermal free air, `1/beta = 1/beta_oil + x_air p_atm / p_abs^2`.
    #[inline(always)]
    pub fn bulk_modulus(&self, p: f64) -> f64 {
        let pa = (p + P_ATM).max(self.p_abs_min);
        let pa2 = pa * pa;
        pa2 / (pa2 * self.inv_beta + self.air_term)
    }

    /// The largest slope `d beta / dp` of the effective bulk modulus over the gauge
    /// pressures `[lo, hi]`, 1: `2 x p_atm p_abs / (p_abs^2 / beta_oil + x p_atm)^2`,
    /// largest at `p_abs = sqrt(x p_atm beta_oil / 3)` (the pressure rate's own
    /// sensitivity at a given net flow `q` is `(d beta / dp) q / V`).
    #[inline(always)]
    pub fn bulk_modulus_slope_max(&self, lo: f64, hi: f64) -> f64 {
        let peak = (self.air_term * self.p.bulk_modulus_pa / 3.0).sqrt();
        // max/min rather than clamp: the same value for finite bounds, and no panic when a
        // bound is NaN (a state that has left every physical range).
        let pa = peak
            .max(lo + P_ATM)
            .min((hi + P_ATM).max(lo + P_ATM))
            .max(1.0);
        let den = pa * pa * self.inv_beta + self.air_term;
        2.0 * self.air_term * pa / (den * den)
    }

    /// Pressure rate of a volume `v` (m^3) at gauge pressure `p` with net inflow `q`
    /// (m^3/s): `beta(p) q / v`, Pa/s (one division).
    #[inline(always)]
    pub fn pressure_rate(&self, p: f64, v: f64, q: f64) -> f64 {
        let pa = (p + P_ATM).max(self.p_abs_min);
        let pa2 = pa * pa;
        q * pa2 / (v * (pa2 * self.inv_beta + self.air_term))
    }

    /// Relief flow (m^3/s) of a relief valve at pressure `p`.
    #[inline(always)]
    pub fn relief(r: &ReliefParams, p: f64) -> f64 {
        r.gain_m3pspa * (p - r.cracking_pa).max(0.0)
    }

    /// Pump displacement fraction the regulator drives towards: negative flow control
    /// from the negative-control pressure `p_nc`, capped by the total horsepower limit at
    /// the sum `p_sum` of both pump pressures, never below standby.
    #[inline(always)]
    pub fn pump_target(&self, p_nc: f64, p_sum: f64) -> f64 {
        let nfc = 1.0 - (p_nc - self.p.negative_control_full_pa) * self.inv_nfc_span;
        // Power limit: displacement fraction <= P_total / ((p1 + p2) Q_max), without a
        // division unless it binds.
        let p = p_sum.max(1.0);
        let target = if nfc * p > self.power_pressure {
            self.power_pressure / p
        } else {
            nfc
        };
        target.clamp(self.standby, 1.0)
    }

    /// Centre-bypass flow (m^3/s) and negative-control pressure (Pa) of a pump line at
    /// pressure `p_pump` whose open-centre passages in series have area `a_bypass`.
    /// The bypass passage is in series with the negative-control orifice, which has a
    /// relief in parallel.
    #[inline(always)]
    pub fn bypass(&self, a_bypass: f64, p_pump: f64) -> (f64, f64) {
        if a_bypass <= 0.0 {
            return (0.0, 0.0);
        }
        let a_nc = self.p.negative_control_orifice_m2;
        let a_tot = 1.0 / (1.0 / (a_bypass * a_bypass) + 1.0 / (a_nc * a_nc)).sqrt();
        let q = self.orifice(a_tot, p_pump);
        let r = q / (self.k_orifice * a_nc);
        let p_nc = r * r.abs();
        if p_nc > self.p.negative_control_relief_pa {
            let p_nc = self.p.negative_control_relief_pa;
            (
                self.orifice(a_bypass, p_pump - p_nc).max(self.q_nc_crack),
                p_nc,
            )
        } else {
            (q, p_nc)
        }
    }
}

/// The play (backlash) law of a hysteresis of half-width `b` >= 0: the part of the
/// difference `e` between an element's drive and its output beyond `b` (zero inside the
/// band), `e - clamp(e, -b, b)`. An output driven at a rate proportional to it settles
/// `b` behind a slowly rising drive and `b` ahead of a falling one: a loop of width `2 b`,
/// the memory held by the output's own state, and a rate no steeper than without it
/// (`e` itself for `b = 0`).
#[inline(always)]
pub fn play(e: f64, b: f64) -> f64 {
    e - e.clamp(-b, b)
}

/// The half-width of a hysteresis loop of width `2 half` at the drive `v` (a fraction of
/// full scale): `half`, narrowed to close the loop at zero and at full scale, where the
/// element rests against a stop (the EPPR vents at zero command and passes its supply at
/// full command; the preloaded springs centre the main spool, full stroke is its stop),
/// `min(half, |v|, 1 - |v|)`, never below zero.
#[inline(always)]
pub fn hysteresis_band(half: f64, v: f64) -> f64 {
    let a = v.abs();
    half.min(a).min(1.0 - a).max(0.0)
}

/// A holding valve's constants for the derivative ([`HoldingValveParams`]): its
/// poppet's target opening from the lowering pilot, its time constant, and the passages
/// its chamber's outflow meets with it in series.
#[derive(Debug, Clone, Copy)]
pub struct HoldingShape {
    /// Whether the valve is fitted.
    pub enabled: bool,
    /// Cracking pilot pressure as a fraction of the maximum pilot pressure, 1.
    crack: f64,
    /// `1 / (full - cracking)` in fractions of the maximum pilot pressure.
    inv_span: f64,
    /// `1 / tau` of the poppet, 1/s.
    pub inv_tau: f64,
    /// `1 / A_open^2` of the fully open poppet, 1/m^4.
    pub inv_open2: f64,
    /// `1 / A^2` of the fixed meter-out path (the chamber's line and the return line) of
    /// the guarded chamber, 1/m^4.
    pub inv_meter_out2: f64,
    /// `1 / A^2` of the fixed regeneration path (head and rod lines), 1/m^4.
    pub inv_regeneration2: f64,
    /// The factor on the spool lands' leakage out of the guarded chamber with the poppet
    /// closed: its seat in series with the two lands (P and T) at the spool side,
    /// `g_seat / (g_seat + 2 g_land)`, 1.
    pub seal: f64,
}

impl HoldingShape {
    /// The constants of valve `v` at the maximum pilot pressure `max_pilot_pa` (Pa), the
    /// guarded chamber's fixed meter-out and regeneration paths (m^2) and the spool's
    /// land leakage conductance `land_leak` (m^3/(s Pa)).
    pub fn new(
        v: &HoldingValveParams,
        max_pilot_pa: f64,
        meter_out_m2: f64,
        regeneration_m2: f64,
        land_leak: f64,
    ) -> Self {
        let seal = if v.seat_leakage_m3pspa + land_leak > 0.0 {
            v.seat_leakage_m3pspa / (v.seat_leakage_m3pspa + 2.0 * land_leak)
        } else {
            1.0
        };
        Self {
            enabled: v.enabled,
            crack: v.cracking_pilot_pa / max_pilot_pa,
            inv_span: max_pilot_pa / (v.full_pilot_pa - v.cracking_pilot_pa),
            inv_tau: 1.0 / v.time_constant_s,
            inv_open2: 1.0 / (v.open_area_m2 * v.open_area_m2),
            inv_meter_out2: 1.0 / (meter_out_m2 * meter_out_m2),
            inv_regeneration2: 1.0 / (regeneration_m2 * regeneration_m2),
            seal,
        }
    }

    /// The poppet's target opening at the lowering pilot pressure `pilot` (a fraction of
    /// the maximum, >= 0 on the lowering side): 0 up to the cracking pilot, rising
    /// linearly to 1 at the full pilot, 1.
    #[inline(always)]
    pub fn target(&self, pilot: f64) -> f64 {
        ((pilot - self.crack) * self.inv_span).clamp(0.0, 1.0)
    }

    /// `1 / A^2` of the poppet at opening `o` > 0, 1/m^4.
    #[inline(always)]
    pub fn inv_area2(&self, o: f64) -> f64 {
        self.inv_open2 / (o * o)
    }

    /// The factor on the lands' leakage out of the guarded chamber at opening `o`:
    /// `seal` closed, 1 open, linear between, 1.
    #[inline(always)]
    pub fn leak_factor(&self, o: f64) -> f64 {
        let o = o.clamp(0.0, 1.0);
        o + (1.0 - o) * self.seal
    }
}

/// Metering areas of a 4-way valve at normalised spool position `x` in [-1, 1], m^2:
/// `(P->A, A->T, P->B, B->T)`. Closed over the overlap |x| < overlap; beyond it the area
/// grows as `A_max s^n` with `s` the opening normalised to the remaining stroke.
#[inline(always)]
pub fn metering_areas(v: &ValveParams, x: f64) -> [f64; 4] {
    let s = ((x.abs() - v.overlap) / (1.0 - v.overlap)).clamp(0.0, 1.0);
    if s <= 0.0 {
        return [0.0; 4];
    }
    let n = v.area_exponent;
    let f = if n == 2.0 {
        s * s
    } else if n == 1.0 {
        s
    } else {
        s.powf(n)
    };
    // Meter-in notch in series with the parallel feed passage.
    let a_notch = v.meter_in_area_m2 * f;
    let a_in = a_notch * v.parallel_feed_area_m2
        / (a_notch * a_notch + v.parallel_feed_area_m2 * v.parallel_feed_area_m2).sqrt();
    let a_out = v.meter_out_area_m2 * f;
    if x > 0.0 {
        [a_in, 0.0, 0.0, a_out * v.extend_meter_out_fraction]
    } else {
        [0.0, a_out, a_in, 0.0]
    }
}

/// Open-centre bypass area of one valve at spool position `x`, m^2: full at neutral,
/// closing quadratically to `bypass_residual` of it at the overlap edge, then linearly to
/// zero at full stroke.
#[inline(always)]
pub fn bypass_area(v: &ValveParams, x: f64) -> f64 {
    let ax = x.abs();
    let r = v.bypass_residual;
    if ax < v.overlap {
        let c = 1.0 - ax / v.overlap;
        v.bypass_area_m2 * (r + (1.0 - r) * c * c)
    } else {
        v.bypass_area_m2 * r * (1.0 - (ax - v.overlap) / (1.0 - v.overlap)).max(0.0)
    }
}

/// A valve's metering and bypass geometry with its reciprocals precomputed, for the
/// derivative's hot path: [`metering_areas`] and [`bypass_area`] with multiplications in
/// place of their divisions (equal to rounding).
#[derive(Debug, Clone, Copy)]
pub struct ValveShape {
    /// The valve.
    pub v: ValveParams,
    /// `1 / overlap`.
    inv_overlap: f64,
    /// `1 / (1 - overlap)`.
    inv_open_span: f64,
}

impl ValveShape {
    /// Prepares the reciprocals.
    pub fn new(v: &ValveParams) -> Self {
        Self {
            v: *v,
            inv_overlap: 1.0 / v.overlap,
            inv_open_span: 1.0 / (1.0 - v.overlap),
        }
    }

    /// Metering shape `s^n` at spool position `x` (0 inside the overlap): the meter-in
    /// notch area is `meter_in_area_m2` times it, the meter-out area `meter_out_area_m2`
    /// times it ([`metering_areas`]).
    #[inline(always)]
    pub fn opening(&self, x: f64) -> f64 {
        let s = ((x.abs() - self.v.overlap) * self.inv_open_span).clamp(0.0, 1.0);
        let n = self.v.area_exponent;
        if n == 2.0 {
            s * s
        } else if n == 1.0 {
            s
        } else if s <= 0.0 {
            0.0
        } else {
            s.powf(n)
        }
    }

    /// [`bypass_area`].
    #[inline(always)]
    pub fn bypass_area(&self, x: f64) -> f64 {
        let v = &self.v;
        let ax = x.abs();
        let r = v.bypass_residual;
        if ax < v.overlap {
            let c = 1.0 - ax * self.inv_overlap;
            v.bypass_area_m2 * (r + (1.0 - r) * c * c)
        } else {
            v.bypass_area_m2 * r * (1.0 - (ax - v.overlap) * self.inv_open_span).max(0.0)
        }
    }
}

/// Equivalent area of open-centre passages in series, m^2 (`1/A^2 = sum 1/A_i^2`); zero if
/// any is closed.
#[inline(always)]
pub fn series_area(areas: &[f64]) -> f64 {
    let mut inv = 0.0;
    for &a in areas {
        if a <= 0.0 {
            return 0.0;
        }
        inv += 1.0 / (a * a);
    }
    1.0 / inv.sqrt()
}

/// `1 / sqrt(sum 1 / A_i^2)`: the equivalent area of passages in series, m^2 (all > 0).
fn series(areas: &[f64]) -> f64 {
    1.0 / areas.iter().map(|a| 1.0 / (a * a)).sum::<f64>().sqrt()
}

/// The flow paths of the circuit with their fixed passages (parallel feeds, lines, return
/// line) folded into one equivalent area each, for the derivative's hot path: a path's
/// flow is then [`Circuit::series_orifice_split`] of its metering notch and this area.
/// The confluence and regeneration paths are those of the slots of
/// [`LAYOUT`], whether or not the circuit has them.
#[derive(Debug, Clone, Copy)]
pub struct Paths {
    /// The circuit has the layout's sections beyond the main spools (the production
    /// circuit: confluence, regeneration, cut valve, holding valves) rather than the main
    /// spools alone (the paper's): [`crate::params::Topology::has_sections`].
    pub production: bool,
    /// Meter-in path of each link's main spool, `[retract, extend]`: parallel feed and
    /// the line to the chamber being filled, m^2.
    pub meter_in: [[f64; 2]; 3],
    /// Meter-out path, `[retract, extend]`: the line from the chamber being emptied and
    /// the return line, m^2.
    pub meter_out: [[f64; 2]; 3],
    /// Confluence paths (the layout's slots: boom 2, arm 2): feed and the line of the
    /// chamber filled, m^2.
    pub confluence: [f64; 2],
    /// Regeneration paths (slots: boom, arm): head and rod lines, m^2.
    pub regeneration: [f64; 2],
    /// Confluence sections' metering and bypass geometry (slots: boom 2, arm 2).
    pub confluence_shapes: [ValveShape; 2],
    /// `1 / span` of the arm regeneration cut valve, 1/Pa.
    pub inv_arm_cut_span: f64,
}

impl Paths {
    /// Folds the fixed passages of `h` into each path's equivalent area. In the
    /// production circuit the line into a chamber that a confluence section joins (the
    /// head of boom and of arm) carries the main and the confluence flow together, which
    /// are about equal: each path sees that line with half its area (the loss of the
    /// combined flow).
    pub fn new(h: &HydraulicParams) -> Self {
        let topology = h.circuit.topology();
        let production = topology.has_sections();
        let l = &h.lines;
        // The line into link `i`'s chamber `c`, m^2.
        let line = |i: usize, c: Chamber| match c {
            Chamber::Head => l.head_area_m2[i],
            Chamber::Rod => l.rod_area_m2[i],
        };
        let meter_in = [0, 1, 2].map(|i| {
            let feed = h.valves[i].parallel_feed_area_m2;
            [0, 1].map(|d| {
                let shared = if topology.line_shared(i, d) { 0.5 } else { 1.0 };
                series(&[feed, shared * line(i, Chamber::filled(d))])
            })
        });
        let meter_out = [0, 1, 2]
            .map(|i| [0, 1].map(|d| series(&[line(i, Chamber::emptied(d)), l.return_area_m2])));
        let c = &h.confluence;
        let confluence = [0, 1].map(|k| {
            let s = LAYOUT.confluence_at(k);
            series(&[
                c.section(k).parallel_feed_area_m2,
                0.5 * line(s.on.link, Chamber::filled(s.on.dir)),
            ])
        });
        let regeneration = [0, 1].map(|k| {
            let i = LAYOUT.regeneration_at(k).on.link;
            series(&[l.head_area_m2[i], l.rod_area_m2[i]])
        });
        let shape = |main: &ValveParams, s: &crate::params::ConfluenceSection| {
            ValveShape::new(&ValveParams {
                meter_in_area_m2: s.meter_in_area_m2,
                parallel_feed_area_m2: s.parallel_feed_area_m2,
                bypass_area_m2: s.bypass_area_m2,
                bypass_residual: s.bypass_residual,
                ..*main
            })
        };
        Self {
            production,
            meter_in,
            meter_out,
            confluence,
            regeneration,
            confluence_shapes: [0, 1]
                .map(|k| shape(&h.valves[LAYOUT.confluence_at(k).on.link], c.section(k))),
            inv_arm_cut_span: 1.0 / h.regeneration.arm_cut_span_pa,
        }
    }
}

#[cfg(test)]
mod tests;
