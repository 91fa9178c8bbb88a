//! The header's machine-readable fields: what `check`, `preview` and `check --model` read back
//! from a pipeslice G-code file. The header's prose lines are for people; these fields are for
//! programs, written and read here only.
//!
//! A field is a comment line `; key = value`, the form PrusaSlicer's configuration block uses,
//! so host software that lists such keys shows them too:
//!
//! ```text
//! ; profile: paper-5axis
//! ; profile_hash = 0x1f2e3d4c5b6a7988
//! ; placement_base = lowest
//! ; placement_scale = 25.4
//! ; placement_base_centre = 1.250000,-3.000000,0.000000
//! ; thinnest_wall_mm = 2.000
//! ```
//!
//! `placement_scale` is written only when the model was scaled; `placement_base_centre` is the
//! centre of the base end face in the model file's frame (after scaling), in mm.

use crate::mesh::BaseEnd;
use nalgebra::Point3;

/// Key of the profile's hash ([`crate::profile::Profile::hash_hex`]).
pub const PROFILE_HASH: &str = "profile_hash";
/// Key of the base end face chosen (`lowest` or `other`).
pub const PLACEMENT_BASE: &str = "placement_base";
/// Key of the scale applied to the model file's coordinates (absent: none).
pub const PLACEMENT_SCALE: &str = "placement_scale";
/// Key of the base end face's centre in the model file's frame, `x,y,z` in mm.
pub const PLACEMENT_BASE_CENTRE: &str = "placement_base_centre";
/// Key of the pipe's thinnest wall, mm (how deep inside the model a tip may lie, for
/// `check --model`).
pub const THINNEST_WALL_MM: &str = "thinnest_wall_mm";
/// The prose line naming the profile (`; profile: NAME`), read back for messages.
pub const PROFILE_NAME_PREFIX: &str = "profile: ";

/// Decimals of [`PLACEMENT_BASE_CENTRE`]'s coordinates.
const CENTRE_DECIMALS: usize = 6;

/// A header line `key = value` (without the leading "; " the writer adds).
pub fn field(key: &str, value: &str) -> String {
    format!("{key} = {value}")
}

/// The header lines naming the profile: its name (prose, control characters blanked) and the
/// [`PROFILE_HASH`] field.
pub fn profile_lines(profile: &crate::profile::Profile) -> [String; 2] {
    [
        format!("{PROFILE_NAME_PREFIX}{}", sanitize(&profile.name)),
        field(PROFILE_HASH, &profile.hash_hex()),
    ]
}

/// How the model was placed for slicing: which end face was the base, the scale, and where
/// the base end face's centre lay in the model file's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// The base end used.
    pub base: BaseEnd,
    /// The scale applied to the file's coordinates, if one was given.
    pub scale: Option<f64>,
    /// Centre of the base end face in the file's frame (after scaling), mm.
    pub base_centre: Point3<f64>,
}

impl Placement {
    /// The placement's header fields.
    pub fn lines(&self) -> Vec<String> {
        let mut v = vec![field(
            PLACEMENT_BASE,
            match self.base {
                BaseEnd::Lowest => "lowest",
                BaseEnd::Other => "other",
            },
        )];
        if let Some(s) = self.scale {
            v.push(field(PLACEMENT_SCALE, &format!("{s}")));
        }
        let c = |v: f64| super::fmt_num(v, CENTRE_DECIMALS).unwrap_or_else(|| "nan".into());
        v.push(field(
            PLACEMENT_BASE_CENTRE,
            &format!(
                "{},{},{}",
                c(self.base_centre.x),
                c(self.base_centre.y),
                c(self.base_centre.z)
            ),
        ));
        v
    }

    /// How far `other`'s base centre may lie from this one's and still be the same placement:
    /// the fields' rounding, and the float noise of placing a model again.
    pub fn same_base_centre(&self, other: &Point3<f64>) -> bool {
        let tol = 2.0 * 10f64.powi(-(CENTRE_DECIMALS as i32)) + 1e-9 * other.coords.norm();
        (self.base_centre - other).norm() <= tol
    }
}

/// The fields read back from a pipeslice G-code file's header (the comment lines before the
/// first command). A field that is absent or does not parse is `None`: another slicer's
/// G-code has none of them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HeaderFields {
    /// The profile's name ("" when absent).
    pub profile_name: String,
    /// The profile's hash.
    pub profile_hash: Option<u64>,
    /// The model's placement.
    pub placement: Option<Placement>,
    /// The pipe's thinnest wall, mm.
    pub thinnest_wall_mm: Option<f64>,
}

