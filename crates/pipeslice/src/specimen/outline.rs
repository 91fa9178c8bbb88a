//! The specimens' outlines: the exact ISO 527-2 type 1A dumbbell (arcs of radius 24 mm tangent
//! to the narrow portion, within a chordal tolerance) and the ISO 178 bar, with their areas.

use super::THICKNESS_MM;
use pipeslice_geom::polygon::Ring;

/// Chordal tolerance of the dumbbell's arcs, mm.
pub(super) const ARC_TOL_MM: f64 = 0.001;

/// Which specimen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecimenKind {
    /// ISO 527-2 type 1A dumbbell (the paper's Fig. 17a, GB/T 1040.2).
    Tensile,
    /// ISO 178 bar (the paper's Fig. 17b, GB/T 9341).
    Bending,
}

/// ISO 527-2 type 1A: overall length l3, mm.
pub(super) const T_L3: f64 = 170.0;
/// Narrow portion length l1, mm.
pub(super) const T_L1: f64 = 80.0;
/// Narrow portion width b1, mm.
pub(super) const T_B1: f64 = 10.0;
/// Width at the ends b2, mm.
pub(super) const T_B2: f64 = 20.0;
/// Radius r, mm.
pub(super) const T_R: f64 = 24.0;
/// ISO 178 bar: length l and width b, mm.
pub(super) const B_L: f64 = 80.0;
pub(super) const B_B: f64 = 10.0;

impl SpecimenKind {
    /// The standard, in words.
    pub fn standard(self) -> &'static str {
        match self {
            SpecimenKind::Tensile => "ISO 527-2 type 1A dumbbell (tensile; GB/T 1040.2)",
            SpecimenKind::Bending => "ISO 178 bar (three-point bending; GB/T 9341)",
        }
    }

    /// The dimensions, in words.
    pub fn dimensions(self) -> String {
        match self {
            SpecimenKind::Tensile => format!(
                "overall {T_L3:.1} mm, narrow portion {T_L1:.1} × {T_B1:.1} mm, ends {T_B2:.1} mm \
                 wide, radius {T_R:.1} mm tangent to the narrow portion (broad portions {:.2} mm \
                 apart), thickness {THICKNESS_MM:.1} mm",
                2.0 * tensile_arc_end_x()
            ),
            SpecimenKind::Bending => {
                format!("{B_L:.1} × {B_B:.1} mm, thickness {THICKNESS_MM:.1} mm")
            }
        }
    }

    /// Overall length (along X) and width (along Y), mm.
    pub fn size(self) -> (f64, f64) {
        match self {
            SpecimenKind::Tensile => (T_L3, T_B2),
            SpecimenKind::Bending => (B_L, B_B),
        }
    }

    /// The exact outline, counter-clockwise, centred on the origin, long axis along X; the
    /// dumbbell's arcs within 0.001 mm (chordal).
    pub fn outline(self) -> Ring {
        match self {
            SpecimenKind::Bending => {
                let (hx, hy) = (0.5 * B_L, 0.5 * B_B);
                vec![[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]
            }
            SpecimenKind::Tensile => {
                let (hx, n2) = (0.5 * T_L3, 0.5 * T_B2);
                let (l1, cy) = (0.5 * T_L1, 0.5 * T_B1 + T_R);
                let phi_t = ((cy - n2) / T_R).acos();
                let step = 2.0 * (1.0 - ARC_TOL_MM / T_R).acos();
                let m = ((phi_t / step).ceil() as usize).max(2);
                // the top edge, right to left
                let mut top: Ring = vec![[hx, n2]];
                for k in 0..=m {
                    let phi = phi_t * (m - k) as f64 / m as f64;
                    top.push([l1 + T_R * phi.sin(), cy - T_R * phi.cos()]);
                }
                for k in 0..=m {
                    let phi = phi_t * k as f64 / m as f64;
                    top.push([-l1 - T_R * phi.sin(), cy - T_R * phi.cos()]);
                }
                top.push([-hx, n2]);
                // then the bottom edge, its mirror, left to right
                let bottom: Ring = top.iter().rev().map(|p| [p[0], -p[1]]).collect();
                top.into_iter().chain(bottom).collect()
            }
        }
    }

    /// The exact area of the outline, mm².
    pub fn area_mm2(self) -> f64 {
        match self {
            SpecimenKind::Bending => B_L * B_B,
            SpecimenKind::Tensile => {
                let a = tensile_arc_end_x() - 0.5 * T_L1;
                let cy = 0.5 * T_B1 + T_R;
                // ∫₀ᵃ (cy − √(r² − u²)) du, the area under one quarter's arc
                let prim =
                    |u: f64| 0.5 * (u * (T_R * T_R - u * u).sqrt() + T_R * T_R * (u / T_R).asin());
                let under_arc = cy * a - prim(a);
                T_L1 * T_B1 + 2.0 * (0.5 * T_L3 - tensile_arc_end_x()) * T_B2 + 4.0 * under_arc
            }
        }
    }
}

/// Where the dumbbell's arc meets the broad end (x > 0), mm: the arc of radius r tangent to the
/// narrow portion rises by (b2 − b1)/2 over √(r² − (r − (b2 − b1)/2)²).
pub(super) fn tensile_arc_end_x() -> f64 {
    let rise = 0.5 * (T_B2 - T_B1);
    0.5 * T_L1 + (T_R * T_R - (T_R - rise).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use pipeslice_geom::polygon::ring_area;

    #[test]
    fn dumbbell_outline_is_the_exact_1a_geometry() {
        let o = SpecimenKind::Tensile.outline();
        assert!(ring_area(&o) > 0.0, "counter-clockwise");
        // the polygon's area approaches the exact one from inside (chords of concave arcs lie
        // outside them; the arcs bound the region from outside: chords are inside the circle)
        let exact = SpecimenKind::Tensile.area_mm2();
        assert_relative_eq!(ring_area(&o), exact, max_relative = 1e-4);
        // broad portions 109.33 mm apart (ISO 527-2: l2 = 109.3 ± 3.2)
        assert_relative_eq!(2.0 * tensile_arc_end_x(), 109.33, epsilon = 0.01);
        // every arc point at 24 mm from its centre, the narrow edges at ±5, ends at ±10
        for p in &o {
            let (x, y) = (p[0].abs(), p[1].abs());
            assert!(x <= 85.0 + 1e-12 && y <= 10.0 + 1e-12);
            if x > 40.0 + 1e-9 && x < tensile_arc_end_x() - 1e-9 {
                assert_relative_eq!((x - 40.0).hypot(29.0 - y), 24.0, epsilon = 1e-9);
            }
            if x < 40.0 {
                assert_relative_eq!(y, 5.0, epsilon = 1e-12);
            }
        }
        assert_relative_eq!(SpecimenKind::Bending.area_mm2(), 800.0);
        assert_relative_eq!(ring_area(&SpecimenKind::Bending.outline()), 800.0);
    }
}
