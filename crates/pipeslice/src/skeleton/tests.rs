//! Unit tests on tubes built here (straight and 90° bend, solid and hollow), with exact
//! centrelines.

use super::*;
use crate::mesh::{BaseEnd, EndFace, Mesh, Part};
use nalgebra::{Isometry3, Point3, Unit, Vector3};

/// Centreline kinds with exact geometry.
#[derive(Clone, Copy)]
enum Line {
    /// Along +Z, length.
    Straight(f64),
    /// Quarter torus in the XZ plane: bend radius.
    Bend(f64),
}

impl Line {
    fn len(&self) -> f64 {
        match *self {
            Line::Straight(l) => l,
            Line::Bend(rb) => rb * std::f64::consts::FRAC_PI_2,
        }
    }
    /// Point, tangent, u, w (right-handed u × w = t) at arc length s.
    fn frame(&self, s: f64) -> (Point3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        match *self {
            Line::Straight(_) => (
                Point3::new(0.0, 0.0, s),
                Vector3::z(),
                Vector3::x(),
                Vector3::y(),
            ),
            Line::Bend(rb) => {
                let f = s / rb;
                let p = Point3::new(rb - rb * f.cos(), 0.0, rb * f.sin());
                let t = Vector3::new(f.sin(), 0.0, f.cos());
                let w = Vector3::y();
                let u = w.cross(&t);
                (p, t, u, w)
            }
        }
    }
    fn dist(&self, p: &Point3<f64>) -> f64 {
        match *self {
            Line::Straight(l) => {
                let z = p.z.clamp(0.0, l);
                (p - Point3::new(0.0, 0.0, z)).norm()
            }
            Line::Bend(rb) => {
                let f = p.z.atan2(rb - p.x).clamp(0.0, std::f64::consts::FRAC_PI_2);
                (p - self.frame(f * rb).0).norm()
            }
        }
    }
}

/// A closed outward tube mesh as a `Part`.
fn tube(line: Line, r: f64, bore: Option<f64>, n_around: usize, n_along: usize) -> Part {
    let mut v = Vec::new();
    let mut faces = Vec::new();
    let ring = |v: &mut Vec<Point3<f64>>, i: usize, rad: f64| -> usize {
        let (c, _, u, w) = line.frame(line.len() * i as f64 / n_along as f64);
        let start = v.len();
        for j in 0..n_around {
            let th = std::f64::consts::TAU * j as f64 / n_around as f64;
            v.push(c + (u * th.cos() + w * th.sin()) * rad);
        }
        start
    };
    let outer: Vec<usize> = (0..=n_along).map(|i| ring(&mut v, i, r)).collect();
    let quad = |faces: &mut Vec<[usize; 3]>, a: usize, b: usize, c: usize, d: usize, flip: bool| {
        // a=(i,j) b=(i,j+1) c=(i+1,j+1) d=(i+1,j)
        if flip {
            faces.push([a, d, b]);
            faces.push([b, d, c]);
        } else {
            faces.push([a, b, d]);
            faces.push([b, c, d]);
        }
    };
    let nj = n_around;
    // the quads between consecutive rings of a wall (`flip`: facing the axis, the bore's)
    let wall = |faces: &mut Vec<[usize; 3]>, rings: &[usize], flip: bool| {
        for i in 0..n_along {
            for j in 0..nj {
                let j1 = (j + 1) % nj;
                let (a, b) = (rings[i] + j, rings[i] + j1);
                quad(faces, a, b, rings[i + 1] + j1, rings[i + 1] + j, flip);
            }
        }
    };
    wall(&mut faces, &outer, false);
    let mut holes_b = Vec::new();
    let mut holes_t = Vec::new();
    match bore {
        None => {
            let cb = v.len();
            v.push(line.frame(0.0).0);
            let ct = v.len();
            v.push(line.frame(line.len()).0);
            for j in 0..nj {
                let j1 = (j + 1) % nj;
                faces.push([cb, outer[0] + j1, outer[0] + j]);
                faces.push([ct, outer[n_along] + j, outer[n_along] + j1]);
            }
        }
        Some(rb) => {
            let inner: Vec<usize> = (0..=n_along).map(|i| ring(&mut v, i, rb)).collect();
            wall(&mut faces, &inner, true);
            for j in 0..nj {
                let j1 = (j + 1) % nj;
                let (o0, o1, q0, q1) = (outer[0] + j, outer[0] + j1, inner[0] + j, inner[0] + j1);
                faces.push([o0, q0, o1]);
                faces.push([o1, q0, q1]);
                let (o0, o1, q0, q1) = (
                    outer[n_along] + j,
                    outer[n_along] + j1,
                    inner[n_along] + j,
                    inner[n_along] + j1,
                );
                faces.push([o0, o1, q0]);
                faces.push([o1, q1, q0]);
            }
            holes_b.push((0..nj).map(|j| v[inner[0] + j]).collect());
            holes_t.push((0..nj).map(|j| v[inner[n_along] + j]).collect());
        }
    }
    let area = std::f64::consts::PI * (r * r - bore.map_or(0.0, |b| b * b));
    let (c0, t0, _, _) = line.frame(0.0);
    let (c1, t1, _, _) = line.frame(line.len());
    let bottom = EndFace {
        centre: c0,
        normal: Unit::new_normalize(-t0),
        outer: (0..nj).map(|j| v[outer[0] + j]).collect(),
        holes: holes_b,
        area,
    };
    let top = EndFace {
        centre: c1,
        normal: Unit::new_normalize(t1),
        outer: (0..nj).map(|j| v[outer[n_along] + j]).collect(),
        holes: holes_t,
        area,
    };
    Part {
        mesh: Mesh { vertices: v, faces },
        to_part: Isometry3::identity(),
        bottom,
        top,
        base: BaseEnd::Lowest,
        warnings: Vec::new(),
        bottom_faces: Vec::new(),
        top_faces: Vec::new(),
        weld_tolerance: 0.0,
    }
}

