//! Step 12: the part frame, base end face centred at the origin with its normal along −Z, the
//! rotation about Z canonical.

use super::*;

/// The rigid motion taking the file frame to the part frame (see module docs, step 12).
pub(super) fn placement(base: &EndFace, top: &EndFace, diag: f64) -> Isometry3<f64> {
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
pub(super) fn first_harmonic_phase(l: &[Point3<f64>], w: &[f64]) -> f64 {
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
