//! The profile hash the G-code header records (and `check` compares): FNV-1a 64 of the canonical
//! JSON of the effective values.

use super::Profile;

impl Profile {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::DEFAULT_PROFILE_TOML;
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
}
