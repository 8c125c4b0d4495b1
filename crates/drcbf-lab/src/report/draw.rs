//! The drawing of the report's plots with plotters: trajectory overlays, lines
//! with error bars, latency histograms, on any backend.

use plotters::coord::Shift as PlotShift;
use plotters::prelude::*;

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

pub(super) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../assets/DejaVuSans.ttf"),
        );
    });
}

pub(super) type PlotResult = Result<(), String>;

pub(super) fn e2s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

pub(super) fn draw_trajectories<DB: DrawingBackend>(
    root: &DrawingArea<DB, PlotShift>,
    title: &str,
    obstacles: &[([f64; 2], f64)],
    band: f64,
    grow: f64,
    series: &[(String, Vec<[f32; 2]>)],
    goal: Option<[f64; 2]>,
) -> PlotResult {
    root.fill(&WHITE).map_err(e2s)?;
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for (_, t) in series {
        xs.extend(t.iter().map(|p| p[0] as f64));
        ys.extend(t.iter().map(|p| p[1] as f64));
    }
    for (c, r) in obstacles {
        xs.extend([c[0] - r - band, c[0] + r + band]);
        ys.extend([c[1] - r - band, c[1] + r + band]);
    }
    if let Some(g) = goal {
        xs.push(g[0]);
        ys.push(g[1]);
    }
    let (x0, x1) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min) - 0.2,
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max) + 0.2,
    );
    let (y0, y1) = (
        ys.iter().copied().fold(f64::INFINITY, f64::min) - 0.2,
        ys.iter().copied().fold(f64::NEG_INFINITY, f64::max) + 0.2,
    );
    // Equal aspect: widen the shorter side.
    let (w, h) = (x1 - x0, y1 - y0);
    let (x0, x1, y0, y1) = if w > h {
        let d = (w - h) / 2.0;
        (x0, x1, y0 - d, y1 + d)
    } else {
        let d = (h - w) / 2.0;
        (x0 - d, x1 + d, y0, y1)
    };
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()
        .map_err(e2s)?;
    let circle = |c: [f64; 2], r: f64| -> Vec<(f64, f64)> {
        (0..=120)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / 120.0;
                (c[0] + r * a.cos(), c[1] + r * a.sin())
            })
            .collect()
    };
    for (c, r) in obstacles {
        // Noisy band of the robot's centre: where ρ² − d² + w crosses 0 for
        // |w| ≤ 2σ, ρ the obstacle radius grown by the robot's.
        let rho = r + grow;
        let outer = (rho * rho + band).sqrt();
        let inner = (rho * rho - band).max(0.0).sqrt();
        chart
            .draw_series(std::iter::once(Polygon::new(
                circle(*c, outer),
                RGBColor(255, 190, 120).mix(0.35).filled(),
            )))
            .map_err(e2s)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                circle(*c, inner),
                RGBColor(230, 140, 60),
            )))
            .map_err(e2s)?;
        chart
            .draw_series(std::iter::once(Polygon::new(
                circle(*c, *r),
                RGBColor(200, 60, 50).mix(0.8).filled(),
            )))
            .map_err(e2s)?;
    }
    for (i, (name, t)) in series.iter().enumerate() {
        let col = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                t.iter().map(|p| (p[0] as f64, p[1] as f64)),
                col.stroke_width(2),
            ))
            .map_err(e2s)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    if let Some(g) = goal {
        chart
            .draw_series(std::iter::once(Cross::new(
                (g[0], g[1]),
                8,
                BLACK.stroke_width(2),
            )))
            .map_err(e2s)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    root.present().map_err(e2s)
}

/// A chart on `root` fitted to `points` (`(x, mean, lo, hi)`) and the reference
/// line `hline` (drawn, labelled), with `headroom` rows of `dy` above the data for
/// the legend; returns it and the data's x width.
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn framed<'a, 'p, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, PlotShift>,
    title: &str,
    font: u32,
    xdesc: &str,
    ydesc: &str,
    points: impl Iterator<Item = &'p (f64, f64, f64, f64)>,
    hline: Option<(f64, &str)>,
    headroom: f64,
) -> Result<
    (
        ChartContext<
            'a,
            DB,
            Cartesian2d<
                plotters::coord::types::RangedCoordf64,
                plotters::coord::types::RangedCoordf64,
            >,
        >,
        f64,
    ),
    String,
