//! A tiny hand-written SVG line-plot helper ([`Plot`]): axes with ticks and
//! labels, a legend, several series per plot, lines, dashed lines and
//! scatter points, circles in data units and an optional equal aspect
//! ratio. Non-finite values are never written: they break a line (a gap)
//! and scatter points with them are skipped.

use std::fmt::Write as _;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Solid polyline.
    Line,
    /// Dashed polyline (references).
    Dashed,
    /// One dot per point (measurements).
    Scatter,
}

/// One series of a plot.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Data points (x, y); non-finite ones are skipped / break the line.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
    /// Break the line where |Δy| exceeds this (angle wraps).
    pub break_dy: Option<f64>,
}

/// A circle in data units (posts, net).
#[derive(Debug, Clone)]
pub struct Circle {
    /// Centre x (plot x), data units.
    pub cx: f64,
    /// Centre y (plot y), data units.
    pub cy: f64,
    /// Radius, data units (drawn at least 1.5 px).
    pub r: f64,
    /// Filled (posts) or outline (net).
    pub filled: bool,
    /// Stroke / fill colour.
    pub color: String,
}

/// A line plot, rendered by [`Plot::to_svg`].
#[derive(Debug, Clone)]
pub struct Plot {
    /// Title above the plot.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// The series, drawn in order, coloured from a fixed palette.
    pub series: Vec<Series>,
    /// Circles in data units.
    pub circles: Vec<Circle>,
    /// Same data units per pixel on both axes.
    pub equal_aspect: bool,
    /// Fixed y range (otherwise from the data).
    pub y_range: Option<(f64, f64)>,
    /// Fixed y tick step (otherwise a 1-2-5 step).
    pub y_tick_step: Option<f64>,
    /// Canvas width, px.
    pub width: f64,
    /// Canvas height, px.
    pub height: f64,
}

/// Series colours (colour-blind friendly, Okabe-Ito).
pub const PALETTE: &[&str] = &[
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442",
];

const MARGIN_LEFT: f64 = 70.0;
const MARGIN_RIGHT: f64 = 20.0;
const MARGIN_TOP: f64 = 36.0;
const MARGIN_BOTTOM: f64 = 50.0;

/// Mapping from data to pixel coordinates, with the axis ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axes {
    /// X range shown.
    pub x: (f64, f64),
    /// Y range shown.
    pub y: (f64, f64),
    /// Tick step on x.
    pub x_step: f64,
    /// Tick step on y.
    pub y_step: f64,
    /// Plot area: left, top, width, height (px).
    pub area: (f64, f64, f64, f64),
}

impl Axes {
    /// Pixel x of a data x.
    pub fn px(&self, x: f64) -> f64 {
        let (l, _, w, _) = self.area;
        l + (x - self.x.0) / (self.x.1 - self.x.0) * w
    }
    /// Pixel y of a data y (y grows upwards).
    pub fn py(&self, y: f64) -> f64 {
        let (_, t, _, h) = self.area;
        t + (self.y.1 - y) / (self.y.1 - self.y.0) * h
    }
}

/// A "nice" tick step (1, 2 or 5 × 10^k) for about `target` intervals.
pub fn nice_step(span: f64, target: f64) -> f64 {
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let raw = span / target.max(1.0);
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let k = if norm <= 1.0 {
        1.0
    } else if norm <= 2.0 {
        2.0
    } else if norm <= 5.0 {
        5.0
    } else {
        10.0
    };
    k * mag
}

/// Extends a data range to tick multiples; a degenerate range gets a width.
fn nice_range(lo: f64, hi: f64) -> (f64, f64, f64) {
    let (mut lo, mut hi) = if lo.is_finite() && hi.is_finite() && lo <= hi {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    if hi - lo < 1e-9 * (1.0 + lo.abs().max(hi.abs())) {
        let w = if lo.abs() > 1e-9 { lo.abs() * 0.1 } else { 1.0 };
        lo -= w;
        hi += w;
    }
    let step = nice_step(hi - lo, 6.0);
    ((lo / step).floor() * step, (hi / step).ceil() * step, step)
}

fn decimals(step: f64) -> usize {
    if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()).clamp(0.0, 9.0) as usize
    }
}

