//! STL reading (binary and ASCII) into a plain triangle soup. No geometry, no welding.
//!
//! The format is decided by the file's size, not by a leading `solid`: a file of exactly
//! 84 + 50·n bytes whose header count is n is binary (SolidWorks and others write binary
//! files whose header starts with "solid"). Otherwise a file that starts with `solid` and
//! holds no NUL byte is parsed as ASCII (keywords in any case, LF, CRLF or CR-only line
//! ends, any bytes in solid names, several solids); anything else of at least 84 bytes is
//! binary and must match its count (fewer than 50 trailing bytes are tolerated with a
//! warning). Every coordinate must be finite. Errors name the line (ASCII) or the
//! triangle index (binary, 0-based) where the problem is.
//!
//! Memory is bounded by the file: a binary count claiming more triangles than the file holds
//! is an error found before anything is allocated for them.

use nalgebra::Point3;
use thiserror::Error;

/// One triangle as stored in the file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle {
    /// The three corners, file units, file order.
    pub vertices: [Point3<f64>; 3],
}

/// Binary or ASCII.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StlFormat {
    /// 80-byte header, u32 count, 50 bytes a triangle.
    Binary,
    /// `solid ... endsolid`.
    Ascii,
}

/// What the reader found.
#[derive(Debug, Clone)]
pub struct StlData {
    /// All triangles of all solids, in file order.
    pub triangles: Vec<Triangle>,
    /// The format decided from the file's size and content.
    pub format: StlFormat,
    /// One line per oddity tolerated (trailing bytes, several solids...).
    pub warnings: Vec<String>,
}

/// Why a file cannot be read as STL.
#[derive(Debug, Error)]
pub enum StlError {
    /// Reading failed.
    #[error("cannot read the STL file: {0}")]
    Io(#[from] std::io::Error),
    /// The file holds no triangle.
    #[error("the STL file has no triangles; export the model again")]
    Empty,
    /// Binary file shorter than its 84-byte header.
    #[error(
        "the file is only {size} bytes, shorter than a binary STL header (84 bytes) and not \
         ASCII STL: the file is truncated, export it again"
    )]
    TooShort {
        /// File size, bytes.
        size: usize,
    },
    /// Binary file whose count claims more triangles than the file holds.
    #[error(
        "the binary STL is truncated: its header announces {claimed} triangles ({expected} bytes) \
         but the file has {size} bytes, so triangle {first_missing} (0-based) and later are \
         missing; export or copy the file again"
    )]
    Truncated {
        /// Triangles announced by the header.
        claimed: u64,
        /// File size the header implies, bytes.
        expected: u64,
        /// Actual size, bytes.
        size: usize,
        /// Index of the first incomplete triangle.
        first_missing: u64,
    },
    /// Binary file with more data than its count announces.
    #[error(
        "the binary STL header announces {claimed} triangles but the file holds {holds} \
         ({size} bytes): the triangle count is wrong, repair or export the file again"
    )]
    WrongCount {
        /// Triangles announced by the header.
        claimed: u64,
        /// Whole triangles the file's size allows.
        holds: u64,
        /// File size, bytes.
        size: usize,
    },
    /// ASCII syntax error.
    #[error(
        "ASCII STL syntax error at line {line}: expected {expected}, found \"{found}\"; the file \
         is damaged or not an STL file, export it again"
    )]
    Syntax {
        /// 1-based line number.
        line: usize,
        /// What the parser expected.
        expected: &'static str,
        /// What it found (shortened).
        found: String,
    },
    /// ASCII file that ends inside a solid.
    #[error(
        "the ASCII STL ends at line {line} inside a {inside} (expected {expected}): the file is \
         truncated, export or copy it again"
    )]
    AsciiTruncated {
        /// Last line number.
        line: usize,
        /// What was open ("solid", "facet"...).
        inside: &'static str,
        /// What the parser expected.
        expected: &'static str,
    },
    /// Text that is not ASCII STL at all (OBJ, PLY, ...).
    #[error(
        "this is a text file but not an STL file: line 1 is \"{first_line}\" where an ASCII STL \
         starts with \"solid\"{hint}; export the model as STL"
    )]
    NotStl {
        /// The first line, shortened.
        first_line: String,
        /// A guess at what the file is.
        hint: &'static str,
    },
    /// NaN or infinite coordinate.
    #[error(
        "triangle {triangle} (0-based{at}) has a coordinate that is not a finite number \
         ({value}); the exporter wrote a broken triangle, repair the model and export it again"
    )]
    NonFinite {
        /// Index of the triangle in the file, 0-based.
        triangle: usize,
        /// ", line N" for ASCII files, empty for binary.
        at: String,
        /// The offending value as text.
        value: String,
    },
}

