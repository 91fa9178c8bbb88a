//! Uniform hash grids: sparse cells of one size holding indices, for nearest-point and
//! closest-surface-point queries (the skeleton's remeshing and contraction). Lookups only: a
//! map's iteration order never reaches a result, and ties go to the smaller index.

use crate::query::closest_on_triangle;
use nalgebra::Point3;

/// A grid cell's integer coordinates.
pub type Cell = (i64, i64, i64);

/// Grid cells → triangles (lookups only: the map's order never reaches the results).
type CellMap = rustc_hash::FxHashMap<Cell, Vec<u32>>;

/// `x.floor() as i64` (saturating at the ends of `i64`, NaN → 0) without a call: on the
/// x86-64 baseline (no SSE4.1 `roundsd`) `f64::floor` is a library call, and grids take one per
/// coordinate of every point. Truncation, then one down for a negative fraction: exact, as
/// `t as f64` is exact wherever x has a fraction (|x| < 2^52).
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_sub(i64::from(x < t as f64))
}

/// The cell of `p` in a grid of cell size `h`.
pub fn cell_of(p: &Point3<f64>, h: f64) -> Cell {
    (floor_i64(p.x / h), floor_i64(p.y / h), floor_i64(p.z / h))
}

/// The 27 cells of a cube of 3 × 3 × 3 around cell `k` (itself included), x slowest, z
/// fastest; saturating at the ends of `i64`. Every neighbour of a point within one cell size
/// lies in one of them.
pub fn cells_around(k: [i64; 3]) -> impl Iterator<Item = [i64; 3]> {
    (-1i64..=1).flat_map(move |dx| {
        (-1i64..=1).flat_map(move |dy| {
            (-1i64..=1).map(move |dz| {
                [
                    k[0].saturating_add(dx),
                    k[1].saturating_add(dy),
                    k[2].saturating_add(dz),
                ]
            })
        })
    })
}

/// Uniform grid of triangles for closest-point projection. Lookups only, so the hash map's
/// order never reaches the results.
pub struct TriGrid {
    h: f64,
    cells: CellMap,
    pos: Vec<Point3<f64>>,
    faces: Vec<[u32; 3]>,
}

impl TriGrid {
    /// Indexes the triangles `faces` (indices into `pos`) in cells of size `h`.
    pub fn new(pos: Vec<Point3<f64>>, faces: Vec<[u32; 3]>, h: f64) -> Self {
        let mut cells: CellMap = Default::default();
        for (fi, t) in faces.iter().enumerate() {
            let mut lo = pos[t[0] as usize];
            let mut hi = lo;
            for &v in &t[1..] {
                lo = lo.inf(&pos[v as usize]);
                hi = hi.sup(&pos[v as usize]);
            }
            let (a, b) = (cell_of(&lo, h), cell_of(&hi, h));
            for i in a.0..=b.0 {
                for j in a.1..=b.1 {
                    for k in a.2..=b.2 {
                        cells.entry((i, j, k)).or_default().push(fi as u32);
                    }
                }
            }
        }
        TriGrid {
            h,
            cells,
            pos,
            faces,
        }
    }

    /// Closest surface point within about one cell of `p`, or `None`.
    pub fn closest(&self, p: &Point3<f64>) -> Option<Point3<f64>> {
        let c = cell_of(p, self.h);
        let mut best: Option<(f64, Point3<f64>)> = None;
        for i in -1..=1 {
            for j in -1..=1 {
                for k in -1..=1 {
                    if let Some(list) = self.cells.get(&(c.0 + i, c.1 + j, c.2 + k)) {
                        for &f in list {
                            let t = self.faces[f as usize];
                            let (q, _) = closest_on_triangle(
                                p,
                                &[
                                    self.pos[t[0] as usize],
                                    self.pos[t[1] as usize],
                                    self.pos[t[2] as usize],
                                ],
                            );
                            let d = (q - p).norm_squared();
                            if best.is_none_or(|(bd, _)| d < bd) {
                                best = Some((d, q));
                            }
                        }
                    }
                }
            }
        }
        best.map(|(_, q)| q)
    }
}

/// Uniform grid of points for nearest-neighbour queries (shell search).
pub struct PointGrid {
    h: f64,
    cells: CellMap,
    pts: Vec<Point3<f64>>,
    max_ring: i64,
}

