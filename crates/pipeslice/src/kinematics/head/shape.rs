//! The head's shape in the tip frame (nozzle cone, heater block, carriage) and the kinds of
//! obstacle it can meet.

#[allow(unused_imports)]
use super::*;

/// Which part of the head.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadPart {
    /// The nozzle cone, from the tip flat to the heater block.
    Cone,
    /// The heater block, `head.nozzle_length` above the tip.
    Block,
    /// The carriage, above the heater block.
    Carriage,
}

impl HeadPart {
    /// In words.
    pub fn name(self) -> &'static str {
        match self {
            HeadPart::Cone => "nozzle cone",
            HeadPart::Block => "heater block",
            HeadPart::Carriage => "carriage",
        }
    }
}

/// What an obstacle point belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleKind {
    /// The rotary table disc.
    Table,
    /// The support tube.
    Support,
    /// An axial layer printed before this one.
    EarlierLayer,
    /// A path of this layer printed before this one.
    EarlierPath,
    /// This path's own stretch printed before (more than the check's ignored distance back).
    ThisPath,
}

impl ObstacleKind {
    /// In words.
    pub fn name(self) -> &'static str {
        match self {
            ObstacleKind::Table => "the table",
            ObstacleKind::Support => "the support tube",
            ObstacleKind::EarlierLayer => "an axial layer printed before",
            ObstacleKind::EarlierPath => "a path of this layer printed before",
            ObstacleKind::ThisPath => "this path's own stretch printed before",
        }
    }
}

/// Planning margin added to the head's boxes (heater block, carriage) beyond the check's growth,
/// mm: half the 1 mm spacing of the obstacle samples along a path, plus the firmware's
/// interpolation between planned points.
pub const BOX_MARGIN_MM: f64 = 0.5;

/// Planning margin added to the nozzle cone's radius beyond the check's growth, mm (the cone
/// works beside the beads: a larger margin would make every pose next to a bead collide).
pub const CONE_MARGIN_MM: f64 = 0.1;

/// The head's solids in the tip frame (machine axes, origin at the tip), grown like
/// `pipeslice check`'s (boxes by half a bead width, the cone by half the bead's flat top, only
/// material more than a layer above the tip plane counts) plus [`BOX_MARGIN_MM`] and
/// [`CONE_MARGIN_MM`].
#[derive(Debug, Clone)]
pub struct HeadShape {
    pub(super) head: Head,
    /// Growth of the boxes, mm.
    pub(super) grow: f64,
    /// Growth of the cone's radius, mm.
    pub(super) grow_cone: f64,
    /// Material counts only above this height over the tip, mm.
    pub(super) above: f64,
    /// Largest horizontal reach of any grown solid from the nozzle axis, mm.
    pub(super) lateral: f64,
    /// Highest point of the grown head above the tip, mm.
    pub(super) top: f64,
    /// Per solid (cone, block, carriage): lowest and highest height above the tip and largest
    /// distance from the nozzle axis, grown, mm.
    pub(super) zones: [(f64, f64, f64); 3],
    /// Per solid (cone, block, carriage): half sizes in x and y and the heights of a box that
    /// holds it, grown, mm.
    pub(super) boxes: [(f64, f64, f64, f64); 3],
}

impl HeadShape {
    /// The head of `profile`.
    pub fn new(profile: &Profile) -> HeadShape {
        let p = &profile.process;
        let grow = 0.5 * p.path_width + BOX_MARGIN_MM;
        let grow_cone = 0.5 * (p.path_width - p.layer_height.min(p.support_layer_height)).max(0.0)
            + CONE_MARGIN_MM;
        let above = p.layer_height.max(p.support_layer_height);
        HeadShape::with_head(profile.head.clone(), grow, grow_cone, above)
    }

