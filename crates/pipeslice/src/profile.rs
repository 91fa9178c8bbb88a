//! Printer profiles (TOML).
//!
//! A profile describes one printer: its filament, temperatures, the table-tilting kinematics
//! (A tilts the table, C turns it about its own normal; see [`crate::kinematics`]), the machine
//! limits of the nozzle tip, the process parameters of the axial method, speeds, retraction, the
//! head geometry used by collision checks, and start/end G-code.
//!
//! Every table uses `deny_unknown_fields`, and [`Profile::from_toml_str`] validates every value
//! once, at load, so later stages can trust the numbers.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The embedded default profile: the paper's machine (see `profiles/default.toml`).
pub const DEFAULT_PROFILE_TOML: &str = include_str!("../../../profiles/default.toml");

/// Why a profile cannot be used.
#[derive(Debug, Error)]
pub enum ProfileError {
    /// The TOML does not parse or does not match the schema (unknown key, wrong type...).
    #[error("profile {origin}: {message}")]
    Parse { origin: String, message: String },
    /// A value parses but is out of range.
    #[error("profile {origin}, line {line}: `{key}` {problem}")]
    Invalid {
        origin: String,
        key: String,
        line: usize,
        problem: String,
    },
}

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

impl Profile {
    /// The embedded default profile (the paper's machine).
    pub fn embedded_default() -> Profile {
        // The embedded text is tested to parse and validate (see the tests below), so this
        // cannot fail at run time; fall back to a panic-free path anyway.
        match Profile::from_toml_str(DEFAULT_PROFILE_TOML, "<embedded default>") {
            Ok(p) => p,
            Err(e) => unreachable_default(e),
        }
    }

