//! Multiple shooting: the logs cut into segments, each simulated from its own start
//! state (the logged angles and, where logged, pressures) with the logged commands. The
//! rows where a joint is at an end stop ([`crate::stops`]) are left out of the segments,
//! or fitted through, as [`SegmentOptions::end_stops`] says.

use crate::log::Log;
use crate::stops::{contacts, Contact, EndStops};
use excavator_env::{ParamError, Plant, PlantParams};

/// How the logs are cut into segments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentOptions {
    /// Target length of a segment, s. Default 10: long enough for the slow effects
    /// (leakage drift, the pump regulator), short enough that a first guess 30 % off does
    /// not drift far from the log before the next restart.
    pub segment_s: f64,
    /// Shortest segment kept, s. Default 2.
    pub min_segment_s: f64,
    /// A time step longer than this is a gap, s: no segment crosses it. Default 0.5.
    pub max_gap_s: f64,
    /// A sample is a rest point (a preferred cut) when every valve command has been
    /// neutral for this long before it and the angles have moved less than
    /// [`REST_MOTION_DEG`], s. Default 0.5 (the spools are closed well within it).
    pub rest_s: f64,
    /// The joint ranges (boom, arm, bucket) `[min, max]` whose ends are the end stops,
    /// rad: the base parameters' ([`crate::log::Limits`]). `None`: no end-stop contact is
    /// looked for. Default `None`; [`crate::Options::for_params`] sets the base's.
    pub joint_range_rad: Option<[[f64; 2]; 3]>,
    /// A joint whose logged angle is within this of an end of its range is at its stop,
    /// deg. Default 0.5 (estimated: some 20 counts of a 14-bit resolver, so that the
    /// approach's last samples and a stop a little off the base's geometry count, and
    /// far inside the excitation's margins).
    pub stop_margin_deg: f64,
    /// Left out on each side of an end-stop contact with [`EndStops::LeaveOut`], s.
    /// Default 0.1 (estimated: the ten rows of the central difference a restart's rates
    /// are taken from stay clear of the contact).
    pub stop_pad_s: f64,
    /// What the fit does with the end-stop contacts. Default [`EndStops::LeaveOut`].
    pub end_stops: EndStops,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        Self {
            segment_s: 10.0,
            min_segment_s: 2.0,
            max_gap_s: 0.5,
            rest_s: 0.5,
            joint_range_rad: None,
            stop_margin_deg: 0.5,
            stop_pad_s: 0.1,
            end_stops: EndStops::LeaveOut,
        }
    }
}

/// Largest angle change over the rest window for a rest point, deg (four counts of a
/// 14-bit resolver).
pub const REST_MOTION_DEG: f64 = 0.09;

/// One segment: rows `start..=end` of log `log`, simulated from the state at `start`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Index of the log.
    pub log: usize,
    /// First row (the start state).
    pub start: usize,
    /// Last row.
    pub end: usize,
    /// Whether the start is a rest point (then the start rates are zero).
    pub at_rest: bool,
}

fn neutral(u: &[f64; 3]) -> bool {
    u.iter().all(|v| *v == 0.0)
}

/// Whether row `r` of `log` is a rest point ([`SegmentOptions::rest_s`]).
fn is_rest(log: &Log, r: usize, rest_s: f64) -> bool {
    let s = &log.samples;
    let t = s[r].t;
    if r == 0 {
        return neutral(&s[0].u);
    }
    let mut k = r;
    loop {
        let a = &s[k];
        if !neutral(&a.u) {
            return false;
        }
        if (0..3).any(|j| (a.q[j] - s[r].q[j]).abs().to_degrees() > REST_MOTION_DEG) {
            return false;
        }
        if t - a.t >= rest_s {
            return true;
        }
        if k == 0 {
            return false;
        }
        k -= 1;
    }
}

/// An end-stop contact and what became of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    /// The contact (contacts nearer than a segment's length, with the pads, are one).
    pub contact: Contact,
    /// The times `[from, to]` of the log around the contact that no segment covers
    /// ([`EndStops::LeaveOut`]), s; `None` where the segments run through it
    /// ([`EndStops::Fit`], or in a section that works soil).
    pub left_out_s: Option<[f64; 2]>,
    /// What was done with it, and why.
    pub why: &'static str,
}