/// Reads binary or ASCII STL from any reader (see the module docs for the rules).
pub fn read_stl(mut r: impl std::io::Read) -> Result<StlData, StlError> {
    let mut bytes = Vec::new();
    r.read_to_end(&mut bytes)?;
    parse_stl(&bytes)
}

/// Parses STL from bytes in memory (see the module docs for the rules).
pub fn parse_stl(bytes: &[u8]) -> Result<StlData, StlError> {
    let size = bytes.len();
    let binary_count = bytes
        .get(80..84)
        .map(|c| u64::from(u32::from_le_bytes([c[0], c[1], c[2], c[3]])));
    if let Some(count) = binary_count {
        if 84 + 50 * count == size as u64 {
            return parse_binary(bytes, count, Vec::new());
        }
    }
    let starts_solid = starts_with_solid(bytes);
    let has_nul = bytes.contains(&0);
    if starts_solid && !has_nul {
        return parse_ascii(bytes);
    }
    if size == 0 {
        return Err(StlError::Empty);
    }
    if !has_nul && looks_like_text(bytes) {
        let first_line = first_line(bytes);
        let hint = guess_text_kind(bytes);
        return Err(StlError::NotStl { first_line, hint });
    }
    let Some(count) = binary_count else {
        return Err(StlError::TooShort { size });
    };
    let expected = 84 + 50 * count;
    if (size as u64) < expected {
        return Err(StlError::Truncated {
            claimed: count,
            expected,
            size,
            first_missing: (size as u64 - 84) / 50,
        });
    }
    let extra = size as u64 - expected;
    if extra >= 50 {
        return Err(StlError::WrongCount {
            claimed: count,
            holds: (size as u64 - 84) / 50,
            size,
        });
    }
    let warnings = vec![format!(
        "the binary STL has {extra} trailing byte(s) after its {count} triangles; ignored"
    )];
    parse_binary(bytes, count, warnings)
}

fn starts_with_solid(bytes: &[u8]) -> bool {
    let t = trim_start(bytes);
    t.len() >= 5 && t[..5].eq_ignore_ascii_case(b"solid")
}

fn trim_start(bytes: &[u8]) -> &[u8] {
    let skip = bytes.iter().take_while(|b| b.is_ascii_whitespace()).count();
    &bytes[skip..]
}

/// True when the first kilobyte is mostly printable text.
fn looks_like_text(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(1024)];
    let printable = head
        .iter()
        .filter(|b| b.is_ascii_graphic() || b.is_ascii_whitespace() || **b >= 0x80)
        .count();
    printable * 100 >= head.len() * 95
}

fn first_line(bytes: &[u8]) -> String {
    let t = trim_start(bytes);
    let end = t
        .iter()
        .position(|b| *b == b'\n' || *b == b'\r')
        .unwrap_or(t.len());
    shorten(&String::from_utf8_lossy(&t[..end]))
}

fn shorten(s: &str) -> String {
    let mut out: String = s.chars().take(60).collect();
    if s.chars().count() > 60 {
        out.push_str("...");
    }
    out
}

fn guess_text_kind(bytes: &[u8]) -> &'static str {
    let t = trim_start(bytes);
    let line = &t[..t
        .iter()
        .position(|b| *b == b'\n' || *b == b'\r')
        .unwrap_or(t.len())];
    let starts = |p: &[u8]| line.len() >= p.len() && line[..p.len()].eq_ignore_ascii_case(p);
    let has = |p: &[u8]| t.windows(p.len()).any(|w| w == p);
    if starts(b"ply") {
        " (it looks like a PLY file)"
    } else if starts(b"v ") || starts(b"o ") || starts(b"mtllib") || has(b"\nv ") || has(b"\nf ") {
        " (it looks like a Wavefront OBJ file)"
    } else if starts(b"<?xml") || starts(b"<") {
        " (it looks like XML, perhaps 3MF or AMF)"
    } else if starts(b"iso-10303") {
        " (it looks like a STEP file)"
    } else {
        ""
    }
}

