//! The hydraulic circuit: oil, pumps and their negative flow control, reliefs; it holds
//! the sections of `valves.rs`, `circuit.rs` and `lines.rs`.

use super::check::{check, End, Range, CIRCUIT_PRESSURE, PASSAGE_AREA};
use super::circuit::{CircuitVariant, ConfluenceParams, RegenerationParams};
use super::constants::{LINK_NAMES, P_ATM};
use super::lines::LineParams;
use super::per_link::LinkDefaults;
use super::valves::{HoldingValves, ReliefParams, ValveParams};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// The hydraulic circuit: oil, pumps, main valves, reliefs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HydraulicParams {
    /// Oil density, kg/m^3. Default 870 (ISO VG 46 mineral oil).
    pub density_kgpm3: f64,
    /// Effective bulk modulus of oil with hoses at high pressure, Pa. Default 1.2e9 (the
    /// middle of the 1.0-1.4 GPa range for oil in hoses; randomised with oil temperature).
    pub bulk_modulus_pa: f64,
    /// Volume fraction of undissolved air at atmospheric pressure, 1. Default 0.005
    /// (estimated, 0.1-1 % is typical). It softens the oil near tank pressure
    /// (1/beta = 1/beta_oil + x_air p_atm / p_abs^2, isothermal air), which makes
    /// cavitating chambers behave physically instead of going to large negative pressure.
    pub air_fraction: f64,
    /// Vapour pressure floor, Pa gauge. Default -0.99e5: a chamber under suction cannot go
    /// below ~1 kPa absolute (cavitation).
    pub vapour_pressure_pa: f64,
    /// Orifice discharge coefficient, 1. Default 0.65 (0.6-0.7 for spool notches).
    pub discharge_coefficient: f64,
    /// Laminar transition pressure of the orifice law, Pa. Default 5e5. Below it the flow
    /// goes smoothly to linear in dP, Q = Cd A sqrt(2/rho) dP / (dP^2 + p_lam^2)^(1/4).
    /// Estimated: the true transition (critical Reynolds number ~10-100) is far below 1 bar
    /// for these orifices, so this is a numerical regularisation. It bounds the orifice
    /// conductance, the stiffest mode, which sets the substep; 5 bar keeps flows within
    /// 1.2 % of the turbulent law above 20 bar and within 5.4 % at the 10 bar full-open drop.
    pub laminar_pressure_pa: f64,
    /// Maximum pump flow at rated engine speed, per pump, m^3/s. Default 214.5 L/min (CAT
    /// 320: 429 L/min for the two pumps).
    pub pump_max_flow_m3ps: f64,
    /// Standby flow of a destroked pump (negative flow control at neutral), m^3/s.
    /// Default 40 L/min (estimated, ~20 % of max).
    pub pump_standby_flow_m3ps: f64,
    /// Time constant of the pump regulator stroking the swash plate, s. Default 0.08
    /// (estimated: 50-150 ms for servo-piston regulators; with the pilot stage it gives the
    /// paper's ~0.13 s start lag).
    pub pump_time_constant_s: f64,
    /// Power limit of the two pumps together (total horsepower control: each regulator
    /// senses the sum of both pump pressures, so both displacements are capped at
    /// `P / ((p1 + p2) Q_max)`, and a lightly loaded pump leaves its share to the other),
    /// W. Default 110 kW: the net engine power of the class (Komatsu PC200-8 110 kW,
    /// CAT 320D2 110 kW, Hyundai R210LC-9 110 kW at 1,900 rpm) less ~5 % for the pilot
    /// pump and fan drive, at ~95 % pump efficiency seen at the swash plate (estimated).
    /// Kawasaki K3V112DT pumps of this class use this simultaneous (total) control.
    pub pump_total_power_w: f64,
    /// Volume of one pump line (pump to valves, including the valve galleries), m^3.
    /// Default 3e-3 (estimated: ~2 m of 1.25" hose plus galleries).
    pub pump_line_volume_m3: f64,
    /// Negative-control orifice area downstream of the centre bypass, m^2. Default 1.6e-5:
    /// the standby flow makes 18 bar, the paper's ~20 bar pump pressure at rest (Fig. 5).
    pub negative_control_orifice_m2: f64,
    /// Negative-control pressure at or above which the pump is fully destroked, Pa.
    /// Default 1.5e6 (estimated).
    pub negative_control_destroke_pa: f64,
    /// Negative-control pressure at or below which the pump is at full stroke, Pa.
    /// Default 0.5e6 (estimated).
    pub negative_control_full_pa: f64,
    /// Negative-control relief (in parallel with its orifice), Pa. Default 3.0e6
    /// (estimated, typical 25-40 bar).
    pub negative_control_relief_pa: f64,
    /// Main relief of each pump line. Cracking 34.3 MPa (CAT 320C main relief); gain so
    /// that full pump flow passes at +1 MPa override (estimated).
    pub main_relief: ReliefParams,
    /// Port relief of each cylinder port. Cracking 36.8 MPa (CAT 320C line reliefs); gain
    /// 1e-9 m^3/(s Pa) (estimated: 60 L/min at +1 MPa).
    pub port_relief: ReliefParams,
    /// Anti-cavitation make-up check from tank into each port: opens below minus this
    /// cracking pressure, Pa, with this gain. Default 0.3 bar, 1e-9 m^3/(s Pa) (estimated).
    pub makeup: ReliefParams,
    /// Main spool valves: boom (boom 1), arm (arm 1), bucket. Written in documents as an
    /// object keyed by link, `valves = {boom = {...}, arm = {...}, bucket = {...}}`, each
    /// link and field optional (its link's default for what is left out; an array is
    /// refused): see `per_link.rs`.
    #[serde(with = "super::per_link")]
    pub valves: [ValveParams; 3],
    /// Which circuit the valves form: the class's production circuit (default) or the
    /// paper's simplified one (its Fig. 18). Scenario and parameter files select it as
    /// `hydraulics.circuit = "production"` or `"paper"`.
    pub circuit: CircuitVariant,
    /// Second sections of the production circuit: boom 2 (pump 2 joins the boom head on
    /// boom up) and arm 2 (pump 1 joins the arm head on arm in). Unused by the paper
    /// circuit.
    pub confluence: ConfluenceParams,
    /// Regeneration passages of the production circuit (boom down: head to rod; arm in:
    /// rod to head). Unused by the paper circuit.
    pub regeneration: RegenerationParams,
    /// Pressure losses of the lines, hoses and passages between the valves, the
    /// cylinders and the tank (both circuits).
    pub lines: LineParams,
    /// Holding (anti-drift) valves of the production circuit: boom head side and arm rod
    /// side, each with its switch (`enabled`); the paper circuit has none.
    pub holding: HoldingValves,
}

