//! Triangle soup → welded, checked, oriented mesh, placed in the *part frame*:
//! the bottom end face on z = 0 centred at the origin, the pipe going up +Z (paper 3.2.1).
//!
//! [`prepare`] runs these steps, each repair reported as one line in [`Part::warnings`]:
//!
//! 1. apply [`PrepareOptions::scale`]; every coordinate must stay finite;
//! 2. weld vertices closer than `1e-6 ×` the bounding-box diagonal (grid hashing, first vertex
//!    in file order wins: deterministic);
//! 3. drop degenerate triangles (two corners welded, or height below the weld tolerance); the
//!    neighbour across the long edge of a collapsed (collinear) triangle is split at its middle
//!    corner, so no T-junction is left;
//! 4. remove duplicate faces (same three vertices);
//! 5. refuse edges shared by more than two faces ([`MeshError::NonManifold`]);
//! 6. make the winding consistent in every connected body (breadth-first over shared edges);
//! 7. drop debris: bodies under 2 % of the largest body's area (a printing tab, a stray shell);
//! 8. close small holes (perimeter ≤ 1 % of the diagonal; or ≤ 8 edges and either flat, a lost
//!    facet or two, or a crack between vertices that should have been welded), refuse others;
//! 9. refuse several bodies (overlapping ones: the export was never merged);
//! 10. flip all faces when the signed volume is negative (inward normals);
//! 11. find the two planar end faces: regions of faces joined across smooth edges (dihedral
//!     ≤ 30°), planar (normals within 0.5° of the area-weighted normal, vertices within
//!     `1e-4 ×` diagonal of its plane), whose neighbouring regions are all curved (so the
//!     faces of a box are not end faces, and neither are the flat facet strips of a tube's
//!     wall, which merge with the rest of the wall across their smooth edges);
//! 12. place: base end face (lowest centroid in file Z, or the other one) centred at the origin
//!     with its outward normal along −Z; rotation about Z canonical (top centre in the +X half
//!     of the XZ plane; else the base outline's longest principal axis along +X; else a peak
//!     of its lowest angular harmonic, such as a vertex of a regular polygon, on +X).

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rustc_hash::{FxHashMap, FxHashSet};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use thiserror::Error;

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

    /// Axis-aligned bounding box of the vertices (`None` for an empty mesh).
    pub fn bbox(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        bbox_of(self.vertices.iter())
    }
}

fn bbox_of<'a>(pts: impl Iterator<Item = &'a Point3<f64>>) -> Option<(Point3<f64>, Point3<f64>)> {
    let mut it = pts.peekable();
    let first = **it.peek()?;
    Some(it.fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
}

/// A planar end face of the pipe.
#[derive(Debug, Clone)]
pub struct EndFace {
    /// Area centroid of the face region.
    pub centre: Point3<f64>,
    /// Outward unit normal (out of the part).
    pub normal: Unit<Vector3<f64>>,
    /// Outer boundary loop, ordered counter-clockwise seen from outside the part (from the side
    /// `normal` points to).
    pub outer: Vec<Point3<f64>>,
    /// Inner boundary loops (the bore), if the pipe is hollow. Like [`SectionLoop`]
    /// holes they run clockwise seen from outside (material on the left of every loop).
    pub holes: Vec<Vec<Point3<f64>>>,
    /// Area of the face region, mm².
    pub area: f64,
}

impl EndFace {
    fn transformed(&self, iso: &Isometry3<f64>) -> EndFace {
        let tr = |l: &Vec<Point3<f64>>| l.iter().map(|p| iso * p).collect::<Vec<_>>();
        EndFace {
            centre: iso * self.centre,
            normal: Unit::new_normalize(iso.rotation * self.normal.into_inner()),
            outer: tr(&self.outer),
            holes: self.holes.iter().map(tr).collect(),
            area: self.area,
        }
    }
}

/// Which end face becomes the base (z = 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BaseEnd {
    /// The end face lowest in the file's Z.
    #[default]
    Lowest,
    /// The other one.
    Other,
}

/// Options of [`prepare`].
#[derive(Debug, Clone, Default)]
pub struct PrepareOptions {
    /// Which end face is the base.
    pub base: BaseEnd,
    /// Scale applied to the file's coordinates first (1.0 = millimetres).
    pub scale: Option<f64>,
}

/// The model, checked and placed in the part frame.
#[derive(Debug, Clone)]
pub struct Part {
    /// The mesh in the part frame.
    pub mesh: Mesh,
    /// File frame (after scaling) → part frame.
    pub to_part: Isometry3<f64>,
    /// Bottom end face, part frame: centre at the origin, normal −Z.
    pub bottom: EndFace,
    /// Top end face, part frame.
    pub top: EndFace,
    /// Which end was chosen as the base.
    pub base: BaseEnd,
    /// One line per repair or oddity.
    pub warnings: Vec<String>,
    /// Indices into `mesh.faces` of the faces forming the bottom end face, ascending.
    pub bottom_faces: Vec<usize>,
    /// Indices into `mesh.faces` of the faces forming the top end face, ascending.
    pub top_faces: Vec<usize>,
    /// The weld tolerance used, mm (part-frame units).
    pub weld_tolerance: f64,
}

impl Part {
    /// True when the pipe has a bore: an end face has at least one hole.
    pub fn is_hollow(&self) -> bool {
        !self.bottom.holes.is_empty() || !self.top.holes.is_empty()
    }

    /// Axis-aligned bounding box of the part-frame mesh, `(min, max)`.
    pub fn bbox(&self) -> (Point3<f64>, Point3<f64>) {
        self.mesh
            .bbox()
            .unwrap_or((Point3::origin(), Point3::origin()))
    }

    /// Face indices (into `mesh.faces`) of the end faces, `[bottom, top]`. The skeleton stage
    /// closes the tube by removing or keeping these; every other face is wall (outer or bore).
    pub fn end_face_faces(&self) -> [&[usize]; 2] {
        [&self.bottom_faces, &self.top_faces]
    }
}

/// One connected body, as listed in [`MeshError::MultipleBodies`].
#[derive(Debug, Clone, PartialEq)]
pub struct BodyInfo {
    /// Number of triangles.
    pub triangles: usize,
    /// Surface area, mm².
    pub area: f64,
    /// Bounding box minimum.
    pub min: Point3<f64>,
    /// Bounding box maximum.
    pub max: Point3<f64>,
}

fn fmt_p(p: &Point3<f64>) -> String {
    // never "-0.000": a message should not depend on the sign of a rounding error
    let f = |v: f64| crate::gcode::fmt_num(v, 3).unwrap_or_else(|| "NaN".to_string());
    format!("({}, {}, {})", f(p.x), f(p.y), f(p.z))
}

fn list_bodies(bodies: &[BodyInfo]) -> String {
    let mut s = String::new();
    for (i, b) in bodies.iter().enumerate().take(10) {
        s.push_str(&format!(
            "; body {}: {} triangles, area {:.1} mm², from {} to {}",
            i + 1,
            b.triangles,
            b.area,
            fmt_p(&b.min),
            fmt_p(&b.max)
        ));
    }
    if bodies.len() > 10 {
        s.push_str(&format!("; and {} more", bodies.len() - 10));
    }
    s
}

/// Why a mesh cannot be used.
#[derive(Debug, Error)]
pub enum MeshError {
    /// Any other reason the model is not a pipe.
    #[error("{0}")]
    NotAPipe(String),
    /// No triangles at all.
    #[error("the model has no triangles; export it again")]
    Empty,
    /// The scale option is not a positive finite number.
    #[error("the scale {0} is not a positive finite number; give a scale such as 1 or 25.4")]
    BadScale(f64),
    /// A coordinate is NaN or infinite (perhaps after scaling).
    #[error(
        "triangle {triangle} (0-based) has a coordinate that is not finite after scaling; \
         repair the model or use a smaller scale"
    )]
    NonFinite {
        /// Index of the triangle in the input.
        triangle: usize,
    },
    /// Every triangle is degenerate.
    #[error(
        "all {count} triangles are degenerate (zero area): the model is empty or flat; export \
         it again as a solid"
    )]
    AllDegenerate {
        /// Number of triangles.
        count: usize,
    },
    /// An edge is used by more than two faces.
    #[error(
        "the mesh is not manifold: {edges} edge(s) are shared by more than two faces, the first \
         (used by {faces} faces) at {}; merge the bodies or repair the mesh in your CAD tool \
         and export a single closed solid", fmt_p(.at)
    )]
    NonManifold {
        /// Number of such edges.
        edges: usize,
        /// Faces on the first one.
        faces: usize,
        /// Midpoint of the first one, file frame (scaled).
        at: Point3<f64>,
    },
    /// The surface is one-sided (Möbius-like): no consistent winding exists.
    #[error(
        "the surface cannot be oriented consistently (it is one-sided) near {}; repair the mesh \
         in your CAD tool", fmt_p(.at)
    )]
    NonOrientable {
        /// A point where the conflict was found.
        at: Point3<f64>,
    },
    /// Holes too large to close automatically.
    #[error(
        "the mesh has {count} hole(s) too large to close automatically; the largest (perimeter \
         {perimeter:.2} mm, {edges} edges) is around {}: close it in your CAD tool or export as \
         a closed solid (holes are closed only when their perimeter is under 1 % of the model's \
         size, or when they have at most 8 edges and are flat or a crack)", fmt_p(.at)
    )]
    LargeHoles {
        /// Number of large holes.
        count: usize,
        /// Perimeter of the largest, mm.
        perimeter: f64,
        /// Its number of edges.
        edges: usize,
        /// Centre of its boundary loop, file frame (scaled).
        at: Point3<f64>,
    },
    /// Several separate bodies of similar size.
    #[error(
        "the model has {} separate bodies{}; a pipe is one body: delete the extra bodies or \
         export only the pipe", .bodies.len(), list_bodies(.bodies)
    )]
    MultipleBodies {
        /// The bodies, largest first.
        bodies: Vec<BodyInfo>,
    },
    /// Closed bodies that overlap each other.
    #[error(
        "the model has {count} closed bodies that overlap each other (e.g. around {}): the \
         export was never merged; unite the bodies (boolean union) in your CAD tool and export \
         one solid", fmt_p(.at)
    )]
    OverlappingBodies {
        /// Number of bodies.
        count: usize,
        /// A vertex of one body inside another.
        at: Point3<f64>,
    },
    /// The closed surface encloses no volume.
    #[error(
        "the closed surface encloses no volume (it is flat or its halves cancel); export the \
         model as a solid"
    )]
    ZeroVolume,
    /// Not exactly two planar end faces.
    #[error(
        "no two planar end faces found: {found}; a pipe needs two flat end faces bounded by \
         sharp edges (cut the ends flat in your CAD tool)"
    )]
    NoEndFaces {
        /// What was found instead.
        found: String,
    },
    /// More than two planar faces between smooth walls, all parallel and stacked along one
    /// axis: the shoulders of collars or flanges, not a branch.
    #[error(
        "the section changes along the pipe (a collar, a flange or a step?): it has {faces} \
         planar faces between its walls, all parallel and centred on one axis ({stations}), \
         where a pipe of constant section has only its 2 end faces; pipeslice prints pipes of \
         constant section only: remove the collars in your CAD tool and slice the plain tube \
         (print the collars separately){found}"
    )]
    SectionSteps {
        /// Number of planar faces found.
        faces: usize,
        /// Where they are along the axis.
        stations: String,
        /// Their areas and centres.
        found: String,
    },
    /// More than two planar end faces between smooth walls: a Y or T piece.
    #[error(
        "the model branches (a Y or T piece?): it has {ends} planar end faces, a pipe has \
         exactly 2; every axial path runs from one end face to the other, so a branch cannot be \
         printed as one pipe: split the model at the junction in your CAD tool and slice each \
         arm on its own{found}"
    )]
    Branch {
        /// Number of end faces found.
        ends: usize,
        /// Their areas and centres.
        found: String,
    },
}

