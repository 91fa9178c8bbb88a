//! A picture rasterised to PNG with tiny-skia (anti-aliased lines, the bitmap font's pixels).

use super::colour::BACKGROUND;
use super::font::text_pixels;
use super::picture::Item;
use super::{Picture, PreviewError, Rgb};

impl Picture {
    /// The picture as PNG.
    pub fn png_bytes(&self) -> Result<Vec<u8>, PreviewError> {
        use tiny_skia::{
            Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform,
        };
        let mut pm = Pixmap::new(self.width, self.height)
            .ok_or_else(|| PreviewError::Png("no memory".into()))?;
        pm.fill(Color::from_rgba8(
            BACKGROUND.0,
            BACKGROUND.1,
            BACKGROUND.2,
            255,
        ));
        let paint_of = |c: Rgb, aa: bool| {
            let mut p = Paint::default();
            p.set_color_rgba8(c.0, c.1, c.2, 255);
            p.anti_alias = aa;
            p
        };
        for it in &self.items {
            match it {
                Item::Line { pts, color, width } => {
                    let mut pb = PathBuilder::new();
                    pb.move_to(pts[0].0, pts[0].1);
                    for p in &pts[1..] {
                        pb.line_to(p.0, p.1);
                    }
                    if let Some(path) = pb.finish() {
                        let stroke = Stroke {
                            width: *width,
                            line_cap: LineCap::Round,
                            line_join: LineJoin::Round,
                            ..Stroke::default()
                        };
                        pm.stroke_path(
                            &path,
                            &paint_of(*color, true),
                            &stroke,
                            Transform::identity(),
                            None,
                        );
                    }
                }
                Item::Rect { x, y, w, h, color } => {
                    if let Some(r) = Rect::from_xywh(*x, *y, *w, *h) {
                        pm.fill_rect(r, &paint_of(*color, false), Transform::identity(), None);
                    }
                }
                Item::Text {
                    x,
                    y,
                    px,
                    text,
                    color,
                } => {
                    let mut pb = PathBuilder::new();
                    for (gx, gy) in text_pixels(*x, *y, *px, text) {
                        if let Some(r) = Rect::from_xywh(gx, gy, *px, *px) {
                            pb.push_rect(r);
                        }
                    }
                    if let Some(path) = pb.finish() {
                        pm.fill_path(
                            &path,
                            &paint_of(*color, false),
                            FillRule::Winding,
                            Transform::identity(),
                            None,
                        );
                    }
                }
            }
        }
        pm.encode_png()
            .map_err(|e| PreviewError::Png(e.to_string()))
    }
}
