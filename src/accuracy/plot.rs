//! `accuracy.png`: one panel per knob, error against time on log–log axes,
//! each point labelled with its value, the scene's own value in red, the
//! Pareto front (no other point both faster and more accurate) drawn through.
//!
//! Drawn with `plotters` into memory and written as a PNG by wisp's own
//! encoder. Text goes through `ab_glyph` with DejaVu Sans embedded from
//! `assets/fonts/` (its licence beside it), so the plot looks the same on
//! every machine and needs no system fonts or fontconfig.

use super::report::{num, Report, Row};
use crate::error::{Result, WispError};
use crate::image::Image;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The embedded font, registered once for plotters' text.
pub fn register() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded file is a valid TrueType font (a test draws with it).
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

const PANEL: (u32, u32) = (560, 400);
const COLS: u32 = 3;

/// Errors of exactly zero (a reference against itself) sit on the floor.
fn floor_of(rows: &[&Row]) -> f64 {
    let min = rows
        .iter()
        .map(|r| r.error)
        .filter(|e| *e > 0.0 && e.is_finite())
        .fold(f64::INFINITY, f64::min);
    if min.is_finite() {
        min / 10.0
    } else {
        1e-9
    }
}

/// The points no other point beats on both time and error, by time.
pub fn pareto(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points.to_vec();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut out: Vec<(f64, f64)> = Vec::new();
    for q in p {
        if out.last().is_none_or(|l| q.1 < l.1) {
            out.push(q);
        }
    }
    out
}

/// A log axis around [lo, hi], padded and at least a factor of 12 wide, so
/// it carries a labelled power of ten or two.
fn log_range(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo / 1.5, hi * 1.5) };
    let pad = (hi / lo).powf(0.12).max(1.15).max((12.0 / (hi / lo)).sqrt());
    (lo / pad)..(hi * pad)
}

fn err<E: std::fmt::Display>(e: E) -> WispError {
    WispError::invalid("accuracy.png", e.to_string(), "a plot that draws")
}

/// The report's plot as an image.
pub fn draw(report: &Report) -> Result<Image> {
    register();
    let knobs = report.knobs();
    let n = knobs.len().max(1) as u32;
    let rows = n.div_ceil(COLS);
    let (w, h) = (PANEL.0 * COLS.min(n), PANEL.1 * rows + 40);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let title = format!(
            "wisp accuracy: {} on {} ({}){}",
            if report.name.is_empty() {
                &report.scene
            } else {
                &report.name
            },
            report.adapter,
            report.backend,
            if report.quick { ", --quick" } else { "" }
        );
        let (top, body) = root.split_vertically(40);
        top.draw(&Text::new(
            title,
            (12, 10),
            ("sans-serif", 20).into_font().color(&BLACK),
        ))
        .map_err(err)?;
        let panels = body.split_evenly((rows as usize, COLS.min(n) as usize));
        for (area, k) in panels.iter().zip(&knobs) {
            panel(area, report, k)?;
        }
        root.present().map_err(err)?;
    }
    let mut rgba = Vec::with_capacity((w * h * 4) as usize);
    for px in buf.chunks_exact(3) {
        rgba.extend_from_slice(&[px[0], px[1], px[2], 255]);
    }
    Ok(Image {
        width: w,
        height: h,
        rgba,
    })
}

fn panel<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, report: &Report, knob: &str) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let rows = report.rows_of(knob);
    let floor = floor_of(&rows);
    let pts: Vec<(f64, f64, &Row)> = rows
        .iter()
        .map(|r| (r.stage_ms.max(1e-6), if r.error > 0.0 { r.error } else { floor }, *r))
        .collect();
    let (x0, x1) = pts
        .iter()
        .fold((f64::INFINITY, 0.0f64), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (y0, y1) = pts
        .iter()
        .fold((f64::INFINITY, 0.0f64), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    let r0 = rows[0];
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{knob} ({})", r0.key),
            ("sans-serif", 16).into_font().color(&BLACK),
        )
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(log_range(x0, x1).log_scale(), log_range(y0, y1).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(format!("{} ms / frame", r0.stages.join(" + ")))
        .y_desc(r0.metric.clone())
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|x| num(*x))
        .y_label_formatter(&|y| num(*y))
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 12))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    let front = pareto(&pts.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>());
    chart
        .draw_series(LineSeries::new(
            front,
            ShapeStyle::from(&RGBColor(40, 160, 70)).stroke_width(2),
        ))
        .map_err(err)?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RGBColor(40, 160, 70)));
    let blue = RGBColor(40, 90, 200);
    let red = RGBColor(210, 40, 40);
    chart
        .draw_series(pts.iter().map(|&(x, y, r)| {
            let (c, size) = if r.scene_value { (red, 6) } else { (blue, 4) };
            let label = if r.error > 0.0 {
                r.value.clone()
            } else {
                format!("{} (exact)", r.value)
            };
            EmptyElement::at((x, y))
                + Circle::new((0, 0), size, ShapeStyle::from(&c).filled())
                + Text::new(label, (7, -14), ("sans-serif", 12).into_font().color(&c))
        }))
        .map_err(err)?;
    chart
        .draw_series(std::iter::once(Circle::new(
            (0.0, 0.0),
            0,
            ShapeStyle::from(&red).filled(),
        )))
        .map_err(err)?
        .label("the scene's value")
        .legend(move |(x, y)| Circle::new((x + 8, y), 5, ShapeStyle::from(&red).filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(200, 200, 200))
        .label_font(("sans-serif", 11))
        .draw()
        .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_what_nothing_beats() {
        let p = [(1.0, 5.0), (2.0, 3.0), (3.0, 4.0), (4.0, 1.0), (0.5, 9.0)];
        assert_eq!(pareto(&p), vec![(0.5, 9.0), (1.0, 5.0), (2.0, 3.0), (4.0, 1.0)]);
    }

    #[test]
    fn a_report_plots_with_text() {
        let row = |v: &str, e: f64, ms: f64, own: bool| Row {
            knob: "swaps".into(),
            key: "control.swaps".into(),
            value: v.into(),
            scene_value: own,
            metric: "energy / optimum − 1".into(),
            error: e,
            extra: Default::default(),
            stages: vec!["correspondence".into()],
            stage_ms: ms,
            frame_ms: ms * 3.0,
            adapter: "test".into(),
            backend: "cpu".into(),
            frames: 3,
            finer_is_larger: Some(true),
            note: String::new(),
        };
        let report = Report {
            scene: "x.toml".into(),
            name: "x".into(),
            quick: true,
            backend: "cpu".into(),
            adapter: "test".into(),
            clock: "wall clock".into(),
            markers: 1,
            controls: 1,
            rows: vec![
                row("100", 0.3, 1.0, false),
                row("400", 0.1, 2.0, true),
                row("1600", 0.0, 4.0, false),
            ],
            skipped: Vec::new(),
        };
        let img = draw(&report).unwrap();
        assert_eq!((img.width, img.height), (PANEL.0, PANEL.1 + 40));
        // Text and points were drawn: many pixels that are neither white nor grey.
        let coloured = img
            .rgba
            .chunks_exact(4)
            .filter(|p| !(p[0] == p[1] && p[1] == p[2]))
            .count();
        let dark = img
            .rgba
            .chunks_exact(4)
            .filter(|p| p[0] < 80 && p[1] < 80 && p[2] < 80)
            .count();
        assert!(coloured > 200, "{coloured} coloured pixels");
        assert!(dark > 500, "{dark} dark (text) pixels");
        assert!(img.png().unwrap().len() > 1000);
    }
}
