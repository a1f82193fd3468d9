//! Line charts rendered to SVG with plotters.
//!
//! Text is emitted as SVG `<text>` elements and laid out by the viewer, so no font
//! library is needed (plotters' built-in size estimate is used for spacing).

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{ReportError, write_atomic};

/// Size used by [`write_svg_atomic`], in pixels.
pub const DEFAULT_WIDTH: u32 = 1024;
/// Size used by [`write_svg_atomic`], in pixels.
pub const DEFAULT_HEIGHT: u32 = 640;

/// Smallest accepted size; below it the margins and label areas leave no plot.
const MIN_WIDTH: u32 = 200;
const MIN_HEIGHT: u32 = 150;

const FONT: &str = "sans-serif";
/// Most tick labels per axis.
const X_LABELS: usize = 10;
const Y_LABELS: usize = 8;

/// Tableau 10, colour-blind friendly enough and distinct in print.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A 2-D line chart.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Dashed horizontal lines, e.g. a nominal voltage; always inside the y range.
    pub reference_lines: Vec<ReferenceLine>,
}

impl Chart {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Chart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Chart::default()
        }
    }

    pub fn with_series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    pub fn with_reference_line(mut self, label: impl Into<String>, y: f64) -> Self {
        self.reference_lines.push(ReferenceLine {
            label: label.into(),
            y,
        });
        self
    }
}

/// One named data series. Non-finite points are skipped, leaving a gap in the line.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: SeriesStyle,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            points,
            style: SeriesStyle::Line,
        }
    }

    pub fn step(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            points,
            style: SeriesStyle::Step,
        }
    }

    /// A shaded band between `lower` and `upper` (same x values, ascending), e.g. a
    /// P5-P95 percentile band. It takes the colour of the next non-band series.
    pub fn band(name: impl Into<String>, lower: &[(f64, f64)], upper: &[(f64, f64)]) -> Self {
        let points = upper
            .iter()
            .copied()
            .chain(lower.iter().rev().copied())
            .collect();
        Series {
            name: name.into(),
            points,
            style: SeriesStyle::Band,
        }
    }
}

/// How consecutive points are joined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SeriesStyle {
    /// Straight segments between points.
    #[default]
    Line,
    /// Each value holds until the next point's x ("step after").
    Step,
    /// A filled polygon: the upper edge left to right, then the lower edge back.
    Band,
}

/// A labelled horizontal line at `y`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceLine {
    pub label: String,
    pub y: f64,
}

/// Renders `chart` as an SVG document of `width` x `height` pixels.
pub fn render_svg(chart: &Chart, width: u32, height: u32) -> Result<String, ReportError> {
    if width < MIN_WIDTH || height < MIN_HEIGHT {
        return Err(ReportError::Plot(format!(
            "chart size {width}x{height} is below the minimum {MIN_WIDTH}x{MIN_HEIGHT}"
        )));
    }
    let ((x0, x1), (y0, y1)) = axis_ranges(chart);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;

        let mut builder = ChartBuilder::on(&root);
        builder
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(72);
        if !chart.title.is_empty() {
            builder.caption(&chart.title, (FONT, 22));
        }
        let mut cc = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err)?;

        let x_fmt = |v: &f64| tick_label(*v, x0, x1, X_LABELS);
        let y_fmt = |v: &f64| tick_label(*v, y0, y1, Y_LABELS);
        let mut mesh = cc.configure_mesh();
        mesh.x_labels(X_LABELS)
            .y_labels(Y_LABELS)
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .bold_line_style(BLACK.mix(0.15))
            .light_line_style(BLACK.mix(0.05));
        if !chart.x_label.is_empty() {
            mesh.x_desc(&chart.x_label);
        }
        if !chart.y_label.is_empty() {
            mesh.y_desc(&chart.y_label);
        }
        mesh.draw().map_err(plot_err)?;

        for r in chart.reference_lines.iter().filter(|r| r.y.is_finite()) {
            let style = BLACK.mix(0.6).stroke_width(1);
            cc.draw_series(DashedLineSeries::new([(x0, r.y), (x1, r.y)], 6, 4, style))
                .map_err(plot_err)?;
            if !r.label.is_empty() {
                let color = BLACK.mix(0.75);
                let text = TextStyle::from((FONT, 13))
                    .color(&color)
                    .pos(Pos::new(HPos::Left, VPos::Bottom));
                cc.draw_series(std::iter::once(
                    EmptyElement::at((x0, r.y)) + Text::new(r.label.clone(), (6, -3), text),
                ))
                .map_err(plot_err)?;
            }
        }

        let mut colour = 0;
        for s in &chart.series {
            if s.style == SeriesStyle::Band {
                let fill = PALETTE[colour % PALETTE.len()].mix(0.18).filled();
                let ring: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .collect();
                if ring.len() >= 3 {
                    let anno = cc
                        .draw_series(std::iter::once(Polygon::new(ring, fill)))
                        .map_err(plot_err)?;
                    if !s.name.is_empty() {
                        anno.label(s.name.as_str()).legend(move |(x, y)| {
                            Rectangle::new([(x, y - 5), (x + 20, y + 5)], fill)
                        });
                    }
                }
                continue;
            }
            let style = PALETTE[colour % PALETTE.len()].stroke_width(2);
            colour += 1;
            let anno = cc
                .draw_series(
                    segments(s)
                        .into_iter()
                        .map(move |seg| PathElement::new(seg, style)),
                )
                .map_err(plot_err)?;
            if !s.name.is_empty() {
                anno.label(s.name.as_str())
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
            }
        }

        if chart.series.len() > 1 {
            cc.configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .label_font((FONT, 14))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.4))
                .draw()
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(out)
}