impl Default for HydraulicParams {
    fn default() -> Self {
        let valve = |a_in: f64, a_par: f64, out_extend: f64| ValveParams {
            parallel_feed_area_m2: a_par,
            extend_meter_out_fraction: out_extend,
            overlap: 0.30,
            meter_in_area_m2: a_in,
            meter_out_area_m2: 1.3 * a_in,
            area_exponent: 2.0,
            bypass_area_m2: 1.5e-4,
            bypass_residual: 0.05,
            leakage_m3pspa: 1.5e-14,
        };
        let q_max = 214.5e-3 / 60.0;
        Self {
            density_kgpm3: 870.0,
            bulk_modulus_pa: 1.2e9,
            air_fraction: 0.005,
            vapour_pressure_pa: -0.99e5,
            discharge_coefficient: 0.65,
            laminar_pressure_pa: 5e5,
            pump_max_flow_m3ps: q_max,
            pump_standby_flow_m3ps: 40e-3 / 60.0,
            pump_time_constant_s: 0.08,
            pump_total_power_w: 110e3,
            pump_line_volume_m3: 3e-3,
            negative_control_orifice_m2: 1.6e-5,
            negative_control_destroke_pa: 1.5e6,
            negative_control_full_pa: 0.5e6,
            negative_control_relief_pa: 3.0e6,
            main_relief: ReliefParams {
                cracking_pa: 34.3e6,
                gain_m3pspa: q_max / 1e6,
            },
            port_relief: ReliefParams {
                cracking_pa: 36.8e6,
                gain_m3pspa: 1e-9,
            },
            makeup: ReliefParams {
                cracking_pa: 0.3e5,
                gain_m3pspa: 1e-9,
            },
            valves: [
                valve(1.15e-4, 3e-4, 1.0),
                valve(1.15e-4, 3e-4, 0.3),
                valve(0.95e-4, 5e-5, 1.0),
            ],
            circuit: CircuitVariant::Production,
            confluence: ConfluenceParams::default(),
            regeneration: RegenerationParams::default(),
            lines: LineParams::default(),
            holding: HoldingValves::default(),
        }
    }
}

impl LinkDefaults for ValveParams {
    const KEY: &'static str = "valves";
    fn link_defaults() -> [Self; 3] {
        HydraulicParams::default().valves
    }
}

/// The effective bulk modulus' range: [1e7, 1e15] Pa. Oil in hoses is 1.0-1.4 GPa (the
/// default 1.2 GPa); 10 MPa is oil foaming with air. Admissible up to 1e15: a served
/// scenario stiffer than the server can integrate is refused by its substep limit
/// (`LimitExceeded`, protocol/WIRE.md) long before, and the end keeps every stiffness
/// finite.
const BULK_MODULUS: Range = Range::closed(
    1e7,
    1e15,
    "Pa",
    "admissible: oil with air to far above any oil; oil in hoses 1.0-1.4 GPa; the server's substep limit refuses the stiff end",
);