fn fmt_tick(v: f64, step: f64) -> String {
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    format!("{v:.*}", decimals(step))
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let mut v = Vec::new();
    let mut k = (lo / step).ceil();
    while k * step <= hi + step * 1e-9 && v.len() < 100 {
        v.push(k * step);
        k += 1.0;
    }
    v
}

impl Plot {
    /// An empty plot, 760 × 420 px.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.to_string(),
            x_label: x_label.to_string(),
            y_label: y_label.to_string(),
            series: Vec::new(),
            circles: Vec::new(),
            equal_aspect: false,
            y_range: None,
            y_tick_step: None,
            width: 760.0,
            height: 420.0,
        }
    }

    fn add(mut self, name: &str, points: Vec<(f64, f64)>, style: Style) -> Self {
        self.series.push(Series {
            name: name.to_string(),
            points,
            style,
            break_dy: None,
        });
        self
    }

    /// Adds a solid line.
    pub fn line(self, name: &str, points: Vec<(f64, f64)>) -> Self {
        self.add(name, points, Style::Line)
    }

    /// Adds a dashed line.
    pub fn dashed(self, name: &str, points: Vec<(f64, f64)>) -> Self {
        self.add(name, points, Style::Dashed)
    }

    /// Adds scatter points.
    pub fn scatter(self, name: &str, points: Vec<(f64, f64)>) -> Self {
        self.add(name, points, Style::Scatter)
    }

    /// Breaks the lines of every series where |Δy| exceeds `dy` (angle wraps).
    pub fn break_jumps(mut self, dy: f64) -> Self {
        for s in &mut self.series {
            s.break_dy = Some(dy);
        }
        self
    }

    /// Adds a circle in data units.
    pub fn circle(mut self, cx: f64, cy: f64, r: f64, filled: bool, color: &str) -> Self {
        self.circles.push(Circle {
            cx,
            cy,
            r,
            filled,
            color: color.to_string(),
        });
        self
    }

    /// Same scale on both axes.
    pub fn equal_aspect(mut self) -> Self {
        self.equal_aspect = true;
        self.height = self.width * 0.85;
        self
    }

    /// Fixes the y range.
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }

    /// Fixes the y tick step.
    pub fn y_step(mut self, step: f64) -> Self {
        self.y_tick_step = Some(step);
        self
    }

    /// True when no series has a finite point.
    pub fn is_empty(&self) -> bool {
        !self
            .series
            .iter()
            .any(|s| s.points.iter().any(|p| p.0.is_finite() && p.1.is_finite()))
    }

    /// Axis ranges and ticks from the data (finite points and circles).
    pub fn axes(&self) -> Axes {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for s in &self.series {
            for &(x, y) in &s.points {
                if x.is_finite() && y.is_finite() {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
            }
        }
        for c in &self.circles {
            if c.cx.is_finite() && c.cy.is_finite() && c.r.is_finite() {
                x0 = x0.min(c.cx - c.r);
                x1 = x1.max(c.cx + c.r);
                y0 = y0.min(c.cy - c.r);
                y1 = y1.max(c.cy + c.r);
            }
        }
        if let Some((a, b)) = self.y_range {
            if a.is_finite() && b.is_finite() && a < b {
                y0 = a;
                y1 = b;
            }
        }
        let area = (
            MARGIN_LEFT,
            MARGIN_TOP,
            (self.width - MARGIN_LEFT - MARGIN_RIGHT).max(10.0),
            (self.height - MARGIN_TOP - MARGIN_BOTTOM).max(10.0),
        );
        let (mut xa, mut xb, mut xs) = nice_range(x0, x1);
        let (mut ya, mut yb, mut ys) = match self.y_range {
            Some((a, b)) if a.is_finite() && b.is_finite() && a < b => {
                (a, b, nice_step(b - a, 6.0))
            }
            _ => nice_range(y0, y1),
        };
        if self.equal_aspect {
            let scale = ((xb - xa) / area.2).max((yb - ya) / area.3);
            let (cx, cy) = ((xa + xb) / 2.0, (ya + yb) / 2.0);
            xa = cx - scale * area.2 / 2.0;
            xb = cx + scale * area.2 / 2.0;
            ya = cy - scale * area.3 / 2.0;
            yb = cy + scale * area.3 / 2.0;
            let step = nice_step((xb - xa).max(yb - ya), 8.0);
            xs = step;
            ys = step;
        }
        if let Some(st) = self.y_tick_step {
            if st.is_finite() && st > 0.0 && (yb - ya) / st <= 50.0 {
                ys = st;
            }
        }
        Axes {
            x: (xa, xb),
            y: (ya, yb),
            x_step: xs,
            y_step: ys,
            area,
        }
    }

    /// Renders the plot as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let a = self.axes();
        let (l, t, w, h) = a.area;
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" viewBox="0 0 {:.0} {:.0}" font-family="sans-serif" font-size="12">"#,
            self.width, self.height, self.width, self.height
        );
        let _ = writeln!(
            s,
            r#"<rect x="0" y="0" width="{:.0}" height="{:.0}" fill="white"/>"#,
            self.width, self.height
        );
        let _ = writeln!(
            s,
            r#"<defs><clipPath id="area"><rect x="{l:.1}" y="{t:.1}" width="{w:.1}" height="{h:.1}"/></clipPath></defs>"#
        );
        // Grid, ticks and tick labels.
        for x in ticks(a.x.0, a.x.1, a.x_step) {
            let px = a.px(x);
            let _ = writeln!(
                s,
                r##"<line x1="{px:.1}" y1="{t:.1}" x2="{px:.1}" y2="{:.1}" stroke="#e5e5e5"/><line x1="{px:.1}" y1="{:.1}" x2="{px:.1}" y2="{:.1}" stroke="black"/><text x="{px:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                t + h,
                t + h,
                t + h + 5.0,
                t + h + 18.0,
                fmt_tick(x, a.x_step)
            );
        }
        for y in ticks(a.y.0, a.y.1, a.y_step) {
            let py = a.py(y);
            let _ = writeln!(
                s,
                r##"<line x1="{l:.1}" y1="{py:.1}" x2="{:.1}" y2="{py:.1}" stroke="#e5e5e5"/><line x1="{:.1}" y1="{py:.1}" x2="{l:.1}" y2="{py:.1}" stroke="black"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                l + w,
                l - 5.0,
                l - 8.0,
                py + 4.0,
                fmt_tick(y, a.y_step)
            );
        }
        let _ = writeln!(
            s,
            r#"<rect x="{l:.1}" y="{t:.1}" width="{w:.1}" height="{h:.1}" fill="none" stroke="black"/>"#
        );
        // Circles.
        let _ = writeln!(s, r#"<g clip-path="url(#area)">"#);
        let unit = w / (a.x.1 - a.x.0);
        for c in &self.circles {
            if !(c.cx.is_finite() && c.cy.is_finite() && c.r.is_finite()) {
                continue;
            }
            let r = (c.r * unit).max(1.5);
            let color = esc(&c.color);
            let fill = if c.filled {
                color.clone()
            } else {
                "none".into()
            };
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="{r:.1}" fill="{fill}" stroke="{color}" stroke-width="1"/>"#,
                a.px(c.cx),
                a.py(c.cy)
            );
        }
        // Series.
        for (i, se) in self.series.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            match se.style {
                Style::Scatter => {
                    let _ = write!(s, r#"<g fill="{color}">"#);
                    for &(x, y) in &se.points {
                        if x.is_finite() && y.is_finite() {
                            let _ = write!(
                                s,
                                r#"<circle cx="{:.1}" cy="{:.1}" r="2"/>"#,
                                a.px(x),
                                a.py(y)
                            );
                        }
                    }
                    let _ = writeln!(s, "</g>");
                }
                Style::Line | Style::Dashed => {
                    let dash = if se.style == Style::Dashed {
                        r#" stroke-dasharray="6 4""#
                    } else {
                        ""
                    };
                    for seg in segments(&se.points, se.break_dy) {
                        let mut pts = String::new();
                        let mut last: Option<(f64, f64)> = None;
                        let n = seg.len();
                        for (k, &(x, y)) in seg.iter().enumerate() {
                            let p = (a.px(x), a.py(y));
                            // Drop points closer than 0.3 px to the last one written.
                            if let Some(q) = last {
                                if k + 1 < n && (p.0 - q.0).abs() < 0.3 && (p.1 - q.1).abs() < 0.3 {
                                    continue;
                                }
                            }
                            let _ = write!(pts, "{:.1},{:.1} ", p.0, p.1);
                            last = Some(p);
                        }
                        let _ = writeln!(
                            s,
                            r#"<polyline fill="none" stroke="{color}" stroke-width="1.5"{dash} points="{}"/>"#,
                            pts.trim_end()
                        );
                    }
                }
            }
        }
        let _ = writeln!(s, "</g>");
        // Legend (top right inside the plot area).
        let named: Vec<(usize, &Series)> = self
            .series
            .iter()
            .enumerate()
            .filter(|(_, x)| !x.name.is_empty())
            .collect();
        if !named.is_empty() {
            let lw = 40.0
                + 7.0
                    * named
                        .iter()
                        .map(|(_, x)| x.name.chars().count())
                        .max()
                        .unwrap_or(0) as f64;
            let lh = 8.0 + 18.0 * named.len() as f64;
            let lx = l + w - lw - 8.0;
            let ly = t + 8.0;
            let _ = writeln!(
                s,
                r##"<rect x="{lx:.1}" y="{ly:.1}" width="{lw:.1}" height="{lh:.1}" fill="white" fill-opacity="0.85" stroke="#999"/>"##
            );
            for (row, (i, se)) in named.iter().enumerate() {
                let color = PALETTE[i % PALETTE.len()];
                let y = ly + 16.0 + 18.0 * row as f64;
                match se.style {
                    Style::Scatter => {
                        let _ = write!(
                            s,
                            r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{color}"/>"#,
                            lx + 18.0,
                            y - 4.0
                        );
                    }
                    Style::Line | Style::Dashed => {
                        let dash = if se.style == Style::Dashed {
                            r#" stroke-dasharray="6 4""#
                        } else {
                            ""
                        };
                        let _ = write!(
                            s,
                            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="2"{dash}/>"#,
                            lx + 6.0,
                            y - 4.0,
                            lx + 30.0,
                            y - 4.0
                        );
                    }
                }
                let _ = writeln!(
                    s,
                    r#"<text x="{:.1}" y="{y:.1}">{}</text>"#,
                    lx + 36.0,
                    esc(&se.name)
                );
            }
        }
        // Title and axis labels.
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
            self.width / 2.0,
            esc(&self.title)
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="13">{}</text>"#,
            l + w / 2.0,
            self.height - 10.0,
            esc(&self.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="16" y="{:.1}" text-anchor="middle" font-size="13" transform="rotate(-90 16 {:.1})">{}</text>"#,
            t + h / 2.0,
            t + h / 2.0,
            esc(&self.y_label)
        );
        s.push_str("</svg>\n");
        s
    }
}

