//! G-code reader. OWNER: helper "check".
