//! The viewer's WGSL shaders, embedded at compile time (validated with naga in the tests).
//! Each is `camera.wgsl` (the shared per-frame uniform) followed by its own file.

macro_rules! with_camera {
    ($file:literal) => {
        concat!(include_str!("shaders/camera.wgsl"), include_str!($file))
    };
}

/// Skinned meshes: the character, the hulls and the scenery (`vs_main`, `fs_main`).
pub const SKINNED: &str = with_camera!("shaders/skinned.wgsl");
/// The floor with its grid and blob shadows (`vs_ground`, `fs_ground`).
pub const GROUND: &str = with_camera!("shaders/ground.wgsl");
/// Debug lines (`vs_line`, `fs_line`).
pub const LINES: &str = with_camera!("shaders/lines.wgsl");
/// Every shader with its file name.
pub const ALL: [(&str, &str); 3] = [
    ("skinned.wgsl", SKINNED),
    ("ground.wgsl", GROUND),
    ("lines.wgsl", LINES),
];
