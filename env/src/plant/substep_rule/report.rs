//! The named modes of the model behind the substep rule ([`Plant::stiffness_report`]).

use crate::params::topology::LAYOUT;
use crate::plant::Plant;

impl Plant {
    /// The stiffest eigenvalue magnitudes of the model, 1/s, with names: the bound that
    /// sets the substep. Pressure modes are `beta g (1/V1 + 1/V2)` with `g` the largest
    /// conductance connected to the volume (orifice in its laminar band, relief gain);
    /// mechanical modes use the smallest effective piston mass over the joint ranges.
    /// The first three are the single metering, confluence and regeneration paths at
    /// their worst case (every spool fully open, every chamber at its dead volume: the
    /// rule of the fixed 24 substeps before the substep was chosen from the state); the
    /// last is the bound of `Self::stiffness_at` over all states, all paths together.
    pub fn stiffness_report(&self) -> Vec<(&'static str, f64)> {
        let dead = self
            .model
            .params
            .actuators
            .cylinders()
            .map(|c| [c.head_dead_volume_m3, c.rod_dead_volume_m3]);
        let [lam_in, lam_regen, lam_out] = self.path_modes(dead);
        let mut report = vec![
            ("chamber+line through open meter-in orifice(s)", lam_in),
            (
                "head and rod chambers through the regeneration passage",
                lam_regen,
            ),
            ("chamber through open meter-out orifice", lam_out),
        ];
        report.extend(self.fixed_modes());
        report.push((
            "pressure network, all paths together (Gershgorin bound over all states)",
            self.rule.worst,
        ));
        report
    }

    /// The single-path modes (meter-in with the confluence, regeneration, meter-out) of
    /// the three links with every spool fully open, at chamber volumes `vol` (head, rod),
    /// m^3, 1/s. A confluence's two meter-in paths (conductances `g1`, `g2`) from the two
    /// pump lines into one head chamber give `beta (max(g1, g2) / V_line + (g1 + g2) / V)`,
    /// the symmetric mode `beta g (1/V_line + 2/V)` for equal paths.
    pub(crate) fn path_modes(&self, vol: [[f64; 2]; 3]) -> [f64; 3] {
        let f = [1.0; 3];
        let h = &self.model.params.hydraulics;
        let bg = h.bulk_modulus_pa * self.model.circuit.max_conductance(1.0);
        let inv_vline = 1.0 / h.pump_line_volume_m3;
        let paths = &self.model.prep.paths;
        let series = |a: f64, b: f64| a * b / (a * a + b * b).sqrt();
        let mut lam = [0.0f64; 3];
        for i in 0..3 {
            let v = &h.valves[i];
            let [vh, vr] = vol[i];
            for d in 0..2 {
                let extend = d == 1;
                let (v_in, v_out) = if extend { (vh, vr) } else { (vr, vh) };
                let g_in = series(v.meter_in_area_m2 * f[i], paths.meter_in[i][d]);
                let conf = LAYOUT.confluence_on(i, d).filter(|_| paths.production);
                let g_c = if let Some(k) = conf {
                    let a = paths.confluence_shapes[k].v.meter_in_area_m2;
                    series(a * f[i], paths.confluence[k])
                } else {
                    0.0
                };
                lam[0] = lam[0].max(bg * (g_in.max(g_c) * inv_vline + (g_in + g_c) / v_in));
                let g_out = series(v.meter_out_area_m2 * f[i], paths.meter_out[i][d]);
                lam[2] = lam[2].max(bg * g_out / v_out);
                let regen = LAYOUT.regeneration_on(i, d).filter(|_| paths.production);
                if let Some(k) = regen {
                    let a_rg = h.regeneration.area_m2(k);
                    let g = series(a_rg * f[i], paths.regeneration[k]);
                    lam[1] = lam[1].max(bg * g * (1.0 / vh + 1.0 / vr));
                }
            }
        }
        lam
    }

    /// The modes of [`Self::stiffness_report`] that the substep rule takes at their
    /// worst case whatever the state, 1/s, with names.
    pub(crate) fn fixed_modes(&self) -> Vec<(&'static str, f64)> {
        let h = &self.model.params.hydraulics;
        let c = &self.model.circuit;
        let beta = h.bulk_modulus_pa;
        let vline = h.pump_line_volume_m3;
        let mut lam_relief: f64 = 0.0;
        let mut lam_bypass: f64 = 0.0;
        for (i, cyl) in self.model.params.actuators.cylinders().iter().enumerate() {
            let v = &h.valves[i];
            let vmin = cyl.head_dead_volume_m3.min(cyl.rod_dead_volume_m3);
            lam_relief = lam_relief.max(beta * h.port_relief.gain_m3pspa / vmin);
            lam_bypass = lam_bypass.max(beta * c.max_conductance(v.bypass_area_m2) / vline);
        }
        lam_relief = lam_relief.max(beta * h.main_relief.gain_m3pspa / vline);
        let m_eff = self.rule.m_eff;
        let act = &self.model.params.actuators;
        let mut lam_fric: f64 = 0.0;
        let mut lam_stop: f64 = 0.0;
        let mut lam_hyd: f64 = 0.0;
        for (i, cyl) in act.cylinders().iter().enumerate() {
            // Seal viscous friction; the stick state constrains a joint instead of adding
            // a stiff near-zero-speed damper, and Coulomb friction has no derivative.
            lam_fric = lam_fric.max(cyl.viscous_friction_nspm / m_eff[i]);
            lam_stop = lam_stop.max(
                (act.end_stop_stiffness_npm / m_eff[i]).sqrt()
                    + act.end_stop_damping_nspm / m_eff[i],
            );
            let k_hyd = beta
                * (self.model.areas[i][0].powi(2) / cyl.head_dead_volume_m3
                    + self.model.areas[i][1].powi(2) / cyl.rod_dead_volume_m3);
            lam_hyd = lam_hyd.max((k_hyd / m_eff[i]).sqrt());
        }
        let p = &self.model.params.pilot;
        // The track-ground contact of a free base: `c m + sqrt(k m)` with the tumblers'
        // mobility (0 with the base fixed).
        let lam_track = self.model.base.as_ref().map_or(0.0, |b| {
            let m = self.rule.track_mobility;
            b.damping * m + (b.stiffness * m).sqrt()
        });
        // The holding valves' poppets: first order at `1 / tau` (0 where none is fitted).
        let lam_poppet = self
            .model
            .prep
            .holding
            .iter()
            .filter(|hv| hv.enabled)
            .map(|hv| hv.inv_tau)
            .fold(0.0, f64::max);
        vec![
            ("track-ground contact at the tumblers", lam_track),
            ("pump line through open centre bypass", lam_bypass),
            ("relief valves", lam_relief),
            ("cylinder seal viscous friction", lam_fric),
            ("end stops", lam_stop),
            ("hydraulic spring (oil column)", lam_hyd),
            ("main spool", p.spool_natural_frequency_radps),
            ("holding valve poppets", lam_poppet),
        ]
    }
}
