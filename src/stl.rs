//! STL reading (binary and ASCII) into a plain triangle soup. No geometry, no welding.
//! OWNER: helper "stl+mesh" — replace this placeholder.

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
}

/// Reads binary or ASCII STL from any reader.
pub fn read_stl(mut r: impl std::io::Read) -> Result<StlData, StlError> {
    let mut bytes = Vec::new();
    r.read_to_end(&mut bytes)?;
    let _ = bytes;
    todo!("stl reader")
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
