//! Stage 6, contact: soil support with support friction, the bucket's resistance in the
//! layer it cuts (Balovnev, [`crate::soil`]) with the pile ahead of its edge, and the
//! soil carried in the bucket.

use super::{tip_rate, Kinematics, Outputs};
use crate::mechanics::{BasePose, PointMass};
use crate::params::SoilParams;
use crate::plant::index::{CARRIED_SOIL, CUT_SOIL, PILE_SOIL, SOIL_FLOOR, SPILT_SOIL};
use crate::plant::model::Model;
use crate::plant::state::N_STATES;
pub(crate) use crate::soil::pile_load;

/// Penetration over which the soil's normal damping builds up, m: the damping force is
/// `c v_n d / (d + d_0)`, so the contact force is continuous at first touch (a damper
/// acting at zero penetration would jump to `c |v_n|`; Hunt-Crossley-type contact). 1 mm
/// (estimated: small against the centimetres of penetration the support is for).
pub(crate) const SOIL_DAMPING_ONSET_M: f64 = 1e-3;

/// The rate of the floor under the tip, m/s, towards `cut` (the tip's depth below the
/// surface line, or the ground's where the tip is above it), from the floor `floor` (its
/// depth below the line), at tip speed `speed` along the surface: below the
/// floor the edge cuts its way down, so the floor follows the tip over
/// [`SOIL_DAMPING_ONSET_M`] of penetration, but no faster than the tip can descend
/// without the bucket's bottom touching (`speed tan(clearance)`, `clearance_slope`); above
/// it the floor comes up to the tip as the tip moves along by one cut length
/// (`inv_cut_length` = 1 / cut length). Pressing down faster than the clearance allows,
/// or at rest, penetrates below the floor and meets the support.
#[inline(always)]
pub(crate) fn floor_rate(
    cut: f64,
    floor: f64,
    speed: f64,
    inv_cut_length: f64,
    clearance_slope: f64,
) -> f64 {
    let gap = cut - floor;
    if gap > 0.0 {
        (gap / SOIL_DAMPING_ONSET_M).min(clearance_slope) * speed
    } else {
        gap * speed * inv_cut_length
    }
}

/// What the contact stage hands the rigid body: the soil's generalised forces on the
/// front's absolute angles, N m, and on the base's `(z, theta)`, N and N m (zero with the
/// base fixed), and the soil carried in the bucket as a point mass (none when empty).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ContactLoads {
    /// On the front's absolute angles, N m.
    pub front: [f64; 3],
    /// On the base's heave and pitch, N and N m.
    pub base: [f64; 2],
    /// The bucket's contents.
    pub carried: Option<PointMass>,
}

impl Model {
    /// The soil carried in the bucket (`x`'s carried volume, if any) as a point mass at
    /// the payload point: its weight over gravity, kg. The rigid-body stage and the
    /// stick-slip arrest impulse ([`crate::plant::Plant`]'s events) take the same one.
    #[inline(always)]
    pub(crate) fn carried_load(&self, x: &[f64; N_STATES]) -> Option<PointMass> {
        let soil = self.params.soil.as_ref()?;
        let carried = x[CARRIED_SOIL];
        (carried > 0.0).then(|| PointMass {
            mass_kg: soil.unit_weight_npm3 * carried / self.params.mechanics.gravity_mps2,
            at_m: self.params.mechanics.payload_com_m,
        })
    }

    /// Stage 6, contact: the soil at the bucket (support below the floor with support
    /// friction, the resistance of the layer above the tip after Balovnev
    /// ([`crate::soil`]) with the surcharge and drag of the pile ahead of the edge) as
    /// generalised forces on the absolute angles, and the soil carried in the bucket as a
    /// point mass for the rigid body; the rates of the soil floor and of the cut, pile,
    /// carried and spilt volumes written to `dx`.
    #[inline(always)]
    pub(crate) fn contact_stage<const DIAG: bool>(
        &self,
        x: &[f64; N_STATES],
        kin: &Kinematics,
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) -> ContactLoads {
        if let Some(soil) = &self.params.soil {
            let (q, q_base) =
                self.soil_forces::<DIAG>(soil, x, &kin.sc, &kin.phid, &kin.base, dx, out);
            ContactLoads {
                front: q,
                base: q_base,
                carried: self.carried_load(x),
            }
        } else {
            if DIAG {
                out.tip = kin.base.to_world(self.front.tip_jacobian(&kin.sc).0);
            }
            ContactLoads {
                front: [0.0; 3],
                base: [0.0; 2],
                carried: None,
            }
        }
    }

