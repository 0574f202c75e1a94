//! The viewer's WGSL shaders, embedded at compile time (validated with naga in the tests).

/// Skinned meshes: the character, the hulls and the scenery (`vs_main`, `fs_main`).
pub const SKINNED: &str = include_str!("shaders/skinned.wgsl");
/// The floor with its grid and blob shadows (`vs_ground`, `fs_ground`).
pub const GROUND: &str = include_str!("shaders/ground.wgsl");
/// Debug lines (`vs_line`, `fs_line`).
pub const LINES: &str = include_str!("shaders/lines.wgsl");
/// Every shader with its file name.
pub const ALL: [(&str, &str); 3] = [
    ("skinned.wgsl", SKINNED),
    ("ground.wgsl", GROUND),
    ("lines.wgsl", LINES),
];
