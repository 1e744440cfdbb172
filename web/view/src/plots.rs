//! Plots drawn with wgpu: axes, grid, thick (optionally dashed) polylines, in canvas pixels.
//!
//! The CPU turns data into screen-space quads (one per segment), grouped per plot so each group can
//! be scissored to its plot rectangle; `shaders/plot.wgsl` draws them. Tick positions come from
//! [`nice_ticks`] / [`log_ticks`] so the DOM overlay (labels, legends) and the GPU grid agree.

/// A rectangle in canvas pixels (origin top-left).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Rect {
    /// Left edge.
    pub x: f32,
    /// Top edge.
    pub y: f32,
    /// Width.
    pub w: f32,
    /// Height.
    pub h: f32,
}

impl Rect {
    /// True when the rectangle has positive area.
    pub fn is_visible(&self) -> bool {
        self.w >= 2.0 && self.h >= 2.0
    }
    /// The rectangle shrunk by `m` pixels on every side.
    pub fn inset(&self, m: f32) -> Rect {
        Rect { x: self.x + m, y: self.y + m, w: (self.w - 2.0 * m).max(0.0), h: (self.h - 2.0 * m).max(0.0) }
    }
}

/// One vertex of plot geometry.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PlotVertex {
    /// Canvas pixel position.
    pub position: [f32; 2],
    /// `[distance along the line (px), dash period (px, 0 = solid)]`.
    pub dash: [f32; 2],
    /// Linear RGBA colour.
    pub color: [f32; 4],
}

/// An axis: data range and scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axis {
    /// Smallest value shown.
    pub min: f64,
    /// Largest value shown.
    pub max: f64,
    /// Logarithmic (base 10) scale; `min` and `max` must be positive.
    pub log: bool,
}

impl Axis {
    /// A linear axis.
    pub const fn linear(min: f64, max: f64) -> Self {
        Self { min, max, log: false }
    }
    /// A log axis.
    pub const fn log(min: f64, max: f64) -> Self {
        Self { min, max, log: true }
    }
    /// A linear axis covering `values` with 5 % margin (a unit range if they are all equal).
    pub fn fit(values: impl Iterator<Item = f64>, include_zero: bool) -> Self {
        let (mut lo, mut hi) = if include_zero { (0.0, 0.0) } else { (f64::INFINITY, f64::NEG_INFINITY) };
        for v in values.filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() || !hi.is_finite() {
            return Self::linear(-1.0, 1.0);
        }
        if hi - lo < 1e-12 * (1.0 + hi.abs()) {
            let d = 0.5 * (1.0 + hi.abs() * 0.1);
            return Self::linear(lo - d, hi + d);
        }
        let m = 0.05 * (hi - lo);
        Self::linear(lo - m, hi + m)
    }
    /// Position of `v` in `[0, 1]` along the axis (outside for values out of range).
    pub fn unit(&self, v: f64) -> f64 {
        if self.log {
            let (a, b) = (self.min.max(1e-300).log10(), self.max.max(1e-300).log10());
            (v.max(1e-300).log10() - a) / (b - a)
        } else {
            (v - self.min) / (self.max - self.min)
        }
    }
    /// Tick values for about `count` ticks.
    pub fn ticks(&self, count: usize) -> Vec<f64> {
        if self.log {
            log_ticks(self.min, self.max)
        } else {
            nice_ticks(self.min, self.max, count)
        }
    }
}

/// Ticks at 1, 2 or 5 × 10^k covering `[min, max]`, about `count` of them.
pub fn nice_ticks(min: f64, max: f64, count: usize) -> Vec<f64> {
    if !(min.is_finite() && max.is_finite()) || max <= min || count == 0 {
        return Vec::new();
    }
    let raw = (max - min) / count as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (min / step).ceil() as i64;
    let last = (max / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).map(|v| if v.abs() < step * 1e-9 { 0.0 } else { v }).collect()
}

/// Ticks at the powers of ten within `[min, max]` (positive).
pub fn log_ticks(min: f64, max: f64) -> Vec<f64> {
    if !(min > 0.0 && max > min) {
        return Vec::new();
    }
    let (a, b) = (min.log10().ceil() as i32, max.log10().floor() as i32);
    let stride = ((b - a) / 6).max(1);
    (a..=b).step_by(stride as usize).map(|e| 10f64.powi(e)).collect()
}

