//! The terrain: a height profile along the task's plane that cutting lowers and spillage
//! raises, so that a second pass meets the trench of the first.
//!
//! The profile is the height of the ground above the soil's surface line
//! ([`crate::params::SoilParams`] `point_m`, `incline_rad`) in cells of `terrain_cell_m`
//! along it, from `terrain_start_m` for `terrain_length_m` (at most 8000 cells: the
//! declared ranges bound the memory); outside it the ground is the undisturbed line. Every
//! cell stays within the declared admissible heights [`TERRAIN_HEIGHT_M`] (a cut below
//! its floor lowers a cell to the floor, spillage above its top is lost): what the
//! observation of the surface ahead is bounded by. It is
//! discrete state of the plant: held constant through a control step (the derivative reads
//! it) and updated after each step from the tip's path, deterministically.

use crate::error::ParamError;
use crate::params::check::{check, declare, End, Range};
use crate::params::{SoilParams, MAX_PROFILE_POINTS, TERRAIN_HEIGHT, TERRAIN_HEIGHT_M};

/// The starting profile's height above the surface line at `s` (m along it), m: the
/// breakpoints `profile` (`[s, h]`, sorted by `s`) piecewise linear, level beyond its
/// ends; 0 without one.
pub fn profile_height(profile: &[[f64; 2]], s: f64) -> f64 {
    let k = profile.partition_point(|b| b[0] <= s);
    match (k.checked_sub(1).map(|j| &profile[j]), profile.get(k)) {
        (None, None) => 0.0,
        (None, Some(b)) | (Some(b), None) => b[1],
        // a[0] <= s < b[0]: the segment has a length.
        (Some(a), Some(b)) => a[1] + (b[1] - a[1]) * (s - a[0]) / (b[0] - a[0]),
    }
}

/// Checks a starting profile (a scraping contact's `profile_m`): at most
/// [`MAX_PROFILE_POINTS`], each `s` within 50 m of the soil's point and not before the one
/// ahead of it, each height in [`TERRAIN_HEIGHT`]. Fields are named `profile_m[i][0]`
/// (along) and `profile_m[i][1]` (height); the scenario's validation prefixes them. The
/// element checks are declared first as the list's generic entries (`profile_m[i][0]`, any `i`),
/// so that [`crate::params::check::declared`] lists them for a profile of any length,
/// none included.
pub fn validate_profile(profile: &[[f64; 2]]) -> Result<(), ParamError> {
    let n = profile.len();
    const COUNT: Range = Range::up_to(
        MAX_PROFILE_POINTS as f64,
        "points",
        "admissible: at most 4096 breakpoints (params::MAX_PROFILE_POINTS), bounding the profile's memory",
    );
    const ALONG: Range = Range::closed(-50.0, 50.0, "m", "admissible: within 50 m of the point");
    /// Sorted: `s` not below the breakpoint before it (no bound for the first).
    fn sorted(before: f64) -> Range {
        Range::new(
            if before.is_finite() {
                End::Closed(before)
            } else {
                End::Unbounded
            },
            End::Unbounded,
            "m",
            "must not be below profile_m[i-1][0], the point before it: the breakpoints sorted along the surface",
        )
    }
    check("profile_m", n as f64, COUNT)?;
    declare("profile_m[i][0]", ALONG);
    declare("profile_m[i][0]", sorted(f64::NEG_INFINITY));
    declare("profile_m[i][1]", TERRAIN_HEIGHT);
    let mut before = f64::NEG_INFINITY;
    for (i, &[s, h]) in profile.iter().enumerate() {
        let field = format!("profile_m[{i}][0]");
        check(&field, s, ALONG)?;
        check(&field, s, sorted(before))?;
        before = s;
        check(&format!("profile_m[{i}][1]"), h, TERRAIN_HEIGHT)?;
    }
    Ok(())
}

/// A height profile along the soil's surface line.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    /// Along-surface coordinate of the first cell's start, m.
    start: f64,
    /// Cell length, m.
    cell: f64,
    /// `1 / cell`, 1/m.
    inv_cell: f64,
    /// Height of each cell (at its centre) above the surface line, m.
    heights: Vec<f64>,
    /// The heights at the start (for [`Self::reset`]).
    initial: Vec<f64>,
}

