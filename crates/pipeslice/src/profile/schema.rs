//! The profile's schema: one struct per TOML table (`deny_unknown_fields` everywhere), the serde
//! defaults of the optional keys, and the small values derived from a table (the head's solids,
//! the fan's PWM).

use serde::{Deserialize, Serialize};

/// Which machine axis the A axis is parallel to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AAxis {
    /// A rotates about machine +X.
    X,
    /// A rotates about machine +Y.
    Y,
}

/// How E values are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ExtrusionMode {
    /// `M83`: every E is the filament length of its own move.
    Relative,
    /// `M82`: E is the running total.
    Absolute,
}

/// `[filament]`
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Filament {
    /// Filament diameter, mm.
    pub diameter: f64,
    /// Density, g/cm³ (for the mass in the header).
    #[serde(default = "default_density")]
    pub density: f64,
}

fn default_density() -> f64 {
    1.25
}

/// `[temperature]`
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Temperature {
    /// Nozzle temperature, °C.
    pub nozzle: f64,
    /// Bed temperature, °C; 0 leaves the bed off.
    #[serde(default)]
    pub bed: f64,
}

/// `[kinematics]`: the table-tilting chain
/// `m = pivot + R_a(a_sign·A) · ( R_z(c_sign·C) · p + (0, 0, table_offset) )`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct KinematicsConfig {
    /// Axis the A rotation is about.
    pub a_axis: AAxis,
    /// Machine coordinates (mm) where the A axis meets the C axis, at A = C = 0.
    pub pivot: [f64; 3],
    /// Distance along the C axis from the pivot to the table surface, mm.
    pub table_offset: f64,
    /// +1 or -1: direction of positive A.
    pub a_sign: i32,
    /// +1 or -1: direction of positive C.
    pub c_sign: i32,
}

/// `[limits]`: travel of the nozzle tip in the machine frame, and of the rotary axes.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// X range, mm.
    pub x: [f64; 2],
    /// Y range, mm.
    pub y: [f64; 2],
    /// Z range, mm.
    pub z: [f64; 2],
    /// A range, degrees.
    pub a: [f64; 2],
    /// C range, degrees; `None` is unbounded (slip ring).
    #[serde(default)]
    pub c: Option<[f64; 2]>,
}

/// `[process]`
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Process {
    /// Radial thickness of one axial layer, mm.
    pub layer_height: f64,
    /// Path spacing L_m along a layer's perimeter, and bead width, mm.
    pub path_width: f64,
    /// Minimum wall of the support tube, mm.
    pub support_wall: f64,
    /// Arc length S_m between tangent-plane slices along the skeleton, mm.
    pub slice_spacing: f64,
    /// Planar layer height of the support tube, mm.
    #[serde(default = "default_support_layer_height")]
    pub support_layer_height: f64,
    /// A angle of the axial phase, degrees: +90 or -90.
    #[serde(default = "default_tilt")]
    pub tilt: f64,
    /// Clearance kept above the part by travels and rotations, mm.
    #[serde(default = "default_clearance")]
    pub clearance: f64,
    /// Length of support tube between the table and the pipe's base face, mm (the paper's
    /// "support length" that sets point H): the head must reach the base face without touching
    /// the tilted table.
    #[serde(default = "default_standoff")]
    pub standoff: f64,
    /// Largest overhang of the support tube's wall from its layers' build direction, degrees:
    /// while the planar layers' wall overhangs by at most this, the support is printed in planar
    /// layers at A = C = 0; beyond it, in layers tilted toward the skeleton's tangent.
    #[serde(default = "default_support_overhang")]
    pub support_overhang: f64,
    /// Relative (M83) or absolute (M82) E.
    #[serde(default = "default_extrusion")]
    pub extrusion: ExtrusionMode,
}

fn default_support_layer_height() -> f64 {
    0.2
}
fn default_tilt() -> f64 {
    90.0
}
fn default_clearance() -> f64 {
    5.0
}
fn default_standoff() -> f64 {
    30.0
}
fn default_support_overhang() -> f64 {
    45.0
}
fn default_extrusion() -> ExtrusionMode {
    ExtrusionMode::Relative
}

