//! The picture as a display list (lines, rectangles, text) and how a panel is laid out on it:
//! the view's projection, depth-sorted runs of segments, title, legend, scale bar and axis triad.

use super::colour::{ramp, AXIS_COLORS, GREY, INK, TRAVEL};
use super::font::text_width;
use super::{Rgb, View, HEAD, MARK, TABLE};
use nalgebra::{Point3, Vector3};

#[derive(Debug, Clone, PartialEq)]
pub(super) enum Item {
    Line {
        pts: Vec<(f32, f32)>,
        color: Rgb,
        width: f32,
    },
    Rect {
        x: f32,
        y: f32,
        w: f32,
        h: f32,
        color: Rgb,
    },
    Text {
        x: f32,
        y: f32,
        px: f32,
        text: String,
        color: Rgb,
    },
}

/// A rendered picture (a display list).
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    pub(super) items: Vec<Item>,
}

/// The projection of a view: (right, up) screen directions.
pub(super) fn view_axes(view: View) -> (Vector3<f64>, Vector3<f64>) {
    match view {
        View::Front => (Vector3::x(), Vector3::z()),
        View::Top => (Vector3::x(), Vector3::y()),
        View::Side => (Vector3::y(), Vector3::z()),
        View::Iso => {
            let az = 35f64.to_radians();
            let el = 28f64.to_radians();
            // camera looks from (−sin az, −cos az, ·) towards the origin, elevated by `el`
            let right = Vector3::new(az.cos(), -az.sin(), 0.0);
            let fwd = Vector3::new(az.sin(), az.cos(), 0.0);
            let up = Vector3::z() * el.cos() - fwd * el.sin();
            (right, up)
        }
    }
}

pub(super) fn view_name(view: View) -> &'static str {
    match view {
        View::Iso => "ISO",
        View::Front => "FRONT",
        View::Top => "TOP",
        View::Side => "SIDE",
    }
}

/// A polyline to paint: points, colour, width, mean depth, order of creation.
pub(super) type Run = (Vec<(f32, f32)>, Rgb, f32, f64, usize);

/// One drawn segment.
pub(super) struct Seg {
    pub(super) a: Point3<f64>,
    pub(super) b: Point3<f64>,
    pub(super) color: Rgb,
    pub(super) width: f32,
}

/// Largest 1, 2 or 5 × 10^k not above `x`.
pub(super) fn nice(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 || !x.is_finite() {
        return 1.0;
    }
    let k = x.log10().floor();
    let b = 10f64.powf(k);
    for m in [5.0, 2.0, 1.0] {
        if m * b <= x {
            return m * b;
        }
    }
    b
}

impl Picture {
    pub(super) fn new(width: u32, height: u32) -> Picture {
        Picture {
            width,
            height,
            items: Vec::new(),
        }
    }

    pub(super) fn text(&mut self, x: f32, y: f32, px: f32, text: &str, color: Rgb) {
        self.items.push(Item::Text {
            x,
            y,
            px,
            text: text.to_string(),
            color,
        });
    }

    pub(super) fn rect(&mut self, x: f32, y: f32, w: f32, h: f32, color: Rgb) {
        self.items.push(Item::Rect { x, y, w, h, color });
    }

    pub(super) fn line(&mut self, pts: Vec<(f32, f32)>, color: Rgb, width: f32) {
        if pts.len() >= 2 {
            self.items.push(Item::Line { pts, color, width });
        }
    }

