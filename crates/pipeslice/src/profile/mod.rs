//! Printer profiles (TOML).
//!
//! A profile describes one printer: its filament, temperatures, the table-tilting kinematics
//! (A tilts the table, C turns it about its own normal; see [`crate::kinematics`]), the machine
//! limits of the nozzle tip, the process parameters of the axial method, speeds, retraction, the
//! head geometry used by collision checks, and start/end G-code.
//!
//! Every table uses `deny_unknown_fields`, and [`Profile::from_toml_str`] validates every value
//! once, at load, so later stages can trust the numbers.
//!
//! The submodules (private; the public items are re-exported here): `schema` (the tables, their
//! serde defaults and small derived values), `validate` (the range checks at load, each naming
//! the key and its line from the TOML parser's spans), `hash` (the profile hash the G-code
//! header records).

mod hash;
mod schema;
mod validate;

pub use schema::{
    AAxis, ExtrusionMode, Fan, Filament, GcodeConfig, Head, KinematicsConfig, Limits, Machine,
    Process, Profile, Retraction, Speed, Table, Temperature,
};
use thiserror::Error;

/// The embedded default profile: the paper's machine (see `profiles/default.toml`).
pub const DEFAULT_PROFILE_TOML: &str = include_str!("../../../../profiles/default.toml");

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

    /// Cross-section of the filament, mm².
    pub fn filament_area(&self) -> f64 {
        std::f64::consts::PI * 0.25 * self.filament.diameter * self.filament.diameter
    }
}

#[cold]
fn unreachable_default(e: ProfileError) -> Profile {
    // Only reachable if the embedded file is edited into an invalid state, which the unit test
    // `embedded_default_is_valid` catches before release.
    panic!("embedded default profile is invalid: {e}")
}

#[cfg(test)]
mod tests {
    use super::*;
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
    fn wrong_type_is_refused() {
        let text = DEFAULT_PROFILE_TOML.replace("a_sign = 1 ", "a_sign = \"up\" ");
        assert!(Profile::from_toml_str(&text, "p").is_err());
    }
}
