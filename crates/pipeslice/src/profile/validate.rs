//! Validation at load: every value of a parsed profile checked once against its range, the error
//! naming the table, the key and its line (found from the TOML parser's spans, 0 for a default),
//! so later stages can trust the numbers.

use super::{Profile, ProfileError};

impl Profile {
    pub(super) fn validate(&self, text: &str, origin: &str) -> Result<(), ProfileError> {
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
    use crate::profile::DEFAULT_PROFILE_TOML;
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
}