    /// Parses and validates a profile. `origin` names the file in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Profile, ProfileError> {
        let profile: Profile = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| 1 + text[..s.start.min(text.len())].matches('\n').count());
            let msg = e.message().trim().to_string();
            ProfileError::Parse {
                origin: origin.to_string(),
                message: match line {
                    Some(l) => format!("line {l}: {msg}"),
                    None => msg,
                },
            }
        })?;
        profile.validate(text, origin)?;
        Ok(profile)
    }

    fn validate(&self, text: &str, origin: &str) -> Result<(), ProfileError> {
        let bad = |table: &str, key: &str, problem: String| ProfileError::Invalid {
            origin: origin.to_string(),
            key: format!("{table}.{key}"),
            line: find_key_line(text, table, key),
            problem,
        };
        let positive = |table: &str, key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(
                    table,
                    key,
                    format!("must be a positive number of mm, not {v}"),
                ))
            }
        };
        positive("filament", "diameter", self.filament.diameter)?;
        positive("filament", "density", self.filament.density)?;
        for (k, v) in [
            ("nozzle", self.temperature.nozzle),
            ("bed", self.temperature.bed),
        ] {
            if !(v.is_finite() && (0.0..=500.0).contains(&v)) {
                return Err(bad("temperature", k, format!("must be 0–500 °C, not {v}")));
            }
        }
        let k = &self.kinematics;
        if k.pivot.iter().any(|v| !v.is_finite()) || !k.table_offset.is_finite() {
            return Err(bad("kinematics", "pivot", "must be finite numbers".into()));
        }
        if k.a_sign != 1 && k.a_sign != -1 {
            return Err(bad(
                "kinematics",
                "a_sign",
                format!("must be 1 or -1, not {}", k.a_sign),
            ));
        }
        if k.c_sign != 1 && k.c_sign != -1 {
            return Err(bad(
                "kinematics",
                "c_sign",
                format!("must be 1 or -1, not {}", k.c_sign),
            ));
        }
        let l = &self.limits;
        for (name, r) in [("x", l.x), ("y", l.y), ("z", l.z)] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                return Err(bad(
                    "limits",
                    name,
                    format!("must be [min, max] with min < max, not {r:?}"),
                ));
            }
        }
        if !(l.a[0].is_finite() && l.a[1].is_finite() && l.a[0] < l.a[1])
            || l.a[0] < -180.0
            || l.a[1] > 180.0
        {
            return Err(bad(
                "limits",
                "a",
                format!(
                    "must be [min, max] degrees within ±180 with min < max, not {:?}",
                    l.a
                ),
            ));
        }
        if let Some(c) = l.c {
            if !(c[0].is_finite() && c[1].is_finite() && c[0] < c[1]) {
                return Err(bad(
                    "limits",
                    "c",
                    format!("must be [min, max] with min < max, not {c:?}"),
                ));
            }
        }
        for (i, name) in ["x", "y", "z"].iter().enumerate() {
            let r = [l.x, l.y, l.z][i];
            if k.pivot[i] < r[0] || k.pivot[i] > r[1] {
                return Err(bad(
                    "kinematics",
                    "pivot",
                    format!(
                        "{name} = {} lies outside limits.{name} = {:?}; the pivot must be inside the machine",
                        k.pivot[i], r
                    ),
                ));
            }
        }
        let p = &self.process;
        positive("process", "layer_height", p.layer_height)?;
        positive("process", "path_width", p.path_width)?;
        positive("process", "support_wall", p.support_wall)?;
        positive("process", "slice_spacing", p.slice_spacing)?;
        positive("process", "support_layer_height", p.support_layer_height)?;
        if p.layer_height > p.path_width {
            return Err(bad(
                "process",
                "layer_height",
                format!(
                    "({}) must not exceed process.path_width ({}): a bead is wider than it is high",
                    p.layer_height, p.path_width
                ),
            ));
        }
        if p.support_layer_height > p.path_width {
            return Err(bad(
                "process",
                "support_layer_height",
                format!(
                    "({}) must not exceed process.path_width ({})",
                    p.support_layer_height, p.path_width
                ),
            ));
        }
        if !(p.support_overhang.is_finite()
            && p.support_overhang >= 5.0
            && p.support_overhang <= 80.0)
        {
            return Err(bad(
                "process",
                "support_overhang",
                format!(
                    "must lie within [5, 80] degrees (the overhang FDM layers bear without sagging, \
                     45 for most filaments), not {}",
                    p.support_overhang
                ),
            ));
        }
        if p.tilt != 90.0 && p.tilt != -90.0 {
            return Err(bad(
                "process",
                "tilt",
                format!(
                    "must be 90 or -90 (the table tilts the pipe horizontal), not {}",
                    p.tilt
                ),
            ));
        }
        if p.tilt < l.a[0] || p.tilt > l.a[1] {
            return Err(bad(
                "process",
                "tilt",
                format!("({}) lies outside limits.a = {:?}", p.tilt, l.a),
            ));
        }
        if !(p.standoff.is_finite() && (0.0..=1000.0).contains(&p.standoff)) {
            return Err(bad(
                "process",
                "standoff",
                format!("must be 0–1000 mm, not {}", p.standoff),
            ));
        }
        if !(p.clearance.is_finite() && p.clearance >= 0.0) {
            return Err(bad(
                "process",
                "clearance",
                format!("must be ≥ 0 mm, not {}", p.clearance),
            ));
        }
        let s = &self.speed;
        for (name, v) in [
            ("support", s.support),
            ("first_layer", s.first_layer),
            ("axial", s.axial),
            ("travel", s.travel),
            ("z", s.z),
            ("rotary", s.rotary),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 10_000.0) {
                return Err(bad(
                    "speed",
                    name,
                    format!("must be a positive speed, not {v}"),
                ));
            }
        }
        let r = &self.retraction;
        if !(r.length.is_finite() && (0.0..=20.0).contains(&r.length)) {
            return Err(bad(
                "retraction",
                "length",
                format!("must be 0–20 mm, not {}", r.length),
            ));
        }
        if !(r.speed.is_finite() && r.speed > 0.0) {
            return Err(bad(
                "retraction",
                "speed",
                format!("must be positive, not {}", r.speed),
            ));
        }
        for (name, arr) in [
            ("max_feed", self.machine.max_feed),
            ("max_accel", self.machine.max_accel),
        ] {
            if arr.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(bad(
                    "machine",
                    name,
                    format!("must be six positive numbers, not {arr:?}"),
                ));
            }
        }
        let h = &self.head;
        for (name, v) in [
            ("nozzle_tip_diameter", h.nozzle_tip_diameter),
            ("nozzle_length", h.nozzle_length),
            ("nozzle_diameter", h.nozzle_diameter),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad("head", name, format!("must be positive, not {v}")));
            }
        }
        for (name, arr) in [("heater_block", h.heater_block), ("carriage", h.carriage)] {
            if arr.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(bad(
                    "head",
                    name,
                    format!("must be three positive sizes, not {arr:?}"),
                ));
            }
        }
        for (name, v) in [
            ("diameter", self.table.diameter),
            ("thickness", self.table.thickness),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad("table", name, format!("must be positive, not {v}")));
            }
        }
        let fan = &self.fan;
        if !(fan.speed.is_finite() && (0.0..=100.0).contains(&fan.speed)) {
            return Err(bad(
                "fan",
                "speed",
                format!("must be 0–100 % (0 = no fan commands), not {}", fan.speed),
            ));
        }
        if fan.off_layers > 100_000 {
            return Err(bad(
                "fan",
                "off_layers",
                format!(
                    "must be a number of layers up to 100000, not {}",
                    fan.off_layers
                ),
            ));
        }
        if self.gcode.home.trim().is_empty() {
            return Err(bad(
                "gcode",
                "home",
                "must not be empty: the machine must know where it is before it moves; write \
                 \"G28\" or, without endstops on A and C, \"G28 X Y Z\\nG92 A0 C0\""
                    .into(),
            ));
        }
        Ok(())
    }

    /// A hash of the profile's effective values (every key after defaults are filled in,
    /// except `name`): 64-bit FNV-1a of the canonical JSON serialisation (keys in declaration
    /// order, numbers in Rust's shortest round-trip form), so the same values give the same hash
    /// on every run and machine, whatever the TOML's formatting, key order or comments.
    pub fn hash(&self) -> u64 {
        let mut unnamed = self.clone();
        unnamed.name = String::new();
        let canonical = serde_json::to_string(&unnamed).unwrap_or_default();
        fnv1a64(canonical.as_bytes())
    }

    /// [`Profile::hash`] as written in the G-code header: `0x` and 16 hex digits.
    pub fn hash_hex(&self) -> String {
        format!("0x{:016x}", self.hash())
    }

    /// Cross-section of the filament, mm².
    pub fn filament_area(&self) -> f64 {
        std::f64::consts::PI * 0.25 * self.filament.diameter * self.filament.diameter
    }
}

