//! SVG plots of simulation results (plotters, SVG backend).

use plotters::prelude::*;
use std::path::Path;

/// One panel of [`panels`]: title, y label and named series.
pub type Panel<'a> = (&'a str, &'a str, Vec<(String, Vec<f64>)>);

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
];

/// One panel: several named series over time.
fn panel<S: AsRef<str>>(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    t: &[f64],
    series: &[(S, Vec<f64>)],
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let (t0, t1) = (t[0], *t.last().unwrap_or(&1.0));
    let mut lo = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .fold(f64::INFINITY, f64::min);
    let mut hi = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .fold(f64::NEG_INFINITY, f64::max);
    // Also true when either bound is NaN (no finite value to plot).
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        lo -= 1.0;
        hi += 1.0;
    }
    let pad = 0.05 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(56)
        .build_cartesian_2d(t0..t1.max(t0 + 1e-9), (lo - pad)..(hi + pad))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(e)?;
    for (k, (name, ys)) in series.iter().enumerate() {
        let c = COLORS[k % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(ys.iter().copied()),
                c.stroke_width(2),
            ))
            .map_err(e)?
            .label(name.as_ref())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

/// Untitled panels stacked in a `size` (width, height in px) canvas, sharing the x
/// series `t` (the open-loop simulation's figure).
pub fn stacked(
    path: &Path,
    size: (u32, u32),
    x_label: &str,
    t: &[f64],
    panels: &[Panel<'_>],
) -> Result<(), String> {
    if t.is_empty() || panels.is_empty() {
        return Err("nothing to plot".into());
    }
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, (title, y, series)) in areas.iter().zip(panels) {
        panel(area, title, x_label, y, t, series)?;
    }
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// Stacked panels sharing an x axis; each panel has a title, a y label and named series.
pub fn panels(
    path: &Path,
    title: &str,
    x_label: &str,
    x: &[f64],
    panels: &[Panel<'_>],
) -> Result<(), String> {
    if x.is_empty() || panels.is_empty() {
        return Err("nothing to plot".into());
    }
    let h = 60 + 280 * panels.len() as u32;
    let root = SVGBackend::new(path, (1000, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(|e| e.to_string())?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, (t, y, series)) in areas.iter().zip(panels) {
        let series: Vec<(String, Vec<f64>)> = series
            .iter()
            .map(|(k, v)| (k.clone(), v[..v.len().min(x.len())].to_vec()))
            .collect();
        panel(
            area,
            t,
            x_label,
            y,
            &x[..series.iter().map(|s| s.1.len()).min().unwrap_or(0)],
            &series,
        )?;
    }
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}
