//! The whole job: STL → G-code. OWNER: lead.
use thiserror::Error;
/// Any error of the pipeline.
#[derive(Debug, Error)]
pub enum Error {}
/// Options.
#[derive(Debug, Clone, Default)]
pub struct SliceOptions {}
/// Result.
#[derive(Debug, Clone)]
pub struct SliceResult {}
/// Runs the job.
pub fn slice() {}
