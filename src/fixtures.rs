//! Exact pipe geometry: centrelines, sections, closed hollow meshes, and exact distances, for
//! fixtures, tests and benchmarks. OWNER: helper "fixtures+curve" — replace this placeholder.