/// Which pump feeds each link's main spool: pump 1 (index 0) boom (boom 1) and bucket,
/// pump 2 (index 1) the arm (arm 1), in both circuits (the topologies' `main_pump`,
/// [`super::topology`], equal in every variant that fits the layout). The production
/// circuit adds the confluence sections on the other pump ([`ConfluenceParams`]).
pub const PUMP_OF_LINK: [usize; 3] = super::topology::LAYOUT.main_pump;

impl HydraulicParams {
    /// Checks the section; fields are named `hydraulics.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        let f = |s: &str| format!("hydraulics.{s}");
        check(
            &f("density_kgpm3"),
            self.density_kgpm3,
            Range::closed(
                500.0,
                2000.0,
                "kg/m^3",
                "admissible: 500-2,000; hydraulic fluids are 850-1,300 (ISO VG 46: 870)",
            ),
        )?;
        check(&f("bulk_modulus_pa"), self.bulk_modulus_pa, BULK_MODULUS)?;
        check(
            &f("air_fraction"),
            self.air_fraction,
            Range::up_to(
                0.5,
                "1",
                "admissible: up to half the volume; 0.1-1 % is typical",
            ),
        )?;
        check(
            &f("vapour_pressure_pa"),
            self.vapour_pressure_pa,
            Range::new(
                End::Open(-P_ATM),
                End::Open(0.0),
                "Pa",
                "between vacuum and 0 gauge",
            ),
        )?;
        check(
            &f("discharge_coefficient"),
            self.discharge_coefficient,
            Range::new(
                End::Open(0.0),
                End::Open(1.0),
                "1",
                "admissible: a contraction; 0.6-0.7 for spool notches",
            ),
        )?;
        check(
            &f("laminar_pressure_pa"),
            self.laminar_pressure_pa,
            Range::closed(
                1e3,
                1e7,
                "Pa",
                "admissible: 10 mbar to 100 bar; 5 bar estimated",
            ),
        )?;
        let pump_flow = Range::closed(
            1e-7,
            0.1,
            "m^3/s",
            "admissible: up to 6,000 L/min; the class has 214.5 L/min per pump (CAT 320)",
        );
        check(&f("pump_max_flow_m3ps"), self.pump_max_flow_m3ps, pump_flow)?;
        check(
            &f("pump_standby_flow_m3ps"),
            self.pump_standby_flow_m3ps,
            pump_flow,
        )?;
        check(
            &f("pump_standby_flow_m3ps"),
            self.pump_standby_flow_m3ps,
            Range::new(
                End::Unbounded,
                End::Closed(self.pump_max_flow_m3ps),
                "m^3/s",
                "must not exceed pump_max_flow_m3ps",
            ),
        )?;
        check(
            &f("pump_time_constant_s"),
            self.pump_time_constant_s,
            Range::closed(
                1e-3,
                10.0,
                "s",
                "admissible: 1 ms to 10 s; 50-150 ms for servo-piston regulators",
            ),
        )?;
        check(
            &f("pump_total_power_w"),
            self.pump_total_power_w,
            Range::closed(
                1e3,
                1e7,
                "W",
                "admissible: 1 kW to 10 MW; the class has 110 kW",
            ),
        )?;
        self.confluence.validate()?;
        self.regeneration.validate()?;
        self.lines.validate()?;
        self.holding.validate()?;
        check(
            &f("pump_line_volume_m3"),
            self.pump_line_volume_m3,
            Range::closed(
                1e-5,
                0.1,
                "m^3",
                "admissible: 10 mL to 100 L; 3 L estimated",
            ),
        )?;
        check(
            &f("negative_control_orifice_m2"),
            self.negative_control_orifice_m2,
            PASSAGE_AREA,
        )?;
        check(
            &f("negative_control_destroke_pa"),
            self.negative_control_destroke_pa,
            CIRCUIT_PRESSURE,
        )?;
        check(
            &f("negative_control_full_pa"),
            self.negative_control_full_pa,
            Range::up_to(1e8, "Pa", "admissible: up to 1,000 bar"),
        )?;
        check(
            &f("negative_control_full_pa"),
            self.negative_control_full_pa,
            Range::new(
                End::Unbounded,
                End::Open(self.negative_control_destroke_pa),
                "Pa",
                "must be below negative_control_destroke_pa",
            ),
        )?;
        check(
            &f("negative_control_relief_pa"),
            self.negative_control_relief_pa,
            CIRCUIT_PRESSURE,
        )?;
        for (name, r) in [
            ("main_relief", &self.main_relief),
            ("port_relief", &self.port_relief),
            ("makeup", &self.makeup),
        ] {
            r.validate(&f(name))?;
        }
        for (name, v) in LINK_NAMES.iter().zip(&self.valves) {
            v.validate(&format!("hydraulics.valves.{name}"))?;
        }
        Ok(())
    }
}