    /// Draws one panel: segments projected and fitted into the box (x0, y0, w, h).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn panel(
        &mut self,
        x0: f32,
        w: f32,
        h: f32,
        title: &str,
        subtitle: &str,
        segs: &[Seg],
        view: View,
        legend: &[(Rgb, String)],
        ramp_legend: Option<&(&str, String, String)>,
    ) {
        let (right, up) = view_axes(view);
        let proj = |p: &Point3<f64>| (p.coords.dot(&right), p.coords.dot(&up));
        let mut lo = (f64::INFINITY, f64::INFINITY);
        let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for s in segs {
            for p in [&s.a, &s.b] {
                let (u, v) = proj(p);
                lo = (lo.0.min(u), lo.1.min(v));
                hi = (hi.0.max(u), hi.1.max(v));
            }
        }
        let margin = 30.0f32;
        let top = 150.0f32;
        let bottom = 90.0f32;
        let aw = (w - 2.0 * margin) as f64;
        let ah = (h - top - bottom) as f64;
        let bw = (hi.0 - lo.0).max(1e-6);
        let bh = (hi.1 - lo.1).max(1e-6);
        let scale = (aw / bw).min(ah / bh);
        let cx = x0 as f64 + margin as f64 + 0.5 * aw;
        let cy = top as f64 + 0.5 * ah;
        let mu = 0.5 * (lo.0 + hi.0);
        let mv = 0.5 * (lo.1 + hi.1);
        let to_px = |p: &Point3<f64>| {
            let (u, v) = proj(p);
            (
                (cx + (u - mu) * scale) as f32,
                (cy - (v - mv) * scale) as f32,
            )
        };
        // frame and title
        self.line(
            vec![
                (x0 + 8.0, 8.0),
                (x0 + w - 8.0, 8.0),
                (x0 + w - 8.0, h - 8.0),
                (x0 + 8.0, h - 8.0),
                (x0 + 8.0, 8.0),
            ],
            Rgb(200, 200, 200),
            1.0,
        );
        self.text(x0 + 24.0, 22.0, 3.0, title, INK);
        self.text(x0 + 24.0, 52.0, 2.0, subtitle, GREY);
        // legend
        let mut ly = 76.0f32;
        let mut lx = x0 + 24.0;
        for (c, label) in legend {
            self.rect(lx, ly, 26.0, 12.0, *c);
            self.text(lx + 34.0, ly, 2.0, label, INK);
            lx += 34.0 + text_width(label, 2.0) + 28.0;
        }
        if let Some((what, first, last)) = ramp_legend {
            // the colour ramp: the layer numbers of the `;LAYER:axial k` comments, or the lean
            ly += 24.0;
            lx = x0 + 24.0;
            self.text(lx, ly, 2.0, what, INK);
            let rx = lx + text_width(what, 2.0) + 14.0;
            self.text(rx, ly, 2.0, first, INK);
            let bx = rx + text_width(first, 2.0) + 8.0;
            let steps = 40;
            for i in 0..steps {
                let t = i as f64 / (steps - 1) as f64;
                self.rect(bx + i as f32 * 4.0, ly, 4.0, 14.0, ramp(t));
            }
            self.text(bx + steps as f32 * 4.0 + 8.0, ly, 2.0, last, INK);
        }
        // content: merge connected runs of one colour into polylines, then paint them far to
        // near (by mean depth), beads lightened with distance so the form reads
        let toward = right.cross(&up);
        let mut runs: Vec<Run> = Vec::new();
        let mut cur: Vec<(f32, f32)> = Vec::new();
        let mut cur_color = INK;
        let mut cur_width = 1.0f32;
        let mut depth_sum = 0.0f64;
        // runs are cut into short chunks so that far-to-near painting is right locally
        let mut run_len = 0.0f64;
        let chunk = (bw * bw + bh * bh).sqrt() / 100.0;
        let flush =
            |pts: Vec<(f32, f32)>, color: Rgb, width: f32, depth_sum: f64, runs: &mut Vec<_>| {
                if pts.len() >= 2 {
                    let d = depth_sum / (pts.len() - 1) as f64;
                    let n = runs.len();
                    runs.push((pts, color, width, d, n));
                }
            };
        for s in segs {
            let a = to_px(&s.a);
            let b = to_px(&s.b);
            let joined = cur
                .last()
                .is_some_and(|l| (l.0 - a.0).abs() < 0.01 && (l.1 - a.1).abs() < 0.01)
                && s.color == cur_color
                && s.width == cur_width
                && run_len < chunk;
            if !joined {
                let done = std::mem::take(&mut cur);
                flush(done, cur_color, cur_width, depth_sum, &mut runs);
                depth_sum = 0.0;
                run_len = 0.0;
                cur.push(a);
                cur_color = s.color;
                cur_width = s.width;
            }
            depth_sum += 0.5 * (s.a.coords + s.b.coords).dot(&toward);
            run_len += (s.b - s.a).norm();
            cur.push(b);
        }
        flush(cur, cur_color, cur_width, depth_sum, &mut runs);
        let (dmin, dmax) = runs
            .iter()
            .filter(|r| r.1 != TRAVEL && !matches!(r.1, MARK | TABLE | HEAD))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                (lo.min(r.3), hi.max(r.3))
            });
        // travels first, then the beads far to near, then the outlines and the marks on top
        let overlay = |c: Rgb| matches!(c, MARK | TABLE | HEAD);
        let layer = |c: Rgb| {
            if c == TRAVEL {
                0u8
            } else if !overlay(c) {
                1
            } else if c == MARK {
                3
            } else {
                2
            }
        };
        runs.sort_by(|x, y| {
            layer(x.1)
                .cmp(&layer(y.1))
                .then(x.3.total_cmp(&y.3))
                .then(x.4.cmp(&y.4))
        });
        for (pts, color, width, d, _) in runs {
            let color = if color == TRAVEL
                || overlay(color)
                || dmax.is_nan()
                || dmin.is_nan()
                || dmax <= dmin
            {
                color
            } else {
                // far runs up to 45 % towards white
                let far = (1.0 - (d - dmin) / (dmax - dmin)).clamp(0.0, 1.0) * 0.45;
                let mix = |c: u8| (c as f64 + (255.0 - c as f64) * far).round() as u8;
                Rgb(mix(color.0), mix(color.1), mix(color.2))
            };
            self.line(pts, color, width);
        }
        // scale bar
        let len_mm = nice(0.25 * aw / scale);
        let len_px = (len_mm * scale) as f32;
        let sx = x0 + w - margin - len_px - 10.0;
        let sy = h - 40.0;
        self.rect(sx, sy, len_px, 4.0, INK);
        self.rect(sx, sy - 8.0, 2.0, 20.0, INK);
        self.rect(sx + len_px - 2.0, sy - 8.0, 2.0, 20.0, INK);
        let label = format!("{} MM", fmt_mm(len_mm));
        self.text(
            sx + 0.5 * len_px - 0.5 * text_width(&label, 2.0),
            sy - 26.0,
            2.0,
            &label,
            INK,
        );
        // axis triad
        let ox = x0 + 70.0;
        let oy = h - 50.0;
        for (k, (name, c)) in [
            ("X", AXIS_COLORS[0]),
            ("Y", AXIS_COLORS[1]),
            ("Z", AXIS_COLORS[2]),
        ]
        .iter()
        .enumerate()
        {
            let mut e = Vector3::zeros();
            e[k] = 1.0;
            let du = e.dot(&right) as f32 * 40.0;
            let dv = -(e.dot(&up) as f32) * 40.0;
            if du.abs() + dv.abs() < 4.0 {
                // axis towards the viewer: a dot
                self.rect(ox - 3.0, oy - 3.0, 6.0, 6.0, *c);
                self.text(ox + 6.0, oy + 4.0, 2.0, name, *c);
                continue;
            }
            self.line(vec![(ox, oy), (ox + du, oy + dv)], *c, 3.0);
            let n = (du * du + dv * dv).sqrt();
            self.text(
                ox + du * (1.0 + 10.0 / n) - 5.0,
                oy + dv * (1.0 + 10.0 / n) - 7.0,
                2.0,
                name,
                *c,
            );
        }
    }
}

pub(super) fn fmt_mm(v: f64) -> String {
    if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    pub(super) fn nice_numbers() {
        assert_eq!(nice(7.3), 5.0);
        assert_eq!(nice(23.0), 20.0);
        assert_eq!(nice(0.13), 0.1);
        assert_eq!(nice(100.0), 100.0);
    }
}