> {
    root.fill(&WHITE).map_err(e2s)?;
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, _, lo, hi) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(lo);
        y1 = y1.max(hi);
    }
    if let Some((h, _)) = hline {
        y0 = y0.min(h);
        y1 = y1.max(h);
    }
    if !(x0.is_finite() && y0.is_finite()) {
        return Err("no finite points to plot".into());
    }
    let dx = (x1 - x0).max(1e-3) * 0.08;
    let dy = (y1 - y0).max(1e-3) * 0.1;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", font))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(
            (x0 - dx)..(x1 + dx),
            (y0 - dy).max(if y0 >= 0.0 { 0.0 } else { f64::NEG_INFINITY })..y1 + headroom * dy,
        )
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .x_desc(xdesc)
        .y_desc(ydesc)
        .draw()
        .map_err(e2s)?;
    if let Some((h, label)) = hline {
        chart
            .draw_series(LineSeries::new(
                vec![(x0 - dx, h), (x1 + dx, h)],
                BLACK.stroke_width(1),
            ))
            .map_err(e2s)?
            .label(label.to_owned())
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    Ok((chart, x1 - x0))
}

/// A named series of `(x, mean, lo, hi)` points.
pub(super) type XySeries = (String, Vec<(f64, f64, f64, f64)>);

pub(super) fn draw_xy<DB: DrawingBackend>(
    root: &DrawingArea<DB, PlotShift>,
    title: &str,
    xdesc: &str,
    ydesc: &str,
    series: &[XySeries],
    hline: Option<(f64, &str)>,
) -> PlotResult {
    let pts = series.iter().flat_map(|(_, v)| v.iter());
    // Headroom above the data for the legend (upper left), so it covers no line.
    let (mut chart, _) = framed(root, title, 22, xdesc, ydesc, pts, hline, 4.0)?;
    for (i, (name, v)) in series.iter().enumerate() {
        let col = COLORS[i % COLORS.len()];
        let mut v = v.clone();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(
                v.iter().map(|p| (p.0, p.1)),
                col.stroke_width(2),
            ))
            .map_err(e2s)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        chart
            .draw_series(
                v.iter()
                    .map(|p| ErrorBar::new_vertical(p.0, p.2, p.1, p.3, col.filled(), 6)),
            )
            .map_err(e2s)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    root.present().map_err(e2s)
}

/// Evaluates `$then` with `$m` bound to a closure making the marker of shift kind
/// `$kind` at a point, in `$col`: filled circle, triangle, cross, square, then the
/// hollow circle, triangle, square and a ringed dot, so up to eight kinds in one
/// figure look different. (A macro: each marker is its own element type.)
macro_rules! with_marker {
    ($kind:expr, $col:expr, |$m:ident| $then:expr) => {{
        let fill = $col.filled();
        let line = $col.stroke_width(2);
        match $kind % 8 {
            0 => {
                let $m = move |p| EmptyElement::at(p) + Circle::new((0, 0), 5, fill);
                $then
            }
            1 => {
                let $m = move |p| EmptyElement::at(p) + TriangleMarker::new((0, 0), 7, fill);
                $then
            }
            2 => {
                let $m = move |p| EmptyElement::at(p) + Cross::new((0, 0), 6, line);
                $then
            }
            3 => {
                let $m = move |p| EmptyElement::at(p) + Rectangle::new([(-5, -5), (5, 5)], fill);
                $then
            }
            4 => {
                let $m = move |p| EmptyElement::at(p) + Circle::new((0, 0), 6, line);
                $then
            }
            5 => {
                let $m = move |p| EmptyElement::at(p) + TriangleMarker::new((0, 0), 8, line);
                $then
            }
            6 => {
                let $m = move |p| EmptyElement::at(p) + Rectangle::new([(-5, -5), (5, 5)], line);
                $then
            }
            _ => {
                let $m = move |p| {
                    EmptyElement::at(p)
                        + Circle::new((0, 0), 7, line)
                        + Circle::new((0, 0), 2, fill)
                };
                $then
            }
        }
    }};
}