impl PointGrid {
    /// Indexes `pts` in cells of size `h`.
    pub fn new(pts: &[Point3<f64>], h: f64) -> Self {
        let mut cells: CellMap = Default::default();
        let mut lo = Point3::new(f64::MAX, f64::MAX, f64::MAX);
        let mut hi = Point3::new(f64::MIN, f64::MIN, f64::MIN);
        for (i, p) in pts.iter().enumerate() {
            cells.entry(cell_of(p, h)).or_default().push(i as u32);
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let ext = (hi - lo).amax();
        PointGrid {
            h,
            cells,
            pts: pts.to_vec(),
            max_ring: (ext / h).ceil() as i64 + 2,
        }
    }

    /// Nearest point to `q` other than `exclude`: (index, distance).
    pub fn nearest(&self, q: &Point3<f64>, exclude: u32) -> Option<(u32, f64)> {
        if self.pts.len() <= 2048 {
            // small sets: a linear scan beats the shell search
            let mut best: Option<(f64, u32)> = None;
            for (v, p) in self.pts.iter().enumerate() {
                let v = v as u32;
                if v == exclude {
                    continue;
                }
                let d = (p - q).norm_squared();
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, v));
                }
            }
            return best.map(|(d, v)| (v, d.sqrt()));
        }
        let c = cell_of(q, self.h);
        let mut best: Option<(f64, u32)> = None;
        for r in 0..=self.max_ring {
            for i in -r..=r {
                for j in -r..=r {
                    for k in -r..=r {
                        if i.abs() != r && j.abs() != r && k.abs() != r {
                            continue;
                        }
                        if let Some(list) = self.cells.get(&(c.0 + i, c.1 + j, c.2 + k)) {
                            for &v in list {
                                if v == exclude {
                                    continue;
                                }
                                let d = (self.pts[v as usize] - q).norm_squared();
                                if best.is_none_or(|(bd, bv)| d < bd || (d == bd && v < bv)) {
                                    best = Some((d, v));
                                }
                            }
                        }
                    }
                }
            }
            if let Some((d, _)) = best {
                let reach = r as f64 * self.h;
                if d.sqrt() <= reach {
                    break;
                }
            }
        }
        best.map(|(d, v)| (v, d.sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_around_are_the_27_neighbours_once() {
        let k = [4, -2, i64::MAX];
        let cells: Vec<[i64; 3]> = cells_around(k).collect();
        assert_eq!(cells.len(), 27);
        assert_eq!(cells[13], k, "the cell itself in the middle");
        let mut sorted = cells.clone();
        sorted.sort_unstable();
        sorted.dedup();
        // at i64::MAX the z offsets +0 and +1 saturate to the same cell
        assert_eq!(sorted.len(), 18);
        assert!(cells
            .iter()
            .all(|c| (c[0] - k[0]).abs() <= 1 && (c[1] - k[1]).abs() <= 1));
        assert_eq!(
            cells_around([0, 0, 0])
                .collect::<std::collections::BTreeSet<_>>()
                .len(),
            27
        );
    }
    use proptest::prelude::*;

    fn config() -> proptest::test_runner::Config {
        proptest::test_runner::Config {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_216),
            ..proptest::test_runner::Config::default()
        }
    }

    proptest! {
        #![proptest_config(config())]
        #[test]
        fn nearest_is_the_brute_force_nearest(
            pts in prop::collection::vec((-50.0..50.0f64, -50.0..50.0f64, -5.0..5.0f64), 1..3000),
            q in (-60.0..60.0f64, -60.0..60.0f64, -10.0..10.0f64),
            h in 0.5..8.0f64,
        ) {
            let pts: Vec<Point3<f64>> = pts.into_iter().map(|(x, y, z)| Point3::new(x, y, z)).collect();
            let q = Point3::new(q.0, q.1, q.2);
            let g = PointGrid::new(&pts, h);
            let (i, d) = g.nearest(&q, u32::MAX).unwrap();
            let best = pts.iter().map(|p| (p - q).norm()).fold(f64::INFINITY, f64::min);
            prop_assert!((d - best).abs() < 1e-12, "grid {d} brute {best}");
            prop_assert!(((pts[i as usize] - q).norm() - d).abs() < 1e-12);
        }
    }

    #[test]
    fn closest_finds_the_surface_within_a_cell_and_nothing_beyond() {
        // a unit square of two triangles at z = 0
        let pos = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        let g = TriGrid::new(pos, vec![[0, 1, 2], [0, 2, 3]], 0.5);
        let q = g.closest(&Point3::new(0.3, 0.6, 0.2)).unwrap();
        assert!((q - Point3::new(0.3, 0.6, 0.0)).norm() < 1e-15);
        assert!(g.closest(&Point3::new(0.3, 0.6, 5.0)).is_none());
    }
}

#[cfg(test)]
mod floor_tests {
    use super::floor_i64;

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config {
            cases: 20000,
            rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_216),
            ..proptest::test_runner::Config::default()
        })]
        #[test]
        fn floor_i64_is_floor_as_i64(bits in proptest::num::u64::ANY, x in -1e6..1e6f64) {
            for v in [f64::from_bits(bits), x, x.round(), x * 1e-9] {
                proptest::prop_assert_eq!(floor_i64(v), v.floor() as i64, "{}", v);
            }
        }
    }

    #[test]
    fn floor_i64_at_the_edges() {
        for v in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            -1.0,
            -1.5,
            2.0f64.powi(52) + 0.5,
            -(2.0f64.powi(52)) - 0.5,
            2.0f64.powi(63),
            -(2.0f64.powi(63)),
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            -4503599627370495.5,
            9007199254740993.0,
        ] {
            assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
        }
    }
}
