// The per-frame uniform every viewer shader reads, prepended to each of them by shaders.rs
// (WGSL has no include); its layout matches `GpuCamera` in render.rs.

struct Camera {
    view_proj: mat4x4<f32>,
    // xyz: the eye; w: the floor height.
    eye: vec4<f32>,
    // xyz: the light's direction (towards the scene).
    light_dir: vec4<f32>,
    // Blob shadows on the floor, one per character: x, z of the centre, radius, darkness
    // (0: none).
    shadows: array<vec4<f32>, 8>,
};

@group(0) @binding(0) var<uniform> camera: Camera;