fn errors(line: Line, pts: &[Point3<f64>]) -> (f64, f64) {
    let d: Vec<f64> = pts.iter().map(|p| line.dist(p)).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    (max, d.iter().sum::<f64>() / d.len() as f64)
}

fn check_mesh_closed(p: &Part) {
    let mut half = std::collections::BTreeSet::new();
    for f in &p.mesh.faces {
        for k in 0..3 {
            assert!(half.insert((f[k], f[(k + 1) % 3])), "duplicate half edge");
        }
    }
    for &(a, b) in &half {
        assert!(half.contains(&(b, a)), "open edge");
    }
    // positive volume (outward)
    let vol: f64 = p
        .mesh
        .faces
        .iter()
        .map(|f| {
            let (a, b, c) = (
                p.mesh.vertices[f[0]],
                p.mesh.vertices[f[1]],
                p.mesh.vertices[f[2]],
            );
            a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
        })
        .sum();
    assert!(vol > 0.0);
}

fn run(part: &Part) -> SkeletonResult {
    let t = std::time::Instant::now();
    let r = extract(part, &SkeletonOptions::default(), &mut |_, _| {}).unwrap();
    eprintln!("extract: {:.3} s", t.elapsed().as_secs_f64());
    r
}

#[test]
fn generated_tubes_are_closed_and_outward() {
    check_mesh_closed(&tube(Line::Straight(100.0), 10.0, None, 32, 20));
    check_mesh_closed(&tube(Line::Bend(40.0), 10.0, Some(8.0), 32, 20));
}

#[test]
fn straight_solid_tube() {
    let line = Line::Straight(100.0);
    let part = tube(line, 10.0, None, 48, 60);
    let r = run(&part);
    let (rmax, rmean) = errors(line, &r.raw.points);
    let (fmax, fmean) = errors(line, &r.refined.points);
    eprintln!("raw {rmax:.4}/{rmean:.4} refined {fmax:.5}/{fmean:.5}");
    assert!(rmax < 5.0, "raw error {rmax}");
    assert!(fmax < 0.05, "refined error {fmax}");
    assert_eq!(r.refined.points[0], part.bottom.centre);
    assert_eq!(*r.refined.points.last().unwrap(), part.top.centre);
}

