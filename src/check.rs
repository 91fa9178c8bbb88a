//! Replay and verification of G-code. OWNER: helper "check".