/// A welded, repaired, closed, outward-oriented single body (steps 1–10 of the module docs),
/// in the file frame after scaling.
#[derive(Debug, Clone)]
pub struct Repaired {
    /// The mesh, unused vertices removed, vertex order = first use in the file.
    pub mesh: Mesh,
    /// One line per repair.
    pub warnings: Vec<String>,
    /// Bounding-box diagonal of the input after scaling, mm.
    pub diagonal: f64,
    /// Weld tolerance used, mm.
    pub weld_tolerance: f64,
}

/// Welds, checks, repairs and places a triangle soup (see module docs).
pub fn prepare(
    triangles: &[crate::stl::Triangle],
    opts: &PrepareOptions,
) -> Result<Part, MeshError> {
    let Repaired {
        mut mesh,
        warnings,
        diagonal: diag,
        weld_tolerance: tol,
    } = repair(triangles, opts.scale)?;
    let adj = adjacency(&mesh)?;
    // 11. end faces
    let ends = find_end_faces(&mesh, &adj, diag)?;
    // 12. placement
    let (bi, ti) = match opts.base {
        BaseEnd::Lowest => {
            if ends[1].face.centre.z < ends[0].face.centre.z {
                (1, 0)
            } else {
                (0, 1)
            }
        }
        BaseEnd::Other => {
            if ends[1].face.centre.z < ends[0].face.centre.z {
                (0, 1)
            } else {
                (1, 0)
            }
        }
    };
    let to_part = placement(&ends[bi].face, &ends[ti].face, diag);
    for v in &mut mesh.vertices {
        *v = to_part * *v;
    }
    let mut bottom = ends[bi].face.transformed(&to_part);
    bottom.centre = Point3::origin();
    let top = ends[ti].face.transformed(&to_part);
    Ok(Part {
        mesh,
        to_part,
        bottom,
        top,
        base: opts.base,
        warnings,
        bottom_faces: ends[bi].faces.clone(),
        top_faces: ends[ti].faces.clone(),
        weld_tolerance: tol,
    })
}

/// Steps 1–10 of the module docs: scale, weld, drop degenerate and duplicate faces, check
/// manifoldness, repair the winding, drop debris, close small holes, refuse several bodies,
/// orient outwards. `scale` defaults to 1.
pub fn repair(
    triangles: &[crate::stl::Triangle],
    scale: Option<f64>,
) -> Result<Repaired, MeshError> {
    let scale = scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(MeshError::BadScale(scale));
    }
    if triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    let mut pts = Vec::with_capacity(3 * triangles.len());
    for (i, t) in triangles.iter().enumerate() {
        for v in &t.vertices {
            let p = Point3::from(v.coords * scale);
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(MeshError::NonFinite { triangle: i });
            }
            pts.push(p);
        }
    }
    let (lo, hi) = bbox_of(pts.iter()).ok_or(MeshError::Empty)?;
    let diag = (hi - lo).norm();
    if !(diag.is_finite() && diag > 0.0) {
        return Err(MeshError::AllDegenerate {
            count: triangles.len(),
        });
    }
    let tol = 1e-6 * diag;
    let mut warnings = Vec::new();

    // 2. weld
    let (vertices, corner) = weld(&pts, tol);
    let mut mesh = Mesh {
        vertices,
        faces: Vec::new(),
    };
    // 3. degenerate triangles, T-junction repair
    let raw: Vec<[usize; 3]> = corner.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let (faces, dropped, splits) = drop_degenerate(&mesh.vertices, &raw, tol);
    if faces.is_empty() {
        return Err(MeshError::AllDegenerate {
            count: triangles.len(),
        });
    }
    if dropped > 0 {
        let extra = if splits > 0 {
            format!("; {splits} neighbouring face(s) split so no gap is left")
        } else {
            String::new()
        };
        warnings.push(format!(
            "dropped {dropped} degenerate (zero-area) triangle(s){extra}"
        ));
    }
    // 4. duplicates
    let mut seen: FxHashSet<[usize; 3]> = FxHashSet::default();
    let mut dup = 0usize;
    mesh.faces = Vec::with_capacity(faces.len());
    for f in faces {
        let mut k = f;
        k.sort_unstable();
        if !seen.insert(k) {
            dup += 1;
        } else {
            mesh.faces.push(f);
        }
    }
    if dup > 0 {
        warnings.push(format!("removed {dup} duplicate face(s)"));
    }
    // 4b. cracks: exporters that tessellate every CAD face on its own leave the vertices of a
    // shared edge up to ~1e-3 mm apart, far more than the weld tolerance
    let crack_tol = CRACK_MM.max(CRACK_REL * diag);
    let (snapped, widest) = snap_cracks(&mut mesh, crack_tol);
    if snapped > 0 {
        let before = mesh.faces.len();
        let mut seen: FxHashSet<[usize; 3]> = FxHashSet::default();
        mesh.faces.retain(|f| {
            let mut k = *f;
            k.sort_unstable();
            f[0] != f[1] && f[1] != f[2] && f[0] != f[2] && seen.insert(k)
        });
        warnings.push(format!(
            "welded {snapped} vertices across cracks up to {widest:.4} mm wide along open edges \
             (faces tessellated separately by the exporter){}",
            if before > mesh.faces.len() {
                format!(
                    "; {} face(s) collapsed and dropped",
                    before - mesh.faces.len()
                )
            } else {
                String::new()
            }
        ));
    }
    // 4c. T-junctions along such cracks: a vertex of one face's open edge lying on another's
    let mut tsplit = 0;
    for _ in 0..3 {
        let n = split_t_junctions(&mut mesh, crack_tol);
        if n == 0 {
            break;
        }
        tsplit += n;
    }
    if tsplit > 0 {
        warnings.push(format!(
            "split {tsplit} face(s) at T-junctions along open edges (a vertex of one face lying \
             on the edge of another), so the faces meet"
        ));
    }
    // 5. manifold edges
    let adj = adjacency(&mesh)?;
    // 6. consistent winding per body
    let (comp, ncomp) = orient(&mut mesh, &adj, &mut warnings)?;
    // 7. debris
    let mut bodies: Vec<(f64, Vec<usize>)> = vec![(0.0, Vec::new()); ncomp];
    for (f, &c) in comp.iter().enumerate() {
        bodies[c].0 += 0.5 * mesh.face_cross(f).norm();
        bodies[c].1.push(f);
    }
    let largest = bodies.iter().map(|b| b.0).fold(0.0, f64::max);
    let (keep, debris): (Vec<_>, Vec<_>) = bodies
        .into_iter()
        .partition(|b| b.0 >= DEBRIS_FRACTION * largest);
    if !debris.is_empty() {
        let tris: usize = debris.iter().map(|b| b.1.len()).sum();
        let area: f64 = debris.iter().map(|b| b.0).sum();
        let where_ = face_centre(&mesh, &debris[0].1);
        warnings.push(format!(
            "dropped {} small separate bod{} ({} triangles, {:.2} mm² in all, the first around \
             {}): stray debris under 2 % of the main body's area",
            debris.len(),
            if debris.len() == 1 { "y" } else { "ies" },
            tris,
            area,
            fmt_p(&where_)
        ));
        let mut kept: Vec<usize> = keep.iter().flat_map(|b| b.1.iter().copied()).collect();
        kept.sort_unstable();
        mesh.faces = kept.iter().map(|&f| mesh.faces[f]).collect();
    }
    // 8. holes
    close_holes(&mut mesh, diag, &mut warnings)?;
    let adj = adjacency(&mesh)?;
    let (comp, ncomp) = components(&mesh, &adj);
    // 9. several bodies
    if ncomp > 1 {
        return Err(several_bodies(&mesh, &comp, ncomp));
    }
    // 10. outward
    let vol = mesh.signed_volume_centred();
    if vol.abs() <= 1e-12 * diag.powi(3) {
        return Err(MeshError::ZeroVolume);
    }
    if vol < 0.0 {
        for f in &mut mesh.faces {
            f.swap(1, 2);
        }
        warnings.push(
            "the normals pointed inwards (negative volume); all faces were flipped".to_string(),
        );
    }
    compact(&mut mesh);
    Ok(Repaired {
        mesh,
        warnings,
        diagonal: diag,
        weld_tolerance: tol,
    })
}