fn parse_binary(bytes: &[u8], count: u64, warnings: Vec<String>) -> Result<StlData, StlError> {
    if count == 0 {
        return Err(StlError::Empty);
    }
    // the caller checked that the file holds `count` triangles
    let n = usize::try_from(count).map_err(|_| StlError::WrongCount {
        claimed: count,
        holds: 0,
        size: bytes.len(),
    })?;
    let mut triangles = Vec::with_capacity(n);
    for (i, rec) in bytes[84..].chunks_exact(50).take(n).enumerate() {
        let f = |k: usize| {
            let o = 12 + 4 * k;
            f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]])
        };
        let mut vertices = [Point3::origin(); 3];
        for (j, v) in vertices.iter_mut().enumerate() {
            let (x, y, z) = (f(3 * j), f(3 * j + 1), f(3 * j + 2));
            for c in [x, y, z] {
                if !c.is_finite() {
                    return Err(StlError::NonFinite {
                        triangle: i,
                        at: String::new(),
                        value: c.to_string(),
                    });
                }
            }
            *v = Point3::new(f64::from(x), f64::from(y), f64::from(z));
        }
        triangles.push(Triangle { vertices });
    }
    Ok(StlData {
        triangles,
        format: StlFormat::Binary,
        warnings,
    })
}

/// Splits into (1-based line number, line) with LF, CRLF or CR-only line ends.
fn lines(bytes: &[u8]) -> Vec<(usize, &[u8])> {
    let mut out = Vec::new();
    let mut start = 0;
    let mut line = 1;
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'\n' => {
                out.push((line, &bytes[start..i]));
                line += 1;
                start = i + 1;
            }
            b'\r' => {
                out.push((line, &bytes[start..i]));
                line += 1;
                if bytes.get(i + 1) == Some(&b'\n') {
                    i += 1;
                }
                start = i + 1;
            }
            _ => {}
        }
        i += 1;
    }
    if start < bytes.len() {
        out.push((line, &bytes[start..]));
    }
    out
}

#[derive(Clone, Copy, PartialEq)]
enum AsciiState {
    /// Expect `solid` (or end of file after at least one solid).
    Outside,
    /// Inside a solid: expect `facet` or `endsolid`.
    Solid,
    /// Expect `outer loop`.
    Facet,
    /// Expect vertex k (0..3) or, when k == 3, `endloop`.
    Loop(usize),
    /// Expect `endfacet`.
    EndFacet,
}

fn parse_ascii(bytes: &[u8]) -> Result<StlData, StlError> {
    let mut triangles = Vec::new();
    let mut warnings = Vec::new();
    let mut state = AsciiState::Outside;
    let mut solids = 0usize;
    let mut cur = [Point3::origin(); 3];
    let mut last_line = 0;
    for (ln, line) in lines(bytes) {
        last_line = ln;
        let mut toks = line
            .split(|b| b.is_ascii_whitespace())
            .filter(|t| !t.is_empty());
        let Some(kw) = toks.next() else { continue };
        let is = |k: &[u8]| kw.eq_ignore_ascii_case(k);
        let syntax = |expected: &'static str| StlError::Syntax {
            line: ln,
            expected,
            found: shorten(String::from_utf8_lossy(line).trim()),
        };
        match state {
            AsciiState::Outside => {
                if is(b"solid") {
                    solids += 1;
                    state = AsciiState::Solid;
                } else {
                    return Err(syntax("\"solid\""));
                }
            }
            AsciiState::Solid => {
                if is(b"facet") {
                    // the normal is ignored: it is recomputed from the vertices
                    state = AsciiState::Facet;
                } else if is(b"endsolid") {
                    state = AsciiState::Outside;
                } else {
                    return Err(syntax("\"facet\" or \"endsolid\""));
                }
            }
            AsciiState::Facet => {
                let second = toks.next();
                if is(b"outer") && second.is_some_and(|s| s.eq_ignore_ascii_case(b"loop")) {
                    state = AsciiState::Loop(0);
                } else {
                    return Err(syntax("\"outer loop\""));
                }
            }
            AsciiState::Loop(k) if k < 3 => {
                if !is(b"vertex") {
                    return Err(syntax("\"vertex x y z\""));
                }
                let mut c = [0.0f64; 3];
                for slot in c.iter_mut() {
                    let t = toks.next().ok_or_else(|| syntax("\"vertex x y z\""))?;
                    let s = std::str::from_utf8(t).map_err(|_| syntax("a number"))?;
                    let v: f64 = s.parse().map_err(|_| syntax("a number"))?;
                    if !v.is_finite() {
                        return Err(StlError::NonFinite {
                            triangle: triangles.len(),
                            at: format!(", line {ln}"),
                            value: s.to_string(),
                        });
                    }
                    *slot = v;
                }
                if toks.next().is_some() {
                    return Err(syntax("exactly three coordinates after \"vertex\""));
                }
                cur[k] = Point3::new(c[0], c[1], c[2]);
                state = AsciiState::Loop(k + 1);
            }
            AsciiState::Loop(_) => {
                if is(b"endloop") {
                    state = AsciiState::EndFacet;
                } else if is(b"vertex") {
                    return Err(syntax("\"endloop\" (a facet has exactly three vertices)"));
                } else {
                    return Err(syntax("\"endloop\""));
                }
            }
            AsciiState::EndFacet => {
                if is(b"endfacet") {
                    triangles.push(Triangle { vertices: cur });
                    state = AsciiState::Solid;
                } else {
                    return Err(syntax("\"endfacet\""));
                }
            }
        }
    }
    let (inside, expected) = match state {
        AsciiState::Outside => ("", ""),
        AsciiState::Solid => ("solid", "\"facet\" or \"endsolid\""),
        AsciiState::Facet => ("facet", "\"outer loop\""),
        AsciiState::Loop(k) if k < 3 => ("facet", "\"vertex x y z\""),
        AsciiState::Loop(_) => ("facet", "\"endloop\""),
        AsciiState::EndFacet => ("facet", "\"endfacet\""),
    };
    if !inside.is_empty() {
        return Err(StlError::AsciiTruncated {
            line: last_line,
            inside,
            expected,
        });
    }
    if triangles.is_empty() {
        return Err(StlError::Empty);
    }
    if solids > 1 {
        warnings.push(format!(
            "the ASCII STL holds {solids} solids; their triangles were read as one model"
        ));
    }
    Ok(StlData {
        triangles,
        format: StlFormat::Ascii,
        warnings,
    })
}

