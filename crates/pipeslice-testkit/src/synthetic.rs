//! A synthetic program (tests, benchmarks, previews): a straight pipe's G-code written by hand
//! rather than by the slicer, so `check` and `preview` are tested on a program the slicer did not
//! make.

use nalgebra::{Point3, Vector3};
use pipeslice::kinematics::Kinematics;
use pipeslice::profile::Profile;

/// A straight pipe printed the axial way: a planar support tube at A = C = 0, then axial layers
/// at A = `process.tilt`, one path along the pipe per C. Clean on a profile whose table does
/// not reach the head (see [`SyntheticPipe::program`]).
#[derive(Debug, Clone)]
pub struct SyntheticPipe {
    /// Outer radius of the support tube, mm.
    pub radius: f64,
    /// Height of the pipe, mm.
    pub height: f64,
    /// Perimeters per support layer.
    pub support_perimeters: usize,
    /// Axial layers.
    pub axial_layers: usize,
    /// Part z where the axial paths start (keep the head off the table), mm.
    pub axial_start: f64,
    /// Segment length of the paths, mm.
    pub segment: f64,
}

impl Default for SyntheticPipe {
    fn default() -> Self {
        SyntheticPipe {
            radius: 10.0,
            height: 20.0,
            support_perimeters: 2,
            axial_layers: 2,
            axial_start: 2.0,
            segment: 1.0,
        }
    }
}