#[test]
fn bent_hollow_tube() {
    let line = Line::Bend(40.0);
    let part = tube(line, 10.0, Some(8.0), 48, 60);
    let r = run(&part);
    let (rmax, rmean) = errors(line, &r.raw.points);
    let (fmax, fmean) = errors(line, &r.refined.points);
    eprintln!("raw {rmax:.4}/{rmean:.4} refined {fmax:.5}/{fmean:.5}");
    assert!(rmax < 5.0, "raw error {rmax}");
    assert!(fmax < 0.05, "refined error {fmax}");
}

#[test]
fn remesh_reaches_the_target_edge_length_and_stays_closed() {
    let part = tube(Line::Bend(40.0), 10.0, Some(8.0), 64, 120);
    let outer = surface::outer_surface(&part);
    let target = 3.0;
    let m = remesh::remesh(&outer.pos, &outer.faces, target, 3, &mut |_, _| {});
    let (pos, faces, _) = m.compact();
    let mut half = std::collections::BTreeSet::new();
    for f in &faces {
        for k in 0..3 {
            assert!(half.insert((f[k], f[(k + 1) % 3])));
        }
    }
    for &(a, b) in &half {
        assert!(half.contains(&(b, a)), "remeshed surface is open");
    }
    // Euler characteristic 2: the capped outer wall is a sphere, the bore is gone
    let e = half.len() / 2;
    assert_eq!(pos.len() as i64 - e as i64 + faces.len() as i64, 2);
    let lens: Vec<f64> = half
        .iter()
        .map(|&(a, b)| (pos[a as usize] - pos[b as usize]).norm())
        .collect();
    let mean = lens.iter().sum::<f64>() / lens.len() as f64;
    assert!((mean - target).abs() < 0.25 * target, "mean edge {mean}");
    // vertices lie on the input: on the outer wall (radius 10) or on the caps
    let line = Line::Bend(40.0);
    for p in &pos {
        let d = line.dist(p);
        assert!(d < 10.2, "vertex {d} mm from the centreline");
    }
}

#[test]
fn main_path_drops_spurs_and_refuses_branches() {
    use super::graph::{main_path, PathOutcome};
    use super::mcf::Graph;
    let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
    // a line 0..100 along z with a short spur and, optionally, a long side arm at z = 50
    let mut g = Graph {
        nodes: (0..=10).map(|i| p(0.0, 0.0, 10.0 * i as f64)).collect(),
        edges: (0..10).map(|i| (i, i + 1)).collect(),
    };
    g.nodes.push(p(3.0, 0.0, 50.0));
    g.edges.push((5, 11));
    let PathOutcome::Path(path) =
        main_path(&g, &p(0.0, 0.0, -5.0), &p(0.0, 0.0, 105.0), 25.0, 15.0)
    else {
        panic!("no path");
    };
    assert_eq!(path.len(), 11);
    assert!(path.iter().all(|q| q.x == 0.0));
    g.nodes.push(p(40.0, 0.0, 50.0));
    g.edges.push((11, 12));
    match main_path(&g, &p(0.0, 0.0, -5.0), &p(0.0, 0.0, 105.0), 25.0, 15.0) {
        PathOutcome::Branch { length, .. } => assert!((length - 40.0).abs() < 1e-9),
        o => panic!("{o:?}"),
    }
    // the arm cut off from the path (MCF can pinch a side arm at its root): still a branch
    g.edges.retain(|&e| e != (5, 11));
    match main_path(&g, &p(0.0, 0.0, -5.0), &p(0.0, 0.0, 105.0), 25.0, 15.0) {
        PathOutcome::Branch { length, .. } => assert!((length - 40.0).abs() < 1e-9),
        o => panic!("{o:?}"),
    }
    g.edges.push((5, 11));
    g.edges.retain(|&e| e != (4, 5));
    assert!(matches!(
        main_path(&g, &p(0.0, 0.0, -5.0), &p(0.0, 0.0, 105.0), 25.0, 15.0),
        PathOutcome::Disconnected
    ));
}