    pub(super) fn with_head(head: Head, grow: f64, grow_cone: f64, above: f64) -> HeadShape {
        let top = head.carriage_z().1 + grow;
        let (b0, b1) = head.block_z();
        let (c0, c1) = head.carriage_z();
        let half_diag = |s: [f64; 3]| (0.5 * s[0] + grow).hypot(0.5 * s[1] + grow);
        let zones = [
            (
                above,
                head.nozzle_length,
                head.cone_radius_at(f64::INFINITY)
                    .max(head.cone_radius_at(0.0))
                    + grow_cone,
            ),
            (b0 - grow, b1 + grow, half_diag(head.heater_block)),
            (c0 - grow, c1 + grow, half_diag(head.carriage)),
        ];
        // the widest zone: a grown box's half diagonal, hypot(x/2 + g, y/2 + g), is up to
        // g·(√2 − 1) more than the head's reach plus g
        let lateral = zones.iter().map(|z| z.2).fold(
            (head.reach() + grow).max(head.cone_radius_at(f64::INFINITY) + grow_cone),
            f64::max,
        );
        let cone_r = zones[0].2;
        let g = grow;
        let boxes = [
            (cone_r, cone_r, above, head.nozzle_length),
            (
                0.5 * head.heater_block[0] + g,
                0.5 * head.heater_block[1] + g,
                b0 - g,
                b1 + g,
            ),
            (
                0.5 * head.carriage[0] + g,
                0.5 * head.carriage[1] + g,
                c0 - g,
                c1 + g,
            ),
        ];
        HeadShape {
            head,
            grow,
            grow_cone,
            above,
            lateral,
            top,
            zones,
            boxes,
        }
    }

    /// The same head with a nozzle `length` mm long (the heater block and carriage that far
    /// above the tip, the cone as wide at its top).
    pub fn with_nozzle_length(&self, length: f64) -> HeadShape {
        let mut head = self.head.clone();
        head.nozzle_length = length;
        HeadShape::with_head(head, self.grow, self.grow_cone, self.above)
    }

    /// The nozzle length, mm.
    pub fn nozzle_length(&self) -> f64 {
        self.head.nozzle_length
    }

    /// The head part a tip-frame point `q` lies in, if any.
    pub fn hit(&self, q: &Vector3<f64>) -> Option<HeadPart> {
        if q.z <= self.above || q.z > self.top {
            return None;
        }
        let h = &self.head;
        let g = self.grow;
        if q.z <= h.nozzle_length {
            let r = h.cone_radius_at(q.z) + self.grow_cone;
            if q.x * q.x + q.y * q.y <= r * r {
                return Some(HeadPart::Cone);
            }
        }
        let in_box = |size: [f64; 3], z0: f64, z1: f64| {
            q.x.abs() <= 0.5 * size[0] + g && q.y.abs() <= 0.5 * size[1] + g && {
                q.z >= z0 - g && q.z <= z1 + g
            }
        };
        let (b0, b1) = h.block_z();
        if in_box(h.heater_block, b0, b1) {
            return Some(HeadPart::Block);
        }
        let (c0, c1) = h.carriage_z();
        if in_box(h.carriage, c0, c1) {
            return Some(HeadPart::Carriage);
        }
        None
    }

    /// Whether an axis-aligned tip-frame box (centre `q`, half extents `e`) certainly misses
    /// the head: it misses the cone's bounding box (a square of the cone's top radius from
    /// `above` to the nozzle length) and the heater block's and the carriage's grown boxes.
    /// Tighter than [`HeadShape::misses_sphere`] where a box's corner is not the
    /// circumscribed cylinder's (beside the carriage's corners, the table disc).
    pub(super) fn misses_box(&self, q: &Vector3<f64>, e: &Vector3<f64>) -> bool {
        let s = PLANE_SLACK_MM;
        let (ax, ay) = (q.x.abs() - e.x - s, q.y.abs() - e.y - s);
        let (zlo, zhi) = (q.z - e.z - s, q.z + e.z + s);
        self.boxes
            .iter()
            .all(|&(hx, hy, z0, z1)| ax > hx || ay > hy || zhi < z0 || zlo > z1)
    }

    /// Whether a sphere (centre `q` in the tip frame, radius `rho`) certainly misses the head.
    pub(super) fn misses_sphere(&self, q: &Vector3<f64>, rho: f64) -> bool {
        if q.z + rho <= self.above
            || q.z - rho > self.top
            || q.x * q.x + q.y * q.y > (self.lateral + rho).powi(2)
        {
            return true;
        }
        let lat2 = q.x * q.x + q.y * q.y;
        self.zones.iter().all(|&(z0, z1, lat)| {
            q.z + rho < z0 || q.z - rho > z1 || lat2 > (lat + rho) * (lat + rho)
        })
    }
}
