//! End-stop contacts in a log: the rows where a logged joint angle is at an end of its
//! joint range (the cylinder at the end of its stroke) or within a small margin of it.
//! Real machines run into their stops all the time; there the motion is the stop's
//! (cushion, penetration, rebound), which the plant's end-stop model (a spring and damper
//! past the stroke, `actuators.end_stop_*`) describes only roughly. The segmentation
//! ([`crate::segment`]) leaves the contacts out of the fit by default, up to the next rest
//! point, or fits through them with that model ([`EndStops`]); the report lists each
//! contact and what was done.

use crate::log::Log;
use serde::{Deserialize, Serialize};

/// What the fit does with the rows where a joint is at an end stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EndStops {
    /// Leave them out (the default): a contact ends the segment before it
    /// ([`crate::segment::SegmentOptions::stop_pad_s`] before it), and the log restarts
    /// at the first rest point after it (a known state), so the rows from the contact to
    /// that rest point are in no segment. The fit never rests on the stop model.
    #[default]
    LeaveOut,
    /// Fit them: the segments run through the contacts with the plant's end-stop model.
    Fit,
}

/// One end-stop contact of a log: consecutive rows with a joint within the margin of an
/// end of its range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Index of the log.
    pub log: usize,
    /// First row of the contact.
    pub first: usize,
    /// Last row of the contact.
    pub last: usize,
    /// Per joint (boom, arm, bucket): `Some(true)` at its upper end, `Some(false)` at its
    /// lower end, `None` clear of both, over the contact.
    pub at: [Option<bool>; 3],
    /// Per joint, the farthest the logged angle went past the end it touched (negative:
    /// it stayed inside, within the margin), deg.
    pub past_deg: [f64; 3],
}

impl Contact {
    /// The joints at their stops, as the report writes them: `arm at its upper stop
    /// (155.07 deg; logged up to 1.09 deg past it)`.
    pub fn describe(&self, range_rad: &[[f64; 2]; 3]) -> String {
        let mut parts = Vec::new();
        for (j, name) in ["boom", "arm", "bucket"].iter().enumerate() {
            if let Some(upper) = self.at[j] {
                let [lo, hi] = range_rad[j];
                let (end, value) = if upper { ("upper", hi) } else { ("lower", lo) };
                let past = self.past_deg[j];
                let how = if past > 0.0 {
                    format!("logged up to {past:.2} deg past it")
                } else {
                    format!("logged within {:.2} deg of it", -past)
                };
                parts.push(format!(
                    "{name} at its {end} stop ({:.2} deg; {how})",
                    value.to_degrees()
                ));
            }
        }
        parts.join(", ")
    }
}

/// Whether joint `j` at `q` rad is within `margin` rad of an end of `range`: `Some(true)`
/// at the upper end, `Some(false)` at the lower.
fn at_end(q: f64, range: [f64; 2], margin: f64) -> Option<bool> {
    let [lo, hi] = range;
    if q >= hi - margin {
        Some(true)
    } else if q <= lo + margin {
        Some(false)
    } else {
        None
    }
}

/// The end-stop contacts in rows `a..=b` of log `li` (`log`): maximal runs of rows where
/// some joint's logged angle is within `margin_rad` of an end of `range_rad`.
pub fn contacts(
    log: &Log,
    li: usize,
    a: usize,
    b: usize,
    range_rad: &[[f64; 2]; 3],
    margin_rad: f64,
) -> Vec<Contact> {
    let mut out: Vec<Contact> = Vec::new();
    let mut open: Option<Contact> = None;
    for r in a..=b {
        let q = log.samples[r].q;
        let ends: [Option<bool>; 3] = [0, 1, 2].map(|j| at_end(q[j], range_rad[j], margin_rad));
        if ends.iter().all(Option::is_none) {
            if let Some(c) = open.take() {
                out.push(c);
            }
            continue;
        }
        let c = open.get_or_insert(Contact {
            log: li,
            first: r,
            last: r,
            at: [None; 3],
            past_deg: [f64::NEG_INFINITY; 3],
        });
        c.last = r;
        for j in 0..3 {
            if let Some(upper) = ends[j] {
                c.at[j] = Some(upper);
                let [lo, hi] = range_rad[j];
                let past = if upper { q[j] - hi } else { lo - q[j] };
                c.past_deg[j] = c.past_deg[j].max(past.to_degrees());
            }
        }
    }
    out.extend(open);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::Sample;

    #[test]
    fn a_contact_is_the_run_of_rows_within_the_margin_of_an_end() {
        // The arm's range [0.3, 2.7] rad; it passes its upper end at rows 3-4 and is
        // within the 0.5 deg margin of it (2.6913 rad) at row 5, not at row 2.
        let arm = [2.0, 2.5, 2.69, 2.71, 2.72, 2.695, 2.6, 2.0];
        let samples = arm
            .iter()
            .enumerate()
            .map(|(k, &q)| Sample {
                t: k as f64 * 0.01,
                u: [0.0; 3],
                q: [0.5, q, 1.0],
                p: [None; 8],
                payload_kg: None,
                soil: None,
            })
            .collect();
        let log = Log {
            source: "l".into(),
            samples,
            pressure_logged: [false; 8],
        };
        let range = [[-1.0, 1.0], [0.3, 2.7], [-0.5, 3.0]];
        let c = contacts(&log, 0, 0, 7, &range, 0.5f64.to_radians());
        assert_eq!(c.len(), 1, "{c:?}");
        assert_eq!((c[0].first, c[0].last), (3, 5));
        assert_eq!(c[0].at, [None, Some(true), None]);
        assert!((c[0].past_deg[1] - 0.02f64.to_degrees()).abs() < 1e-9);
        let d = c[0].describe(&range);
        assert!(d.starts_with("arm at its upper stop (154.70 deg"), "{d}");
    }
}