/// The segments of a set of logs, and their end-stop contacts.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Cut {
    /// The segments, in log and time order.
    pub segments: Vec<Segment>,
    /// The end-stop contacts, in log and time order.
    pub stops: Vec<Stop>,
}

/// Cuts every log into segments ([`cut`]), without the end-stop contacts.
pub fn segments(logs: &[Log], o: &SegmentOptions) -> Vec<Segment> {
    cut(logs, o).segments
}

/// Contacts whose rows, with the pads, lie closer than a shortest segment are one.
fn merge_close(cs: Vec<Contact>, log: &Log, o: &SegmentOptions) -> Vec<Contact> {
    let s = &log.samples;
    let mut out: Vec<Contact> = Vec::new();
    for c in cs {
        match out.last_mut() {
            Some(p) if s[c.first].t - s[p.last].t < 2.0 * o.stop_pad_s + o.min_segment_s => {
                p.last = c.last;
                for j in 0..3 {
                    p.at[j] = p.at[j].or(c.at[j]);
                    p.past_deg[j] = p.past_deg[j].max(c.past_deg[j]);
                }
            }
            _ => out.push(c),
        }
    }
    out
}

/// The rows of section `a..=b` that the segments may cover around its end-stop
/// contacts `cs`: from the section's start to [`SegmentOptions::stop_pad_s`] before the
/// first contact, then from the first rest point at least the pad after each contact (a
/// known state: the spools' positions are not logged, and a restart in motion after a
/// contact, the joint leaving its stop at full flow, would start them closed) to the pad
/// before the next; nothing after a contact that no rest point follows.
fn pieces(
    log: &Log,
    a: usize,
    b: usize,
    cs: &[Contact],
    o: &SegmentOptions,
) -> Vec<(usize, usize)> {
    let s = &log.samples;
    let pad = o.stop_pad_s;
    let mut out = Vec::new();
    let mut start = Some(a);
    for c in cs {
        if let Some(st) = start.filter(|st| *st < c.first) {
            // The last row at least `pad` before the contact.
            let mut end = c.first;
            while end > st && s[end].t > s[c.first].t - pad {
                end -= 1;
            }
            if end > st {
                out.push((st, end));
            }
        }
        // A rest point inside a later contact (a joint resting at its stop) is passed by
        // that contact in turn.
        start =
            (c.last + 1..=b).find(|&r| s[r].t >= s[c.last].t + pad && is_rest(log, r, o.rest_s));
    }
    if let Some(st) = start.filter(|st| *st < b) {
        out.push((st, b));
    }
    out
}

/// Cuts every log into segments: sections split at gaps and at changes of payload or
/// soil flag, each section into segments of about `segment_s`, cut at the rest point
/// nearest the target length where one lies within half a segment of it (else the first
/// up to twice the length, else at the target). A section with the soil flag set is one
/// segment: the soil's state at a cut is not in the log. With
/// [`SegmentOptions::joint_range_rad`], the end-stop contacts are found and, with
/// [`EndStops::LeaveOut`], split the sections: the rows from the pad before a contact to
/// the first rest point after it are in no segment (but in a soil section, which runs
/// whole, fitted through); with [`EndStops::Fit`] they are only listed.
pub fn cut(logs: &[Log], o: &SegmentOptions) -> Cut {
    let mut out = Cut::default();
    for (li, log) in logs.iter().enumerate() {
        let s = &log.samples;
        let mut a = 0;
        while a < s.len() {
            let mut b = a;
            while b + 1 < s.len()
                && s[b + 1].t - s[b].t <= o.max_gap_s
                && s[b + 1].payload_kg == s[a].payload_kg
                && s[b + 1].soil == s[a].soil
            {
                b += 1;
            }
            let found = match o.joint_range_rad {
                Some(r) => contacts(log, li, a, b, &r, o.stop_margin_deg.to_radians()),
                None => Vec::new(),
            };
            let found = merge_close(found, log, o);
            let soil = s[a].soil == Some(true);
            // The soil's own state (the floor of the cut, the soil carried in the bucket)
            // is not logged: a section that works soil runs whole from its start, through
            // its end-stop contacts (no restart after one could know that state).
            let leave_out = o.end_stops == EndStops::LeaveOut && !soil;
            let first = out.segments.len();
            if soil {
                if s[b].t - s[a].t >= o.min_segment_s {
                    out.segments.push(Segment {
                        log: li,
                        start: a,
                        end: b,
                        at_rest: is_rest(log, a, o.rest_s),
                    });
                }
            } else if leave_out {
                for (p, q) in pieces(log, a, b, &found, o) {
                    cut_section(log, li, p, q, o, &mut out.segments);
                }
            } else {
                cut_section(log, li, a, b, o, &mut out.segments);
            }
            let kept: Vec<(f64, f64)> = out.segments[first..]
                .iter()
                .map(|g| (s[g.start].t, s[g.end].t))
                .collect();
            for c in found {
                let left_out_s = leave_out.then(|| {
                    let from = kept
                        .iter()
                        .map(|k| k.1)
                        .filter(|e| *e <= s[c.first].t)
                        .fold(s[a].t, f64::max);
                    let to = kept
                        .iter()
                        .map(|k| k.0)
                        .filter(|t| *t >= s[c.last].t)
                        .fold(s[b].t, f64::min);
                    [from, to]
                });
                let why = match left_out_s {
                    Some([_, to]) if to < s[b].t => "left out up to the first rest point after it",
                    Some(_) => "left out to the end of its section: no rest point follows it",
                    None if soil => "fitted with the end-stop model: a section that works soil runs whole (its soil's state is not logged)",
                    None => "fitted with the end-stop model (--end-stops fit)",
                };
                out.stops.push(Stop {
                    contact: c,
                    left_out_s,
                    why,
                });
            }
            a = b + 1;
        }
    }
    out
}

