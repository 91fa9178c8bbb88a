//! Skeleton extraction: mean-curvature-flow contraction (Tagliasacchi et al. 2012) of the pipe's
//! outer wall closed at its ends, the main path between the end faces, then refinement to the
//! centroids of the mesh's cross-sections. OWNER: helper "skeleton" — replace this placeholder.

use crate::mesh::Part;
use nalgebra::Point3;
use thiserror::Error;

/// An ordered polyline from the bottom end face to the top end face, part frame.
#[derive(Debug, Clone, Default)]
pub struct Skeleton {
    /// Points from bottom to top.
    pub points: Vec<Point3<f64>>,
}

/// Options of skeleton extraction.
#[derive(Debug, Clone)]
pub struct SkeletonOptions {
    /// Refine the MCF curve to cross-section centroids (default true).
    pub refine: bool,
}

impl Default for SkeletonOptions {
    fn default() -> Self {
        SkeletonOptions { refine: true }
    }
}

/// Why no skeleton could be found.
#[derive(Debug, Error)]
pub enum SkeletonError {
    /// Placeholder.
    #[error("{0}")]
    Failed(String),
}

/// Both stages of skeleton extraction.
#[derive(Debug, Clone)]
pub struct SkeletonResult {
    /// The MCF skeleton graph's main path, bottom to top.
    pub raw: Skeleton,
    /// The refined skeleton (cross-section centroids), bottom to top, ending exactly at the
    /// end-face centres. Equal to `raw` when refinement is off.
    pub refined: Skeleton,
}

/// Extracts the skeleton of a placed pipe. `progress(stage, fraction)` is called now and then.
pub fn extract(
    part: &Part,
    opts: &SkeletonOptions,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<SkeletonResult, SkeletonError> {
    let _ = (part, opts, progress);
    todo!("skeleton")
}
