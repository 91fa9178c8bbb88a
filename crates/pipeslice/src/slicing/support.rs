//! The support tube: its mesh (the wall's inner part and the standoff column), the planar
//! layers' sections and fills, and where the tilted layers take over.

#[allow(unused_imports)]
use super::*;

/// Builds the closed support-tube mesh: the outer contour offset inward by `depth`, the bore
/// (or nothing for a solid section), swept through the stations and extended straight down by
/// `standoff` to the table, capped at both ends.
pub fn support_mesh(model: &PipeModel, stations: &[Station], depth: f64, standoff: f64) -> Mesh {
    let mut rings: Vec<Station> = Vec::with_capacity(stations.len() + 1);
    if standoff > 0.0 {
        if let Some(first) = stations.first() {
            let mut foot = first.clone();
            foot.point = first.point - Vector3::z() * standoff;
            rings.push(foot);
        }
    }
    rings.extend(stations.iter().cloned());
    let stations = &rings[..];
    let perim = model.outer.length();
    let n = ((perim / 0.5).ceil() as usize).clamp(64, 2048);
    let ts: Vec<f64> = (0..n)
        .map(|i| i as f64 * std::f64::consts::TAU / n as f64)
        .collect();
    let outer2: Vec<Point2<f64>> = ts
        .iter()
        .map(|&t| model.outer.offset_point(t, depth))
        .collect();
    let bore2: Option<Vec<Point2<f64>>> = model
        .bore
        .as_ref()
        .map(|b| ts.iter().map(|&t| b.point(t)).collect());
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    let m = stations.len();
    let lift = |st: &Station, p: &Point2<f64>| st.point + st.frame * Vector3::new(p.x, p.y, 0.0);
    // outer rings: index o(i, j) = i*n + j
    for st in stations {
        for p in &outer2 {
            vertices.push(lift(st, p));
        }
    }
    let o = |i: usize, j: usize| i * n + (j % n);
    for i in 0..m - 1 {
        for j in 0..n {
            // outward: counter-clockwise seen from outside
            faces.push([o(i, j), o(i, j + 1), o(i + 1, j + 1)]);
            faces.push([o(i, j), o(i + 1, j + 1), o(i + 1, j)]);
        }
    }
    match &bore2 {
        Some(bore2) => {
            let base = vertices.len();
            for st in stations {
                for p in bore2 {
                    vertices.push(lift(st, p));
                }
            }
            let b = |i: usize, j: usize| base + i * n + (j % n);
            for i in 0..m - 1 {
                for j in 0..n {
                    faces.push([b(i, j), b(i + 1, j + 1), b(i, j + 1)]);
                    faces.push([b(i, j), b(i + 1, j), b(i + 1, j + 1)]);
                }
            }
            for j in 0..n {
                // bottom annulus (normal −tangent), top annulus (normal +tangent)
                faces.push([o(0, j), b(0, j), b(0, j + 1)]);
                faces.push([o(0, j), b(0, j + 1), o(0, j + 1)]);
                faces.push([o(m - 1, j), o(m - 1, j + 1), b(m - 1, j + 1)]);
                faces.push([o(m - 1, j), b(m - 1, j + 1), b(m - 1, j)]);
            }
        }
        None => {
            let c0 = vertices.len();
            vertices.push(stations[0].point);
            let c1 = vertices.len();
            vertices.push(stations[m - 1].point);
            for j in 0..n {
                faces.push([c0, o(0, j + 1), o(0, j)]);
                faces.push([c1, o(m - 1, j), o(m - 1, j + 1)]);
            }
        }
    }
    Mesh { vertices, faces }
}

pub(super) fn loops_2d(mesh: &Mesh, z: f64) -> Vec<Ring> {
    let n = Unit::new_unchecked(Vector3::z());
    rings_of(plane_section(mesh, &Point3::new(0.0, 0.0, z), &n))
}