/// Renders `chart` at the default size and writes it to `path` atomically.
pub fn write_svg_atomic(path: &Path, chart: &Chart) -> Result<(), ReportError> {
    write_svg_atomic_sized(path, chart, DEFAULT_WIDTH, DEFAULT_HEIGHT)
}

/// Renders `chart` at `width` x `height` and writes it to `path` atomically.
pub fn write_svg_atomic_sized(
    path: &Path,
    chart: &Chart,
    width: u32,
    height: u32,
) -> Result<(), ReportError> {
    let svg = render_svg(chart, width, height)?;
    write_atomic(path, svg.as_bytes())
}

fn plot_err(e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot(e.to_string())
}

/// Runs of consecutive finite points, expanded to stairs for [`SeriesStyle::Step`].
fn segments(s: &Series) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for &(x, y) in &s.points {
        if !(x.is_finite() && y.is_finite()) {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        if s.style == SeriesStyle::Step
            && let Some(&(_, prev_y)) = cur.last()
        {
            cur.push((x, prev_y));
        }
        cur.push((x, y));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// A tick label for `v` on an axis spanning `lo..hi` with at most `n` ticks: fixed
/// notation with as many decimals as the tick spacing needs, exponent notation for very
/// large or small magnitudes.
fn tick_label(v: f64, lo: f64, hi: f64, n: usize) -> String {
    let step = (hi - lo) / n.max(1) as f64;
    let mag = lo.abs().max(hi.abs());
    if !(step > 0.0 && step.is_finite() && mag.is_finite()) {
        return format!("{v}");
    }
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v }; // rounding noise at a zero tick
    let step_exp = step.log10().floor();
    let s = if (1e-3..1e6).contains(&mag) {
        let decimals = (-step_exp).clamp(0.0, 6.0) as usize;
        format!("{v:.decimals$}")
    } else if v == 0.0 {
        "0".to_string()
    } else {
        let digits = (mag.log10().floor() - step_exp).clamp(0.0, 6.0) as usize;
        format!("{v:.digits$e}")
    };
    // Avoid "-0", "-0.00" and the like for values rounding to zero.
    match s.strip_prefix('-') {
        Some(rest)
            if rest
                .split('e')
                .next()
                .is_some_and(|m| m.bytes().all(|c| matches!(c, b'0' | b'.'))) =>
        {
            rest.to_string()
        }
        _ => s,
    }
}

/// Axis ranges covering all finite data (and reference lines for y), with a margin.
fn axis_ranges(chart: &Chart) -> ((f64, f64), (f64, f64)) {
    let finite = chart
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    let xs = finite.clone().map(|p| p.0);
    let ys = finite.map(|p| p.1).chain(
        chart
            .reference_lines
            .iter()
            .map(|r| r.y)
            .filter(|y| y.is_finite()),
    );
    (padded_range(xs, 0.02), padded_range(ys, 0.05))
}

/// `[min, max]` of `values` widened by `frac` of its span on each side; never empty or
/// zero-width, and always finite.
fn padded_range(values: impl Iterator<Item = f64>, frac: f64) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        return (0.0, 1.0); // no data
    }
    // Keep the padded span finite near the limits of f64.
    const LIMIT: f64 = f64::MAX / 4.0;
    let (lo, hi) = (lo.clamp(-LIMIT, LIMIT), hi.clamp(-LIMIT, LIMIT));
    let scale = lo.abs().max(hi.abs());
    let span = hi - lo;
    let pad = if span > scale * 1e-9 {
        span * frac
    } else if scale > 0.0 {
        scale * 0.05 // constant data: +-5 % of the value
    } else {
        1.0
    };
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn well_formed(svg: &str) {
        assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
        assert!(svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<svg").count(), 1);
        assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
        assert!(
            !svg.contains("NaN") && !svg.contains("inf"),
            "non-finite in svg"
        );
    }

    fn voltage_chart() -> Chart {
        Chart::new("Pantograph voltage", "time [s]", "voltage [V]")
            .with_series(Series::line(
                "train A",
                (0..50).map(|i| (i as f64, 750.0 - i as f64)).collect(),
            ))
            .with_series(Series::step(
                "substation 1",
                vec![(0.0, 800.0), (10.0, 780.0), (30.0, 790.0)],
            ))
            .with_reference_line("nominal 750 V", 750.0)
    }

    #[test]
    fn renders_text_and_structure() {
        let svg = render_svg(&voltage_chart(), 800, 500).unwrap();
        well_formed(&svg);
        for needle in [
            "Pantograph voltage",
            "time [s]",
            "voltage [V]",
            "train A",
            "substation 1",
            "nominal 750 V",
            "width=\"800\"",
        ] {
            assert!(svg.contains(needle), "missing {needle:?}");
        }
    }

    #[test]
    fn escapes_markup_in_text() {
        let chart = Chart::new("a < b & c", "x", "y")
            .with_series(Series::line("s1", vec![(0.0, 1.0)]))
            .with_series(Series::line("<s2>", vec![(1.0, 2.0)]));
        let svg = render_svg(&chart, 400, 300).unwrap();
        well_formed(&svg);
        assert!(svg.contains("a &lt; b &amp; c"));
        assert!(svg.contains("&lt;s2&gt;"));
    }

    #[test]
    fn single_series_has_no_legend() {
        let chart = Chart::new("t", "x", "y")
            .with_series(Series::line("only", vec![(0.0, 1.0), (1.0, 2.0)]));
        let svg = render_svg(&chart, 400, 300).unwrap();
        well_formed(&svg);
        assert!(!svg.contains("only"));
    }

    #[test]
    fn degenerate_data_does_not_panic() {
        let nan = f64::NAN;
        let inf = f64::INFINITY;
        let cases = [
            Chart::default(),
            Chart::new("empty", "x", "y"),
            Chart::new("empty series", "x", "y")
                .with_series(Series::line("a", vec![]))
                .with_series(Series::step("b", vec![])),
            Chart::new("single", "x", "y").with_series(Series::line("a", vec![(3.0, 4.0)])),
            Chart::new("all nan", "x", "y")
                .with_series(Series::line("a", vec![(nan, nan), (inf, 1.0), (1.0, -inf)])),
            Chart::new("gaps", "x", "y").with_series(Series::step(
                "a",
                vec![(0.0, 1.0), (1.0, nan), (2.0, 3.0), (3.0, 4.0)],
            )),
            Chart::new("constant", "x", "y")
                .with_series(Series::line("a", vec![(0.0, 750.0), (10.0, 750.0)])),
            Chart::new("zeros", "x", "y")
                .with_series(Series::line("a", vec![(0.0, 0.0), (0.0, 0.0)])),
            Chart::new("only reference", "x", "y").with_reference_line("nominal", 750.0),
            Chart::new("nan reference", "x", "y").with_reference_line("bad", nan),
            Chart::new("huge", "x", "y").with_series(Series::line(
                "a",
                vec![(-f64::MAX, f64::MAX), (f64::MAX, -f64::MAX)],
            )),
            Chart::new("tiny", "x", "y")
                .with_series(Series::line("a", vec![(0.0, 1e-300), (1e-300, 2e-300)])),
            Chart::new("", "", "").with_series(Series::line("", vec![(0.0, 1.0), (1.0, 0.0)])),
        ];
        for chart in &cases {
            let svg =
                render_svg(chart, 640, 400).unwrap_or_else(|e| panic!("{}: {e}", chart.title));
            well_formed(&svg);
            assert!(svg.contains(&chart.title));
        }
    }

    #[test]
    fn rejects_tiny_size() {
        assert!(matches!(
            render_svg(&voltage_chart(), 10, 10),
            Err(ReportError::Plot(_))
        ));
    }

    #[test]
    fn ranges_are_padded_and_never_flat() {
        assert_eq!(padded_range([].into_iter(), 0.05), (0.0, 1.0));
        let (a, b) = padded_range([750.0, 750.0].into_iter(), 0.05);
        assert!(a < 750.0 && b > 750.0);
        assert_eq!(padded_range([0.0].into_iter(), 0.05), (-1.0, 1.0));
        let (a, b) = padded_range([0.0, 10.0].into_iter(), 0.05);
        assert!((a + 0.5).abs() < 1e-12 && (b - 10.5).abs() < 1e-12);
        let (a, b) = padded_range([-f64::MAX, f64::MAX].into_iter(), 0.05);
        assert!(a.is_finite() && b.is_finite() && a < b);
        let (a, b) = padded_range([f64::MAX].into_iter(), 0.05);
        assert!(a.is_finite() && b.is_finite() && a < b);
    }

    #[test]
    fn tick_labels_are_compact() {
        assert_eq!(tick_label(20.0, -0.5, 10.5, 10), "20");
        assert_eq!(tick_label(0.2, -0.05, 1.05, 10), "0.2");
        assert_eq!(tick_label(-0.0001, -0.5, 10.5, 10), "0");
        assert_eq!(tick_label(750.0, 712.5, 787.5, 8), "750");
        assert_eq!(tick_label(3.5e9, 0.9e9, 3.6e9, 8), "3.5e9");
        assert_eq!(tick_label(2.5e-6, 0.0, 1e-5, 10), "2.5e-6");
        assert_eq!(tick_label(1e300, -1e300, 1e300, 10), "1.0e300");
        assert_eq!(tick_label(-1e-15, -1e-6, 1e-6, 10), "0");
        assert_eq!(tick_label(-4e-7, -1e-6, 1e-6, 10), "-4.0e-7");
        assert_eq!(tick_label(1.0, 0.0, 0.0, 10), "1");
    }

    #[test]
    fn reference_line_extends_y_range() {
        let chart = Chart::new("t", "x", "y")
            .with_series(Series::line("a", vec![(0.0, 600.0), (1.0, 700.0)]))
            .with_reference_line("nominal", 750.0);
        let (_, (lo, hi)) = axis_ranges(&chart);
        assert!(lo < 600.0 && hi > 750.0);
    }

    #[test]
    fn step_segments_and_gaps() {
        let s = Series::step(
            "s",
            vec![
                (0.0, 1.0),
                (1.0, 2.0),
                (2.0, f64::NAN),
                (3.0, 5.0),
                (4.0, 6.0),
            ],
        );
        assert_eq!(
            segments(&s),
            vec![
                vec![(0.0, 1.0), (1.0, 1.0), (1.0, 2.0)],
                vec![(3.0, 5.0), (4.0, 5.0), (4.0, 6.0)],
            ]
        );
        let l = Series {
            style: SeriesStyle::Line,
            ..s
        };
        assert_eq!(segments(&l)[0], vec![(0.0, 1.0), (1.0, 2.0)]);
    }

    #[test]
    fn writes_file() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("plots/v.svg");
        write_svg_atomic(&path, &voltage_chart()).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        well_formed(&text);
        assert!(text.contains(&format!("width=\"{DEFAULT_WIDTH}\"")));
    }
}
