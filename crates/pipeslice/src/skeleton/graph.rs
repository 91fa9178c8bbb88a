//! The main path of the skeleton graph between the two end faces; spurs and loops are dropped,
//! long side branches are reported.

use super::mcf::Graph;
use nalgebra::Point3;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Result of the main-path search.
#[derive(Debug)]
pub(crate) enum PathOutcome {
    /// The main path, bottom to top.
    Path(Vec<Point3<f64>>),
    /// The graph does not connect the two ends.
    Disconnected,
    /// A side branch reaching `length` mm away from the main path at `at`.
    Branch { at: Point3<f64>, length: f64 },
}

fn adjacency(g: &Graph) -> Vec<Vec<(u32, f64)>> {
    let mut adj = vec![Vec::new(); g.nodes.len()];
    for &(a, b) in &g.edges {
        let l = (g.nodes[a as usize] - g.nodes[b as usize]).norm();
        adj[a as usize].push((b, l));
        adj[b as usize].push((a, l));
    }
    adj
}

/// Multi-source Dijkstra: distances and predecessors.
fn dijkstra(adj: &[Vec<(u32, f64)>], sources: &[u32]) -> (Vec<f64>, Vec<u32>) {
    let n = adj.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut pred = vec![u32::MAX; n];
    let mut heap = BinaryHeap::new();
    for &s in sources {
        dist[s as usize] = 0.0;
        heap.push((Reverse(0u64), Reverse(s)));
    }
    while let Some((Reverse(db), Reverse(v))) = heap.pop() {
        let d = f64::from_bits(db);
        if d > dist[v as usize] {
            continue;
        }
        for &(w, l) in &adj[v as usize] {
            let nd = d + l;
            if nd < dist[w as usize] {
                dist[w as usize] = nd;
                pred[w as usize] = v;
                heap.push((Reverse(nd.to_bits()), Reverse(w)));
            }
        }
    }
    (dist, pred)
}

/// Main path from the node nearest `bottom` to the node nearest `top`.
/// A side branch whose far end is more than `branch_reach` from the path is a branch, unless it
/// hangs from the path within `end_zone` (arc length) of an end: those are the medial axis's
/// end spurs.
pub(crate) fn main_path(
    g: &Graph,
    bottom: &Point3<f64>,
    top: &Point3<f64>,
    end_zone: f64,
    branch_reach: f64,
) -> PathOutcome {
    if g.nodes.len() < 2 {
        return PathOutcome::Disconnected;
    }
    let nearest = |p: &Point3<f64>| {
        let mut best = 0u32;
        let mut bd = f64::INFINITY;
        for (i, q) in g.nodes.iter().enumerate() {
            let d = (q - p).norm_squared();
            if d < bd {
                bd = d;
                best = i as u32;
            }
        }
        best
    };
    let (s, t) = (nearest(bottom), nearest(top));
    if s == t {
        return PathOutcome::Disconnected;
    }
    let adj = adjacency(g);
    let (dist, pred) = dijkstra(&adj, &[s]);
    if !dist[t as usize].is_finite() {
        return PathOutcome::Disconnected;
    }
    let mut path = vec![t];
    let mut cur = t;
    while cur != s {
        cur = pred[cur as usize];
        if cur == u32::MAX {
            return PathOutcome::Disconnected;
        }
        path.push(cur);
    }
    path.reverse();
    // side branches: distance of every reachable node from the path, measured in the graph;
    // a side branch is long when its far end is far from the path in space too
    let (dpath, pred2) = dijkstra(&adj, &path);
    let mut on_path = vec![false; g.nodes.len()];
    let mut arc = vec![0.0; g.nodes.len()];
    let mut acc = 0.0;
    for (k, &v) in path.iter().enumerate() {
        if k > 0 {
            acc += (g.nodes[v as usize] - g.nodes[path[k - 1] as usize]).norm();
        }
        arc[v as usize] = acc;
        on_path[v as usize] = true;
    }
    let total = acc;
    let mut worst: Option<(f64, u32)> = None;
    for v in 0..g.nodes.len() {
        if on_path[v] {
            continue;
        }
        // foot: the path node this branch hangs from; for a piece the surgery cut off from the
        // path (MCF can pinch a side arm at its root), the nearest path node
        let mut f = v as u32;
        if dpath[v].is_finite() {
            while !on_path[f as usize] {
                f = pred2[f as usize];
                if f == u32::MAX {
                    break;
                }
            }
        } else {
            f = path
                .iter()
                .copied()
                .min_by(|&a, &b| {
                    let da = (g.nodes[a as usize] - g.nodes[v]).norm_squared();
                    let db = (g.nodes[b as usize] - g.nodes[v]).norm_squared();
                    da.total_cmp(&db).then(a.cmp(&b))
                })
                .unwrap_or(u32::MAX);
        }
        if f == u32::MAX {
            continue;
        }
        let reach = (g.nodes[v] - g.nodes[f as usize]).norm();
        // branches at the two ends of the path are end spurs of the medial axis, not branches
        let fa = arc[f as usize];
        let end_spur = fa < end_zone || fa > total - end_zone;
        if !end_spur && reach > branch_reach && worst.is_none_or(|(w, _)| reach > w) {
            worst = Some((reach, f));
        }
    }
    if let Some((length, f)) = worst {
        return PathOutcome::Branch {
            at: g.nodes[f as usize],
            length,
        };
    }
    PathOutcome::Path(path.iter().map(|&v| g.nodes[v as usize]).collect())
}
