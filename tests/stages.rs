//! The slicing and kinematics stages alone, on models fitted to the fixtures' exact centrelines and
//! sections (no STL, no skeleton extraction): whatever error shows here is the slicer's own.

use nalgebra::{Point2, Point3, Vector3};
use pipeslice::curve::{fit_contour, fit_skeleton, EndConstraints};
use pipeslice::kinematics::{build_program, Item, Kinematics, MoveKind};
use pipeslice::profile::Profile;
use pipeslice::slicing::{plan, PipeModel, SliceParams};
use pipeslice_testkit::{paper_fixtures, PipeSpec};

fn exact_model(spec: &PipeSpec) -> PipeModel {
    let len = spec.centreline.length();
    let n = (len / 0.5).ceil() as usize;
    let pts: Vec<Point3<f64>> = (0..=n)
        .map(|i| spec.centreline.point(len * i as f64 / n as f64))
        .collect();
    let ends = EndConstraints {
        start: Point3::origin(),
        start_dir: Vector3::z_axis(),
        end: spec.centreline.point(len),
        end_dir: spec.centreline.tangent(len),
    };
    let skeleton = fit_skeleton(&pts, &ends, 0.002).unwrap();
    let ring = |s: &pipeslice_testkit::Section| -> Vec<Point2<f64>> {
        (0..360)
            .map(|i| s.point(i as f64 * std::f64::consts::TAU / 360.0))
            .collect()
    };
    PipeModel {
        skeleton,
        outer: fit_contour(&ring(&spec.outer)).unwrap(),
        bore: spec.bore.as_ref().map(|b| fit_contour(&ring(b)).unwrap()),
    }
}

#[test]
fn axial_tips_lie_on_their_offset_surfaces_and_normals_point_up() {
    let profile = Profile::embedded_default();
    let params = SliceParams::from_profile(&profile);
    let kin = Kinematics::from_config(&profile.kinematics);
    for spec in paper_fixtures() {
        let t0 = std::time::Instant::now();
        let model = exact_model(&spec);
        let t1 = std::time::Instant::now();
        let tp = plan(&model, &params).unwrap();
        let t2 = std::time::Instant::now();
        // equal arc-length stations (eq. 3)
        let sm = tp.slice_spacing;
        assert!((sm - profile.process.slice_spacing).abs() < 0.5 * profile.process.slice_spacing);
        for w in tp.stations.windows(2) {
            let s0 = model.skeleton.length_to(w[0].u);
            let s1 = model.skeleton.length_to(w[1].u);
            assert!(((s1 - s0) - sm).abs() < 1e-6, "{}: {}", spec.name, s1 - s0);
        }
        // frames: orthonormal, third column the tangent, rotation-minimizing start
        for st in &tp.stations {
            let m = st.frame.matrix();
            assert!((m * m.transpose() - nalgebra::Matrix3::identity()).norm() < 1e-9);
            assert!((m.column(2) - st.tangent.into_inner()).norm() < 1e-9);
        }
        assert!((tp.stations[0].frame.matrix() - nalgebra::Matrix3::identity()).norm() < 1e-9);
        let mut worst = 0.0f64;
        for layer in &tp.axial {
            for path in &layer.paths {
                for p in &path.points {
                    worst = worst.max(spec.distance_to_outer_offset(&p.tip, layer.depth));
                }
            }
            // neighbouring paths L_m apart
            let n = layer.paths.len();
            for j in 0..n {
                let a = layer.paths[j].points[0].tip;
                let b = layer.paths[(j + 1) % n].points[0].tip;
                let d = (b - a).norm();
                assert!(
                    (d - layer.spacing).abs() < 0.02 * layer.spacing,
                    "{}: {d}",
                    spec.name
                );
            }
        }
        assert!(worst < 0.01, "{}: tip error {worst}", spec.name);
        // machine program: every path's first extrusion with A and C that turn the normal up
        let mesh = spec.mesh();
        let t3 = std::time::Instant::now();
        let (prog, stats) = build_program(&tp, &mesh, &profile).unwrap();
        eprintln!(
            "{}: fit {:.3} s, plan {:.3} s, program {:.3} s, tip error {worst:.5} mm",
            spec.name,
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            t3.elapsed().as_secs_f64()
        );
        assert_eq!(
            stats.axial_paths,
            tp.axial.iter().map(|l| l.paths.len()).sum::<usize>()
        );
        let mut path_starts = 0;
        for item in &prog.items {
            if let Item::Move(m) = item {
                if m.kind == MoveKind::Unretract && m.to.a != 0.0 {
                    let tip = kin.inverse(&m.to.xyz(), m.to.a, m.to.c)
                        - Vector3::new(0.0, 0.0, profile.process.standoff);
                    let h = 1e-5;
                    let f = |q: Point3<f64>| spec.signed_distance_outer(&q);
                    let g = Vector3::new(
                        f(tip + Vector3::x() * h) - f(tip - Vector3::x() * h),
                        f(tip + Vector3::y() * h) - f(tip - Vector3::y() * h),
                        f(tip + Vector3::z() * h) - f(tip - Vector3::z() * h),
                    );
                    let n = g.normalize();
                    let up = kin.forward_dir(&n, m.to.a, m.to.c);
                    let ang = up.dot(&Vector3::z()).clamp(-1.0, 1.0).acos().to_degrees();
                    // paths start at either end; at the top of a bend's inner side the A range
                    // forces a lean of angle(n, +Z) − A_max
                    let forced =
                        (n.z.clamp(-1.0, 1.0).acos().to_degrees() - profile.limits.a[1]).max(0.0);
                    assert!(
                        ang < forced + 0.5,
                        "{}: normal {ang}° off (forced {forced}°)",
                        spec.name
                    );
                    path_starts += 1;
                }
            }
        }
        assert_eq!(path_starts, stats.axial_paths);
    }
}
