//! A picture written as SVG text (one element per display-list item; text as bitmap-font pixels
//! with the string as its title).

use super::colour::BACKGROUND;
use super::font::text_pixels;
use super::picture::Item;
use super::{Picture, Rgb};

impl Picture {
    /// The picture as SVG text.
    pub fn svg_string(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let col = |c: &Rgb| format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2);
        let _ = writeln!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">",
            w = self.width,
            h = self.height
        );
        let _ = writeln!(
            s,
            "<rect width=\"100%\" height=\"100%\" fill=\"{}\"/>",
            col(&BACKGROUND)
        );
        s.push_str("<g fill=\"none\" stroke-linecap=\"round\" stroke-linejoin=\"round\">\n");
        for it in &self.items {
            match it {
                Item::Line { pts, color, width } => {
                    let _ = write!(
                        s,
                        "<polyline stroke=\"{}\" stroke-width=\"{width}\" points=\"",
                        col(color)
                    );
                    for (i, p) in pts.iter().enumerate() {
                        let _ = write!(s, "{}{:.1},{:.1}", if i == 0 { "" } else { " " }, p.0, p.1);
                    }
                    let _ = writeln!(s, "\"/>");
                }
                Item::Rect { x, y, w, h, color } => {
                    let _ = writeln!(s, "<rect x=\"{x:.2}\" y=\"{y:.2}\" width=\"{w:.2}\" height=\"{h:.2}\" fill=\"{}\"/>", col(color));
                }
                Item::Text {
                    x,
                    y,
                    px,
                    text,
                    color,
                } => {
                    let _ = write!(s, "<path fill=\"{}\" d=\"", col(color));
                    for (gx, gy) in text_pixels(*x, *y, *px, text) {
                        let _ = write!(s, "M{gx:.2} {gy:.2}h{px}v{px}h-{px}z");
                    }
                    let _ = writeln!(s, "\"><title>{}</title></path>", xml_escape(text));
                }
            }
        }
        s.push_str("</g>\n</svg>\n");
        s
    }
}

pub(super) fn xml_escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