/// 64-bit FNV-1a.
fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cold]
fn unreachable_default(e: ProfileError) -> Profile {
    // Only reachable if the embedded file is edited into an invalid state, which the unit test
    // `embedded_default_is_valid` catches before release.
    panic!("embedded default profile is invalid: {e}")
}

/// 1-based line of `key` inside `[table]` in `text`, or 0 when it is absent (a default value),
/// from the spans of the TOML parser (`[table]`, dotted keys and inline tables alike).
fn find_key_line(text: &str, table: &str, key: &str) -> usize {
    use toml::de::{DeTable, DeValue};
    let Ok(doc) = DeTable::parse(text) else {
        return 0;
    };
    let Some(DeValue::Table(t)) = doc
        .get_ref()
        .iter()
        .find(|(k, _)| k.get_ref().as_ref() == table)
        .map(|(_, v)| v.get_ref())
    else {
        return 0;
    };
    t.iter()
        .find(|(k, _)| k.get_ref().as_ref() == key)
        .map_or(0, |(k, _)| {
            1 + text[..k.span().start.min(text.len())].matches('\n').count()
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lines_come_from_the_parser() {
        let t = "# c\n[process]  # p\nlayer_height = 0.2\n\n[head]\nnozzle_length = 6\n";
        assert_eq!(find_key_line(t, "process", "layer_height"), 3);
        assert_eq!(find_key_line(t, "head", "nozzle_length"), 6);
        assert_eq!(find_key_line(t, "head", "layer_height"), 0);
        // dotted keys and inline tables, which a line scanner misses
        let t = "process.layer_height = 0.2\nhead = { nozzle_length = 6 }\n";
        assert_eq!(find_key_line(t, "process", "layer_height"), 1);
        assert_eq!(find_key_line(t, "head", "nozzle_length"), 2);
        assert_eq!(find_key_line("not = [toml", "process", "x"), 0);
    }

    #[test]
    fn embedded_default_is_valid() {
        let p = Profile::from_toml_str(DEFAULT_PROFILE_TOML, "default").unwrap();
        assert_eq!(p.filament.diameter, 1.75);
        assert_eq!(p.temperature.nozzle, 195.0);
        assert_eq!(p.temperature.bed, 50.0);
        assert_eq!(p.limits.a, [-90.0, 90.0]);
        assert!(p.limits.c.is_none());
        assert_eq!(p.kinematics.a_axis, AAxis::X);
    }

    #[test]
    fn unknown_key_is_refused_with_its_line() {
        let text = DEFAULT_PROFILE_TOML.replace("layer_height = 0.2 ", "layer_hieght = 0.2 ");
        let e = Profile::from_toml_str(&text, "p.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("layer_hieght"), "{e}");
        assert!(e.contains("line"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_key_and_line() {
        let text = DEFAULT_PROFILE_TOML.replace("layer_height = 0.2 ", "layer_height = -0.2 ");
        let e = Profile::from_toml_str(&text, "p.toml").unwrap_err();
        match e {
            ProfileError::Invalid { key, line, .. } => {
                assert_eq!(key, "process.layer_height");
                let expect = DEFAULT_PROFILE_TOML
                    .lines()
                    .position(|l| l.starts_with("layer_height"))
                    .unwrap()
                    + 1;
                assert_eq!(line, expect);
            }
            other => panic!("{other}"),
        }
        let text = DEFAULT_PROFILE_TOML.replace("a = [-90.0, 90.0]", "a = [-200.0, 90.0]");
        assert!(Profile::from_toml_str(&text, "p")
            .unwrap_err()
            .to_string()
            .contains("limits.a"));
        let text = DEFAULT_PROFILE_TOML.replace(
            "pivot = [150.0, 200.0, 100.0]",
            "pivot = [400.0, 100.0, 50.0]",
        );
        assert!(Profile::from_toml_str(&text, "p")
            .unwrap_err()
            .to_string()
            .contains("kinematics.pivot"));
    }

    #[test]
    fn fnv1a_known_vectors() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn hash_is_of_the_effective_values() {
        let p = Profile::embedded_default();
        let h = p.hash();
        assert_eq!(p.hash_hex(), format!("0x{h:016x}"));
        assert_eq!(p.hash_hex().len(), 18);
        // comments, formatting and the name do not matter
        let text = DEFAULT_PROFILE_TOML
            .replace("nozzle = 195 ", "nozzle   =   195.0 ")
            .replace("Zhang et al. 2020", "another name for");
        let q = Profile::from_toml_str(&text, "p").unwrap();
        assert_eq!(q.hash(), h);
        // a default filled in equals the value written out
        let text = DEFAULT_PROFILE_TOML.replace("standoff = 30.0 ", "# standoff = 30.0 ");
        assert_eq!(Profile::from_toml_str(&text, "p").unwrap().hash(), h);
        // any value changes it
        for (a, b) in [
            ("nozzle = 195 ", "nozzle = 196 "),
            (
                "pivot = [150.0, 200.0, 100.0]",
                "pivot = [150.0, 200.0, 101.0]",
            ),
            ("off_layers = 1 ", "off_layers = 2 "),
            ("home = \"G28\"", "home = \"G28 X Y Z\""),
        ] {
            assert!(DEFAULT_PROFILE_TOML.contains(a), "{a}");
            let text = DEFAULT_PROFILE_TOML.replace(a, b);
            assert_ne!(Profile::from_toml_str(&text, "p").unwrap().hash(), h, "{b}");
        }
    }

    #[test]
    fn fan_and_home_are_validated() {
        let p = Profile::embedded_default();
        assert_eq!(p.fan.pwm(), Some(255));
        assert_eq!(p.fan.off_layers, 1);
        assert_eq!(p.gcode.home, "G28");
        for (a, b, key) in [
            ("speed = 100 ", "speed = 120 ", "fan.speed"),
            ("speed = 100 ", "speed = -1 ", "fan.speed"),
            ("home = \"G28\"", "home = \" \"", "gcode.home"),
        ] {
            let text = DEFAULT_PROFILE_TOML.replace(a, b);
            match Profile::from_toml_str(&text, "p").unwrap_err() {
                ProfileError::Invalid { key: k, line, .. } => {
                    assert_eq!(k, key);
                    assert!(line > 0, "{key}");
                }
                other => panic!("{other}"),
            }
        }
        let text = DEFAULT_PROFILE_TOML.replace("off_layers = 1 ", "off_layers = \"one\" ");
        let e = Profile::from_toml_str(&text, "p").unwrap_err().to_string();
        assert!(e.contains("line"), "{e}");
        let text = DEFAULT_PROFILE_TOML.replace("off_layers = 1 ", "off_layrs = 1 ");
        let e = Profile::from_toml_str(&text, "p").unwrap_err().to_string();
        assert!(e.contains("off_layrs"), "{e}");
        // a profile without [fan] gets the default fan
        let start = DEFAULT_PROFILE_TOML.find("[fan]").unwrap();
        let end = DEFAULT_PROFILE_TOML.find("[gcode]").unwrap();
        let text = format!(
            "{}{}",
            &DEFAULT_PROFILE_TOML[..start],
            &DEFAULT_PROFILE_TOML[end..]
        );
        let q = Profile::from_toml_str(&text, "p").unwrap();
        assert_eq!(q.fan.pwm(), Some(255));
        let text = DEFAULT_PROFILE_TOML.replace("speed = 100 ", "speed = 0 ");
        assert_eq!(Profile::from_toml_str(&text, "p").unwrap().fan.pwm(), None);
    }

    #[test]
    fn wrong_type_is_refused() {
        let text = DEFAULT_PROFILE_TOML.replace("a_sign = 1 ", "a_sign = \"up\" ");
        assert!(Profile::from_toml_str(&text, "p").is_err());
    }
}