/// Format a tick value compactly (`0.25`, `-3`, `1e-4`).
pub fn format_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e4).contains(&a) {
        let e = a.log10().floor() as i32;
        let m = v / 10f64.powi(e);
        if (m.abs() - 1.0).abs() < 1e-9 {
            return format!("{}1e{e}", if v < 0.0 { "-" } else { "" });
        }
        return format!("{m:.1}e{e}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// A line to draw: data points, colour, width, dash.
#[derive(Clone, Debug)]
pub struct Trace<'a> {
    /// `(x, y)` data points.
    pub points: &'a [[f64; 2]],
    /// Linear RGBA colour.
    pub color: [f32; 4],
    /// Line width (px).
    pub width_px: f32,
    /// Dash period (px), 0 for solid.
    pub dash_px: f32,
}

/// A plot: where, its axes and its traces.
#[derive(Clone, Debug)]
pub struct Plot<'a> {
    /// Plot area in canvas pixels.
    pub rect: Rect,
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
    /// Lines, drawn in order.
    pub traces: Vec<Trace<'a>>,
}

/// Colours shared by the plots and their DOM legends (linear RGB, alpha 1).
pub mod colors {
    /// Panel background.
    pub const PANEL: [f32; 4] = [0.012, 0.016, 0.022, 1.0];
    /// Grid lines.
    pub const GRID: [f32; 4] = [0.035, 0.045, 0.06, 1.0];
    /// The zero line.
    pub const AXIS: [f32; 4] = [0.09, 0.10, 0.12, 1.0];
}

/// A vertex range and the scissor rectangle it is drawn in.
#[derive(Clone, Copy, Debug)]
pub struct Batch {
    /// First vertex.
    pub start: u32,
    /// One past the last vertex.
    pub end: u32,
    /// Scissor rectangle (canvas pixels).
    pub clip: Rect,
}

/// Plot geometry for one frame.
#[derive(Default)]
pub struct PlotMesh {
    /// All vertices.
    pub vertices: Vec<PlotVertex>,
    /// Draw ranges with their scissor rectangles.
    pub batches: Vec<Batch>,
}

impl PlotMesh {
    /// Clear for the next frame, keeping allocations.
    pub fn clear(&mut self) {
        self.vertices.clear();
        self.batches.clear();
    }

    fn quad(&mut self, p: [[f32; 2]; 4], dash: [[f32; 2]; 4], color: [f32; 4]) {
        for i in [0, 1, 2, 0, 2, 3] {
            self.vertices.push(PlotVertex { position: p[i], dash: dash[i], color });
        }
    }

    /// A filled rectangle.
    pub fn fill(&mut self, r: Rect, color: [f32; 4]) {
        let (x0, y0, x1, y1) = (r.x, r.y, r.x + r.w, r.y + r.h);
        self.quad([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], [[0.0; 2]; 4], color);
    }

    /// A polyline through pixel points, `width` px thick, dashed with period `dash_px` if > 0.
    pub fn polyline(&mut self, pts: impl IntoIterator<Item = [f32; 2]>, width: f32, dash_px: f32, color: [f32; 4]) {
        let half = 0.5 * width;
        let mut dist = 0.0f32;
        let mut prev: Option<[f32; 2]> = None;
        for p in pts {
            if !(p[0].is_finite() && p[1].is_finite()) {
                prev = None;
                continue;
            }
            if let Some(a) = prev {
                let (dx, dy) = (p[0] - a[0], p[1] - a[1]);
                let len = (dx * dx + dy * dy).sqrt();
                if len < 0.75 {
                    // Sub-pixel step: extend from the same start point instead of adding a segment.
                    continue;
                }
                {
                    let (nx, ny) = (-dy / len * half, dx / len * half);
                    let d0 = [dist, dash_px];
                    let d1 = [dist + len, dash_px];
                    self.quad(
                        [
                            [a[0] + nx, a[1] + ny],
                            [p[0] + nx, p[1] + ny],
                            [p[0] - nx, p[1] - ny],
                            [a[0] - nx, a[1] - ny],
                        ],
                        [d0, d1, d1, d0],
                        color,
                    );
                    dist += len;
                }
            }
            prev = Some(p);
        }
    }

