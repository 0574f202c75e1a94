// Debug lines (hulls, joints, contacts, COM, support polygon, capture point): a line list
// with a colour per vertex, drawn depth-tested or on top of everything.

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

struct LineIn {
    @location(0) position: vec3<f32>,
    @location(1) color: vec4<f32>,
};

struct LineOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_line(v: LineIn) -> LineOut {
    var out: LineOut;
    out.clip = camera.view_proj * vec4<f32>(v.position, 1.0);
    out.color = v.color;
    return out;
}

@fragment
fn fs_line(in: LineOut) -> @location(0) vec4<f32> {
    return in.color;
}