/// Splits a series into runs of finite points (breaking at |Δy| > `break_dy`).
fn segments(points: &[(f64, f64)], break_dy: Option<f64>) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for &(x, y) in points {
        if !(x.is_finite() && y.is_finite()) {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        if let (Some(d), Some(&(_, py))) = (break_dy, cur.last()) {
            if (y - py).abs() > d {
                out.push(std::mem::take(&mut cur));
            }
        }
        cur.push((x, y));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn no_bad_numbers(svg: &str) {
        assert!(!svg.contains("NaN"), "NaN in svg");
        assert!(!svg.to_lowercase().contains("inf"), "inf in svg");
    }

    #[test]
    fn nice_steps() {
        assert_eq!(nice_step(10.0, 5.0), 2.0);
        assert_eq!(nice_step(1.0, 6.0), 0.2);
        assert_eq!(nice_step(360.0, 6.0), 100.0);
        assert_eq!(nice_range(0.13, 0.92), (0.0, 1.0, 0.2));
        let (a, b, _) = nice_range(2.0, 2.0);
        assert!(a < 2.0 && b > 2.0);
        assert_eq!(fmt_tick(-1e-17, 0.1), "0.0");
    }

    #[test]
    fn svg_is_valid_and_scaled() {
        let p = Plot::new("t <&>", "x", "y")
            .line("a", vec![(0.0, 0.0), (10.0, 5.0)])
            .dashed("b", vec![(0.0, 1.0), (10.0, 1.0)])
            .scatter("m", vec![(5.0, 2.0)]);
        let a = p.axes();
        assert_eq!(a.x, (0.0, 10.0));
        assert_eq!(a.y, (0.0, 5.0));
        assert!((a.px(0.0) - MARGIN_LEFT).abs() < 1e-9);
        assert!((a.py(0.0) - (p.height - MARGIN_BOTTOM)).abs() < 1e-9);
        assert!((a.py(5.0) - MARGIN_TOP).abs() < 1e-9);
        let svg = p.to_svg();
        assert!(svg.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\""));
        assert!(svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<svg").count(), 1);
        assert_eq!(svg.matches("<g").count(), svg.matches("</g>").count());
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(svg.contains("stroke-dasharray"));
        assert!(svg.contains("t &lt;&amp;&gt;"));
        assert!(!svg.contains("t <&>"));
        // The first point of "a" at the bottom-left corner of the area.
        assert!(svg.contains(&format!(
            "{:.1},{:.1}",
            MARGIN_LEFT,
            p.height - MARGIN_BOTTOM
        )));
        no_bad_numbers(&svg);
    }

    #[test]
    fn non_finite_values_are_skipped() {
        let p = Plot::new("nan", "x", "y")
            .line(
                "a",
                vec![
                    (0.0, 1.0),
                    (1.0, 2.0),
                    (2.0, f64::NAN),
                    (3.0, 2.0),
                    (f64::INFINITY, 3.0),
                    (4.0, f64::NEG_INFINITY),
                    (5.0, 1.0),
                ],
            )
            .scatter("s", vec![(f64::NAN, 1.0), (1.0, 1.5)]);
        let a = p.axes();
        assert_eq!(a.x, (0.0, 5.0));
        let svg = p.to_svg();
        no_bad_numbers(&svg);
        // The NaN breaks the line in two; the inf points break it again.
        assert_eq!(svg.matches("<polyline").count(), 3);
        // One finite scatter dot plus the legend dot.
        assert_eq!(svg.matches("r=\"2\"").count(), 1);
        // Only NaN: still a valid, empty plot.
        let e = Plot::new("e", "x", "y").line("a", vec![(f64::NAN, f64::NAN)]);
        assert!(e.is_empty());
        no_bad_numbers(&e.to_svg());
    }

    #[test]
    fn angle_wraps_break_lines_and_equal_aspect() {
        let p = Plot::new("yaw", "t", "deg")
            .line(
                "ψ",
                vec![(0.0, 350.0), (1.0, 359.0), (2.0, 2.0), (3.0, 10.0)],
            )
            .break_jumps(180.0);
        assert_eq!(p.to_svg().matches("<polyline").count(), 2);
        let q = Plot::new("xy", "y", "x")
            .line("v", vec![(0.0, 0.0), (30.0, 5.0)])
            .circle(15.0, 2.0, 6.4, false, "#000")
            .equal_aspect();
        let a = q.axes();
        let sx = (a.x.1 - a.x.0) / a.area.2;
        let sy = (a.y.1 - a.y.0) / a.area.3;
        assert!((sx - sy).abs() < 1e-12, "{sx} {sy}");
        assert!(a.y.0 <= 2.0 - 6.4 && a.y.1 >= 2.0 + 6.4);
        no_bad_numbers(&q.to_svg());
    }
}
