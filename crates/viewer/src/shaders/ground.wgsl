// The floor: a 40 m square at the floor height with a 1 m grid (anti-aliased with fwidth)
// and a soft blob shadow under each character, so that contact with the floor reads.

// `Camera` and `camera` (group 0, binding 0) come from camera.wgsl, prepended.

struct GroundOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_ground(@builtin(vertex_index) i: u32) -> GroundOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let c = corners[i] * 20.0;
    var out: GroundOut;
    out.world = vec3<f32>(c.x, camera.eye.w, c.y);
    out.clip = camera.view_proj * vec4<f32>(out.world, 1.0);
    return out;
}

@fragment
fn fs_ground(in: GroundOut) -> @location(0) vec4<f32> {
    let cell = abs(fract(in.world.xz - vec2<f32>(0.5)) - vec2<f32>(0.5)) / fwidth(in.world.xz);
    let line = 1.0 - min(min(cell.x, cell.y), 1.0);
    var color = mix(vec3<f32>(0.62, 0.63, 0.60), vec3<f32>(0.40, 0.41, 0.40), line);
    for (var k = 0u; k < 8u; k = k + 1u) {
        let s = camera.shadows[k];
        let d = length(in.world.xz - s.xy) / max(s.z, 1e-3);
        color = color * (1.0 - s.w * exp(-2.0 * d * d));
    }
    // Fade the far floor into the sky.
    let fade = clamp(length(in.world.xz - camera.eye.xz) / 20.0, 0.0, 1.0);
    color = mix(color, vec3<f32>(0.70, 0.78, 0.88), fade * fade);
    return vec4<f32>(color, 1.0);
}