    /// The soil forces and volume rates of [`Self::contact_stage`]: generalised forces on
    /// the front's absolute angles and on the base's `(z, theta)` (zero with the base
    /// fixed). The soil lies in the ground's frame: with the base free, the tip's position
    /// and velocity are taken there and the forces brought back to the base frame
    /// ([`BasePose`]).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn soil_forces<const DIAG: bool>(
        &self,
        soil: &SoilParams,
        x: &[f64; N_STATES],
        sc: &[(f64, f64); 3],
        phid: &[f64; 3],
        base: &BasePose,
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) -> ([f64; 3], [f64; 2]) {
        let (tip_b, tj) = self.front.tip_jacobian(sc);
        // Base pitch: the tip in the ground's frame, where the soil is.
        let tip = base.to_world(tip_b);
        let tipd = base.velocity_to_world(tip_b, tip_rate(&tj, phid));
        let (sa, ca) = self.prep.soil_frame;
        let n = [-sa, ca];
        let t = [ca, sa];
        let (depth, surface, _) = self.ground_depth(soil, tip);
        let vn = n[0] * tipd[0] + n[1] * tipd[1];
        let vt = t[0] * tipd[0] + t[1] * tipd[1];
        let floor = x[SOIL_FLOOR];
        let mut f = [0.0; 2];
        // Support: spring-damper on penetration below the floor (its depth below the
        // surface line, not the terrain's face: soil laid down on it or a trench wall ahead
        // is cut, not pressed), Coulomb friction.
        let below_line = depth - surface;
        let pen = below_line - floor;
        let z = vt / soil.friction_smoothing_mps;
        let sgn = z / (1.0 + z * z).sqrt();
        if pen > 0.0 {
            let fn_ = (soil.stiffness_npm * pen
                - soil.damping_nspm * vn * pen / (pen + SOIL_DAMPING_ONSET_M))
                .max(0.0);
            let ft = -soil.friction_coefficient * fn_ * sgn;
            f = [fn_ * n[0] + ft * t[0], fn_ * n[1] + ft * t[1]];
        }
        let speed = vt.abs();
        let pile = x[PILE_SOIL].max(0.0);
        // Cutting: the layer between the ground and the tip, against the cutting direction
        // and (for beta + delta < 90 deg) into the soil; the pile pushed ahead adds its
        // surcharge and its drag.
        if let (Some(law), true) = (&self.prep.cutting, depth > 0.0) {
            // Cutting face: from the tip towards the bucket pin, i.e. minus the bucket line.
            let (s3, c3) = base.angle_to_world(sc[2]);
            let face_t = -(t[0] * c3 + t[1] * s3) * sgn.signum();
            let face_n = -(n[0] * c3 + n[1] * s3);
            // Rake angle between the face and the surface behind the cut.
            let beta = face_n.atan2(-face_t);
            let (q_pile, drag) = pile_load(soil, pile);
            let c = law.force(beta, depth, speed, soil.surcharge_pa + q_pile);
            let h = c.tangential_n + drag;
            let fc = [
                -h * sgn * t[0] - c.normal_n * sgn.abs() * n[0],
                -h * sgn * t[1] - c.normal_n * sgn.abs() * n[1],
            ];
            f = [f[0] + fc[0], f[1] + fc[1]];
            if DIAG {
                out.cutting_force = fc;
                out.rake_angle = beta;
                out.pile_drag = drag * sgn.abs();
            }
        }
        // Base pitch: the force in the base frame, on the front and on the base.
        let fb = base.to_base(f);
        let mut q = [0.0; 3];
        for j in 0..3 {
            q[j] = fb[0] * tj[j][0] + fb[1] * tj[j][1];
        }
        let q_base = base.generalised(tip_b, fb);
        // The floor under the tip ([`floor_rate`]). The cut layer joins the pile ahead of the edge; the
        // pile feeds the bucket over the fill length while the bucket moves towards its
        // opening and is not full, and spills around the side plates beyond its largest
        // size. Ground with no unit weight (hard ground) is not cut.
        if self.prep.cutting.is_some() {
            let target = below_line.max(-surface);
            dx[SOIL_FLOOR] = floor_rate(
                target,
                floor,
                speed,
                self.prep.inv_cut_length,
                self.prep.clearance_slope,
            );
            let cut_rate = soil.cutting_width_m * depth.max(0.0) * speed;
            // Soil enters the bucket only when the tip moves towards the opening (the
            // bucket frame's -y side; the bowl and its mass are on +y); moving back, the
            // bucket's shell pushes the pile.
            let (s3, c3) = base.angle_to_world(sc[2]);
            let towards_opening = vt * (t[0] * s3 - t[1] * c3) > 0.0;
            let room = x[CARRIED_SOIL] * soil.swell_factor < soil.bucket_capacity_m3;
            let fill = if towards_opening && room && depth > 0.0 {
                pile * speed * self.prep.inv_fill_length
            } else {
                0.0
            };
            let spill = (pile - self.prep.pile_max_m3).max(0.0) * speed * self.prep.inv_fill_length;
            dx[CUT_SOIL] = cut_rate;
            dx[PILE_SOIL] = cut_rate - fill - spill;
            dx[CARRIED_SOIL] = fill;
            dx[SPILT_SOIL] = spill;
        }
        if DIAG {
            out.contact_force = f;
            out.penetration = depth.max(0.0);
            out.tip_rate = tipd;
            out.tip = tip;
            out.surface_height = surface;
        }
        (q, q_base)
    }
}