impl Mesh {
    /// Signed volume computed about the bbox centre (less cancellation far from the origin).
    fn signed_volume_centred(&self) -> f64 {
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
}

/// Grid-hash weld: each point maps to the earliest representative within `tol` (bit-identical
/// repeats are looked up directly).
fn weld(pts: &[Point3<f64>], tol: f64) -> (Vec<Point3<f64>>, Vec<usize>) {
    // HashMaps used for lookups only: their iteration order never reaches the output.
    let mut exact: FxHashMap<[u64; 3], usize> = FxHashMap::default();
    let mut grid: FxHashMap<[i64; 3], Vec<usize>> = FxHashMap::default();
    let mut reps: Vec<Point3<f64>> = Vec::new();
    let mut idx = Vec::with_capacity(pts.len());
    let cell = |p: &Point3<f64>| {
        [
            (p.x / tol).floor() as i64,
            (p.y / tol).floor() as i64,
            (p.z / tol).floor() as i64,
        ]
    };
    for p in pts {
        let bits = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        if let Some(&r) = exact.get(&bits) {
            idx.push(r);
            continue;
        }
        let k = cell(p);
        let mut best: Option<usize> = None;
        for dx in -1i64..=1 {
            for dy in -1i64..=1 {
                for dz in -1i64..=1 {
                    let kk = [
                        k[0].saturating_add(dx),
                        k[1].saturating_add(dy),
                        k[2].saturating_add(dz),
                    ];
                    if let Some(list) = grid.get(&kk) {
                        for &r in list {
                            if (reps[r] - p).norm() <= tol && best.is_none_or(|b| r < b) {
                                best = Some(r);
                            }
                        }
                    }
                }
            }
        }
        let r = match best {
            Some(r) => r,
            None => {
                reps.push(*p);
                grid.entry(k).or_default().push(reps.len() - 1);
                reps.len() - 1
            }
        };
        exact.insert(bits, r);
        idx.push(r);
    }
    (reps, idx)
}

/// Cracks up to this wide are welded along open edges, mm (CAD exporters: ~1e-3 mm) …
const CRACK_MM: f64 = 2.5e-3;
/// … or this fraction of the model's diagonal, if larger.
const CRACK_REL: f64 = 1e-5;

/// Welds the vertices of open (boundary) edges to a nearby vertex of another open edge: within
/// `tol`, and within a quarter of the shorter of the two vertices' shortest edges (so no
/// facet collapses), never the two ends of one edge; the earlier vertex wins (deterministic).
/// Returns the number of vertices merged and the widest crack closed, mm.
fn snap_cracks(mesh: &mut Mesh, tol: f64) -> (usize, f64) {
    let uses = edge_uses(&mesh.faces);
    // vertices of open edges, ascending
    let mut open: Vec<usize> = uses
        .iter()
        .filter(|(_, n)| *n == 1)
        .flat_map(|(e, _)| [e.0, e.1])
        .collect();
    if open.is_empty() {
        return (0, 0.0);
    }
    open.sort_unstable();
    open.dedup();
    let nv = mesh.vertices.len();
    let mut shortest = vec![f64::INFINITY; nv];
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            let l = (mesh.vertices[a] - mesh.vertices[b]).norm();
            shortest[a] = shortest[a].min(l);
            shortest[b] = shortest[b].min(l);
        }
    }
    // every edge, ascending (binary search)
    let edges: Vec<(usize, usize)> = uses.iter().map(|(e, _)| *e).collect();
    let cell = |p: &Point3<f64>| {
        [
            (p.x / tol).floor() as i64,
            (p.y / tol).floor() as i64,
            (p.z / tol).floor() as i64,
        ]
    };
    let mut grid: FxHashMap<[i64; 3], Vec<usize>> = FxHashMap::default();
    let mut target: Vec<usize> = (0..nv).collect();
    let mut merged = 0usize;
    let mut widest = 0.0f64;
    for &v in &open {
        let p = mesh.vertices[v];
        let k = cell(&p);
        let mut best: Option<(usize, f64)> = None;
        for dx in -1i64..=1 {
            for dy in -1i64..=1 {
                for dz in -1i64..=1 {
                    let kk = [
                        k[0].saturating_add(dx),
                        k[1].saturating_add(dy),
                        k[2].saturating_add(dz),
                    ];
                    let Some(list) = grid.get(&kk) else { continue };
                    for &r in list {
                        let d = (mesh.vertices[r] - p).norm();
                        let lim = tol.min(0.25 * shortest[r].min(shortest[v]));
                        if d <= lim
                            && edges.binary_search(&ekey(r, v)).is_err()
                            && best.is_none_or(|(b, _)| r < b)
                        {
                            best = Some((r, d));
                        }
                    }
                }
            }
        }
        match best {
            Some((r, d)) => {
                target[v] = r;
                merged += 1;
                widest = widest.max(d);
            }
            None => grid.entry(k).or_default().push(v),
        }
    }
    if merged > 0 {
        for f in &mut mesh.faces {
            for c in f.iter_mut() {
                *c = target[*c];
            }
        }
    }
    (merged, widest)
}

/// Open edges at most this many are searched for T-junctions (the search is quadratic).
const MAX_T_JUNCTION_EDGES: usize = 5000;

/// Splits every face whose open (boundary) edge has vertices of other open edges lying on it
/// (within `tol`, strictly inside the edge) into a fan through them, so the faces on both sides
/// of the edge share its vertices. Returns the number of faces split.
fn split_t_junctions(mesh: &mut Mesh, tol: f64) -> usize {
    let open: Vec<(usize, usize)> = edge_uses(&mesh.faces)
        .into_iter()
        .filter(|(_, n)| *n == 1)
        .map(|(e, _)| e)
        .collect();
    if open.is_empty() || open.len() > MAX_T_JUNCTION_EDGES {
        return 0;
    }
    let verts: BTreeSet<usize> = open.iter().flat_map(|&(a, b)| [a, b]).collect();
    let v = &mesh.vertices;
    let mut mids: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
    for &(a, b) in &open {
        let ab = v[b] - v[a];
        let l2 = ab.norm_squared();
        if l2 <= 0.0 {
            continue;
        }
        let l = l2.sqrt();
        for &m in &verts {
            if m == a || m == b {
                continue;
            }
            let t = (v[m] - v[a]).dot(&ab) / l2;
            // strictly inside, by more than the tolerance from either end
            if t * l <= tol || (1.0 - t) * l <= tol {
                continue;
            }
            if (v[a] + ab * t - v[m]).norm() <= tol {
                mids.entry((a, b)).or_default().push(m);
            }
        }
    }
    if mids.is_empty() {
        return 0;
    }
    let mut out = Vec::with_capacity(mesh.faces.len() + 2 * mids.len());
    let mut split = 0usize;
    for f in std::mem::take(&mut mesh.faces) {
        let hit = (0..3).find(|&k| mids.contains_key(&ekey(f[k], f[(k + 1) % 3])));
        let Some(k) = hit else {
            out.push(f);
            continue;
        };
        let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
        let mut m: Vec<usize> = mids[&ekey(a, b)]
            .iter()
            .copied()
            .filter(|&x| x != c)
            .collect();
        m.sort_unstable_by(|&x, &y| {
            (v[x] - v[a])
                .norm()
                .total_cmp(&(v[y] - v[a]).norm())
                .then(x.cmp(&y))
        });
        m.dedup();
        let mut chain = vec![a];
        chain.extend(m);
        chain.push(b);
        for w in chain.windows(2) {
            out.push([w[0], w[1], c]);
        }
        split += 1;
    }
    mesh.faces = out;
    split
}

/// `items` in ascending order, for items whose first sort key is a small index (`first(x)`, a
/// vertex): a counting sort on it, then each bucket sorted on its own — the order a full sort
/// gives (`T`'s order must begin with `first`), in linear time for meshes.
fn sort_by_vertex<T: Ord + Copy>(items: &[T], first: impl Fn(&T) -> usize) -> Vec<T> {
    let n = items.iter().map(|x| first(x) + 1).max().unwrap_or(0);
    let mut start = vec![0usize; n + 1];
    for x in items {
        start[first(x) + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut out = items.to_vec();
    for x in items {
        let k = &mut fill[first(x)];
        out[*k] = *x;
        *k += 1;
    }
    for w in start.windows(2) {
        out[w[0]..w[1]].sort_unstable();
    }
    out
}

/// Every edge of `faces` once, as [`ekey`] (a < b), in ascending order, with the number of
/// faces using it: what counting into a `BTreeMap<(usize, usize), u32>` iterates.
fn edge_uses(faces: &[[usize; 3]]) -> Vec<((usize, usize), u32)> {
    let keys: Vec<(usize, usize)> = faces
        .iter()
        .flat_map(|f| (0..3).map(move |k| ekey(f[k], f[(k + 1) % 3])))
        .collect();
    let keys = sort_by_vertex(&keys, |e| e.0);
    let mut out: Vec<((usize, usize), u32)> = Vec::with_capacity(keys.len() / 2 + 1);
    for e in keys {
        match out.last_mut() {
            Some((last, n)) if *last == e => *n += 1,
            _ => out.push((e, 1)),
        }
    }
    out
}

fn ekey(a: usize, b: usize) -> (usize, usize) {
    if a < b {
        (a, b)
    } else {
        (b, a)
    }
}

/// Drops degenerate faces; splits the neighbours of collapsed (collinear) ones.
/// Returns (faces, dropped count, number of faces split).
fn drop_degenerate(
    v: &[Point3<f64>],
    raw: &[[usize; 3]],
    tol: f64,
) -> (Vec<[usize; 3]>, usize, usize) {
    let mut faces = Vec::with_capacity(raw.len());
    let mut splits: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
    let mut dropped = 0;
    for &[a, b, c] in raw {
        if a == b || b == c || a == c {
            dropped += 1;
            continue;
        }
        let e = [
            (v[b] - v[a]).norm(),
            (v[c] - v[b]).norm(),
            (v[a] - v[c]).norm(),
        ];
        let (k, longest) =
            e.iter()
                .copied()
                .enumerate()
                .fold((0, 0.0), |acc, (i, l)| if l > acc.1 { (i, l) } else { acc });
        let area2 = (v[b] - v[a]).cross(&(v[c] - v[a])).norm();
        if area2 <= tol * longest {
            dropped += 1;
            let f = [a, b, c];
            let (p, q, m) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            splits.entry(ekey(p, q)).or_default().push(m);
            continue;
        }
        faces.push([a, b, c]);
    }
    let mut nsplit = 0;
    for _pass in 0..8 {
        if splits.is_empty() {
            break;
        }
        let mut changed = false;
        let mut out = Vec::with_capacity(faces.len());
        for f in faces {
            let hit = (0..3).find(|&k| splits.contains_key(&ekey(f[k], f[(k + 1) % 3])));
            let Some(k) = hit else {
                out.push(f);
                continue;
            };
            let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            let mut mids: Vec<usize> = splits
                .get(&ekey(a, b))
                .map(|m| {
                    m.iter()
                        .copied()
                        .filter(|&m| m != a && m != b && m != c)
                        .collect()
                })
                .unwrap_or_default();
            mids.sort_unstable_by(|&x, &y| {
                (v[x] - v[a])
                    .norm()
                    .total_cmp(&(v[y] - v[a]).norm())
                    .then(x.cmp(&y))
            });
            mids.dedup();
            if mids.is_empty() {
                out.push(f);
                continue;
            }
            let mut chain = vec![a];
            chain.extend(mids);
            chain.push(b);
            for w in chain.windows(2) {
                out.push([w[0], w[1], c]);
            }
            nsplit += 1;
            changed = true;
        }
        faces = out;
        if !changed {
            break;
        }
    }
    (faces, dropped, nsplit)
}

/// For each face and each edge k (from corner k to k+1), the neighbouring face, if any.
type Adjacency = Vec<[Option<usize>; 3]>;

fn adjacency(mesh: &Mesh) -> Result<Adjacency, MeshError> {
    let mut edges: Vec<(usize, usize, usize, u8)> = Vec::with_capacity(3 * mesh.faces.len());
    for (fi, f) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = ekey(f[k], f[(k + 1) % 3]);
            edges.push((a, b, fi, k as u8));
        }
    }
    let edges = sort_by_vertex(&edges, |e| e.0);
    let mut adj = vec![[None; 3]; mesh.faces.len()];
    let mut bad = 0usize;
    let mut first: Option<(usize, usize, usize)> = None;
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 && edges[j].1 == edges[i].1 {
            j += 1;
        }
        match j - i {
            1 => {}
            2 => {
                let (f0, k0) = (edges[i].2, edges[i].3 as usize);
                let (f1, k1) = (edges[i + 1].2, edges[i + 1].3 as usize);
                adj[f0][k0] = Some(f1);
                adj[f1][k1] = Some(f0);
            }
            n => {
                bad += 1;
                if first.is_none() {
                    first = Some((edges[i].0, edges[i].1, n));
                }
            }
        }
        i = j;
    }
    if let Some((a, b, n)) = first {
        return Err(MeshError::NonManifold {
            edges: bad,
            faces: n,
            at: nalgebra::center(&mesh.vertices[a], &mesh.vertices[b]),
        });
    }
    Ok(adj)
}

