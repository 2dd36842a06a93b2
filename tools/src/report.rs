//! Mission report: reads a run folder (`series.csv`, `measurements.csv`,
//! `metrics.json`, `config.resolved.toml`) and writes `report.md` with SVG
//! plots in `plots/` (thesis Figs. 6.4-6.54), and the cross-test comparison
//! of Tables 6.4-6.7 (`netinspect compare`).
//!
//! The plots come from a tiny hand-written SVG line-plot helper ([`Plot`]):
//! axes with ticks and labels, a legend, several series per plot, lines,
//! dashed lines and scatter points, circles in data units and an optional
//! equal aspect ratio. Non-finite values are never written: they break a
//! line (a gap) and scatter points with them are skipped.

use crate::metrics::{thesis_values, wrap_pi};
use anyhow::{bail, Context, Result};
use netinspect_config::Config;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------
// SVG plot helper
// ---------------------------------------------------------------------------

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

// ---------------------------------------------------------------------------
// Run folder reading
// ---------------------------------------------------------------------------

/// A numeric CSV table (non-numeric cells read as NaN).
#[derive(Debug, Clone, Default)]
pub struct Table {
    cols: BTreeMap<String, usize>,
    rows: Vec<Vec<f64>>,
}

impl Table {
    /// Parses CSV text with a header line.
    pub fn parse(text: &str) -> Self {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let cols = lines
            .next()
            .map(|h| {
                h.split(',')
                    .enumerate()
                    .map(|(i, c)| (c.trim().to_string(), i))
                    .collect()
            })
            .unwrap_or_default();
        let rows = lines
            .map(|l| {
                l.split(',')
                    .map(|c| c.trim().parse::<f64>().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Self { cols, rows }
    }

    /// Reads a CSV file.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Ok(Self::parse(&text))
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// One column (NaN where missing).
    pub fn col(&self, name: &str) -> Vec<f64> {
        match self.cols.get(name) {
            Some(&i) => self
                .rows
                .iter()
                .map(|r| r.get(i).copied().unwrap_or(f64::NAN))
                .collect(),
            None => vec![f64::NAN; self.rows.len()],
        }
    }
}

fn zip(a: &[f64], b: &[f64]) -> Vec<(f64, f64)> {
    a.iter().copied().zip(b.iter().copied()).collect()
}

fn deg360(rad: f64) -> f64 {
    rad.to_degrees().rem_euclid(360.0)
}

/// What `write_report` produced.
#[derive(Debug, Clone)]
pub struct Report {
    /// `DIR/report.md`.
    pub report: PathBuf,
    /// The SVG files written, in report order.
    pub plots: Vec<PathBuf>,
}

impl Report {
    /// `{"report": path, "plots": [...]}`.
    pub fn to_json(&self) -> Value {
        json!({
            "report": self.report.display().to_string(),
            "plots": self.plots.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        })
    }
}

/// Writes `DIR/report.md` and `DIR/plots/*.svg`; returns the report path.
pub fn write_report(dir: &Path) -> Result<PathBuf> {
    Ok(generate(dir)?.report)
}

fn f3(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x.is_finite() => format!("{x:.3}"),
        _ => "-".to_string(),
    }
}

/// Writes the report and plots of one run folder.
pub fn generate(dir: &Path) -> Result<Report> {
    let series_path = dir.join("series.csv");
    if !series_path.is_file() {
        bail!(
            "{} has no series.csv (not a mission run folder?)",
            dir.display()
        );
    }
    let s = Table::read(&series_path)?;
    let meas_path = dir.join("measurements.csv");
    let m = if meas_path.is_file() {
        Table::read(&meas_path)?
    } else {
        Table::default()
    };
    let metrics_path = dir.join("metrics.json");
    let metrics: Value = if metrics_path.is_file() {
        let text = std::fs::read_to_string(&metrics_path)
            .with_context(|| format!("reading {}", metrics_path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("parsing {}", metrics_path.display()))?
    } else {
        Value::Null
    };
    let cfg_path = dir.join("config.resolved.toml");
    let cfg = match Config::from_resolved_file(&cfg_path) {
        Ok(c) => c,
        Err(e) => {
            let sc = metrics["scenario"].as_str().unwrap_or("T1");
            tracing::warn!(
                "{}: {e}; using the shipped scenario `{sc}`",
                cfg_path.display()
            );
            Config::for_scenario(sc, &[])?
        }
    };
    let scenario = metrics["scenario"]
        .as_str()
        .map(str::to_string)
        .unwrap_or_else(|| cfg.mission.name.clone());
    let steps = scenario == "steps" || cfg.mission.kind == "steps";

    let plots_dir = dir.join("plots");
    std::fs::create_dir_all(&plots_dir)
        .with_context(|| format!("creating {}", plots_dir.display()))?;

    let t = s.col("t_s");
    let col = |n: &str| s.col(n);
    let deg = |n: &str| s.col(n).into_iter().map(deg360).collect::<Vec<_>>();
    let deg180 = |n: &str| {
        s.col(n)
            .into_iter()
            .map(|a| wrap_pi(a).to_degrees())
            .collect::<Vec<_>>()
    };
    let mut figs: Vec<(&str, String, Plot)> = Vec::new();
    let traj = trajectory_plot(&cfg, &col("x_m"), &col("y_m"));
    let rpm = Plot::new("Horizontal thruster commands", "t [s]", "RPM")
        .line("thruster 0", zip(&t, &col("rpm0")))
        .line("thruster 1", zip(&t, &col("rpm1")))
        .line("thruster 2", zip(&t, &col("rpm2")))
        .line("thruster 3", zip(&t, &col("rpm3")));
    if steps {
        figs.push((
            "step_surge",
            "Surge step response (cf. thesis Fig. 6.4a)".into(),
            Plot::new("Surge step response", "t [s]", "u [m/s]")
                .line("u", zip(&t, &col("u_mps")))
                .dashed("u_d", zip(&t, &col("surge_ref_mps"))),
        ));
        figs.push((
            "step_sway",
            "Sway step response (cf. thesis Fig. 6.4b)".into(),
            Plot::new("Sway step response", "t [s]", "v [m/s]")
                .line("v", zip(&t, &col("v_mps")))
                .dashed("v_d", zip(&t, &col("sway_ref_mps"))),
        ));
        figs.push((
            "step_yaw",
            "Yaw step response (cf. thesis Fig. 6.5a)".into(),
            Plot::new("Yaw step response", "t [s]", "ψ [deg]")
                .line("ψ", zip(&t, &deg180("yaw_rad")))
                .dashed("ψ_d", zip(&t, &deg180("yaw_d_rad")))
                .break_jumps(180.0),
        ));
        figs.push((
            "step_depth",
            "Depth step response (cf. thesis Fig. 6.5b)".into(),
            Plot::new("Depth step response", "t [s]", "z [m]")
                .line("z", zip(&t, &col("z_m")))
                .dashed("z_d", zip(&t, &col("depth_ref_m"))),
        ));
        figs.push(("trajectory", "Trajectory in the x-y plane".into(), traj));
        figs.push(("rpm", "Horizontal thruster RPM commands".into(), rpm));
    } else {
        let d_des = cfg.guidance.desired_distance_m;
        let mt = m.col("t_s");
        let valid = m.col("valid");
        let d_corr = m.col("d_corr_m");
        let meas_pts: Vec<(f64, f64)> = mt
            .iter()
            .zip(valid.iter().zip(d_corr.iter()))
            .filter(|(_, (v, _))| **v == 1.0)
            .map(|(t, (_, d))| (*t, *d))
            .collect();
        let t_span: Vec<(f64, f64)> = match (t.first(), t.last()) {
            (Some(a), Some(b)) => vec![(*a, d_des), (*b, d_des)],
            _ => Vec::new(),
        };
        figs.push((
            "trajectory",
            "Trajectory in the x-y plane with the posts and the net (cf. thesis Fig. 6.7)".into(),
            traj,
        ));
        figs.push((
            "distance",
            "Measured, actual and desired distance to the net (cf. Fig. 6.8)".into(),
            Plot::new("Distance to the net", "t [s]", "d [m]")
                .scatter("d measured (valid)", meas_pts)
                .line("d actual", zip(&t, &col("d_actual_m")))
                .dashed("d desired", t_span),
        ));
        figs.push((
            "surge",
            "Surge velocity and its reference (cf. Fig. 6.9)".into(),
            Plot::new("Surge", "t [s]", "u [m/s]")
                .line("u", zip(&t, &col("u_mps")))
                .dashed("u_d", zip(&t, &col("surge_ref_mps"))),
        ));
        figs.push((
            "sway",
            "Sway velocity and its reference (cf. Fig. 6.10)".into(),
            Plot::new("Sway", "t [s]", "v [m/s]")
                .line("v", zip(&t, &col("v_mps")))
                .dashed("v_d", zip(&t, &col("sway_ref_mps"))),
        ));
        figs.push((
            "yaw",
            "Yaw ψ and desired yaw ψ_d (cf. Fig. 6.11)".into(),
            Plot::new("Yaw", "t [s]", "ψ [deg]")
                .line("ψ", zip(&t, &deg("yaw_rad")))
                .dashed("ψ_d", zip(&t, &deg("yaw_d_rad")))
                .break_jumps(180.0)
                .y_range(0.0, 360.0)
                .y_step(60.0),
        ));
        // Yaw reference error (Eq. 6.10) while references were in force.
        let has_refs = refs_in_force(&s);
        let yd = col("yaw_d_rad");
        let yi = col("yaw_ideal_rad");
        let err: Vec<(f64, f64)> = (0..t.len())
            .map(|i| {
                let e = if has_refs[i] {
                    wrap_pi(yd[i] - yi[i]).to_degrees()
                } else {
                    f64::NAN
                };
                (t[i], e)
            })
            .collect();
        figs.push((
            "yaw_ref_error",
            "Yaw reference error ψ_d − ψ_ideal (cf. Fig. 6.12)".into(),
            Plot::new("Yaw reference error", "t [s]", "ψ_d − ψ_ideal [deg]")
                .line("ψ_d − ψ_ideal", err)
                .break_jumps(180.0),
        ));
        figs.push((
            "depth",
            "Depth and its reference (cf. Fig. 6.37)".into(),
            Plot::new("Depth", "t [s]", "z [m]")
                .line("z", zip(&t, &col("z_m")))
                .dashed("z_d", zip(&t, &col("depth_ref_m"))),
        ));
        figs.push((
            "rpm",
            "Horizontal thruster RPM commands (cf. Fig. 6.34)".into(),
            rpm,
        ));
        let uc = col("uc_mps");
        let vc = col("vc_mps");
        if uc
            .iter()
            .chain(vc.iter())
            .any(|x| x.is_finite() && *x != 0.0)
        {
            figs.push((
                "current",
                "Ocean current in the body frame (cf. Fig. 6.44)".into(),
                Plot::new("Body-frame current", "t [s]", "[m/s]")
                    .line("u_c", zip(&t, &uc))
                    .line("v_c", zip(&t, &vc)),
            ));
        }
    }

    let mut plots = Vec::new();
    let mut images = String::new();
    for (name, caption, plot) in &figs {
        if plot.is_empty() && *name != "trajectory" {
            continue;
        }
        let p = plots_dir.join(format!("{name}.svg"));
        std::fs::write(&p, plot.to_svg()).with_context(|| format!("writing {}", p.display()))?;
        let _ = writeln!(images, "### {caption}\n\n![{caption}](plots/{name}.svg)\n");
        plots.push(p);
    }

    let md = markdown(&scenario, &cfg, &metrics, s.len(), m.len(), &images);
    let report = dir.join("report.md");
    std::fs::write(&report, md).with_context(|| format!("writing {}", report.display()))?;
    Ok(Report { report, plots })
}

/// Rows where guidance references had been received (any reference field set).
fn refs_in_force(s: &Table) -> Vec<bool> {
    let cols: Vec<Vec<f64>> = [
        "surge_ref_mps",
        "sway_ref_mps",
        "yaw_d_rad",
        "depth_ref_m",
        "phase",
        "laps",
    ]
    .iter()
    .map(|c| s.col(c))
    .collect();
    let mut seen = false;
    (0..s.len())
        .map(|i| {
            seen = seen || cols.iter().any(|c| c[i].is_finite() && c[i] != 0.0);
            seen
        })
        .collect()
}

fn trajectory_plot(cfg: &Config, x: &[f64], y: &[f64]) -> Plot {
    // East (y) to the right, North (x) up.
    let sc = &cfg.scene;
    let c = sc.cage_center_ned_m;
    let mut p = Plot::new(
        &format!("Trajectory ({})", cfg.mission.name),
        "y (East) [m]",
        "x (North) [m]",
    )
    .line("vehicle", zip(y, x))
    .scatter(
        "start",
        y.iter()
            .zip(x.iter())
            .find(|(a, b)| a.is_finite() && b.is_finite())
            .map(|(a, b)| vec![(*a, *b)])
            .unwrap_or_default(),
    )
    .equal_aspect()
    .circle(c[1], c[0], sc.net_equator_radius_m, false, "#555555")
    .circle(c[1], c[0], sc.post_radius_m(), false, "#bbbbbb");
    let n = sc.post_count.max(1);
    for i in 0..n {
        let a = 2.0 * std::f64::consts::PI * f64::from(i) / f64::from(n);
        p = p.circle(
            c[1] + sc.post_radius_m() * a.sin(),
            c[0] + sc.post_radius_m() * a.cos(),
            sc.post_diameter_m / 2.0,
            true,
            "#333333",
        );
    }
    p
}

const METRIC_ROWS: &[(&str, &str, Option<usize>)] = &[
    ("d_rmse_m", "measured distance d RMSE [m]", Some(0)),
    (
        "d_actual_rmse_m",
        "actual distance d_actual RMSE [m]",
        Some(1),
    ),
    (
        "d_actual_steady_state_m",
        "d_actual steady-state error [m]",
        Some(2),
    ),
    ("d_steady_state_m", "d steady-state error [m]", None),
    (
        "yaw_ref_error_rmse_deg",
        "yaw reference error ψ_d − ψ_ideal RMSE [°]",
        Some(3),
    ),
    ("surge_rmse_mps", "surge u RMSE [m/s]", Some(4)),
    ("sway_rmse_mps", "sway v RMSE [m/s]", Some(5)),
    ("laps_completed", "laps completed", None),
    ("min_post_clearance_m", "minimum post clearance [m]", None),
    ("detections_total", "detector outputs", None),
    ("detections_valid", "valid detections", None),
    (
        "center_within_0_5m_pct",
        "centre estimates within 0.5 m [%]",
        None,
    ),
    ("deadline_misses", "deadline misses", None),
    (
        "exec_overruns_wall",
        "execution overruns, wall time (lockstep)",
        None,
    ),
    ("failsafe_entries", "failsafe entries", None),
    ("sim_time_s", "simulated time [s]", None),
    ("wall_time_s", "wall time [s]", None),
    ("speedup_over_realtime", "speed-up over real time", None),
];

fn markdown(
    scenario: &str,
    cfg: &Config,
    metrics: &Value,
    n_series: usize,
    n_meas: usize,
    images: &str,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Mission report: {scenario}\n");
    let _ = writeln!(md, "{}\n", cfg.mission.description);
    let g = &cfg.guidance;
    let e = &cfg.environment;
    let _ = writeln!(md, "| parameter | value |\n|---|---|");
    let _ = writeln!(md, "| scenario | {scenario} ({}) |", cfg.mission.kind);
    if scenario != "steps" {
        let _ = writeln!(md, "| desired distance | {} m |", g.desired_distance_m);
        let _ = writeln!(md, "| nominal sway | {} m/s |", g.nominal_sway_mps);
        let _ = writeln!(md, "| depths | {:?} m |", g.depths_m);
    }
    let _ = writeln!(
        md,
        "| initial position NED | {:?} m, yaw {}° |",
        e.initial_position_ned_m, e.initial_yaw_deg
    );
    let _ = writeln!(md, "| current NED | {:?} m/s |", e.current_ned_mps);
    let _ = writeln!(md, "| seed | {} |", cfg.mission.seed);
    let _ = writeln!(
        md,
        "| series rows / detector outputs | {n_series} / {n_meas} |"
    );
    if metrics["interrupted"].as_bool() == Some(true) {
        let _ = writeln!(md, "| interrupted | yes (Ctrl-C) |");
    }
    let _ = writeln!(md, "\n## Metrics\n");
    if metrics.is_null() {
        let _ = writeln!(md, "metrics.json is missing.\n");
    } else {
        let thesis = thesis_values(scenario);
        let _ = writeln!(md, "| metric | this run | thesis |\n|---|---:|---:|");
        for (key, label, ti) in METRIC_ROWS {
            let v = &metrics[*key];
            let txt = match v.as_u64() {
                Some(u) => u.to_string(),
                None => f3(v),
            };
            let th = match (thesis, ti) {
                (Some(tv), Some(i)) => tv[*i].map_or("-".into(), |x| format!("{x:.2}")),
                _ => "-".to_string(),
            };
            let _ = writeln!(md, "| {label} | {txt} | {th} |");
        }
        if thesis.is_none() {
            let _ = writeln!(md, "\nThe thesis gives no table values for `{scenario}`.");
        }
    }
    let _ = writeln!(md, "\n## Events\n");
    match metrics["events"].as_array() {
        Some(ev) if !ev.is_empty() => {
            for e in ev {
                let t_s = e["header"]["stamp_ns"].as_f64().map(|n| n * 1e-9);
                let _ = writeln!(
                    md,
                    "- t = {} s: {} ({}, {}, value {})",
                    t_s.map_or("?".into(), |t| format!("{t:.1}")),
                    e["text"].as_str().unwrap_or(""),
                    e["code"].as_str().unwrap_or("?"),
                    e["process"].as_str().unwrap_or("?"),
                    f3(&e["value"])
                );
            }
        }
        _ => {
            let _ = writeln!(md, "No events recorded.");
        }
    }
    let _ = writeln!(md, "\n## Loops\n");
    match metrics["loops"].as_object() {
        Some(lp) if !lp.is_empty() => {
            let _ = writeln!(
                md,
                "| loop | activations | misses | jitter p99 [µs] | exec p99 [µs] | exec max [µs] |\n|---|---:|---:|---:|---:|---:|"
            );
            let us = |v: &Value| {
                v.as_f64()
                    .map_or("-".to_string(), |x| format!("{:.1}", x / 1000.0))
            };
            for (k, v) in lp {
                let _ = writeln!(
                    md,
                    "| {k} | {} | {} | {} | {} | {} |",
                    v["activations"],
                    v["misses"],
                    us(&v["jitter_p99_ns"]),
                    us(&v["exec_p99_ns"]),
                    us(&v["exec_max_ns"])
                );
            }
        }
        _ => {
            let _ = writeln!(md, "No loop health recorded.");
        }
    }
    let _ = writeln!(md, "\n## Plots\n");
    md.push_str(images);
    md
}

// ---------------------------------------------------------------------------
// Comparison with Tables 6.4-6.7
// ---------------------------------------------------------------------------

/// The thesis tests.
pub const TESTS: &[&str] = &["T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9"];

fn thesis_at(test: &str, i: usize) -> Option<f64> {
    thesis_values(test).and_then(|v| v[i])
}

fn cell(test: &str, key: &str, i: usize, runs: &BTreeMap<String, Value>) -> Value {
    json!({
        "thesis": thesis_at(test, i),
        "run": runs.get(test).and_then(|m| m[key].as_f64()),
    })
}

fn table(
    title: &str,
    tests: &[&str],
    cols: &[(&str, usize)],
    runs: &BTreeMap<String, Value>,
) -> Value {
    let rows: Vec<Value> = tests
        .iter()
        .map(|t| {
            let mut o = serde_json::Map::new();
            o.insert("test".into(), json!(t));
            for (k, i) in cols {
                o.insert((*k).into(), cell(t, k, *i, runs));
            }
            Value::Object(o)
        })
        .collect();
    json!({"title": title, "rows": rows})
}

/// Reads the runs, runs the missing T1..T9 when asked, and builds Tables
/// 6.4-6.7 beside the project's values plus the beyond-thesis goals.
pub fn compare(dirs: &[PathBuf], run_missing: bool) -> Result<Value> {
    let mut runs: BTreeMap<String, Value> = BTreeMap::new();
    let mut sources: BTreeMap<String, String> = BTreeMap::new();
    for d in dirs {
        let p = d.join("metrics.json");
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let v: Value =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
        let sc = v["scenario"]
            .as_str()
            .map(str::to_string)
            .with_context(|| format!("{}: no scenario", p.display()))?;
        sources.insert(sc.clone(), d.display().to_string());
        runs.insert(sc, v);
    }
    if run_missing {
        for t in TESTS {
            if runs.contains_key(*t) {
                continue;
            }
            tracing::info!("compare: running missing test {t}");
            let opts = crate::launcher::MissionOptions {
                scenario: (*t).to_string(),
                run: None,
                out: None,
                seed: None,
                set: Vec::new(),
                realtime: false,
                progress: false,
                processes: shared_types::ProcessId::STACK.to_vec(),
                faults: Vec::new(),
            };
            let o = crate::launcher::run_mission(&opts)?;
            sources.insert((*t).to_string(), o.out.display().to_string());
            runs.insert((*t).to_string(), o.metrics);
        }
    }
    let t16 = &TESTS[..6];
    let tables = json!({
        "6.4": table("Table 6.4: RMSE values, T1-T6", t16,
            &[("d_actual_rmse_m", 1), ("yaw_ref_error_rmse_deg", 3)], &runs),
        "6.5": table("Table 6.5: distance steady-state error, T1-T6", t16,
            &[("d_actual_steady_state_m", 2)], &runs),
        "6.6": table("Table 6.6: RMSE, T8-T9 (with current)", &["T8", "T9"],
            &[("d_actual_rmse_m", 1), ("surge_rmse_mps", 4), ("sway_rmse_mps", 5)], &runs),
        "6.7": table("Table 6.7: RMSE of the measured and actual distance", TESTS,
            &[("d_rmse_m", 0), ("d_actual_rmse_m", 1)], &runs),
    });
    let mut goals = Vec::new();
    let mut goal = |test: &str, key: &str, limit: f64, at_least: bool, text: String| {
        let value = runs.get(test).and_then(|m| m[key].as_f64());
        let reached = value.map(|v| if at_least { v >= limit } else { v <= limit });
        goals.push(
            json!({"goal": text, "test": test, "metric": key, "limit": limit,
            "value": value, "reached": reached}),
        );
    };
    for t in t16 {
        goal(
            t,
            "yaw_ref_error_rmse_deg",
            1.0,
            false,
            format!("{t}: yaw reference error RMSE ≤ 1.0°"),
        );
    }
    for t in t16 {
        goal(
            t,
            "d_actual_steady_state_m",
            0.03,
            false,
            format!("{t}: d_actual steady-state error ≤ 0.03 m"),
        );
    }
    goal(
        "T8",
        "sway_rmse_mps",
        0.02,
        false,
        "T8: sway RMSE ≤ 0.02 m/s".into(),
    );
    goal(
        "T7",
        "laps_completed",
        4.0,
        true,
        "T7: four laps completed".into(),
    );
    Ok(json!({"tables": tables, "goals": goals, "runs": sources}))
}

/// Human text of [`compare`]'s result.
pub fn compare_summary(v: &Value) -> String {
    let mut s = String::new();
    let num = |x: &Value| match x.as_f64() {
        Some(f) => format!("{f:.3}"),
        None => "-".into(),
    };
    for id in ["6.4", "6.5", "6.6", "6.7"] {
        let t = &v["tables"][id];
        let _ = writeln!(s, "{}", t["title"].as_str().unwrap_or(id));
        let Some(rows) = t["rows"].as_array() else {
            continue;
        };
        let keys: Vec<String> = rows
            .first()
            .and_then(|r| r.as_object())
            .map(|o| o.keys().filter(|k| *k != "test").cloned().collect())
            .unwrap_or_default();
        let _ = write!(s, "  {:<5}", "test");
        for k in &keys {
            let _ = write!(s, " {:>24}", format!("{k} thesis/run"));
        }
        let _ = writeln!(s);
        for r in rows {
            let _ = write!(s, "  {:<5}", r["test"].as_str().unwrap_or("?"));
            for k in &keys {
                let c = &r[k.as_str()];
                let _ = write!(
                    s,
                    " {:>24}",
                    format!("{} / {}", num(&c["thesis"]), num(&c["run"]))
                );
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "Beyond-thesis goals");
    if let Some(goals) = v["goals"].as_array() {
        for g in goals {
            let state = match g["reached"].as_bool() {
                Some(true) => "reached",
                Some(false) => "not reached",
                None => "no run",
            };
            let _ = writeln!(
                s,
                "  {:<46} {:>10}  {}",
                g["goal"].as_str().unwrap_or("?"),
                num(&g["value"]),
                state
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_bad_numbers(svg: &str) {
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

    fn synthetic_run(dir: &Path, scenario: &str) {
        std::fs::create_dir_all(dir).unwrap();
        let cfg = Config::for_scenario(scenario, &[]).unwrap();
        std::fs::write(dir.join("config.resolved.toml"), cfg.to_toml()).unwrap();
        let mut s = String::from("t_s,x_m,y_m,z_m,yaw_rad,u_mps,v_mps,r_radps,uc_mps,vc_mps,surge_ref_mps,sway_ref_mps,yaw_d_rad,depth_ref_m,phase,laps,d_actual_m,yaw_ideal_rad,post_clearance_m,rpm0,rpm1,rpm2,rpm3\n");
        for i in 0..50 {
            let t = f64::from(i) * 0.1;
            let _ = writeln!(
                s,
                "{t:.3},{:.3},0.1,2.0,{:.4},0.1,0.0,0.0,0.0,0.05,0.1,0.2,{:.4},2.0,2,0,{:.3},0.0,3.0,100,-100,50,-50",
                15.0 + t,
                -0.1 + 0.01 * t,
                0.02,
                8.6 - t
            );
        }
        std::fs::write(dir.join("series.csv"), s).unwrap();
        let meas = "t_s,valid,reason,d_m,d_corr_m,d_actual_m,center_err_m,n_points,pole\n\
                    1.000,1,ok,8.0,7.9,7.6,0.2,40,0\n\
                    2.000,0,too_few_points,nan,nan,nan,nan,3,0\n\
                    3.000,1,ok,6.0,5.9,5.6,0.1,50,1\n";
        std::fs::write(dir.join("measurements.csv"), meas).unwrap();
        let metrics = json!({"scenario": scenario, "d_rmse_m": 0.9, "d_actual_rmse_m": 0.8,
            "d_actual_steady_state_m": null, "yaw_ref_error_rmse_deg": 1.5,
            "laps_completed": 0, "detections_total": 3, "detections_valid": 2,
            "deadline_misses": 0, "sim_time_s": 4.9, "wall_time_s": 1.0,
            "loops": {"control/control": {"activations": 49, "misses": 0,
                "jitter_p99_ns": 1000, "exec_p99_ns": 20000, "exec_max_ns": 30000}},
            "events": [{"header": {"stamp_ns": 1_500_000_000u64}, "text": "approach started",
                "code": "phase", "process": "guidance", "value": 2.0}]});
        std::fs::write(dir.join("metrics.json"), metrics.to_string()).unwrap();
    }

    #[test]
    fn report_of_a_synthetic_run() {
        let dir = std::env::temp_dir().join(format!("netinspect-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        synthetic_run(&dir, "T1");
        let r = generate(&dir).unwrap();
        assert_eq!(r.report, dir.join("report.md"));
        let md = std::fs::read_to_string(&r.report).unwrap();
        assert!(md.contains("# Mission report: T1"));
        assert!(md.contains("| actual distance d_actual RMSE [m] | 0.800 | 0.79 |"));
        assert!(md.contains("approach started"));
        assert!(md.contains("| control/control | 49 |"));
        for name in [
            "trajectory",
            "distance",
            "surge",
            "sway",
            "yaw",
            "yaw_ref_error",
            "depth",
            "rpm",
            "current",
        ] {
            let p = dir.join("plots").join(format!("{name}.svg"));
            assert!(r.plots.contains(&p), "{name} missing");
            let svg = std::fs::read_to_string(&p).unwrap();
            assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
            no_bad_numbers(&svg);
            assert!(md.contains(&format!("(plots/{name}.svg)")));
        }
        // The trajectory draws the 20 posts plus the net and post circles.
        let traj = std::fs::read_to_string(dir.join("plots/trajectory.svg")).unwrap();
        assert!(traj.matches("<circle").count() >= 22);
        let j = r.to_json();
        assert_eq!(j["plots"].as_array().unwrap().len(), 9);
        assert_eq!(write_report(&dir).unwrap(), dir.join("report.md"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn report_of_steps_and_compare() {
        let dir = std::env::temp_dir().join(format!("netinspect-steps-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        synthetic_run(&dir, "steps");
        let r = generate(&dir).unwrap();
        let names: Vec<String> = r
            .plots
            .iter()
            .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .collect();
        assert!(names.contains(&"step_surge".to_string()));
        assert!(names.contains(&"step_depth".to_string()));
        assert!(!names.contains(&"distance".to_string()));

        let t1 = std::env::temp_dir().join(format!("netinspect-cmp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&t1);
        synthetic_run(&t1, "T1");
        let v = compare(std::slice::from_ref(&t1), false).unwrap();
        let row = &v["tables"]["6.4"]["rows"][0];
        assert_eq!(row["test"], "T1");
        assert_eq!(row["d_actual_rmse_m"]["thesis"], 0.79);
        assert_eq!(row["d_actual_rmse_m"]["run"], 0.8);
        let goals = v["goals"].as_array().unwrap();
        let g = goals
            .iter()
            .find(|g| g["test"] == "T1" && g["metric"] == "yaw_ref_error_rmse_deg")
            .unwrap();
        assert_eq!(g["reached"], false);
        let g7 = goals.iter().find(|g| g["test"] == "T7").unwrap();
        assert!(g7["reached"].is_null());
        let txt = compare_summary(&v);
        assert!(txt.contains("Table 6.7"));
        assert!(txt.contains("not reached"));
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&t1);
    }
}