/// [`loops_2d`] through a [`SectionIndex`] of `mesh` (many layers of one mesh).
pub(super) fn loops_2d_indexed(mesh: &Mesh, index: &SectionIndex, z: f64) -> Vec<Ring> {
    let n = Unit::new_unchecked(Vector3::z());
    rings_of(index.section(mesh, &Point3::new(0.0, 0.0, z), &n))
}

pub(super) fn rings_of(loops: Vec<crate::mesh::SectionLoop>) -> Vec<Ring> {
    loops
        .into_iter()
        .filter(|l| l.closed && l.points.len() >= 3)
        .map(|l| l.points.iter().map(|p| [p.x, p.y]).collect())
        .collect()
}

/// How far a support perimeter may leave its eroded ring when simplified, mm (Douglas–Peucker:
/// its vertices are the ring's, its chords within this of it). An eighth of the default
/// 0.2 mm layer and 6 % of the 0.4 mm bead, it makes the moves about twice as long as the
/// section's own edges on a finely tessellated pipe (the 50k fixtures: 0.41 → 0.81 mm
/// median, where 0.005 mm kept every edge), which the AVR planner wants (it stutters on floods
/// of short moves), and takes a third of the support's lines off the program. The check's
/// overhang measure compares the curves through the perimeters' vertices, so their chords
/// falling differently from layer to layer do not read as a lean ([`crate::check`]).
pub const SUPPORT_DEVIATION_MM: f64 = 0.025;

/// The closed perimeters filling one support section bounded by `rings`: successive inward
/// erosions by (r + ½)·`bead`, `rounds` of them at most (until nothing is left for a solid
/// section), the odd middle perimeter of a hollow one kept only where it is an outer loop;
/// outermost erosion first.
pub(super) fn fill_section(
    rings: &[Ring],
    solid: bool,
    p_count: usize,
    rounds: usize,
    support_thickness: f64,
    bead: f64,
) -> Vec<Ring> {
    // An erosion deeper than the largest inscribed disk's radius leaves nothing; skipping it
    // skips the general offset, which decides such an erosion when the closed form gives way
    // (and costs ten times the others there: all the offset edges cross one another).
    let deepest = inradius_bound(rings) * (1.0 + 1e-6) + 1e-6;
    let mut loops = Vec::new();
    let mut r = 0usize;
    while r < rounds {
        let odd_middle = !solid && p_count % 2 == 1 && r == p_count / 2;
        let d = if odd_middle {
            0.5 * support_thickness - 0.05 * bead
        } else {
            (r as f64 + 0.5) * bead
        };
        if d > deepest {
            break; // what `erode` would find, at a fraction of the cost
        }
        let eroded = erode(rings, d);
        if eroded.is_empty() {
            break;
        }
        for ring in eroded {
            if odd_middle && ring_area(&ring) < 0.0 {
                continue;
            }
            let ring = simplify_ring(&drop_spikes(&ring), SUPPORT_DEVIATION_MM, 0.5);
            loops.push(ring);
        }
        r += 1;
        if r > 10_000 {
            break;
        }
    }
    loops
}

/// Support layers whose sections [`support_layers`] cuts at once (on all threads): a bound on
/// the sections cut above the first empty one, which ends the layers.
const SECTIONS_PER_ROUND: usize = 64;

