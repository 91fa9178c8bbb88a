//! `support_gap`: each support layer rests on the one below (the plane of the layer below,
//! recovered from its moves, within the thickness band along the layer's own normal).

#[allow(unused_imports)]
use super::*;

/// Each support layer rests on the one below: the layer's plane is recovered from its moves (the
/// tips of its extruding moves, A and C fixed during a layer; its normal is the nozzle axis in
/// the table frame), and every extruding tip of the next layer must lie, along that layer's own
/// normal, within [`crate::slicing::SUPPORT_BAND`] × `support_layer_height` (± 0.005 mm for the
/// G-code's rounding) of the plane below — the table for the first layer. A layer is the run of
/// moves under one `;LAYER:` number of the support phase; G-code without them is not judged.
pub(super) fn support_rest(replay: &Replay, profile: &Profile, kin: &Kinematics, f: &mut Findings) {
    let hs = profile.process.support_layer_height;
    let band = crate::slicing::SUPPORT_BAND;
    let tol = 0.005;
    let (lo, hi) = (band[0] * hs - tol, band[1] * hs + tol);
    // (layer number, a point of its plane, its normal)
    let mut below: (Option<u32>, Point3<f64>, Vector3<f64>) =
        (None, Point3::origin(), Vector3::z());
    let mut current: Option<(u32, Point3<f64>, Vector3<f64>)> = None;
    let mut poses = crate::kinematics::PoseCache::default();
    for m in &replay.moves {
        if m.phase != Phase::Support || m.kind != ReplayKind::Extrude || m.xyz_length() <= 0.0 {
            continue;
        }
        let Some(layer) = m.layer else { continue };
        let pose = poses.at(kin, m.to.a, m.to.c);
        let p = kin.inverse_at(pose, &m.to.xyz());
        let n = pose.rotation.inverse() * Vector3::z();
        match current {
            Some((l, _, _)) if l == layer => {}
            _ => {
                if let Some((l, o, nn)) = current {
                    below = (Some(l), o, nn);
                }
                current = Some((layer, p, n));
            }
        }
        let denom = n.dot(&below.2);
        let t = if denom > 1e-9 {
            (p - below.1).dot(&below.2) / denom
        } else {
            f64::INFINITY
        };
        if !(lo..=hi).contains(&t) {
            f.push(m.line, FindingKind::SupportGap, || {
                let on = match below.0 {
                    Some(l) => format!("the plane of support layer {l}"),
                    None => "the table".to_string(),
                };
                format!(
                    "support layer {layer}: this tip lies {t:.3} mm from {on} along the layer's \
                     normal, outside {lo:.3}–{hi:.3} mm ({}–{} × process.support_layer_height): \
                     the layer {}; re-slice the model with this profile",
                    band[0],
                    band[1],
                    if t > hi {
                        "would be laid into the air"
                    } else {
                        "would dig into the one below"
                    }
                )
            });
        }
    }
}
