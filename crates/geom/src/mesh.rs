//! The indexed triangle mesh every stage passes around, and its integral quantities.

use nalgebra::{Point3, Vector3};

/// An indexed triangle mesh, outward-oriented (counter-clockwise seen from outside).
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as indices into `vertices`.
    pub faces: Vec<[usize; 3]>,
}

impl Mesh {
    /// Twice-area vector (unnormalised normal) of face `f`.
    pub fn face_cross(&self, f: usize) -> Vector3<f64> {
        let [a, b, c] = self.faces[f];
        let p = self.vertices[a];
        (self.vertices[b] - p).cross(&(self.vertices[c] - p))
    }

    /// Total surface area, mm².
    pub fn area(&self) -> f64 {
        (0..self.faces.len())
            .map(|f| 0.5 * self.face_cross(f).norm())
            .sum()
    }

    /// Signed enclosed volume (positive for an outward-oriented closed mesh), mm³.
    pub fn signed_volume(&self) -> f64 {
        self.faces
            .iter()
            .map(|&[a, b, c]| {
                let (p, q, r) = (self.vertices[a], self.vertices[b], self.vertices[c]);
                p.coords.dot(&q.coords.cross(&r.coords)) / 6.0
            })
            .sum()
    }

    /// [`Mesh::signed_volume`] computed about the bounding box's centre (less cancellation far
    /// from the origin), mm³.
    pub fn signed_volume_centred(&self) -> f64 {
        let Some((lo, hi)) = self.bbox() else {
            return 0.0;
        };
        let c = nalgebra::center(&lo, &hi);
        self.faces
            .iter()
            .map(|&[a, b, cc]| {
                let (p, q, r) = (
                    self.vertices[a] - c,
                    self.vertices[b] - c,
                    self.vertices[cc] - c,
                );
                p.dot(&q.cross(&r)) / 6.0
            })
            .sum()
    }

    /// The box `o + [0,sx]×[0,sy]×[0,sz]`, closed and outward (12 triangles): the test solid of
    /// the mesh, section and check tests, and an obstacle shape.
    pub fn cuboid(o: Vector3<f64>, size: Vector3<f64>) -> Mesh {
        let v =
            |x: f64, y: f64, z: f64| Point3::from(o + size.component_mul(&Vector3::new(x, y, z)));
        Mesh {
            vertices: vec![
                v(0., 0., 0.),
                v(1., 0., 0.),
                v(1., 1., 0.),
                v(0., 1., 0.),
                v(0., 0., 1.),
                v(1., 0., 1.),
                v(1., 1., 1.),
                v(0., 1., 1.),
            ],
            faces: vec![
                [0, 2, 1],
                [0, 3, 2],
                [4, 5, 6],
                [4, 6, 7],
                [0, 1, 5],
                [0, 5, 4],
                [1, 2, 6],
                [1, 6, 5],
                [2, 3, 7],
                [2, 7, 6],
                [3, 0, 4],
                [3, 4, 7],
            ],
        }
    }

    /// Axis-aligned bounding box of the vertices (`None` for an empty mesh).
    pub fn bbox(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        bbox_of(self.vertices.iter())
    }
}

/// Axis-aligned bounding box of points (`None` for none).
pub fn bbox_of<'a>(
    pts: impl Iterator<Item = &'a Point3<f64>>,
) -> Option<(Point3<f64>, Point3<f64>)> {
    let mut it = pts.peekable();
    let first = **it.peek()?;
    Some(it.fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn a_cuboid_far_from_the_origin_has_its_volume_and_area() {
        let m = Mesh::cuboid(Vector3::new(1e6, -2e6, 3e6), Vector3::new(1.0, 2.0, 3.0));
        assert_relative_eq!(m.area(), 22.0, max_relative = 1e-9);
        assert_relative_eq!(m.signed_volume_centred(), 6.0, max_relative = 1e-12);
        assert_relative_eq!(m.signed_volume(), 6.0, max_relative = 1e-3);
        let (lo, hi) = m.bbox().unwrap();
        assert_relative_eq!((hi - lo).norm(), 14f64.sqrt(), max_relative = 1e-12);
        assert!(Mesh::default().bbox().is_none());
    }
}
