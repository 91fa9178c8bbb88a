//! The print head as the motion planner sees it, and what is already there around it, in the
//! *table frame* (the part frame lifted by the standoff: the table surface is z = 0).
//!
//! - [`Clearance`]: how high the tip must be to turn A and C, travel and descend between paths.
//! - [`HeadShape`]: the head's solids in the tip frame (nozzle cone, heater block, carriage, as
//!   in `[head]`), grown as `pipeslice check` grows them (half a bead; the cone by half the
//!   bead's flat top) plus a planning margin, so a pose the planner finds clear is clear for the
//!   check too.
//! - [`Obstacles`]: points of what the head may meet (the table disc, the support tube, the axial
//!   layers and paths already printed) in a two-level grid, for pose tests.
//! - [`avoid_path`]: collision-aware orientation along one axial path. Where the nozzle on the
//!   normal (or at the least lean the A range allows) would meet something, orientations around
//!   it are sampled (azimuth × tilt in a cone up to the head's lean budget), the colliding ones
//!   dropped, and the smoothest sequence chosen by a shortest path over the samples per point
//!   (dynamic programming: least excess lean plus least |ΔA| + |ΔC| between points), after
//!   Zhang et al., "Singularity-aware motion planning for multi-axis additive manufacturing",
//!   IEEE RA-L 6(4), 2021 (their graph search over sampled orientations per waypoint).
//!
//! Modules: `clearance` ([`Clearance`], the table's points), `shape` ([`HeadShape`], the head's
//! parts and the obstacle kinds), `obstacles` ([`Obstacles`]: groups, boxes, the first hit),
//! `avoid` ([`PoseTest`], [`avoid_path`]).

use super::orient::{axes_for_direction, nearest_reachable, Oriented, TiltSide};
use super::{wrap_deg, Axes, Kinematics};
use crate::profile::{Head, Profile};
use nalgebra::{Matrix3, Point3, Vector3};
// lookups only (iteration goes by insertion-ordered lists), so a fast non-random hash
use rustc_hash::FxHashMap as HashMap;

mod avoid;
mod clearance;
mod obstacles;
mod shape;
#[allow(unused_imports)]
use avoid::*;
pub use avoid::{avoid_path, Avoidance, Blocked, PoseTest, AZIMUTHS, EASE_POINTS, TILTS};
#[allow(unused_imports)]
use clearance::*;
pub(crate) use clearance::{table_points, Clearance};
pub use obstacles::Obstacles;
#[allow(unused_imports)]
use obstacles::*;
#[allow(unused_imports)]
use shape::*;
pub use shape::{HeadPart, HeadShape, ObstacleKind, BOX_MARGIN_MM, CONE_MARGIN_MM};

#[cfg(test)]
mod tests;
