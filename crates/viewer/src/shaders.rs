//! The viewer's WGSL shaders, embedded at compile time (validated with naga in the tests).

/// The skinned character (`vs_main`, `fs_main`).
pub const SKINNED: &str = include_str!("shaders/skinned.wgsl");
/// The floor with its grid and blob shadow (`vs_ground`, `fs_ground`).
pub const GROUND: &str = include_str!("shaders/ground.wgsl");
/// Every shader with its file name.
pub const ALL: [(&str, &str); 2] = [("skinned.wgsl", SKINNED), ("ground.wgsl", GROUND)];
