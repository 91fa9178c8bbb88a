//! Every file of the shared corpus through `read_stl` and `prepare`, each with its expected
//! outcome.

use pipeslice::mesh::{prepare, MeshError, Part, PrepareOptions};
use pipeslice::stl::{read_stl, StlError};

const CORPUS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/corpus/");

#[derive(Debug)]
enum Outcome {
    Read(StlError),
    Mesh(MeshError),
    Part(Box<Part>),
}

fn run(rel: &str) -> Outcome {
    let t0 = std::time::Instant::now();
    let f = std::fs::File::open(format!("{CORPUS}{rel}")).unwrap();
    let out = match read_stl(std::io::BufReader::new(f)) {
        Err(e) => Outcome::Read(e),
        Ok(d) => match prepare(&d.triangles, &PrepareOptions::default()) {
            Err(e) => Outcome::Mesh(e),
            Ok(p) => Outcome::Part(Box::new(p)),
        },
    };
    let dt = t0.elapsed().as_secs_f64();
    assert!(dt < 10.0, "{rel} took {dt:.1} s");
    out
}

#[test]
fn probe() {
    for dir in ["real", "bad"] {
        let mut names: Vec<_> = std::fs::read_dir(format!("{CORPUS}{dir}"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        for n in names {
            let rel = format!("{dir}/{n}");
            let t0 = std::time::Instant::now();
            let o = run(&rel);
            let s = match &o {
                Outcome::Read(e) => format!("READ {e:?}\n    {e}"),
                Outcome::Mesh(e) => format!("MESH {e}"),
                Outcome::Part(p) => format!("PART warnings {:?} hollow {} bbox {:?}", p.warnings, p.is_hollow(), p.bbox()),
            };
            println!("{rel} [{:.2}s]: {s}", t0.elapsed().as_secs_f64());
        }
    }
}