/// `[speed]`: mm/s, rotary deg/s.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Speed {
    /// Support perimeters, mm/s.
    pub support: f64,
    /// First support layer, mm/s.
    pub first_layer: f64,
    /// Axial paths, mm/s.
    pub axial: f64,
    /// Travel, mm/s.
    pub travel: f64,
    /// Lifts and descents, mm/s.
    pub z: f64,
    /// Pure rotary moves, deg/s.
    pub rotary: f64,
}

/// `[retraction]`
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Retraction {
    /// Filament length pulled back before travels, mm; 0 disables.
    pub length: f64,
    /// Filament speed of retraction, mm/s.
    pub speed: f64,
}

/// `[machine]`: firmware feed and acceleration limits (M203, M201), X Y Z A C E.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Machine {
    /// Maximum feed per axis: X Y Z mm/s, A C deg/s, E mm/s.
    pub max_feed: [f64; 6],
    /// Maximum acceleration per axis: X Y Z mm/s², A C deg/s², E mm/s².
    pub max_accel: [f64; 6],
}

/// `[head]`: the print head in the nozzle-tip frame (tip at the origin, +Z up the nozzle).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Head {
    /// Diameter of the flat at the nozzle tip, mm.
    pub nozzle_tip_diameter: f64,
    /// Height of the nozzle cone from tip to heater block, mm.
    pub nozzle_length: f64,
    /// Diameter of the cone where it meets the heater block, mm.
    pub nozzle_diameter: f64,
    /// Heater block size x y z, mm, centred on the nozzle axis, above the cone.
    pub heater_block: [f64; 3],
    /// Carriage box size x y z, mm, centred on the nozzle axis, above the heater block.
    pub carriage: [f64; 3],
}

impl Head {
    /// Radius of the nozzle cone at height `z` above the tip (clamped to the cone), mm.
    pub fn cone_radius_at(&self, z: f64) -> f64 {
        let (r_tip, r_noz) = (0.5 * self.nozzle_tip_diameter, 0.5 * self.nozzle_diameter);
        let t = if self.nozzle_length > 0.0 {
            (z / self.nozzle_length).clamp(0.0, 1.0)
        } else {
            1.0
        };
        r_tip + (r_noz - r_tip) * t
    }

    /// Lowest height of the nozzle cone above the tip at horizontal distance `d` from the
    /// axis (0 within the tip flat), or `None` beyond the cone, mm.
    pub fn cone_height_at(&self, d: f64) -> Option<f64> {
        let (r_tip, r_noz) = (0.5 * self.nozzle_tip_diameter, 0.5 * self.nozzle_diameter);
        if d > r_noz.max(r_tip) {
            None
        } else if d <= r_tip || r_noz <= r_tip {
            Some(0.0)
        } else {
            Some(self.nozzle_length * (d - r_tip) / (r_noz - r_tip))
        }
    }

    /// Bottom and top of the heater block above the tip, mm.
    pub fn block_z(&self) -> (f64, f64) {
        (
            self.nozzle_length,
            self.nozzle_length + self.heater_block[2],
        )
    }

    /// Bottom and top of the carriage box above the tip, mm.
    pub fn carriage_z(&self) -> (f64, f64) {
        let z0 = self.block_z().1;
        (z0, z0 + self.carriage[2])
    }

    /// Half-angle of the nozzle cone's side from the nozzle axis, degrees.
    pub fn cone_half_angle_deg(&self) -> f64 {
        let dr = 0.5 * (self.nozzle_diameter - self.nozzle_tip_diameter);
        if self.nozzle_length > 0.0 {
            dr.max(0.0).atan2(self.nozzle_length).to_degrees()
        } else {
            90.0
        }
    }