/// Writes a binary STL (80-byte header from `header`, triangles with their unit normals).
pub fn write_binary_stl(
    mut w: impl std::io::Write,
    header: &str,
    triangles: &[[Point3<f64>; 3]],
) -> std::io::Result<()> {
    let mut head = [b' '; 80];
    for (d, s) in head.iter_mut().zip(header.bytes()) {
        *d = s;
    }
    w.write_all(&head)?;
    let count = u32::try_from(triangles.len())
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "too many triangles"))?;
    w.write_all(&count.to_le_bytes())?;
    let mut buf = Vec::with_capacity(50);
    for t in triangles {
        let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
        let n = if n.norm() > 0.0 { n.normalize() } else { n };
        buf.clear();
        for v in [n.x, n.y, n.z] {
            buf.extend_from_slice(&(v as f32).to_le_bytes());
        }
        for p in t {
            for v in [p.x, p.y, p.z] {
                buf.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
        buf.extend_from_slice(&[0, 0]);
        w.write_all(&buf)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri(o: f64) -> [Point3<f64>; 3] {
        [
            Point3::new(o, 0.0, 0.0),
            Point3::new(o + 1.0, 0.0, 0.0),
            Point3::new(o, 1.0, 0.5),
        ]
    }

    fn binary(header: &str, n: usize) -> Vec<u8> {
        let tris: Vec<_> = (0..n).map(|i| tri(i as f64)).collect();
        let mut out = Vec::new();
        write_binary_stl(&mut out, header, &tris).unwrap();
        out
    }

    const ASCII: &str = "solid one\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   \
        vertex 1 0 0\n   vertex 0 1 0.5\n  endloop\n endfacet\nendsolid one\n";

    #[test]
    fn binary_round_trip_even_with_solid_header() {
        let bytes = binary("solid SolidWorks export", 3);
        let d = read_stl(&bytes[..]).unwrap();
        assert_eq!(d.format, StlFormat::Binary);
        assert_eq!(d.triangles.len(), 3);
        assert_eq!(d.triangles[2].vertices, tri(2.0));
        assert!(d.warnings.is_empty());
    }

    #[test]
    fn binary_trailing_bytes_warn() {
        let mut bytes = binary("solid x", 2);
        bytes.push(b'\n');
        let d = read_stl(&bytes[..]).unwrap();
        assert_eq!(d.triangles.len(), 2);
        assert_eq!(d.warnings.len(), 1);
        assert!(d.warnings[0].contains("1 trailing byte"));
    }

    #[test]
    fn binary_truncated_and_wrong_count() {
        let bytes = binary("x", 4);
        match read_stl(&bytes[..bytes.len() - 60]) {
            Err(StlError::Truncated {
                claimed: 4,
                first_missing: 2,
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        let mut bytes = binary("x", 4);
        bytes[80..84].copy_from_slice(&2u32.to_le_bytes());
        match read_stl(&bytes[..]) {
            Err(StlError::WrongCount {
                claimed: 2,
                holds: 4,
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        // a count of 4 billion must not allocate anything
        let mut bytes = binary("x", 1);
        bytes[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            read_stl(&bytes[..]),
            Err(StlError::Truncated {
                first_missing: 1,
                ..
            })
        ));
        assert!(matches!(
            read_stl(&binary("x", 0)[..]),
            Err(StlError::Empty)
        ));
        assert!(matches!(
            read_stl(&[1u8, 0, 2][..]),
            Err(StlError::TooShort { size: 3 })
        ));
        assert!(matches!(read_stl(&[][..]), Err(StlError::Empty)));
    }

    #[test]
    fn binary_nan_names_the_triangle() {
        let mut bytes = binary("x", 3);
        let off = 84 + 50 * 2 + 12 + 4;
        bytes[off..off + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        match read_stl(&bytes[..]) {
            Err(StlError::NonFinite { triangle: 2, .. }) => {}
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn ascii_variants() {
        let d = read_stl(ASCII.as_bytes()).unwrap();
        assert_eq!(d.format, StlFormat::Ascii);
        assert_eq!(d.triangles.len(), 1);
        assert_eq!(d.triangles[0].vertices, tri(0.0));
        let upper = ASCII.to_uppercase().replace('\n', "\r");
        let d = read_stl(upper.as_bytes()).unwrap();
        assert_eq!(d.triangles[0].vertices, tri(0.0));
        let crlf = ASCII.replace('\n', "\r\n").replace("one", "月亮");
        let d = read_stl(crlf.as_bytes()).unwrap();
        assert_eq!(d.triangles[0].vertices, tri(0.0));
        let two = format!("{ASCII}{ASCII}");
        let d = read_stl(two.as_bytes()).unwrap();
        assert_eq!(d.triangles.len(), 2);
        assert_eq!(d.warnings.len(), 1);
    }

    #[test]
    fn ascii_errors_name_the_line() {
        let cut = &ASCII[..ASCII.find("endloop").unwrap()];
        match read_stl(cut.as_bytes()) {
            Err(StlError::AsciiTruncated { line: 7, .. }) => {}
            other => panic!("{other:?}"),
        }
        let bad = ASCII.replace("vertex 1 0 0", "vertex 1 zero 0");
        match read_stl(bad.as_bytes()) {
            Err(StlError::Syntax { line: 5, .. }) => {}
            other => panic!("{other:?}"),
        }
        let nan = ASCII.replace("vertex 1 0 0", "vertex 1 nan 0");
        match read_stl(nan.as_bytes()) {
            Err(StlError::NonFinite { triangle: 0, .. }) => {}
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            read_stl("solid e\nendsolid e\n".as_bytes()),
            Err(StlError::Empty)
        ));
        let obj = "# made by hand\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        match read_stl(obj.as_bytes()) {
            Err(e @ StlError::NotStl { .. }) => assert!(e.to_string().contains("OBJ")),
            other => panic!("{other:?}"),
        }
    }

    proptest::proptest! {
        #![proptest_config(crate::proptest_config(256))]
        /// Damaged files give an answer, never a panic; a successful read is never empty.
        #[test]
        fn damaged_files_never_panic(
            cut in 0usize..400,
            flips in proptest::collection::vec((0usize..400, proptest::prelude::any::<u8>()), 0..6),
            ascii in proptest::prelude::any::<bool>(),
        ) {
            let mut bytes = if ascii { ASCII.repeat(3).into_bytes() } else { binary("solid x", 5) };
            for (at, b) in flips {
                if let Some(x) = bytes.get_mut(at) {
                    *x = b;
                }
            }
            bytes.truncate(cut.min(bytes.len()));
            if let Ok(d) = parse_stl(&bytes) {
                proptest::prop_assert!(!d.triangles.is_empty());
                for t in &d.triangles {
                    for v in &t.vertices {
                        proptest::prop_assert!(v.x.is_finite() && v.y.is_finite() && v.z.is_finite());
                    }
                }
            }
        }
    }
}