impl Terrain {
    /// The profile of validated soil parameters from the validated starting profile
    /// `profile` ([`validate_profile`], [`profile_height`]; level where it is empty), with
    /// the soil's initial trench cut into it (lowered to the trench's floor where it is
    /// above it).
    pub fn new(soil: &SoilParams, profile: &[[f64; 2]]) -> Self {
        let n = soil.terrain_cells().max(2);
        let cell = soil.terrain_cell_m;
        let start = soil.terrain_start_m;
        let [a, b, depth] = soil.initial_trench_m;
        let (lo, hi) = (a.min(b), a.max(b));
        let initial: Vec<f64> = (0..n)
            .map(|i| {
                let c = start + (i as f64 + 0.5) * cell;
                let h = profile_height(profile, c);
                if depth > 0.0 && c >= lo && c <= hi {
                    h.min(-depth)
                } else {
                    h
                }
            })
            .collect();
        Self {
            start,
            cell,
            inv_cell: 1.0 / cell,
            heights: initial.clone(),
            initial,
        }
    }

    /// Back to the profile at the start.
    pub fn reset(&mut self) {
        self.heights.copy_from_slice(&self.initial);
    }

    /// The heights of the cells above the surface line, m.
    pub fn heights(&self) -> &[f64] {
        &self.heights
    }

    /// Cell length, m.
    pub fn cell_m(&self) -> f64 {
        self.cell
    }

    /// Along-surface coordinate of the centre of cell `i`, m.
    pub fn centre(&self, i: usize) -> f64 {
        self.start + (i as f64 + 0.5) * self.cell
    }

    /// The ground's height above the surface line at `s` (m along it), m: linear between
    /// cell centres, the undisturbed line (0) outside the profile.
    #[inline]
    pub fn height_at(&self, s: f64) -> f64 {
        let u = (s - self.start) * self.inv_cell - 0.5;
        let n = self.heights.len();
        if !(u > -1.0 && u < n as f64) {
            return 0.0;
        }
        let i = u.floor();
        let f = u - i;
        let i = i as isize;
        let at = |k: isize| {
            if k < 0 || k >= n as isize {
                0.0
            } else {
                self.heights[k as usize]
            }
        };
        at(i) + f * (at(i + 1) - at(i))
    }

    /// The height of the ground face the tip at `s` meets, m: the higher of the ground
    /// one cell behind and one cell ahead of it (behind the tip of a cut the ground has
    /// been lowered to the tip; ahead it is still whole).
    #[inline]
    pub fn face_at(&self, s: f64) -> f64 {
        self.height_at(s - self.cell)
            .max(self.height_at(s + self.cell))
    }

    /// Cuts the ground along the tip's path from `(s0, z0)` to `(s1, z1)` (along the
    /// surface and height above it, m): every cell whose centre the tip passed over is
    /// lowered to the tip's height there (linear along the path) if it was above it, and
    /// not below the floor of [`TERRAIN_HEIGHT_M`].
    /// Returns the volume removed per metre of width, m^2.
    pub fn cut(&mut self, (s0, z0): (f64, f64), (s1, z1): (f64, f64)) -> f64 {
        let (lo, hi) = (s0.min(s1), s0.max(s1));
        let Some((a, b)) = self.cells_in(lo, hi) else {
            return 0.0;
        };
        let mut removed = 0.0;
        for i in a..=b {
            let c = self.centre(i);
            let z = if hi > lo {
                z0 + (z1 - z0) * (c - s0) / (s1 - s0)
            } else {
                z0.min(z1)
            };
            // Not below the floor (a NaN stays NaN and cuts nothing).
            let z = if z < TERRAIN_HEIGHT_M[0] {
                TERRAIN_HEIGHT_M[0]
            } else {
                z
            };
            if self.heights[i] > z {
                removed += (self.heights[i] - z) * self.cell;
                self.heights[i] = z;
            }
        }
        removed
    }

    /// Raises the ground evenly over `[lo, hi]` (along the surface, m) by a volume per
    /// metre of width `area` (m^2); what falls outside the profile, or would raise a cell
    /// above the top of [`TERRAIN_HEIGHT_M`], is lost to it.
    pub fn deposit(&mut self, lo: f64, hi: f64, area: f64) {
        if area.is_nan() || area <= 0.0 {
            return;
        }
        let Some((a, b)) = self.cells_in(lo.min(hi), lo.max(hi)) else {
            return;
        };
        let dh = area / ((b - a + 1) as f64 * self.cell);
        for h in &mut self.heights[a..=b] {
            *h = (*h + dh).min(TERRAIN_HEIGHT_M[1]);
        }
    }

    /// Volume per metre of width removed from the profile since the start, m^2 (negative
    /// where more was deposited than cut).
    pub fn removed_area(&self) -> f64 {
        self.initial
            .iter()
            .zip(&self.heights)
            .map(|(a, b)| (a - b) * self.cell)
            .sum()
    }