fn cut_section(
    log: &Log,
    li: usize,
    a: usize,
    b: usize,
    o: &SegmentOptions,
    out: &mut Vec<Segment>,
) {
    let s = &log.samples;
    let mut pos = a;
    while s[b].t - s[pos].t >= o.min_segment_s {
        let target = s[pos].t + o.segment_s;
        let end = if s[b].t - target < o.min_segment_s {
            b
        } else {
            // The rest point nearest the target within half a segment of it; else the
            // first rest point after it up to twice the target length; else the target.
            let half = 0.5 * o.segment_s;
            let mut best: Option<(f64, usize)> = None;
            let mut nearest = (f64::INFINITY, b);
            for r in pos + 1..b {
                let dt = s[r].t - target;
                if dt > o.segment_s || (best.is_some() && dt > half) {
                    break;
                }
                if s[r].t - s[pos].t < o.min_segment_s || s[b].t - s[r].t < o.min_segment_s {
                    continue;
                }
                if dt.abs() < nearest.0 {
                    nearest = (dt.abs(), r);
                }
                let score = if dt.abs() <= half { dt.abs() } else { dt };
                if best.is_none_or(|(bd, _)| score < bd) && is_rest(log, r, o.rest_s) {
                    best = Some((score, r));
                }
            }
            best.map_or(nearest.1, |(_, r)| r)
        };
        out.push(Segment {
            log: li,
            start: pos,
            end,
            at_rest: is_rest(log, pos, o.rest_s),
        });
        if end == b {
            break;
        }
        pos = end;
    }
}

/// A segment simulated: the model's angles and pressures at each row of the segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Joint angles at each row `start..=end`, rad.
    pub q: Vec<[f64; 3]>,
    /// Pressures at each row (the order of [`crate::log::PRESSURE_COLUMNS`]), Pa.
    pub p: Vec<[f64; 8]>,
    /// Whether the simulation diverged (the rows after it hold the last state).
    pub diverged: bool,
}

/// The parameters a segment of `log` runs with: the log's payload and soil flag where it
/// has them. Errors where the log works soil and `params` has no soil surface.
pub fn segment_params(
    log: &Log,
    seg: &Segment,
    params: &PlantParams,
) -> Result<PlantParams, ParamError> {
    let first = &log.samples[seg.start];
    let mut p = params.clone();
    if let Some(m) = first.payload_kg {
        p.mechanics.payload_kg = m;
    }
    match first.soil {
        Some(false) => p.soil = None,
        Some(true) if p.soil.is_none() => {
            return Err(ParamError::NonPhysical {
                field: "soil".into(),
                value: 1.0,
                reason: format!(
                "{} works soil (soil = 1) from t = {} s but the parameters have no [soil] section",
                log.source, first.t
            ),
            })
        }
        _ => {}
    }
    p.validate()?;
    Ok(p)
}