/// Does face `g` traverse the edge (a→b) in the same direction?
fn same_direction(g: &[usize; 3], a: usize, b: usize) -> bool {
    (0..3).any(|k| g[k] == a && g[(k + 1) % 3] == b)
}

fn components(mesh: &Mesh, adj: &Adjacency) -> (Vec<usize>, usize) {
    let n = mesh.faces.len();
    let mut comp = vec![usize::MAX; n];
    let mut nc = 0;
    for s in 0..n {
        if comp[s] != usize::MAX {
            continue;
        }
        comp[s] = nc;
        let mut q = VecDeque::from([s]);
        while let Some(f) = q.pop_front() {
            for g in adj[f].iter().flatten() {
                if comp[*g] == usize::MAX {
                    comp[*g] = nc;
                    q.push_back(*g);
                }
            }
        }
        nc += 1;
    }
    (comp, nc)
}

/// Makes the winding consistent inside each body (flipping the minority), returns components.
fn orient(
    mesh: &mut Mesh,
    adj: &Adjacency,
    warnings: &mut Vec<String>,
) -> Result<(Vec<usize>, usize), MeshError> {
    let n = mesh.faces.len();
    let mut comp = vec![usize::MAX; n];
    let mut flip = vec![false; n];
    let mut nc = 0;
    let mut flipped = 0usize;
    for s in 0..n {
        if comp[s] != usize::MAX {
            continue;
        }
        comp[s] = nc;
        let mut members = vec![s];
        let mut q = VecDeque::from([s]);
        while let Some(f) = q.pop_front() {
            let ff = mesh.faces[f];
            for k in 0..3 {
                let Some(g) = adj[f][k] else { continue };
                let same = same_direction(&mesh.faces[g], ff[k], ff[(k + 1) % 3]);
                let want = flip[f] ^ same;
                if comp[g] == usize::MAX {
                    comp[g] = nc;
                    flip[g] = want;
                    members.push(g);
                    q.push_back(g);
                } else if flip[g] != want {
                    return Err(MeshError::NonOrientable {
                        at: nalgebra::center(
                            &mesh.vertices[ff[k]],
                            &mesh.vertices[ff[(k + 1) % 3]],
                        ),
                    });
                }
            }
        }
        let k = members.iter().filter(|&&f| flip[f]).count();
        if 2 * k > members.len() {
            for &f in &members {
                flip[f] = !flip[f];
            }
        }
        flipped += k.min(members.len() - k);
        nc += 1;
    }
    if flipped > 0 {
        for (f, fl) in mesh.faces.iter_mut().zip(&flip) {
            if *fl {
                f.swap(1, 2);
            }
        }
        warnings.push(format!(
            "{flipped} face(s) had a winding inconsistent with their neighbours; flipped"
        ));
    }
    Ok((comp, nc))
}

fn face_centre(mesh: &Mesh, faces: &[usize]) -> Point3<f64> {
    let mut s = Vector3::zeros();
    for &f in faces {
        for &v in &mesh.faces[f] {
            s += mesh.vertices[v].coords;
        }
    }
    Point3::from(s / (3.0 * faces.len().max(1) as f64))
}

/// Boundary loops as vertex sequences whose edges (v_i → v_i+1) are the reverses of the
/// boundary half-edges, i.e. the edges a filling triangle needs.
fn boundary_loops(mesh: &Mesh, adj: &Adjacency) -> Vec<Vec<usize>> {
    let mut next: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (f, nb) in adj.iter().enumerate() {
        for (k, n) in nb.iter().enumerate() {
            if n.is_none() {
                let (a, b) = (mesh.faces[f][k], mesh.faces[f][(k + 1) % 3]);
                next.entry(b).or_default().push(a);
            }
        }
    }
    for l in next.values_mut() {
        l.sort_unstable_by(|x, y| y.cmp(x));
    }
    let mut loops = Vec::new();
    let starts: Vec<usize> = next.keys().copied().collect();
    for start in starts {
        while next.get(&start).is_some_and(|l| !l.is_empty()) {
            let mut lp = vec![start];
            let mut cur = start;
            while let Some(nx) = next.get_mut(&cur).and_then(|l| l.pop()) {
                if nx == start {
                    break;
                }
                lp.push(nx);
                cur = nx;
            }
            loops.push(lp);
        }
    }
    loops
}

fn close_holes(mesh: &mut Mesh, diag: f64, warnings: &mut Vec<String>) -> Result<(), MeshError> {
    let adj = adjacency(mesh)?;
    let loops = boundary_loops(mesh, &adj);
    if loops.is_empty() {
        return Ok(());
    }
    let info: Vec<(f64, Point3<f64>)> = loops
        .iter()
        .map(|l| {
            let per: f64 = (0..l.len())
                .map(|i| (mesh.vertices[l[(i + 1) % l.len()]] - mesh.vertices[l[i]]).norm())
                .sum();
            let c = l
                .iter()
                .fold(Vector3::zeros(), |s, &v| s + mesh.vertices[v].coords)
                / l.len() as f64;
            (per, Point3::from(c))
        })
        .collect();
    let small = |i: usize| {
        info[i].0 <= 0.01 * diag
            || (loops[i].len() <= 8 && {
                let shape = hole_shape(mesh, &loops[i], &info[i].1);
                shape.is_planar(info[i].0) || shape.is_crack()
            })
    };
    let large: Vec<usize> = (0..loops.len()).filter(|&i| !small(i)).collect();
    if let Some(&big) = large
        .iter()
        .max_by(|&&a, &&b| info[a].0.total_cmp(&info[b].0).then(b.cmp(&a)))
    {
        return Err(MeshError::LargeHoles {
            count: large.len(),
            perimeter: info[big].0,
            edges: loops[big].len(),
            at: info[big].1,
        });
    }
    let mut worst = 0;
    for (i, l) in loops.iter().enumerate() {
        if info[i].0 > info[worst].0 {
            worst = i;
        }
        if l.len() < 3 {
            continue;
        }
        if l.len() == 3 {
            mesh.faces.push([l[0], l[1], l[2]]);
        } else {
            mesh.vertices.push(info[i].1);
            let c = mesh.vertices.len() - 1;
            for j in 0..l.len() {
                mesh.faces.push([l[j], l[(j + 1) % l.len()], c]);
            }
        }
    }
    warnings.push(format!(
        "closed {} small hole(s); the largest (perimeter {:.3} mm, {} edges) was around {}",
        loops.len(),
        info[worst].0,
        loops[worst].len(),
        fmt_p(&info[worst].1)
    ));
    Ok(())
}

/// Shape of a hole's boundary loop, seen from the centre of its vertices.
struct HoleShape {
    /// |Σ (vᵢ − c) × (vᵢ₊₁ − c)| / 2: the area of the loop projected on its best plane.
    vector_area: f64,
    /// Σ |(vᵢ − c) × (vᵢ₊₁ − c)| / 2: the area of the fan that closes it.
    fan_area: f64,
    /// Largest distance of a loop vertex from the plane through c normal to the vector area.
    plane_dev: f64,
}

impl HoleShape {
    /// A flat missing piece (a lost facet or two): the fan restores it exactly.
    fn is_planar(&self, perimeter: f64) -> bool {
        self.fan_area > 0.0
            && self.vector_area >= 0.98 * self.fan_area
            && self.plane_dev <= 1e-3 * perimeter
    }

    /// A crack between vertices that should have been one (the fan folds flat onto itself).
    fn is_crack(&self) -> bool {
        self.vector_area <= 0.1 * self.fan_area
    }
}

fn hole_shape(mesh: &Mesh, l: &[usize], c: &Point3<f64>) -> HoleShape {
    let n = l.len();
    let tri = |j: usize| (mesh.vertices[l[j]] - c).cross(&(mesh.vertices[l[(j + 1) % n]] - c));
    let va: Vector3<f64> = (0..n).map(tri).sum::<Vector3<f64>>() * 0.5;
    let fan_area = (0..n).map(|j| tri(j).norm()).sum::<f64>() * 0.5;
    let plane_dev = va.try_normalize(1e-300).map_or(f64::INFINITY, |nrm| {
        l.iter()
            .map(|&v| (mesh.vertices[v] - c).dot(&nrm).abs())
            .fold(0.0, f64::max)
    });
    HoleShape {
        vector_area: va.norm(),
        fan_area,
        plane_dev,
    }
}

/// Generalised winding number of `p` with respect to the faces `faces` of `mesh`.
fn winding_number(mesh: &Mesh, faces: &[usize], p: &Point3<f64>) -> f64 {
    let mut w = 0.0;
    for &f in faces {
        let [a, b, c] = mesh.faces[f];
        let (x, y, z) = (
            mesh.vertices[a] - p,
            mesh.vertices[b] - p,
            mesh.vertices[c] - p,
        );
        let (lx, ly, lz) = (x.norm(), y.norm(), z.norm());
        let num = x.dot(&y.cross(&z));
        let den = lx * ly * lz + x.dot(&y) * lz + y.dot(&z) * lx + z.dot(&x) * ly;
        w += 2.0 * num.atan2(den);
    }
    w / (4.0 * std::f64::consts::PI)
}

fn several_bodies(mesh: &Mesh, comp: &[usize], ncomp: usize) -> MeshError {
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); ncomp];
    for (f, &c) in comp.iter().enumerate() {
        members[c].push(f);
    }
    let boxes: Vec<(Point3<f64>, Point3<f64>)> = members
        .iter()
        .map(|m| {
            bbox_of(
                m.iter()
                    .flat_map(|&f| mesh.faces[f].iter().map(|&v| &mesh.vertices[v])),
            )
            .unwrap_or((Point3::origin(), Point3::origin()))
        })
        .collect();
    let overlap = |a: usize, b: usize| {
        let (la, ha) = boxes[a];
        let (lb, hb) = boxes[b];
        (0..3).all(|k| la[k] <= hb[k] && lb[k] <= ha[k])
    };
    // bounded work: at most 200 bodies are compared, and about 2·10⁷ point-triangle terms
    let mut budget: usize = 20_000_000;
    let compared = if ncomp <= 200 { ncomp } else { 0 };
    'pairs: for a in 0..compared {
        for b in 0..compared {
            if a == b || !overlap(a, b) {
                continue;
            }
            let cost = members[a].len() * 32;
            if cost > budget {
                break 'pairs;
            }
            budget -= cost;
            let verts: BTreeSet<usize> = members[b]
                .iter()
                .flat_map(|&f| mesh.faces[f].iter().copied())
                .collect();
            let verts: Vec<usize> = verts.into_iter().collect();
            let step = verts.len().div_ceil(32).max(1);
            for &v in verts.iter().step_by(step) {
                let p = mesh.vertices[v];
                if winding_number(mesh, &members[a], &p).abs() > 0.5 {
                    return MeshError::OverlappingBodies {
                        count: ncomp,
                        at: p,
                    };
                }
            }
        }
    }
    let mut bodies: Vec<BodyInfo> = members
        .iter()
        .zip(&boxes)
        .map(|(m, (lo, hi))| BodyInfo {
            triangles: m.len(),
            area: m.iter().map(|&f| 0.5 * mesh.face_cross(f).norm()).sum(),
            min: *lo,
            max: *hi,
        })
        .collect();
    bodies.sort_by(|a, b| b.area.total_cmp(&a.area));
    MeshError::MultipleBodies { bodies }
}

