//! The terrain's update after each control step: the tip's path cuts it, the soil spilt
//! in the step goes down behind the edge, and the pile stays behind when the bucket
//! leaves the ground.

use super::index::{JOINT_ANGLE, PILE_SOIL, SPILT_SOIL};
use super::state::N_STATES;
use super::Plant;

impl Plant {
    /// Updates the terrain from the step that went from `x0` to `x` (the new state, whose
    /// pile and spilt volumes it may move): cells the tip passed over are lowered to it;
    /// the soil spilt during the step is laid down behind the edge (from 2 cells to 2 cells
    /// plus the cut length behind the tip); when the tip is above the ground at the end
    /// of the step, the pile is left there (spilt, laid down over the fill length ahead
    /// of the tip). Deterministic; nothing on hard ground (not cut) or in free space.
    pub(crate) fn update_ground(&mut self, x0: &[f64; N_STATES], x: &mut [f64; N_STATES]) {
        let Some(soil) = &self.model.params.soil else {
            return;
        };
        if self.model.prep.cutting.is_none() || self.model.terrain.is_none() {
            return;
        }
        let q = |x: &[f64; N_STATES]| [x[JOINT_ANGLE], x[JOINT_ANGLE + 1], x[JOINT_ANGLE + 2]];
        let tip0 = self.model.front.pins(&q(x0)).tip;
        let tip1 = self.model.front.pins(&q(x)).tip;
        let on_line = |tip: [f64; 2]| {
            let (sa, ca) = self.model.prep.soil_frame;
            let (dx, dy) = (tip[0] - soil.point_m[0], tip[1] - soil.point_m[1]);
            (ca * dx + sa * dy, -sa * dx + ca * dy)
        };
        let (p0, p1) = (on_line(tip0), on_line(tip1));
        let cell = soil.terrain_cell_m;
        let dir = if p1.0 >= p0.0 { 1.0 } else { -1.0 };
        let per_width = soil.swell_factor / soil.cutting_width_m;
        let spilt = (x[SPILT_SOIL] - x0[SPILT_SOIL]).max(0.0);
        let terrain = self.model.terrain.as_mut().expect("checked above");
        terrain.cut(p0, p1);
        if spilt > 0.0 {
            let a = p1.0 - dir * 2.0 * cell;
            terrain.deposit(a, a - dir * soil.cut_length_m, spilt * per_width);
        }
        let depth = self.model.ground_depth(soil, tip1).0;
        let pile = x[PILE_SOIL];
        if depth < 0.0 && pile > 0.0 {
            x[SPILT_SOIL] += pile;
            x[PILE_SOIL] = 0.0;
            let terrain = self.model.terrain.as_mut().expect("checked above");
            terrain.deposit(p1.0, p1.0 + dir * soil.fill_length_m, pile * per_width);
        }
    }

    /// The terrain under the soil surface (None in free space).
    pub fn terrain(&self) -> Option<&crate::terrain::Terrain> {
        self.model.terrain.as_ref()
    }
}