#[test]
fn contraction_then_surgery_gives_a_tree_along_the_axis() {
    let part = tube(Line::Straight(80.0), 10.0, None, 48, 40);
    let outer = surface::outer_surface(&part);
    let mut m = remesh::remesh(&outer.pos, &outer.faces, 10.0 / 3.0, 3, &mut |_, _| {});
    let mut rest: Vec<(Vector3<f64>, f64)> = m.pos.iter().map(|p| (p.coords, 1.0)).collect();
    let params = mcf::McfParams {
        w_h: 0.1,
        w_m: 0.2,
        w_l: 1.0,
        max_angle_deg: 110.0,
        min_edge: 0.2,
        area_tol: 1e-4,
        max_iter: 20,
        max_vertices: 10_000,
        ball_radius: 20.0,
    };
    let a0 = m.area();
    mcf::contract(&mut m, &params, &mut rest, &mut |_, _| {}).unwrap();
    assert!(m.area() < 0.2 * a0, "area {} of {a0}", m.area());
    let g = mcf::surgery(&m, &rest);
    // a graph without faces and without cycles: edges = nodes - components, one component
    assert_eq!(g.edges.len() + 1, g.nodes.len());
    let far = g
        .nodes
        .iter()
        .map(|q| (q.x * q.x + q.y * q.y).sqrt())
        .fold(0.0, f64::max);
    assert!(far < 5.0, "a node {far} mm off the axis");
}

#[test]
fn raw_only_when_refinement_is_off() {
    let part = tube(Line::Straight(60.0), 10.0, None, 32, 30);
    let opts = SkeletonOptions {
        refine: false,
        ..Default::default()
    };
    let r = extract(&part, &opts, &mut |_, _| {}).unwrap();
    assert_eq!(r.raw, r.refined);
}

/// A tessellation far finer than the remesh needs takes the clustered path (cluster.rs), and
/// its skeleton, refined on the clustered surface, is as accurate as a coarse one's.
#[test]
fn a_dense_bent_tube_is_clustered_first_and_its_skeleton_is_as_accurate() {
    let line = Line::Bend(40.0);
    let part = tube(line, 10.0, Some(8.0), 200, 200);
    let outer = surface::outer_surface(&part);
    let area = outer.area();
    let target = 10.0 * SkeletonOptions::default().edge_per_radius;
    let c = cluster_first(&outer, area, target).expect("this tube is clustered first");
    assert!(
        c.faces.len() * 4 < outer.faces.len(),
        "{} faces",
        c.faces.len()
    );
    // a coarse tessellation of the same tube is not
    let coarse = surface::outer_surface(&tube(line, 10.0, Some(8.0), 48, 60));
    assert!(cluster_first(&coarse, area, target).is_none());
    let r = run(&part);
    let (rmax, rmean) = errors(line, &r.raw.points);
    let (fmax, fmean) = errors(line, &r.refined.points);
    // the refinement cuts the clustered surface: its centroids are those of a coarser
    // tessellation (measured: 0.0060 mm against 0.0062 for the 48 × 60 tube, whose refinement
    // cuts its own mesh; the Savitzky–Golay smoothing of the bend leaves 0.004 mm on any)
    let (cmax, cmean) = errors(
        line,
        &run(&tube(line, 10.0, Some(8.0), 48, 60)).refined.points,
    );
    eprintln!("raw {rmax:.4}/{rmean:.4} refined {fmax:.5}/{fmean:.5} coarse {cmax:.5}/{cmean:.5}");
    assert!(rmax < 5.0, "raw error {rmax}");
    assert!(fmax < 0.01, "refined error {fmax}");
    assert!(
        fmax <= cmax + 0.001 && fmean <= cmean + 0.001,
        "refined error {fmax}/{fmean}, the coarse tube's {cmax}/{cmean}"
    );
}