/// Removes unused vertices, keeping the order of the rest.
fn compact(mesh: &mut Mesh) {
    let mut used = vec![usize::MAX; mesh.vertices.len()];
    for f in &mesh.faces {
        for &v in f {
            used[v] = 0;
        }
    }
    let mut verts = Vec::with_capacity(mesh.vertices.len());
    for (i, u) in used.iter_mut().enumerate() {
        if *u == 0 {
            *u = verts.len();
            verts.push(mesh.vertices[i]);
        }
    }
    for f in &mut mesh.faces {
        for v in f.iter_mut() {
            *v = used[*v];
        }
    }
    mesh.vertices = verts;
}

/// Bodies with less than this fraction of the largest body's area are dropped as debris.
const DEBRIS_FRACTION: f64 = 0.02;

/// An end face with the faces it is made of.
struct FoundEnd {
    face: EndFace,
    faces: Vec<usize>,
}

/// Dihedral angle above which an edge is sharp, degrees.
const SHARP_DEG: f64 = 30.0;
/// Smallest dihedral angle along the whole rim of an end face found among planar strips of a
/// coarse wall, degrees (an end face cut obliquely by up to 45° still qualifies).
const RIM_DEG: f64 = 45.0;
/// Largest deviation of a face normal from a planar region's normal, degrees.
const PLANAR_DEG: f64 = 0.5;

fn find_end_faces(mesh: &Mesh, adj: &Adjacency, diag: f64) -> Result<[FoundEnd; 2], MeshError> {
    let n = mesh.faces.len();
    let cross: Vec<Vector3<f64>> = (0..n).map(|f| mesh.face_cross(f)).collect();
    let unit: Vec<Vector3<f64>> = cross
        .iter()
        .map(|c| c.try_normalize(0.0).unwrap_or_else(Vector3::zeros))
        .collect();
    let cos_sharp = SHARP_DEG.to_radians().cos();
    let mut region = vec![usize::MAX; n];
    let mut regions: Vec<Vec<usize>> = Vec::new();
    for s in 0..n {
        if region[s] != usize::MAX {
            continue;
        }
        let r = regions.len();
        region[s] = r;
        let mut members = vec![s];
        let mut q = VecDeque::from([s]);
        while let Some(f) = q.pop_front() {
            for g in adj[f].iter().flatten() {
                if region[*g] == usize::MAX && unit[f].dot(&unit[*g]) >= cos_sharp {
                    region[*g] = r;
                    members.push(*g);
                    q.push_back(*g);
                }
            }
        }
        members.sort_unstable();
        regions.push(members);
    }
    let cos_planar = PLANAR_DEG.to_radians().cos();
    let plane_tol = 1e-4 * diag;
    let mut planar = vec![false; regions.len()];
    let mut normals = vec![Vector3::zeros(); regions.len()];
    for (r, members) in regions.iter().enumerate() {
        let sum: Vector3<f64> = members.iter().map(|&f| cross[f]).sum();
        let area: f64 = members.iter().map(|&f| cross[f].norm()).sum();
        let Some(nrm) = sum.try_normalize(0.0) else {
            continue;
        };
        if sum.norm() < 0.999 * area {
            continue;
        }
        let o = mesh.vertices[mesh.faces[members[0]][0]];
        let ok = members.iter().all(|&f| {
            (cross[f].norm() < 1e-9 * diag * diag || unit[f].dot(&nrm) >= cos_planar)
                && mesh.faces[f]
                    .iter()
                    .all(|&v| (mesh.vertices[v] - o).dot(&nrm).abs() <= plane_tol)
        });
        planar[r] = ok;
        normals[r] = nrm;
    }
    // neighbouring regions of each region
    let mut nbrs: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); regions.len()];
    for f in 0..n {
        for g in adj[f].iter().flatten() {
            if region[f] != region[*g] {
                nbrs[region[f]].insert(region[*g]);
            }
        }
    }
    let total_area: f64 = cross.iter().map(|c| 0.5 * c.norm()).sum();
    let region_area = |r: usize| -> f64 { regions[r].iter().map(|&f| 0.5 * cross[f].norm()).sum() };
    let nplanar = planar.iter().filter(|p| **p).count();
    // planar regions between curved walls (ignoring specks: collapsed triangles, tiny flats)
    let min_area = (1e-3 * diag).powi(2);
    let between: Vec<usize> = (0..regions.len())
        .filter(|&r| {
            planar[r]
                && region_area(r) >= min_area
                && !nbrs[r].is_empty()
                && nbrs[r].iter().all(|&o| !planar[o])
        })
        .collect();
    // ... whose every boundary loop runs along one single smooth wall region
    let mut loops_of: BTreeMap<usize, Vec<RegionLoop>> = between
        .iter()
        .map(|&r| (r, region_loops(mesh, adj, &regions[r], &region)))
        .collect();
    let tubular: Vec<usize> = between
        .iter()
        .copied()
        .filter(|r| loops_of[r].iter().all(|(_, nb)| nb.len() == 1))
        .collect();
    let biggest = tubular.iter().map(|&r| region_area(r)).fold(0.0, f64::max);
    let mut ends: Vec<usize> = tubular
        .iter()
        .copied()
        .filter(|&r| region_area(r) >= 0.01 * biggest)
        .collect();
    if ends.len() < 2 {
        // A coarse mesh of a curved wall (OpenSCAD's default makes a Ø4 bore a hexagon) has
        // facet edges sharper than SHARP_DEG, so the wall falls apart into planar strips and
        // the end faces border planar regions. Then take as end faces the planar regions that
        // border a curved region, whose whole rim is sharp (≥ RIM_DEG: a strip's long edges
        // are the facet turning, an end face meets the wall near 90°) and that are compact
        // (a strip along the pipe is slender).
        let mut rim_min = vec![180.0f64; regions.len()];
        for f in 0..n {
            for g in adj[f].iter().flatten() {
                if region[f] != region[*g] {
                    let d = unit[f].dot(&unit[*g]).clamp(-1.0, 1.0).acos().to_degrees();
                    rim_min[region[f]] = rim_min[region[f]].min(d);
                }
            }
        }
        let coarse: Vec<usize> = (0..regions.len())
            .filter(|&r| {
                planar[r]
                    && region_area(r) >= min_area
                    && nbrs[r].iter().any(|&o| !planar[o])
                    && rim_min[r] >= RIM_DEG
                    && section_aspect(mesh, &regions[r], &face_centre(mesh, &regions[r]))
                        <= MAX_ASPECT
            })
            .collect();
        let biggest = coarse.iter().map(|&r| region_area(r)).fold(0.0, f64::max);
        let coarse: Vec<usize> = coarse
            .into_iter()
            .filter(|&r| region_area(r) >= 0.01 * biggest)
            .collect();
        // only a clean pair: anything else keeps the strict rule's diagnosis
        if coarse.len() == 2 {
            for &r in &coarse {
                loops_of
                    .entry(r)
                    .or_insert_with(|| region_loops(mesh, adj, &regions[r], &region));
            }
            ends = coarse;
        }
    }
    if ends.len() != 2 {
        let describe = |list: &[usize]| {
            let mut s = String::new();
            for &r in list.iter().take(6) {
                let a = region_area(r);
                s.push_str(&format!(
                    "; area {:.1} mm² ({:.2} % of the surface) around {}",
                    a,
                    100.0 * a / total_area,
                    fmt_p(&face_centre(mesh, &regions[r]))
                ));
            }
            if list.len() > 6 {
                s.push_str(&format!("; and {} more", list.len() - 6));
            }
            s
        };
        let found = if nplanar == 0 {
            format!(
                "the surface has {} smooth region(s) and none is planar (a ring, sphere or \
                 free-form body?)",
                regions.len()
            )
        } else if between.is_empty() {
            let curved = regions.len() - nplanar;
            // a few flat faces (a block, perhaps with rounded edges); many: a faceted body
            let blocky = nplanar <= 12;
            format!(
                "{nplanar} planar region(s), but each borders another planar region and none \
                 lies between curved walls{}",
                if blocky {
                    " (a box or block?)".to_string()
                } else {
                    format!(
                        ": the surface is faceted ({nplanar} planar facets meeting at edges \
                         sharper than {SHARP_DEG:.0}°{}) and has no flat end face (a closed \
                         vessel, or a pipe whose ends are not cut flat?)",
                        if curved > 0 {
                            format!(", and {curved} curved region(s)")
                        } else {
                            String::new()
                        }
                    )
                }
            )
        } else if ends.is_empty() {
            format!(
                "{} planar region(s) lie between curved walls, but along their outline the wall \
                 is split by sharp edges (a wing, a crescent or a prism, not a pipe){}",
                between.len(),
                describe(&between)
            )
        } else if ends.len() == 1 {
            format!(
                "only 1 planar end face (a closed-off tube, a cup or a dome?){}",
                describe(&ends)
            )
        } else if let Some(stations) = coaxial_stack(mesh, &regions, &normals, &ends, diag) {
            return Err(MeshError::SectionSteps {
                faces: ends.len(),
                stations,
                found: describe(&ends),
            });
        } else {
            return Err(MeshError::Branch {
                ends: ends.len(),
                found: describe(&ends),
            });
        };
        return Err(MeshError::NoEndFaces { found });
    }
    let mk = |r: usize| -> FoundEnd {
        let members = &regions[r];
        let nrm = Unit::new_normalize(normals[r]);
        let mut area = 0.0;
        let mut acc = Vector3::zeros();
        for &f in members {
            let a = 0.5 * cross[f].norm();
            let [p, q, s] = mesh.faces[f];
            let c =
                (mesh.vertices[p].coords + mesh.vertices[q].coords + mesh.vertices[s].coords) / 3.0;
            acc += a * c;
            area += a;
        }
        let centre = Point3::from(acc / area);
        let mut loops: Vec<Vec<Point3<f64>>> = loops_of[&r]
            .iter()
            .map(|(l, _)| l.iter().map(|&v| mesh.vertices[v]).collect())
            .collect();
        let sa = |l: &Vec<Point3<f64>>| {
            let o = l[0];
            let mut s = Vector3::zeros();
            for i in 1..l.len().saturating_sub(1) {
                s += (l[i] - o).cross(&(l[i + 1] - o));
            }
            0.5 * s.dot(&nrm)
        };
        let outer_i = (0..loops.len())
            .max_by(|&a, &b| sa(&loops[a]).total_cmp(&sa(&loops[b])).then(b.cmp(&a)))
            .unwrap_or(0);
        let outer = if loops.is_empty() {
            Vec::new()
        } else {
            loops.remove(outer_i)
        };
        FoundEnd {
            face: EndFace {
                centre,
                normal: nrm,
                outer,
                holes: loops,
                area,
            },
            faces: members.clone(),
        }
    };
    let found = [mk(ends[0]), mk(ends[1])];
    let aspect: Vec<f64> = found
        .iter()
        .map(|e| section_aspect(mesh, &e.faces, &e.face.centre))
        .collect();
    if aspect.iter().any(|&a| a > MAX_ASPECT) {
        return Err(MeshError::NoEndFaces {
            found: format!(
                "the two planar faces between smooth walls are slender slivers (aspect ratios \
                 {:.1}:1 and {:.1}:1, a pipe's section is at most {MAX_ASPECT}:1): a wing, a \
                 blade or a flat bar, not a pipe",
                aspect[0], aspect[1]
            ),
        });
    }
    Ok(found)
}