    /// A whole plot: panel, grid at the axis ticks, traces; scissored to the plot rectangle.
    pub fn plot(&mut self, plot: &Plot<'_>, dpr: f32) {
        let r = plot.rect;
        if !r.is_visible() {
            return;
        }
        let start = self.vertices.len() as u32;
        self.fill(r, colors::PANEL);
        let to_px = |x: f64, y: f64| -> [f32; 2] {
            [r.x + (plot.x.unit(x) as f32) * r.w, r.y + (1.0 - plot.y.unit(y) as f32) * r.h]
        };
        for t in plot.x.ticks(6) {
            let px = to_px(t, plot.y.min)[0];
            self.fill(Rect { x: px - 0.5 * dpr, y: r.y, w: dpr, h: r.h }, colors::GRID);
        }
        for t in plot.y.ticks(4) {
            let py = to_px(plot.x.min, t)[1];
            let c = if t == 0.0 && !plot.y.log { colors::AXIS } else { colors::GRID };
            self.fill(Rect { x: r.x, y: py - 0.5 * dpr, w: r.w, h: dpr }, c);
        }
        for tr in &plot.traces {
            // At most ~1.5 points per device pixel of width: more is invisible and costs GPU time.
            // Breaks (non-finite points, e.g. where α wraps) are always kept.
            let n = tr.points.len();
            let stride = ((n as f32 / (1.5 * r.w.max(1.0))).ceil() as usize).max(1);
            let last = n.saturating_sub(1);
            let pts = tr
                .points
                .iter()
                .enumerate()
                .filter(|(i, p)| i % stride == 0 || *i == last || !(p[0].is_finite() && p[1].is_finite()))
                .map(|(_, p)| to_px(p[0], p[1]));
            self.polyline(pts, tr.width_px * dpr, tr.dash_px * dpr, tr.color);
        }
        self.batches.push(Batch { start, end: self.vertices.len() as u32, clip: r });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    lab_testkit::lab_test! {
    fn nice_ticks_are_round_and_inside() {
        let t = nice_ticks(-0.13, 0.87, 5);
        let want = [0.0, 0.2, 0.4, 0.6, 0.8];
        assert_eq!(t.len(), want.len(), "{t:?}");
        assert!(t.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{t:?}");
        assert!(nice_ticks(1.0, 1.0, 5).is_empty());
        assert_eq!(log_ticks(3e-5, 2.0), vec![1e-4, 1e-3, 1e-2, 1e-1, 1.0]);
    }

    fn tick_labels_are_compact() {
        assert_eq!(format_tick(0.25), "0.25");
        assert_eq!(format_tick(-3.0), "-3");
        assert_eq!(format_tick(1e-4), "1e-4");
        assert_eq!(format_tick(20000.0), "2.0e4");
    }

    fn dashed_polyline_carries_distance_and_skips_gaps() {
        let mut m = PlotMesh::default();
        m.polyline([[0.0, 0.0], [3.0, 4.0], [f32::NAN, 0.0], [10.0, 0.0], [10.0, 2.0]], 2.0, 6.0, [1.0; 4]);
        // Two segments (the NaN breaks the line), six vertices each.
        assert_eq!(m.vertices.len(), 12);
        assert_eq!(m.vertices[1].dash, [5.0, 6.0]);
        assert!(m.vertices.iter().all(|v| v.dash[1] == 6.0));
    }

    fn decimated_traces_keep_their_breaks() {
        // Regression: the phase orbit's wrap markers (NaN) fell between the kept points of a long
        // trace, and the line was drawn straight across the plot from +π to −π.
        let mut points: Vec<[f64; 2]> = (0..5000).map(|i| [f64::from(i) / 5000.0, 0.5]).collect();
        points[2501] = [f64::NAN, f64::NAN];
        let plot = Plot {
            rect: Rect { x: 0.0, y: 0.0, w: 100.0, h: 50.0 },
            x: Axis::linear(0.0, 1.0),
            y: Axis::linear(0.0, 1.0),
            traces: vec![Trace { points: &points, color: [1.0; 4], width_px: 1.0, dash_px: 0.0 }],
        };
        let mut m = PlotMesh::default();
        m.plot(&plot, 1.0);
        // No segment of the trace spans the break at x = 0.5.
        let spans = m.vertices.chunks(6).filter(|q| q[0].color == [1.0; 4]).any(|q| {
            let xs = q.iter().map(|v| v.position[0]);
            let (lo, hi) = xs.fold((f32::MAX, f32::MIN), |(a, b), x| (a.min(x), b.max(x)));
            lo < 49.9 && hi > 50.1
        });
        assert!(!spans, "a segment crosses the break");
    }

    fn log_axis_maps_decades_evenly() {
        let a = Axis::log(1e-3, 1e1);
        assert!((a.unit(1e-1) - 0.5).abs() < 1e-12);
        let l = Axis::linear(-2.0, 2.0);
        assert!((l.unit(1.0) - 0.75).abs() < 1e-12);
    }
    }
}
