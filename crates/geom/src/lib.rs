//! # pipeslice-geom
//!
//! pipeslice's geometry kernel: the questions every stage asks of triangles, planes and polygons,
//! answered once. It depends on nalgebra only and knows nothing of pipes, printers or files.
//!
//! | module | owns |
//! |---|---|
//! | [`query`] | closest point on a triangle (Ericson 5.1.5) |

pub mod query;