impl HeaderFields {
    /// Reads the header of `gcode`.
    pub fn read(gcode: &str) -> HeaderFields {
        let mut h = HeaderFields::default();
        let (mut base, mut scale, mut centre, mut scale_ok) = (None, None, None, true);
        for line in gcode.lines() {
            let t = line.trim_start();
            if t.is_empty() {
                continue;
            }
            let Some(c) = t.strip_prefix(';') else {
                break; // the first command ends the header
            };
            let c = c.trim();
            if let Some(n) = c.strip_prefix(PROFILE_NAME_PREFIX) {
                h.profile_name = n.trim().to_string();
                continue;
            }
            let Some((k, v)) = c.split_once(" = ") else {
                continue;
            };
            let v = v.trim();
            match k.trim() {
                PROFILE_HASH => {
                    h.profile_hash = v
                        .strip_prefix("0x")
                        .and_then(|x| u64::from_str_radix(x, 16).ok())
                }
                PLACEMENT_BASE => {
                    base = match v {
                        "lowest" => Some(BaseEnd::Lowest),
                        "other" => Some(BaseEnd::Other),
                        _ => None,
                    }
                }
                PLACEMENT_SCALE => match v.parse::<f64>() {
                    Ok(s) if s.is_finite() && s > 0.0 => scale = Some(s),
                    _ => scale_ok = false,
                },
                PLACEMENT_BASE_CENTRE => {
                    let c: Option<Vec<f64>> = v
                        .split(',')
                        .map(|x| x.trim().parse::<f64>().ok().filter(|f| f.is_finite()))
                        .collect();
                    centre = c
                        .filter(|c| c.len() == 3)
                        .map(|c| Point3::new(c[0], c[1], c[2]));
                }
                THINNEST_WALL_MM => {
                    h.thinnest_wall_mm = v.parse::<f64>().ok().filter(|w| w.is_finite() && *w > 0.0)
                }
                _ => {}
            }
        }
        if let (Some(base), Some(base_centre), true) = (base, centre, scale_ok) {
            h.placement = Some(Placement {
                base,
                scale,
                base_centre,
            });
        }
        h
    }
}

/// `s` with control characters blanked, for a header comment line.
pub fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(lines: &[String]) -> String {
        let mut s: String = lines.iter().map(|l| format!("; {l}\n")).collect();
        s.push_str("G28\n; placement_base = other\n");
        s
    }

    #[test]
    fn placement_fields_read_back_what_was_written() {
        for (base, scale) in [
            (BaseEnd::Lowest, None),
            (BaseEnd::Other, Some(25.4)),
            (BaseEnd::Lowest, Some(0.001)),
        ] {
            let p = Placement {
                base,
                scale,
                base_centre: Point3::new(1.25, -3.0000004, 1e4 / 3.0),
            };
            let h = HeaderFields::read(&header(&p.lines()));
            let back = h.placement.unwrap();
            assert_eq!(back.base, base);
            assert_eq!(back.scale, scale);
            assert!(p.same_base_centre(&back.base_centre));
            assert!((back.base_centre - p.base_centre).norm() < 1e-6);
            assert!(!p.same_base_centre(&(back.base_centre + nalgebra::Vector3::x() * 1e-4)));
        }
    }

    #[test]
    fn the_header_ends_at_the_first_command_and_bad_fields_are_none() {
        // the `placement_base = other` after G28 is not read
        let h = HeaderFields::read(&header(&[
            "profile: paper".into(),
            field(PROFILE_HASH, "0x00000000000000ff"),
            field(PLACEMENT_BASE, "lowest"),
            field(PLACEMENT_BASE_CENTRE, "1,2,3"),
            field(THINNEST_WALL_MM, "1.500"),
        ]));
        assert_eq!(h.thinnest_wall_mm, Some(1.5));
        assert_eq!(h.profile_name, "paper");
        assert_eq!(h.profile_hash, Some(255));
        assert_eq!(h.placement.as_ref().map(|p| p.base), Some(BaseEnd::Lowest));
        for bad in [
            vec![
                field(PLACEMENT_BASE, "top"),
                field(PLACEMENT_BASE_CENTRE, "1,2,3"),
            ],
            vec![
                field(PLACEMENT_BASE, "lowest"),
                field(PLACEMENT_BASE_CENTRE, "1,2"),
            ],
            vec![
                field(PLACEMENT_BASE, "lowest"),
                field(PLACEMENT_SCALE, "-1"),
                field(PLACEMENT_BASE_CENTRE, "1,2,3"),
            ],
        ] {
            assert_eq!(HeaderFields::read(&header(&bad)).placement, None, "{bad:?}");
        }
        assert_eq!(HeaderFields::read("G28\n"), HeaderFields::default());
        assert_eq!(
            HeaderFields::read(&header(&[field(PROFILE_HASH, "ff")])).profile_hash,
            None
        );
    }
}