/// One curve of [`draw_markers`]: a filter configuration (its colour) at one shift
/// kind (its marker), `(x, mean, lo, hi)` points.
pub(super) struct KindSeries {
    /// Index of the configuration (colour) in `configs`.
    pub config: usize,
    /// Index of the kind (marker) in `kinds`.
    pub kind: usize,
    /// The points.
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// Points with error bars, coloured by configuration and marked by kind; lines join
/// the points of one configuration and kind only; each configuration is dodged
/// sideways by a small fraction of the x range so equal values stay visible. The
/// legend lists the configurations (colours) and the kinds (markers).
#[allow(clippy::too_many_arguments)]
pub(super) fn draw_markers<DB: DrawingBackend>(
    root: &DrawingArea<DB, PlotShift>,
    title: &str,
    xdesc: &str,
    ydesc: &str,
    configs: &[String],
    kinds: &[String],
    series: &[KindSeries],
    hline: Option<(f64, &str)>,
) -> PlotResult {
    let rows = (configs.len() + kinds.len()) as f64;
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut chart, width) = framed(root, title, 20, xdesc, ydesc, pts, hline, 2.0 + 0.6 * rows)?;
    let dodge = width.max(1e-3) * 0.012;
    let offset = |c: usize| (c as f64 - (configs.len() as f64 - 1.0) / 2.0) * dodge;
    for s in series {
        let col = COLORS[s.config % COLORS.len()];
        let off = offset(s.config);
        let mut v = s.points.clone();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        let pts: Vec<(f64, f64)> = v.iter().map(|p| (p.0 + off, p.1)).collect();
        if pts.len() > 1 {
            chart
                .draw_series(LineSeries::new(pts.clone(), col.stroke_width(1)))
                .map_err(e2s)?;
        }
        chart
            .draw_series(
                v.iter()
                    .map(|p| ErrorBar::new_vertical(p.0 + off, p.2, p.1, p.3, col.filled(), 6)),
            )
            .map_err(e2s)?;
        with_marker!(s.kind, col, |m| chart
            .draw_series(pts.iter().map(|p| m(*p)))
            .map(|_| ()))
        .map_err(e2s)?;
    }
    // The legend: one line per configuration drawn here (its colour, the same in
    // every panel of a figure), one marker per kind.
    for (i, name) in configs.iter().enumerate() {
        if !series.iter().any(|s| s.config == i) {
            continue;
        }
        let col = COLORS[i % COLORS.len()];
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(e2s)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(3)));
    }
    for (k, name) in kinds.iter().enumerate() {
        if !series.iter().any(|s| s.kind == k) {
            continue;
        }
        let series = chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(e2s)?
            .label(format!("shift: {name}"));
        with_marker!(k, BLACK, |m| {
            series.legend(move |(x, y)| m((x + 10, y)));
        });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    root.present().map_err(e2s)
}

pub(super) fn draw_hist<DB: DrawingBackend>(
    root: &DrawingArea<DB, PlotShift>,
    title: &str,
    series: &[(String, Vec<f64>)],
) -> PlotResult {
    root.fill(&WHITE).map_err(e2s)?;
    let all: Vec<f64> = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    if all.is_empty() {
        return Err("no latencies".into());
    }
    let lmax = all.iter().copied().fold(0.0, f64::max).log10().ceil();
    let lmin = all
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .log10()
        .floor();
    let nb = 40usize;
    let w = (lmax - lmin) / nb as f64;
    let mut hists = Vec::new();
    let mut ymax = 0.0f64;
    for (name, v) in series {
        let mut h = vec![0usize; nb];
        for x in v.iter().filter(|x| x.is_finite() && **x > 0.0) {
            let b = (((x.log10() - lmin) / w) as usize).min(nb - 1);
            h[b] += 1;
        }
        let tot = v.len().max(1) as f64;
        let hf: Vec<f64> = h.iter().map(|c| *c as f64 / tot).collect();
        ymax = ymax.max(hf.iter().copied().fold(0.0, f64::max));
        hists.push((name.clone(), hf));
    }
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(lmin..lmax, 0.0..ymax * 1.1)
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .x_desc("filter latency, median per episode [µs, log scale]")
        .x_label_formatter(&|x| {
            let v = 10f64.powf(*x);
            if v >= 10.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.2}")
            }
        })
        .y_desc("fraction of episodes")
        .draw()
        .map_err(e2s)?;
    for (i, (name, h)) in hists.iter().enumerate() {
        let col = COLORS[i % COLORS.len()];
        let pts: Vec<(f64, f64)> = h
            .iter()
            .enumerate()
            .flat_map(|(b, y)| {
                let a = lmin + b as f64 * w;
                [(a, *y), (a + w, *y)]
            })
            .collect();
        chart
            .draw_series(LineSeries::new(pts, col.stroke_width(2)))
            .map_err(e2s)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    root.present().map_err(e2s)
}