    /// The first and last cell whose centre lies in `[lo, hi]`, if any.
    fn cells_in(&self, lo: f64, hi: f64) -> Option<(usize, usize)> {
        let n = self.heights.len() as f64;
        let a = ((lo - self.start) * self.inv_cell - 0.5).ceil().max(0.0);
        let b = ((hi - self.start) * self.inv_cell - 0.5)
            .floor()
            .min(n - 1.0);
        (a.is_finite() && b.is_finite() && a <= b).then_some((a as usize, b as usize))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_lowers_the_cells_passed_over_and_the_volume_is_counted() {
        let soil = SoilParams::default();
        let mut t = Terrain::new(&soil, &[]);
        assert_eq!(t.height_at(0.3), 0.0);
        // A 10 cm deep pass from s = 1 m back to s = 0.
        let removed = t.cut((1.0, -0.1), (0.0, -0.1));
        assert!((removed - 0.1).abs() < 0.1 * 0.03, "{removed}");
        assert!((t.height_at(0.5) + 0.1).abs() < 1e-12);
        assert!((t.removed_area() - removed).abs() < 1e-12);
        // A second pass at the same depth removes nothing; the face it meets is the trench.
        assert_eq!(t.cut((1.0, -0.1), (0.0, -0.1)), 0.0);
        assert!((t.face_at(0.5) + 0.1).abs() < 1e-12);
        // Spillage raises it again.
        t.deposit(0.0, 1.0, 0.05);
        assert!((t.removed_area() - (removed - 0.05)).abs() < 1e-12);
        t.reset();
        assert_eq!(t.removed_area(), 0.0);
        // Far outside the profile the ground is the undisturbed line.
        assert_eq!(t.height_at(1e9), 0.0);
        assert_eq!(t.height_at(f64::NAN), 0.0);
    }

    #[test]
    fn an_initial_trench_is_in_the_profile() {
        let soil = SoilParams {
            initial_trench_m: [-1.0, 2.0, 0.1],
            ..SoilParams::default()
        };
        let t = Terrain::new(&soil, &[]);
        assert!((t.height_at(0.0) + 0.1).abs() < 1e-12);
        assert_eq!(t.height_at(3.0), 0.0);
        let below: f64 = -t.heights().iter().sum::<f64>() * t.cell_m();
        assert!((below - 0.3).abs() < 0.02 * 0.3, "{below}");
        assert_eq!(t.removed_area(), 0.0);
    }

    #[test]
    fn a_starting_profile_is_in_the_terrain_and_the_trench_is_cut_into_it() {
        // A bump 20 cm high from s = 0 to 1 (ramps of 0.2 m), a trench 10 cm deep from
        // s = 0.5 to 2: over the trench the ground is at its floor where the profile is
        // above it and where the profile is already lower it is left.
        let soil = SoilParams {
            initial_trench_m: [0.5, 2.0, 0.1],
            ..SoilParams::default()
        };
        let profile = [[0.0, 0.0], [0.2, 0.2], [0.8, 0.2], [1.0, -0.3]];
        assert!(validate_profile(&profile).is_ok());
        let t = Terrain::new(&soil, &profile);
        // Level at the first point's height before it, at the last's after it.
        assert_eq!(t.height_at(-3.0), 0.0);
        assert!((t.height_at(0.1) - 0.1).abs() < 1e-12);
        assert!((t.height_at(0.41) - 0.2).abs() < 1e-12);
        assert!((t.height_at(0.61) + 0.1).abs() < 1e-12);
        assert!((t.height_at(1.51) + 0.3).abs() < 1e-12);
        assert!((t.height_at(3.01) + 0.3).abs() < 1e-12);
        // Beyond the terrain's extent, the undisturbed line.
        assert_eq!(
            t.height_at(soil.terrain_start_m + soil.terrain_length_m + 1.0),
            0.0
        );
        assert_eq!(t.removed_area(), 0.0);
    }

    #[test]
    fn cutting_and_spillage_keep_the_cells_within_the_admissible_heights() {
        let [lo, hi] = TERRAIN_HEIGHT_M;
        let mut t = Terrain::new(&SoilParams::default(), &[]);
        let removed = t.cut((1.0, -10.0), (0.0, -10.0));
        assert!((t.height_at(0.5) - lo).abs() < 1e-12);
        assert!((removed + lo).abs() < 0.03 * -lo, "{removed}");
        t.deposit(0.0, 1.0, 100.0);
        assert!((t.height_at(0.5) - hi).abs() < 1e-12);
        // A path that is not a number cuts nothing.
        t.reset();
        assert_eq!(t.cut((1.0, f64::NAN), (0.0, f64::NAN)), 0.0);
        assert_eq!(t.removed_area(), 0.0);
    }
}