    /// The largest lean of the nozzle off the surface normal that a layer of `layer_height`
    /// tolerates, degrees: where the edge of the tilted flat drops by (flat/2)·sin τ = 3/4 of a
    /// layer height (the planner lifts the tip by that drop, so the flat's centre then stands up
    /// to 3/4 of a layer above the bead it lays: beyond that the bead is laid rather than
    /// pressed), or where the cone's side comes within 5° of the layer surface (90° − its
    /// half-angle − 5°), whichever is smaller. 22° for a 0.8 mm flat and 0.2 mm layers.
    pub fn lean_budget_deg(&self, layer_height: f64) -> f64 {
        let r = 0.5 * self.nozzle_tip_diameter;
        let drop = 0.75 * layer_height;
        let flat = if r > drop {
            (drop / r).asin().to_degrees()
        } else {
            90.0
        };
        flat.min(85.0 - self.cone_half_angle_deg()).max(0.0)
    }

    /// Largest horizontal distance of any head part from the nozzle axis, mm.
    pub fn reach(&self) -> f64 {
        (0.5 * self.carriage[0].hypot(self.carriage[1]))
            .max(0.5 * self.heater_block[0].hypot(self.heater_block[1]))
            .max(0.5 * self.nozzle_diameter.max(self.nozzle_tip_diameter))
    }
}

/// `[table]`: the rotary table, a disc on the C axis whose top is the table surface.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Table {
    /// Diameter of the table disc, mm.
    pub diameter: f64,
    /// Thickness of the disc below the table surface, mm.
    pub thickness: f64,
}

/// `[gcode]`: user G-code.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GcodeConfig {
    /// The homing G-code, written after the heating and mode lines. `G28` homes every axis,
    /// A and C included, which needs endstops on both; a machine without them homes X Y Z
    /// and sets A and C, e.g. `"G28 X Y Z\nG92 A0 C0"`.
    #[serde(default = "default_home")]
    pub home: String,
    /// After homing and heating.
    #[serde(default)]
    pub start: String,
    /// After the print, with A and C back at 0.
    #[serde(default)]
    pub end: String,
}

fn default_home() -> String {
    "G28".to_string()
}

impl Default for GcodeConfig {
    fn default() -> Self {
        GcodeConfig {
            home: default_home(),
            start: String::new(),
            end: String::new(),
        }
    }
}

/// `[fan]`: the part-cooling fan (M106 / M107).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Fan {
    /// Fan speed once on, percent (M106 S = speed × 2.55); 0 writes no fan commands at all.
    #[serde(default = "default_fan_speed")]
    pub speed: f64,
    /// Layers printed with the fan off, counted from the first support layer (support layers,
    /// then axial layers, as the `;LAYER:` comments number them); the fan goes on at the start
    /// of the next one.
    #[serde(default = "default_fan_off_layers")]
    pub off_layers: u32,
}

fn default_fan_speed() -> f64 {
    100.0
}
fn default_fan_off_layers() -> u32 {
    1
}

impl Default for Fan {
    fn default() -> Self {
        Fan {
            speed: default_fan_speed(),
            off_layers: default_fan_off_layers(),
        }
    }
}

impl Fan {
    /// The `S` word of M106, 0–255, or `None` when the fan is disabled (speed 0).
    pub fn pwm(&self) -> Option<u32> {
        let s = (self.speed * 2.55).round().clamp(0.0, 255.0) as u32;
        (s > 0).then_some(s)
    }
}

/// A whole printer profile.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// Human-readable name, written in the G-code header.
    #[serde(default = "default_name")]
    pub name: String,
    /// `[filament]`
    pub filament: Filament,
    /// `[temperature]`
    pub temperature: Temperature,
    /// `[kinematics]`
    pub kinematics: KinematicsConfig,
    /// `[limits]`
    pub limits: Limits,
    /// `[process]`
    pub process: Process,
    /// `[speed]`
    pub speed: Speed,
    /// `[retraction]`
    pub retraction: Retraction,
    /// `[machine]`
    pub machine: Machine,
    /// `[head]`
    pub head: Head,
    /// `[table]`
    pub table: Table,
    /// `[fan]`; absent: full speed after the first layer.
    #[serde(default)]
    pub fan: Fan,
    /// `[gcode]`
    #[serde(default)]
    pub gcode: GcodeConfig,
}

fn default_name() -> String {
    "unnamed printer".to_string()
}