impl SyntheticPipe {
    /// The G-code (relative E, pipeslice's structure comments).
    pub fn program(&self, profile: &Profile) -> String {
        use std::fmt::Write;
        let kin = Kinematics::from_config(&profile.kinematics);
        let pr = &profile.process;
        let (w, h, hs) = (pr.path_width, pr.layer_height, pr.support_layer_height);
        let area = profile.filament_area();
        let sp = &profile.speed;
        let mut g = String::new();
        let _ = writeln!(g, "; synthetic pipe r={} h={}", self.radius, self.height);
        let _ = writeln!(
            g,
            "M140 S{}\nM104 S{}\nM190 S{}\nM109 S{}",
            profile.temperature.bed,
            profile.temperature.nozzle,
            profile.temperature.bed,
            profile.temperature.nozzle
        );
        let _ = writeln!(g, "G21\nG90\nM83\nG28");
        let pv = profile.kinematics.pivot;
        // above everything the tilt sweeps: the part and the table rim
        let reach = (self.height * self.height + (self.radius + 10.0).powi(2)).sqrt();
        let safe_z = pv[2] + reach.max(0.5 * profile.table.diameter) + 10.0;
        let mv = |g: &mut String, code: &str, m: &Point3<f64>, e: Option<f64>, f: f64| {
            let _ = match e {
                Some(e) => writeln!(
                    g,
                    "{code} X{:.3} Y{:.3} Z{:.3} E{:.5} F{:.0}",
                    m.x, m.y, m.z, e, f
                ),
                None => writeln!(g, "{code} X{:.3} Y{:.3} Z{:.3} F{:.0}", m.x, m.y, m.z, f),
            };
        };
        let _ = writeln!(
            g,
            "G0 X{:.3} Y{:.3} Z{:.3} F{:.0}",
            pv[0],
            pv[1],
            safe_z,
            sp.travel * 60.0
        );
        let _ = writeln!(g, "G0 A0 C0 F{:.0}", sp.rotary * 60.0);
        let _ = writeln!(g, ";PHASE:support");
        let n_layers = (self.height / hs).round() as usize;
        let retract = profile.retraction.length;
        let rf = profile.retraction.speed * 60.0;
        for k in 1..=n_layers {
            let z = k as f64 * hs;
            let _ = writeln!(g, ";LAYER:support {k}");
            let speed = if k == 1 { sp.first_layer } else { sp.support } * 60.0;
            for pi in 0..self.support_perimeters {
                let r = self.radius - w * (pi as f64 + 0.5);
                let n = ((std::f64::consts::TAU * r / self.segment).ceil() as usize).max(8);
                let pt = |i: usize| {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    kin.forward(&Point3::new(r * t.cos(), r * t.sin(), z), 0.0, 0.0)
                };
                mv(&mut g, "G0", &pt(0), None, sp.travel * 60.0);
                if retract > 0.0 {
                    let _ = writeln!(g, "G1 E{retract:.5} F{rf:.0}");
                }
                for i in 1..=n {
                    let (a, b) = (pt(i - 1), pt(i));
                    let e = (b - a).norm() * w * hs / area;
                    mv(&mut g, "G1", &b, Some(e), speed);
                }
                if retract > 0.0 {
                    let _ = writeln!(g, "G1 E{:.5} F{rf:.0}", -retract);
                }
            }
        }
        // to the safe height, tilt
        let top = kin.forward(&Point3::new(0.0, 0.0, self.height), 0.0, 0.0);
        let _ = writeln!(g, "G0 Z{:.3} F{:.0}", top.z + pr.clearance, sp.z * 60.0);
        let _ = writeln!(
            g,
            "G0 X{:.3} Y{:.3} Z{:.3} F{:.0}",
            pv[0],
            pv[1],
            safe_z,
            sp.z * 60.0
        );
        let tilt = pr.tilt;
        let _ = writeln!(g, ";PHASE:axial");
        let mut c_prev = 0.0;
        let mut first = true;
        for j in 1..=self.axial_layers {
            let rr = self.radius + h * j as f64;
            let _ = writeln!(g, ";LAYER:axial {j}");
            let n_paths = (std::f64::consts::TAU * rr / w).floor() as usize;
            let n_seg = (((self.height - self.axial_start) / self.segment).ceil() as usize).max(1);
            for i in 0..n_paths {
                let phi = std::f64::consts::TAU * i as f64 / n_paths as f64;
                let nrm = Vector3::new(phi.cos(), phi.sin(), 0.0);
                let c = match kin.c_for_normal(&nrm, tilt) {
                    Some(c) => pipeslice::kinematics::nearest_turn(c, c_prev),
                    None => continue,
                };
                let _ = writeln!(g, ";PATH:{j} {i}");
                let pt = |s: usize| {
                    let z = self.axial_start
                        + (self.height - self.axial_start) * s as f64 / n_seg as f64;
                    kin.forward(&Point3::new(rr * phi.cos(), rr * phi.sin(), z), tilt, c)
                };
                let start = pt(0);
                let lift = start.z + pr.clearance + 2.0 * h;
                if first {
                    let _ = writeln!(g, "G0 A{tilt:.3} C{c:.3} F{:.0}", sp.rotary * 60.0);
                    first = false;
                } else {
                    let _ = writeln!(g, "G0 C{c:.3} F{:.0}", sp.rotary * 60.0);
                }
                c_prev = c;
                let _ = writeln!(
                    g,
                    "G0 X{:.3} Y{:.3} F{:.0}",
                    start.x,
                    start.y,
                    sp.travel * 60.0
                );
                let _ = writeln!(g, "G0 Z{:.3} F{:.0}", start.z, sp.z * 60.0);
                if retract > 0.0 {
                    let _ = writeln!(g, "G1 E{retract:.5} F{rf:.0}");
                }
                for s in 1..=n_seg {
                    let (a, b) = (pt(s - 1), pt(s));
                    let e = (b - a).norm() * w * h / area;
                    mv(&mut g, "G1", &b, Some(e), sp.axial * 60.0);
                }
                if retract > 0.0 {
                    let _ = writeln!(g, "G1 E{:.5} F{rf:.0}", -retract);
                }
                let end = pt(n_seg);
                let _ = writeln!(g, "G0 Z{:.3} F{:.0}", end.z.max(lift), sp.z * 60.0);
            }
        }
        let _ = writeln!(g, ";PHASE:end");
        let _ = writeln!(g, "G0 Z{safe_z:.3} F{:.0}", sp.z * 60.0);
        let _ = writeln!(g, "G0 A0 C0 F{:.0}", sp.rotary * 60.0);
        let _ = writeln!(g, "{}", profile.gcode.end);
        g
    }
}