/// Simulates `seg` of `log` with `params` (already through [`segment_params`]): from the
/// plant at rest at the logged start angles (clamped into the joint range), with the
/// logged start pressures where the log has them and, unless the start is a rest point,
/// the joint rates of a central difference of the logged angles; the logged commands held
/// from each row to the next; the state at each row's time interpolated linearly between
/// the two control instants around it.
pub fn simulate(log: &Log, seg: &Segment, params: &PlantParams) -> Result<Trace, ParamError> {
    let s = &log.samples[seg.start..=seg.end];
    let mut plant = Plant::new(params.clone())?;
    let q0 = [0, 1, 2].map(|j| {
        let [lo, hi] = plant.linkage().joint_range(j);
        s[0].q[j].clamp(lo, hi)
    });
    plant.reset(q0)?;
    let mut st = *plant.state();
    for (k, v) in s[0].p.iter().enumerate() {
        if let Some(p) = v {
            let p = p.max(params.hydraulics.vapour_pressure_pa);
            match k {
                0..=2 => st.hyd.p_head[k] = p,
                3..=5 => st.hyd.p_rod[k - 3] = p,
                _ => st.hyd.p_pump[k - 6] = p,
            }
        }
    }
    if !seg.at_rest {
        let all = &log.samples;
        let a = seg.start.saturating_sub(5);
        let b = (seg.start + 5).min(all.len() - 1);
        if b > a {
            let dt = all[b].t - all[a].t;
            st.mech.qd = [0, 1, 2].map(|j| (all[b].q[j] - all[a].q[j]) / dt);
        }
    }
    // A start state the plant refuses (a rate past its bound) falls back to rest.
    let _ = plant.set_state(st);
    let dt = plant.control_period();
    let t0 = s[0].t;
    let snap = |p: &Plant| {
        let x = p.state();
        let h = &x.hyd;
        (
            x.mech.q,
            [
                h.p_head[0],
                h.p_head[1],
                h.p_head[2],
                h.p_rod[0],
                h.p_rod[1],
                h.p_rod[2],
                h.p_pump[0],
                h.p_pump[1],
            ],
        )
    };
    let mut q = Vec::with_capacity(s.len());
    let mut p = Vec::with_capacity(s.len());
    let (mut prev, mut cur) = (snap(&plant), snap(&plant));
    let mut k = 0usize; // control instants taken: `cur` is at t0 + k dt
    let mut row_u = 0usize; // the row whose command is in force
    let mut diverged = false;
    for r in s {
        let target = r.t - t0;
        while !diverged && (k as f64) * dt < target - 1e-9 {
            let tk = t0 + k as f64 * dt;
            while row_u + 1 < s.len() && s[row_u + 1].t <= tk + 1e-9 {
                row_u += 1;
            }
            if plant.step(&s[row_u].u).is_err() {
                diverged = true;
                break;
            }
            k += 1;
            prev = cur;
            cur = snap(&plant);
        }
        if diverged || k == 0 {
            q.push(cur.0);
            p.push(cur.1);
            continue;
        }
        // `target` lies in ((k-1) dt, k dt]: interpolate.
        let w = ((target - (k - 1) as f64 * dt) / dt).clamp(0.0, 1.0);
        let lerp = |a: f64, b: f64| a + w * (b - a);
        q.push([0, 1, 2].map(|j| lerp(prev.0[j], cur.0[j])));
        p.push(std::array::from_fn(|j| lerp(prev.1[j], cur.1[j])));
    }
    Ok(Trace { q, p, diverged })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::Sample;

    /// A log at 100 Hz: `moving(t)` says whether the boom valve is open at `t`.
    fn log(times: &[f64], moving: impl Fn(f64) -> bool) -> Log {
        let samples = times
            .iter()
            .map(|&t| Sample {
                t,
                u: [if moving(t) { 0.6 } else { 0.0 }, 0.0, 0.0],
                q: [0.35 + if moving(t) { 0.001 * t } else { 0.0 }, 1.05, 0.87],
                p: [None; 8],
                payload_kg: None,
                soil: None,
            })
            .collect();
        Log {
            source: "l".into(),
            samples,
            pressure_logged: [false; 8],
        }
    }

    #[test]
    fn cuts_at_rest_points_and_never_across_a_gap() {
        // 0-30 s at 100 Hz, moving except 1 s rests at 8-9 s and 21-22 s; then a gap and
        // 40-43 s.
        let mut t: Vec<f64> = (0..=3000).map(|k| k as f64 * 0.01).collect();
        t.extend((0..=300).map(|k| 40.0 + k as f64 * 0.01));
        let l = log(&t, |t| {
            !((8.0..9.0).contains(&t) || (21.0..22.0).contains(&t))
        });
        let segs = segments(std::slice::from_ref(&l), &SegmentOptions::default());
        let spans: Vec<(f64, f64, bool)> = segs
            .iter()
            .map(|s| (l.samples[s.start].t, l.samples[s.end].t, s.at_rest))
            .collect();
        // The first cut is the rest point nearest 10 s (the last row of the rest, 8.99 s),
        // the next the one nearest 18.99 s (21.5 s, the first row 0.5 s into the rest).
        assert_eq!(spans.len(), 4, "{spans:?}");
        assert!((spans[0].1 - 8.99).abs() < 1e-9 && !spans[0].2, "{spans:?}");
        assert!((spans[1].1 - 21.5).abs() < 1e-9 && spans[1].2, "{spans:?}");
        assert!((spans[2].1 - 30.0).abs() < 1e-9 && spans[2].2, "{spans:?}");
        assert!((spans[3].0 - 40.0).abs() < 1e-9 && (spans[3].1 - 43.0).abs() < 1e-9);
    }

    #[test]
    fn an_end_stop_contact_is_left_out_up_to_the_next_rest_point_or_fitted() {
        // 0-30 s, moving except rests at 8-9 s and 21-22 s (the boom at 0.35-0.38 rad);
        // the boom at its upper stop (range [-1, 0.4] rad) at 12-13 s.
        let t: Vec<f64> = (0..=3000).map(|k| k as f64 * 0.01).collect();
        let mut l = log(&t, |t| {
            !((8.0..9.0).contains(&t) || (21.0..22.0).contains(&t))
        });
        for s in l.samples.iter_mut().filter(|s| (12.0..13.0).contains(&s.t)) {
            s.q[0] = 0.399;
        }
        let mut o = SegmentOptions {
            joint_range_rad: Some([[-1.0, 0.4], [0.0, 3.0], [-1.0, 3.0]]),
            ..SegmentOptions::default()
        };
        let c = cut(std::slice::from_ref(&l), &o);
        let spans: Vec<(f64, f64, bool)> = c
            .segments
            .iter()
            .map(|s| (l.samples[s.start].t, l.samples[s.end].t, s.at_rest))
            .collect();
        // The segment before ends 0.1 s before the contact; the next starts at the rest
        // point 0.5 s into the rest at 21 s; nothing covers 11.9-21.5 s.
        assert_eq!(c.stops.len(), 1, "{:?}", c.stops);
        let [from, to] = c.stops[0].left_out_s.unwrap();
        assert!(
            (from - 11.9).abs() < 1e-9 && (to - 21.5).abs() < 1e-9,
            "{from} {to}"
        );
        assert!(
            spans
                .iter()
                .all(|&(a, b, _)| b <= 11.9 + 1e-9 || a >= 21.5 - 1e-9),
            "{spans:?}"
        );
        assert!(
            spans
                .iter()
                .any(|&(a, _, rest)| (a - 21.5).abs() < 1e-9 && rest),
            "{spans:?}"
        );
        assert_eq!(c.stops[0].contact.at, [Some(true), None, None]);
        assert!(
            c.stops[0].why.starts_with("left out up to"),
            "{}",
            c.stops[0].why
        );
        // In a section that works soil (it runs whole: no restart knows the soil's state),
        // fitted through.
        let mut soil = l.clone();
        for s in &mut soil.samples {
            s.soil = Some(true);
        }
        let w = cut(std::slice::from_ref(&soil), &o);
        assert_eq!(
            (w.segments.len(), w.segments[0].start, w.segments[0].end),
            (1, 0, 3000)
        );
        assert_eq!(w.stops[0].left_out_s, None);
        assert!(w.stops[0].why.contains("soil"), "{}", w.stops[0].why);
        // Fitted: the same segments as without the stop, the contact listed.
        o.end_stops = EndStops::Fit;
        let f = cut(std::slice::from_ref(&l), &o);
        assert_eq!(f.stops.len(), 1);
        assert_eq!(f.stops[0].left_out_s, None);
        let plain = SegmentOptions::default();
        assert_eq!(f.segments, segments(std::slice::from_ref(&l), &plain));
    }
}
