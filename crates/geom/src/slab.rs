//! A bound on how high a group of points reaches along any direction, kept beside its box: a
//! direction n and the greatest n · p over the points p (a slab, one-sided). For any direction
//! u and p in the box [lo, hi],
//!
//! ```text
//! u · p = n · p + (u − n) · p ≤ h + max over the box of (u − n) · p = h + (u − n) · corner,
//! ```
//!
//! the corner taking `hi` where u − n is ≥ 0 and `lo` elsewhere ([`slab_top`]). Any n gives a
//! sound bound; with n the direction the points were laid down along (a bead's nozzle axis,
//! its surface's normal) and u a nearby nozzle axis, u − n is small and the bound lies within a
//! few hundredths of a millimetre of the points' true top, where the box's own corner along u
//! lies up to half its diagonal above it (a 2 mm box tilted 45°: 0.8 mm, four layers). The
//! beads under a tip, and beside it on a curved layer, are what it rules out.

use nalgebra::Vector3;

/// [n.x, n.y, n.z, h]: h the greatest n · p over the points; h = −∞ when there are none.
pub type Slab = [f64; 4];

/// The slab of no points.
pub const EMPTY_SLAB: Slab = [0.0, 0.0, 0.0, f64::NEG_INFINITY];

/// Grows `s` to hold `p`, laid down along `up`: an empty slab takes `up` as its direction.
/// Points added in one order give the same bits whichever groups they pass through first.
#[inline]
pub fn grow_slab(s: &mut Slab, p: &Vector3<f64>, up: &Vector3<f64>) {
    if s[3] == f64::NEG_INFINITY {
        *s = [up.x, up.y, up.z, f64::NEG_INFINITY];
    }
    s[3] = crate::fmax(s[0] * p.x + s[1] * p.y + s[2] * p.z, s[3]);
}

/// The bound on u · p over the points of slab `s` whose box is [lo, hi] (see the module
/// docs); −∞ for no points. Never below the true greatest u · p but for rounding (a few
/// 1e-16 of the coordinates' size); non-decreasing as the box and h grow, to the bit (each
/// term is a product with a fixed factor of a bound that only grows, and the sum of such terms
/// is rounded monotonically).
#[inline]
pub fn slab_top(s: &Slab, u: &Vector3<f64>, lo: [f64; 3], hi: [f64; 3]) -> f64 {
    let mut v = s[3];
    for k in 0..3 {
        let d = u[k] - s[k];
        v += d * if d >= 0.0 { hi[k] } else { lo[k] };
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bound is at least u · p for every point, whatever the slab's direction, and close to
    /// it when the direction is u's.
    #[test]
    fn the_top_bounds_every_point() {
        let mut next = {
            let mut x: u64 = 0x9e3779b97f4a7c15;
            move || {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            }
        };
        for _ in 0..500 {
            let n = Vector3::new(next(), next(), next());
            let u = Vector3::new(next(), next(), next()).normalize();
            let pts: Vec<Vector3<f64>> = (0..20)
                .map(|_| Vector3::new(100.0 + 4.0 * next(), -50.0 + 4.0 * next(), 4.0 * next()))
                .collect();
            let mut s = EMPTY_SLAB;
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for p in &pts {
                grow_slab(&mut s, p, &n);
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            let top = slab_top(&s, &u, lo, hi);
            let truth = pts
                .iter()
                .map(|p| u.dot(p))
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(top >= truth - 1e-12, "{top} < {truth}");
            // along u itself the slab is exact
            let mut su = EMPTY_SLAB;
            for p in &pts {
                grow_slab(&mut su, p, &u);
            }
            assert!((slab_top(&su, &u, lo, hi) - truth).abs() < 1e-12);
        }
        assert_eq!(
            slab_top(&EMPTY_SLAB, &Vector3::z(), [0.0; 3], [1.0; 3]),
            f64::NEG_INFINITY
        );
    }
}