/// When the planar regions `ends` are all parallel (within 1°) and their centres lie on one line
/// along their normal (within 1e-3 × the diagonal), the positions of their centres along that
/// axis, as text (from the lowest); `None` otherwise (a branch: its end faces point apart).
fn coaxial_stack(
    mesh: &Mesh,
    regions: &[Vec<usize>],
    normals: &[Vector3<f64>],
    ends: &[usize],
    diag: f64,
) -> Option<String> {
    let &first = ends.first()?;
    let axis = normals[first].try_normalize(1e-300)?;
    let cos_par = 1f64.to_radians().cos();
    if ends.iter().any(|&r| {
        normals[r]
            .try_normalize(1e-300)
            .is_none_or(|n| n.dot(&axis).abs() < cos_par)
    }) {
        return None;
    }
    let c0 = face_centre(mesh, &regions[first]);
    let mut along = Vec::with_capacity(ends.len());
    for &r in ends {
        let d = face_centre(mesh, &regions[r]) - c0;
        let h = d.dot(&axis);
        if (d - axis * h).norm() > 1e-3 * diag {
            return None;
        }
        along.push(h);
    }
    along.sort_by(f64::total_cmp);
    let lo = along[0];
    Some(format!(
        "at {} mm along it",
        along
            .iter()
            .map(|h| format!("{:.1}", h - lo))
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

/// Largest ratio of the principal radii of gyration of an end face accepted as a pipe section.
const MAX_ASPECT: f64 = 5.0;

/// Ratio of the largest to the second principal radius of gyration of a planar face set.
fn section_aspect(mesh: &Mesh, faces: &[usize], centre: &Point3<f64>) -> f64 {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for &f in faces {
        let [a, b, c] = mesh.faces[f].map(|v| mesh.vertices[v] - centre);
        let area = 0.5 * (b - a).cross(&(c - a)).norm();
        let s = a + b + c;
        m += (area / 12.0)
            * (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose());
    }
    // bounded iterations: never loops forever, even on non-finite input
    let Some(eig) = nalgebra::SymmetricEigen::try_new(m, 1e-14, 1000) else {
        return f64::INFINITY;
    };
    let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    ev.sort_by(|x, y| y.total_cmp(x));
    if ev[1].is_nan() || ev[1] <= 0.0 {
        return f64::INFINITY;
    }
    (ev[0] / ev[1]).sqrt()
}

/// A boundary loop of a region (vertex indices) and the regions met across its edges.
type RegionLoop = (Vec<usize>, BTreeSet<usize>);

/// Boundary loops of a region (vertex indices, in face direction: outer counter-clockwise,
/// holes clockwise seen from outside) with the regions met across each loop's edges.
fn region_loops(
    mesh: &Mesh,
    adj: &Adjacency,
    members: &[usize],
    region: &[usize],
) -> Vec<RegionLoop> {
    let me = region[members[0]];
    let mut next: BTreeMap<usize, Vec<(usize, usize)>> = BTreeMap::new();
    for &f in members {
        for (k, n) in adj[f].iter().enumerate() {
            let other = n.map_or(usize::MAX, |g| region[g]);
            if other != me {
                let (a, b) = (mesh.faces[f][k], mesh.faces[f][(k + 1) % 3]);
                next.entry(a).or_default().push((b, other));
            }
        }
    }
    let mut loops = Vec::new();
    let starts: Vec<usize> = next.keys().copied().collect();
    for start in starts {
        while next.get(&start).is_some_and(|l| !l.is_empty()) {
            let mut lp = vec![start];
            let mut nb = BTreeSet::new();
            let mut cur = start;
            while let Some((nx, o)) = next.get_mut(&cur).and_then(|l| l.pop()) {
                nb.insert(o);
                if nx == start {
                    break;
                }
                lp.push(nx);
                cur = nx;
            }
            loops.push((lp, nb));
        }
    }
    loops
}

/// The rigid motion taking the file frame to the part frame (see module docs, step 12).
fn placement(base: &EndFace, top: &EndFace, diag: f64) -> Isometry3<f64> {
    let down = -Vector3::z();
    let r1 = UnitQuaternion::rotation_between(&base.normal, &down).unwrap_or_else(|| {
        // antiparallel: the normal is +Z, turn half a turn about X
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let stage1 = Isometry3::from_parts(Translation3::from(-(r1 * base.centre.coords)), r1);
    let t = stage1 * top.centre;
    let off = (t.x * t.x + t.y * t.y).sqrt();
    let angle = if off > 1e-5 * diag {
        -t.y.atan2(t.x)
    } else {
        // principal axis of the base outline (vertices weighted by their adjacent edge lengths)
        let l: Vec<Point3<f64>> = base.outer.iter().map(|p| stage1 * p).collect();
        let m = l.len();
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        let mut w = vec![0.0; m];
        for i in 0..m {
            let e = (l[(i + 1) % m] - l[i]).norm();
            w[i] += 0.5 * e;
            w[(i + 1) % m] += 0.5 * e;
        }
        for (p, wi) in l.iter().zip(&w) {
            sxx += wi * p.x * p.x;
            syy += wi * p.y * p.y;
            sxy += wi * p.x * p.y;
        }
        let aniso = ((sxx - syy).powi(2) + 4.0 * sxy * sxy).sqrt();
        if aniso > 1e-3 * (sxx + syy) {
            let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
            let (c, s) = (theta.cos(), theta.sin());
            let third: f64 = l
                .iter()
                .zip(&w)
                .map(|(p, wi)| wi * (p.x * c + p.y * s).powi(3))
                .sum();
            let scale = (sxx + syy).powf(1.5).max(f64::MIN_POSITIVE);
            if third < -1e-6 * scale {
                -(theta + std::f64::consts::PI)
            } else {
                -theta
            }
        } else {
            first_harmonic_phase(&l, &w)
        }
    };
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle);
    let rot = rz * r1;
    Isometry3::from_parts(Translation3::from(-(rot * base.centre.coords)), rot)
}

/// For an outline with no principal axis (a circle, a regular polygon): minus the phase of
/// its lowest significant angular harmonic k ≥ 3 divided by k, so a peak of that harmonic (a
/// vertex of a regular polygon) lies on +X. The k such turns give the same placed outline when
/// the outline has k-fold symmetry, which is when no lower harmonic shows. 0 when no harmonic
/// stands out (a finely tessellated circle, whose phase does not matter).
fn first_harmonic_phase(l: &[Point3<f64>], w: &[f64]) -> f64 {
    let polar: Vec<(f64, f64)> = l
        .iter()
        .zip(w)
        .map(|(p, wi)| (wi * (p.x * p.x + p.y * p.y).sqrt(), p.y.atan2(p.x)))
        .collect();
    let total: f64 = polar.iter().map(|q| q.0).sum();
    if total <= 0.0 {
        return 0.0;
    }
    for k in 3..=l.len().min(360) {
        let kf = k as f64;
        let (mut re, mut im) = (0.0, 0.0);
        for &(wr, phi) in &polar {
            re += wr * (kf * phi).cos();
            im += wr * (kf * phi).sin();
        }
        if (re * re + im * im).sqrt() > 1e-3 * total {
            return -im.atan2(re) / kf;
        }
    }
    0.0
}

/// The box `o + [0,sx]×[0,sy]×[0,sz]`, closed and outward: the one test solid of the mesh,
/// section and check tests.
#[cfg(test)]
pub(crate) fn test_box(o: Vector3<f64>, size: Vector3<f64>) -> Mesh {
    let v = |x: f64, y: f64, z: f64| Point3::from(o + size.component_mul(&Vector3::new(x, y, z)));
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

pub(crate) mod query;
pub mod section;
pub mod section_index;
pub use section::{plane_section, SectionLoop};
pub use section_index::SectionIndex;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stl::Triangle;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn tri(a: Point3<f64>, b: Point3<f64>, c: Point3<f64>) -> Triangle {
        Triangle {
            vertices: [a, b, c],
        }
    }

    /// A tube swept along `centre(s)`, s ∈ [0, 1], with frame (u, v, t), u × v = t; outer radius
    /// `ro`, bore `ri` (0 = solid bar), `nseg` around, `nsl` along. Outward triangle soup.
    fn sweep(
        frame: &dyn Fn(f64) -> (Point3<f64>, Vector3<f64>, Vector3<f64>),
        ro: f64,
        ri: f64,
        nseg: usize,
        nsl: usize,
    ) -> Vec<Triangle> {
        let ring = |i: usize, r: f64| -> Vec<Point3<f64>> {
            let (c, u, v) = frame(i as f64 / nsl as f64);
            (0..nseg)
                .map(|j| {
                    let phi = 2.0 * PI * j as f64 / nseg as f64;
                    c + r * (phi.cos() * u + phi.sin() * v)
                })
                .collect()
        };
        let mut out = Vec::new();
        for i in 0..nsl {
            let (p0, p1) = (ring(i, ro), ring(i + 1, ro));
            for j in 0..nseg {
                let k = (j + 1) % nseg;
                out.push(tri(p0[j], p0[k], p1[k]));
                out.push(tri(p0[j], p1[k], p1[j]));
                if ri > 0.0 {
                    let (q0, q1) = (ring(i, ri), ring(i + 1, ri));
                    out.push(tri(q0[j], q1[k], q0[k]));
                    out.push(tri(q0[j], q1[j], q1[k]));
                }
            }
        }
        for (i, top) in [(0, false), (nsl, true)] {
            let p = ring(i, ro);
            let c = frame(i as f64 / nsl as f64).0;
            for j in 0..nseg {
                let k = (j + 1) % nseg;
                let mut t = if ri > 0.0 {
                    let q = ring(i, ri);
                    vec![[p[j], p[k], q[j]], [q[j], p[k], q[k]]]
                } else {
                    vec![[c, p[j], p[k]]]
                };
                for t in &mut t {
                    if !top {
                        t.swap(1, 2);
                    }
                    out.push(tri(t[0], t[1], t[2]));
                }
            }
        }
        out
    }

    /// Straight tube along +Z from z = 0 to `len`.
    fn straight(len: f64, ro: f64, ri: f64) -> Vec<Triangle> {
        let f = move |s: f64| (Point3::new(0.0, 0.0, s * len), Vector3::x(), Vector3::y());
        sweep(&f, ro, ri, 24, 4)
    }

    /// Tube bent by `angle_rad` with bend radius `rb` in the XZ plane, starting at the origin
    /// going +Z and turning towards +X.
    fn bent(rb: f64, angle_rad: f64, ro: f64, ri: f64) -> Vec<Triangle> {
        let f = move |s: f64| {
            let a = s * angle_rad;
            (
                Point3::new(rb * (1.0 - a.cos()), 0.0, rb * a.sin()),
                Vector3::new(a.cos(), 0.0, -a.sin()),
                Vector3::y(),
            )
        };
        sweep(&f, ro, ri, 24, 12)
    }

    fn cube(o: Vector3<f64>, s: f64) -> Vec<Triangle> {
        let m = super::test_box(o, Vector3::repeat(s));
        m.faces
            .iter()
            .map(|f| tri(m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]))
            .collect()
    }

    fn moved(t: &[Triangle], iso: &Isometry3<f64>) -> Vec<Triangle> {
        t.iter()
            .map(|t| Triangle {
                vertices: t.vertices.map(|p| iso * p),
            })
            .collect()
    }

    fn ok(t: &[Triangle]) -> Part {
        prepare(t, &PrepareOptions::default()).unwrap()
    }

    /// Exact area of the 24-gon annulus.
    fn annulus(ro: f64, ri: f64) -> f64 {
        let n = 24.0;
        0.5 * n * (2.0 * PI / n).sin() * (ro * ro - ri * ri)
    }

    #[test]
    fn straight_tube_end_faces_and_frame() {
        let t = straight(40.0, 10.0, 8.0);
        let iso = Isometry3::new(Vector3::new(5.0, -3.0, 7.0), Vector3::new(0.3, -1.1, 0.4));
        let p = ok(&moved(&t, &iso));
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        assert!(p.is_hollow());
        assert_eq!(p.mesh.vertices.len(), 2 * 24 * 5);
        assert_eq!(p.mesh.faces.len(), t.len());
        assert_relative_eq!(p.bottom.centre, Point3::origin(), epsilon = 1e-9);
        assert_relative_eq!(p.bottom.normal.into_inner(), -Vector3::z(), epsilon = 1e-9);
        assert_relative_eq!(p.top.centre, Point3::new(0.0, 0.0, 40.0), epsilon = 1e-9);
        assert_relative_eq!(p.top.normal.into_inner(), Vector3::z(), epsilon = 1e-9);
        for e in [&p.bottom, &p.top] {
            assert_relative_eq!(e.area, annulus(10.0, 8.0), epsilon = 1e-9);
            assert_eq!(e.outer.len(), 24);
            assert_eq!(e.holes.len(), 1);
            assert_eq!(e.holes[0].len(), 24);
            let lp = |l: &Vec<Point3<f64>>| SectionLoop {
                points: l.clone(),
                closed: true,
            };
            // outer counter-clockwise, bore clockwise, seen from outside
            assert_relative_eq!(
                lp(&e.outer).signed_area(&e.normal),
                annulus(10.0, 0.0),
                epsilon = 1e-9
            );
            assert_relative_eq!(
                lp(&e.holes[0]).signed_area(&e.normal),
                -annulus(8.0, 0.0),
                epsilon = 1e-9
            );
        }
        let (lo, hi) = p.bbox();
        assert_relative_eq!(lo.z, 0.0, epsilon = 1e-9);
        assert_relative_eq!(hi.z, 40.0, epsilon = 1e-9);
        let [b, tp] = p.end_face_faces();
        assert_eq!((b.len(), tp.len()), (48, 48));
        for &f in b {
            for &v in &p.mesh.faces[f] {
                assert!(p.mesh.vertices[v].z.abs() < 1e-9);
            }
        }
        // to_part maps the file's vertices onto the part's
        let back = p.to_part * (iso * t[0].vertices[0]);
        assert!(p.mesh.vertices.iter().any(|v| (v - back).norm() < 1e-9));
        // solid bar: not hollow
        let bar = ok(&straight(30.0, 5.0, 0.0));
        assert!(!bar.is_hollow());
        assert_relative_eq!(bar.bottom.area, annulus(5.0, 0.0), epsilon = 1e-9);
    }

    #[test]
    fn base_choice_and_scale() {
        // flipped upside down: the lowest end in file Z is the former top
        let t = moved(
            &straight(40.0, 10.0, 8.0),
            &Isometry3::new(Vector3::zeros(), Vector3::new(PI, 0.0, 0.0)),
        );
        let p = ok(&t);
        let inv = p.to_part.inverse();
        assert_relative_eq!((inv * p.bottom.centre).z, -40.0, epsilon = 1e-9);
        let opts = PrepareOptions {
            base: BaseEnd::Other,
            scale: Some(2.0),
        };
        let q = prepare(&t, &opts).unwrap();
        assert_relative_eq!(
            (q.to_part.inverse() * q.bottom.centre).z,
            0.0,
            epsilon = 1e-9
        );
        assert_relative_eq!(q.top.centre.z, 80.0, epsilon = 1e-9);
        assert_relative_eq!(q.bottom.area, 4.0 * annulus(10.0, 8.0), epsilon = 1e-8);
        for s in [0.0, -1.0, f64::NAN] {
            let o = PrepareOptions {
                scale: Some(s),
                ..Default::default()
            };
            assert!(matches!(prepare(&t, &o), Err(MeshError::BadScale(_))));
        }
        assert!(matches!(
            prepare(&[], &PrepareOptions::default()),
            Err(MeshError::Empty)
        ));
    }

    #[test]
    fn bent_tube_is_placed_canonically() {
        let t = bent(30.0, PI / 2.0, 6.0, 4.0);
        let p = ok(&t);
        // top end centre at (30, 0, 30) from the base centre, normal +X; in the part frame it
        // lies in the +X half of the XZ plane
        assert_relative_eq!(p.top.centre, Point3::new(30.0, 0.0, 30.0), epsilon = 1e-9);
        assert_relative_eq!(p.top.normal.into_inner(), Vector3::x(), epsilon = 1e-9);
        // the same from a rotated and translated copy, base chosen the other way round
        let iso = Isometry3::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(2.0, 0.5, -0.7));
        let q = prepare(
            &moved(&t, &iso),
            &PrepareOptions {
                base: if (iso * Point3::new(30.0, 0.0, 30.0)).z < 3.0 {
                    BaseEnd::Other
                } else {
                    BaseEnd::Lowest
                },
                scale: None,
            },
        )
        .unwrap();
        assert_relative_eq!(q.top.centre, Point3::new(30.0, 0.0, 30.0), epsilon = 1e-9);
    }

    proptest! {
        #![proptest_config(crate::proptest_config(24))]
        #[test]
        fn straight_polygon_tube_placement_ignores_file_orientation(
            ax in -PI..PI, ay in -PI..PI, az in -PI..PI, sides in 13usize..40,
        ) {
            // a straight tube of regular `sides`-gons (13 or more, so the wall is smooth across
            // its facet edges and the ends are found): no top-centre offset and no principal
            // axis, so the turn about Z comes from the outline's harmonic; the placed vertex set
            // must not depend on the file's orientation
            let f = move |s: f64| (Point3::new(0.0, 0.0, s * 30.0), Vector3::x(), Vector3::y());
            let t = sweep(&f, 9.0, 6.0, sides, 3);
            let reference = ok(&t);
            let iso = Isometry3::new(Vector3::new(3.0, -7.0, 11.0), Vector3::new(ax, ay, az));
            let tm = moved(&t, &iso);
            let base = if (iso * Point3::origin()).z <= (iso * Point3::new(0.0, 0.0, 30.0)).z {
                BaseEnd::Lowest
            } else {
                BaseEnd::Other
            };
            let p = prepare(&tm, &PrepareOptions { base, scale: None }).unwrap();
            let key = |v: &Point3<f64>| [v.x, v.y, v.z].map(|c| (c * 1e5).round() as i64);
            let mut a: Vec<_> = p.mesh.vertices.iter().map(key).collect();
            let mut b: Vec<_> = reference.mesh.vertices.iter().map(key).collect();
            a.sort();
            b.sort();
            for (x, y) in a.iter().zip(&b) {
                for k in 0..3 {
                    prop_assert!((x[k] - y[k]).abs() <= 1, "{:?} vs {:?}", x, y);
                }
            }
        }

        #[test]
        fn placement_ignores_file_orientation(
            ax in -PI..PI, ay in -PI..PI, az in -PI..PI,
            tx in -100.0..100.0f64, ty in -100.0..100.0f64, tz in -100.0..100.0f64,
        ) {
            let t = bent(25.0, 1.2, 5.0, 3.5);
            let reference = ok(&t);
            let iso = Isometry3::new(Vector3::new(tx, ty, tz), Vector3::new(ax, ay, az));
            let tm = moved(&t, &iso);
            // pick the same physical end as base
            let base_z = (iso * Point3::origin()).z;
            let top_z = (iso * Point3::new(25.0 * (1.0 - 1.2f64.cos()), 0.0, 25.0 * 1.2f64.sin())).z;
            let base = if base_z <= top_z { BaseEnd::Lowest } else { BaseEnd::Other };
            let p = prepare(&tm, &PrepareOptions { base, scale: None }).unwrap();
            prop_assert_eq!(p.mesh.vertices.len(), reference.mesh.vertices.len());
            let mut a: Vec<_> = p.mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
            let mut b: Vec<_> = reference.mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
            // same vertex order (file order is kept) ...
            for (x, y) in a.iter().zip(&b) {
                for k in 0..3 {
                    prop_assert!((x[k] - y[k]).abs() < 1e-6, "{:?} vs {:?} top {} vs {}", x, y, p.top.centre, reference.top.centre);
                }
            }
            // ... and the same sets after sorting
            let key = |p: &[f64; 3]| p.map(|c| (c * 1e6).round() as i64);
            a.sort_by_key(key);
            b.sort_by_key(key);
            for (x, y) in a.iter().zip(&b) {
                for k in 0..3 {
                    prop_assert!((x[k] - y[k]).abs() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn weld_with_jitter() {
        let t = straight(40.0, 10.0, 8.0);
        // jitter every corner by up to ~2e-8 mm (the diagonal is ~49 mm: tolerance 4.9e-5)
        let mut seed = 12345u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 4e-8
        };
        let j: Vec<Triangle> = t
            .iter()
            .map(|t| Triangle {
                vertices: t.vertices.map(|p| p + Vector3::new(rnd(), rnd(), rnd())),
            })
            .collect();
        let p = ok(&j);
        assert_eq!(p.mesh.vertices.len(), 2 * 24 * 5);
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        assert_relative_eq!(p.top.centre.z, 40.0, epsilon = 1e-6);
    }

    #[test]
    fn degenerate_triangles_dropped_and_t_junction_split() {
        let mut t = straight(40.0, 10.0, 8.0);
        let n = t.len();
        // a needle (two equal corners)
        let a = t[0].vertices[0];
        t.push(tri(a, a, t[0].vertices[1]));
        // replace face 0 (a, b, c) by two halves at the midpoint m of a-b plus the collapsed
        // triangle (a, b, m): the neighbour across a-b must be split at m
        let [a, b, c] = t[0].vertices;
        let m = nalgebra::center(&a, &b);
        t[0] = tri(a, m, c);
        t.push(tri(m, b, c));
        t.push(tri(a, b, m));
        let p = ok(&t);
        assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
        assert!(p.warnings[0].contains("dropped 2 degenerate"));
        assert!(p.warnings[0].contains("1 neighbouring face(s) split"));
        assert_eq!(p.mesh.faces.len(), n + 2);
        assert_eq!(p.mesh.vertices.len(), 2 * 24 * 5 + 1);
        assert_relative_eq!(
            p.mesh.signed_volume(),
            annulus(10.0, 8.0) * 40.0,
            epsilon = 1e-6
        );
    }

    #[test]
    fn duplicates_removed() {
        let mut t = straight(40.0, 10.0, 8.0);
        t.push(t[5]);
        t.push(t[7]);
        let p = ok(&t);
        assert_eq!(p.warnings, vec!["removed 2 duplicate face(s)".to_string()]);
        assert_eq!(p.mesh.faces.len(), t.len() - 2);
    }

    #[test]
    fn flipped_faces_repaired() {
        let t = straight(40.0, 10.0, 8.0);
        let reference = ok(&t);
        let mut f = t.clone();
        for i in [3, 10, 50, 51, 200] {
            f[i].vertices.swap(1, 2);
        }
        let p = ok(&f);
        assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
        assert!(p.warnings[0].starts_with("5 face(s) had a winding"));
        assert_eq!(p.mesh.faces.len(), reference.mesh.faces.len());
        for (f, g) in p.mesh.faces.iter().zip(&reference.mesh.faces) {
            let pf = f.map(|v| p.mesh.vertices[v]);
            let pg = g.map(|v| reference.mesh.vertices[v]);
            assert!((0..3).any(|r| (0..3).all(|k| pf[(k + r) % 3] == pg[k])));
        }
        assert_relative_eq!(
            p.mesh.signed_volume(),
            reference.mesh.signed_volume(),
            epsilon = 1e-9
        );
    }

    #[test]
    fn inward_normals_flipped() {
        let t = straight(40.0, 10.0, 8.0);
        let reference = ok(&t);
        let inv: Vec<Triangle> = t
            .iter()
            .map(|t| tri(t.vertices[0], t.vertices[2], t.vertices[1]))
            .collect();
        let p = ok(&inv);
        assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
        assert!(p.warnings[0].contains("inwards"));
        assert!(p.mesh.signed_volume() > 0.0);
        assert_relative_eq!(
            p.mesh.signed_volume(),
            reference.mesh.signed_volume(),
            epsilon = 1e-9
        );
        assert_relative_eq!(p.top.centre, reference.top.centre, epsilon = 1e-9);
    }

    #[test]
    fn small_hole_closed_large_hole_refused() {
        let t = straight(40.0, 10.0, 8.0);
        let reference = ok(&t);
        // one wall triangle missing: a 3-edge hole, closed by one triangle
        let mut h = t.clone();
        h.remove(1);
        let p = ok(&h);
        assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
        assert!(p.warnings[0].starts_with("closed 1 small hole"));
        assert_eq!(p.mesh.faces.len(), t.len());
        assert_relative_eq!(
            p.mesh.signed_volume(),
            reference.mesh.signed_volume(),
            epsilon = 1e-9
        );
        // one wall quad missing (two triangles, 4 edges, perimeter 25 mm on a 49 mm model):
        // flat, so the fan restores the wall exactly
        let quad = |j: usize| 4 * (24 + j); // outer quad (slice 1, segment j): 2 triangles
        let h: Vec<Triangle> = (0..t.len())
            .filter(|&f| f != quad(3) && f != quad(3) + 1)
            .map(|f| t[f])
            .collect();
        let p = ok(&h);
        assert!(
            p.warnings[0].starts_with("closed 1 small hole"),
            "{:?}",
            p.warnings
        );
        assert_relative_eq!(
            p.mesh.signed_volume(),
            reference.mesh.signed_volume(),
            epsilon = 1e-9
        );
        // two neighbouring quads missing: 6 edges, bent by 15° across the facet edge between
        // them, so a fan would not restore the wall: refused, although it has only 6 edges
        let h: Vec<Triangle> = (0..t.len())
            .filter(|&f| ![quad(3), quad(3) + 1, quad(4), quad(4) + 1].contains(&f))
            .map(|f| t[f])
            .collect();
        match prepare(&h, &PrepareOptions::default()) {
            Err(MeshError::LargeHoles {
                count: 1, edges: 6, ..
            }) => {}
            other => panic!("{other:?}"),
        }
        // a whole end cap missing: a hole with perimeter of 2 × 24 edges
        let cap_start = t.len() - 48;
        let open: Vec<Triangle> = t[..cap_start].to_vec();
        match prepare(&open, &PrepareOptions::default()) {
            Err(e @ MeshError::LargeHoles { count: 2, .. }) => {
                // the two loops of the open end (outer and bore), at z = 40
                let MeshError::LargeHoles { at, perimeter, .. } = &e else {
                    unreachable!()
                };
                assert_relative_eq!(at.z, 40.0, epsilon = 1e-9);
                assert_relative_eq!(
                    *perimeter,
                    24.0 * 2.0 * 10.0 * (PI / 24.0).sin(),
                    epsilon = 1e-9
                );
                assert!(e.to_string().contains("close it in your CAD tool"));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn non_manifold_refused() {
        let mut t = straight(40.0, 10.0, 8.0);
        let [a, b, _] = t[0].vertices;
        t.push(tri(a, b, Point3::new(30.0, 30.0, 30.0)));
        match prepare(&t, &PrepareOptions::default()) {
            Err(MeshError::NonManifold {
                edges: 1,
                faces: 3,
                at,
            }) => {
                assert_relative_eq!(at, nalgebra::center(&a, &b), epsilon = 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn debris_dropped_two_bodies_refused_overlap_refused() {
        let t = straight(40.0, 10.0, 8.0);
        let mut d = t.clone();
        d.extend(cube(Vector3::new(50.0, 0.0, 0.0), 1.0));
        let p = ok(&d);
        assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
        assert!(p.warnings[0].starts_with("dropped 1 small separate body (12 triangles"));
        assert_eq!(p.mesh.faces.len(), t.len());
        assert_eq!(p.mesh.vertices.len(), 2 * 24 * 5);
        // a second tube beside the first
        let mut two = t.clone();
        two.extend(moved(&t, &Isometry3::translation(30.0, 0.0, 0.0)));
        match prepare(&two, &PrepareOptions::default()) {
            Err(e @ MeshError::MultipleBodies { .. }) => {
                let MeshError::MultipleBodies { bodies } = &e else {
                    unreachable!()
                };
                assert_eq!(bodies.len(), 2);
                assert_eq!(bodies[0].triangles, t.len());
                let xs = [bodies[0].max.x, bodies[1].max.x];
                assert!(xs.iter().any(|x| (x - 40.0).abs() < 1e-9), "{xs:?}");
                assert!(e.to_string().contains("2 separate bodies"));
            }
            other => panic!("{other:?}"),
        }
        // a second tube crossing the first: never merged
        let mut over = t.clone();
        over.extend(moved(&t, &Isometry3::translation(5.0, 0.0, 10.0)));
        assert!(matches!(
            prepare(&over, &PrepareOptions::default()),
            Err(MeshError::OverlappingBodies { count: 2, .. })
        ));
    }

    #[test]
    fn not_pipes_refused() {
        let e = prepare(&cube(Vector3::zeros(), 10.0), &PrepareOptions::default()).unwrap_err();
        assert!(matches!(e, MeshError::NoEndFaces { .. }));
        assert!(e
            .to_string()
            .starts_with("no two planar end faces found: 6 planar region(s)"));
        // a closed ring (torus): no planar region at all
        let ring = |s: f64| {
            let a = 2.0 * PI * s;
            (
                Point3::new(20.0 * a.cos(), 20.0 * a.sin(), 0.0),
                Vector3::new(a.cos(), a.sin(), 0.0),
                Vector3::z(),
            )
        };
        let t = sweep(&ring, 5.0, 0.0, 24, 36);
        // drop the end caps and the closing ring (the sweep's last ring coincides with the first)
        let walls: Vec<Triangle> = t[..t.len() - 48].to_vec();
        let e = prepare(&walls, &PrepareOptions::default()).unwrap_err();
        assert!(e.to_string().contains("none is planar"), "{e}");
        // a flat blade: planar ends but a slender section
        let blade = |s: f64| {
            (
                Point3::new(0.0, 0.0, 40.0 * s),
                Vector3::x(),
                0.15 * Vector3::y(),
            )
        };
        let e = prepare(&sweep(&blade, 10.0, 0.0, 96, 4), &PrepareOptions::default()).unwrap_err();
        assert!(e.to_string().contains("slender"), "{e}");
        // all degenerate
        let p = Point3::new(1.0, 1.0, 1.0);
        assert!(matches!(
            prepare(&[tri(p, p, p)], &PrepareOptions::default()),
            Err(MeshError::AllDegenerate { count: 1 })
        ));
        assert!(matches!(
            prepare(
                &[tri(Point3::origin(), p, Point3::new(2.0, 2.0, 2.0))],
                &PrepareOptions::default()
            ),
            Err(MeshError::AllDegenerate { count: 1 })
        ));
    }

    /// Through a binary STL file (f32 rounding) at an awkward orientation and back.
    #[test]
    fn bent_tube_survives_f32_round_trip() {
        let t = bent(30.0, 1.3, 6.0, 4.5);
        let iso = Isometry3::new(
            Vector3::new(120.0, -40.0, 7.5),
            Vector3::new(0.7, 1.9, -0.4),
        );
        let soup: Vec<[Point3<f64>; 3]> = moved(&t, &iso).iter().map(|t| t.vertices).collect();
        let mut bytes = Vec::new();
        crate::stl::write_binary_stl(&mut bytes, "solid bent", &soup).unwrap();
        let d = crate::stl::read_stl(&bytes[..]).unwrap();
        assert_eq!(d.format, crate::stl::StlFormat::Binary);
        let base_low = iso.translation.vector.z
            <= (iso * Point3::new(30.0 * (1.0 - 1.3f64.cos()), 0.0, 30.0 * 1.3f64.sin())).z;
        let opts = PrepareOptions {
            base: if base_low {
                BaseEnd::Lowest
            } else {
                BaseEnd::Other
            },
            scale: None,
        };
        let p = prepare(&d.triangles, &opts).unwrap();
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        let reference = ok(&t);
        assert_relative_eq!(p.top.centre, reference.top.centre, epsilon = 1e-4);
        assert_relative_eq!(
            p.top.normal.into_inner(),
            reference.top.normal.into_inner(),
            epsilon = 1e-5
        );
        assert_eq!(p.mesh.vertices.len(), reference.mesh.vertices.len());
        for (a, b) in p.mesh.vertices.iter().zip(&reference.mesh.vertices) {
            assert!((a - b).norm() < 1e-4, "{a} vs {b}");
        }
    }
}