/// The support layers: planar slices of the support tube at the middle of each layer, filled
/// with closed perimeters offset inward from the support's boundary, up to where the skeleton's
/// tangent comes within [`SUPPORT_RAMP_MARGIN_DEG`] of `support_overhang` from +Z; above, tilted
/// layers ([`tilted_layers`]).
pub(super) fn support_layers(
    model: &PipeModel,
    stations: &[Station],
    depth: f64,
    support_thickness: f64,
    params: &SliceParams,
    warnings: &mut Vec<String>,
) -> Result<(Vec<SupportLayer>, f64), SlicingError> {
    let mesh = support_mesh(model, stations, depth, params.standoff);

    let zmax = mesh
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let hs = params.support_layer_height;
    let solid = model.bore.is_none();
    // perimeter count and bead width that fill the support wall exactly
    let p_count = ((support_thickness / params.path_width).round() as usize).max(1);
    let bead = support_thickness / p_count as f64;
    let rounds = if solid {
        usize::MAX
    } else {
        p_count.div_ceil(2)
    };
    // Where the planar layers stop: below every point of the support's wall at a station whose
    // tangent is steeper than the ramp's start (a planar layer there would overhang the wall by
    // nearly support_overhang).
    let ramp_deg = params.support_overhang_deg - SUPPORT_RAMP_MARGIN_DEG;
    let s_ramp = ramp_start(model, stations, params);
    let z_limit = stations
        .iter()
        .filter(|st| st.theta_rad.to_degrees() > ramp_deg || st.s >= s_ramp)
        .map(|st| {
            (0..64)
                .map(|k| {
                    let q = model
                        .outer
                        .offset_point(k as f64 * std::f64::consts::TAU / 64.0, depth);
                    (st.point + st.frame * Vector3::new(q.x, q.y, 0.0)).z
                })
                .fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min);
    let tilted = z_limit.is_finite();
    // The sections of every layer, then their fills (the erosions), on worker threads, then the layers in order. Each section and each fill is
    // a pure function of its layer, so the output is the same whatever the thread count. The
    // layers go up to the support's top (or the tilted layers' start) and stop below the first
    // empty section; the sections are cut [`SECTIONS_PER_ROUND`] layers at a time.
    let index = SectionIndex::new(&mesh);
    let z_top_of = |i: usize| hs * (i + 1) as f64 - params.standoff;
    let below_top = |i: usize| {
        let z_top = z_top_of(i);
        z_top - 0.5 * hs < zmax && !(tilted && z_top > z_limit)
    };
    let section = |&i: &usize| -> Vec<Ring> {
        loops_2d_indexed(&mesh, &index, z_top_of(i) - 0.5 * hs)
            .iter()
            .map(|r| simplify_ring(r, 0.002, 0.0))
            .collect()
    };
    let mut sections: Vec<Vec<Ring>> = Vec::new();
    loop {
        let first = sections.len();
        let round: Vec<usize> = (first..first + SECTIONS_PER_ROUND)
            .take_while(|&i| below_top(i))
            .collect();
        let cut = crate::par::map_ordered(&round, params.threads, section);
        sections.extend(cut.into_iter().take_while(|rings| !rings.is_empty()));
        // (fewer than a round: the top, or an empty section)
        if sections.len() < first + SECTIONS_PER_ROUND {
            break;
        }
    }
    let fill =
        |rings: &Vec<Ring>| fill_section(rings, solid, p_count, rounds, support_thickness, bead);
    // Sections equal to the bit (a straight pipe's layers cut through the same prism) share
    // one fill: the fill is a pure function of the section, so this changes only the work.
    let mut first_of: rustc_hash::FxHashMap<Vec<u64>, usize> = rustc_hash::FxHashMap::default();
    let mut unique: Vec<&Vec<Ring>> = Vec::new();
    let which: Vec<usize> = sections
        .iter()
        .map(|rings| {
            let key: Vec<u64> = rings
                .iter()
                .flat_map(|r| {
                    std::iter::once(r.len() as u64)
                        .chain(r.iter().flat_map(|p| [p[0].to_bits(), p[1].to_bits()]))
                })
                .collect();
            *first_of.entry(key).or_insert_with(|| {
                unique.push(rings);
                unique.len() - 1
            })
        })
        .collect();
    let unique_fills = crate::par::map_ordered(&unique, params.threads, |r| fill(r));
    let fills = which.iter().map(|&u| unique_fills[u].clone());
    let mut layers = Vec::new();
    let mut last_xy = [0.0f64, 0.0f64];
    for (index, loops) in fills.into_iter().enumerate() {
        let z_top = z_top_of(index);
        if loops.is_empty() {
            // The slice is thinner than a bead: only at an oblique end face, where the support's
            // section shrinks as z rises, so nothing above is printable either.
            if index == 0 {
                return Err(SlicingError::Support {
                    z_mm: z_top,
                    reason: format!(
                        "the support wall ({support_thickness:.3} mm) is too thin for a bead of {bead:.3} mm"
                    ),
                });
            }
            warnings.push(format!(
                "the support tube's top {:.2} mm (above z = {:.2} mm, at an oblique end face) is thinner than a bead and is not printed",
                zmax - (z_top - hs),
                z_top - hs
            ));
            break;
        }
        let origin = Point3::new(0.0, 0.0, z_top);
        let ordered = order_loops(loops, &mut last_xy, |p| Point3::new(p[0], p[1], z_top));
        layers.push(SupportLayer {
            index,
            z: z_top,
            origin,
            normal: Vector3::z_axis(),
            s: None,
            loops: ordered
                .into_iter()
                .map(|points| SupportLoop {
                    thickness: vec![hs; points.len()],
                    points,
                })
                .collect(),
        });
    }
    if layers.is_empty() {
        warnings.push("the support tube has no layer".to_string());
    } else if tilted {
        let z_last = layers.last().map_or(-params.standoff, |l| l.z);
        // fill the whole section (a tilted section across an oblique wall is wider than the
        // wall), dropping the specks the last erosions leave in the middle of the wall
        let fill_tilted = |rings: &[Ring]| {
            let mut loops = fill_section(rings, true, p_count, usize::MAX, 0.0, bead);
            loops.retain(|r| ring_area(r).abs() >= bead * bead);
            loops
        };
        let more = tilted_layers(
            model,
            &mesh,
            z_last,
            layers.len(),
            params,
            fill_tilted,
            warnings,
        )?;
        layers.extend(more);
    }
    Ok((layers, bead))
}

/// Where the tilted layers must start at the latest, mm along the skeleton: far enough before
/// the top end that, turning by at most the band's turn per layer (less what the tangent turns
/// meanwhile), they reach the top end face's normal — so a pipe that ends in a steep bend gets
/// its last layer on its end face. Infinite when the top end is within the ramp's angle of +Z.
pub(super) fn ramp_start(model: &PipeModel, stations: &[Station], params: &SliceParams) -> f64 {
    let (Some(first), Some(last)) = (stations.first(), stations.last()) else {
        return f64::INFINITY;
    };
    let ramp_deg = params.support_overhang_deg - SUPPORT_RAMP_MARGIN_DEG;
    let theta_end = last.theta_rad;
    if theta_end.to_degrees() <= ramp_deg {
        return f64::INFINITY;
    }
    let hs = params.support_layer_height;
    let r_out = model.outer.max_radius();
    let rho = r_out / params.support_overhang_deg.to_radians().cos().max(0.1);
    let step = (0.5 * (SUPPORT_BAND[1] - SUPPORT_BAND[0]) * hs * 0.9 / rho).atan();
    // the tangent's fastest turn per layer
    let turn = stations
        .windows(2)
        .map(|w| w[0].tangent.angle(&w[1].tangent) / (w[1].s - w[0].s).max(1e-9))
        .fold(0.0, f64::max)
        * hs;
    let gain = (step - turn).max(0.25 * step);
    let length = 1.25 * theta_end / gain * hs;
    (last.s - length).max(first.s)
}

/// Puts the loops of one layer in print order (as produced: outermost erosion first), each
/// starting at its point nearest the nozzle, as 3-D points by `to3`.
pub(super) fn order_loops(
    loops: Vec<Ring>,
    last_xy: &mut [f64; 2],
    to3: impl Fn(&[f64; 2]) -> Point3<f64>,
) -> Vec<Vec<Point3<f64>>> {
    let mut ordered = Vec::with_capacity(loops.len());
    for ring in loops {
        let dist = |p: &[f64; 2]| (p[0] - last_xy[0]).hypot(p[1] - last_xy[1]);
        let start = ring
            .iter()
            .map(dist)
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
            .map_or(0, |(i, _)| i);
        let pts: Vec<Point3<f64>> = (0..ring.len())
            .map(|i| to3(&ring[(start + i) % ring.len()]))
            .collect();
        *last_xy = ring[start];
        ordered.push(pts);
    }
    ordered
}
