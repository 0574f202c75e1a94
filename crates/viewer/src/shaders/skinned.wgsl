// Skinned meshes: linear blend skinning of up to 8 bone influences per vertex, on the GPU,
// from the bone matrices the rig computes each frame; lit by one directional light and a
// sky/ground hemisphere. The character, its physics hulls (one bone per body) and the
// scenery (one identity bone) all go through here.

// `Camera` and `camera` (group 0, binding 0) come from camera.wgsl, prepended.
@group(0) @binding(1) var<storage, read> bones: array<mat4x4<f32>>;

// The mesh's colour; alpha below 1 draws it translucent (the physics hulls).
struct Material {
    color: vec4<f32>,
};

@group(0) @binding(2) var<uniform> material: Material;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) joints0: vec4<u32>,
    @location(3) joints1: vec4<u32>,
    @location(4) weights0: vec4<f32>,
    @location(5) weights1: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) world: vec3<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    // The weights of a file need not sum to one: normalise them here.
    let total = dot(v.weights0, vec4<f32>(1.0)) + dot(v.weights1, vec4<f32>(1.0));
    let inv = 1.0 / max(total, 1e-6);
    let skin = (bones[v.joints0.x] * v.weights0.x
        + bones[v.joints0.y] * v.weights0.y
        + bones[v.joints0.z] * v.weights0.z
        + bones[v.joints0.w] * v.weights0.w
        + bones[v.joints1.x] * v.weights1.x
        + bones[v.joints1.y] * v.weights1.y
        + bones[v.joints1.z] * v.weights1.z
        + bones[v.joints1.w] * v.weights1.w) * inv;
    let world = skin * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = camera.view_proj * world;
    out.world = world.xyz;
    // The bones are rigid (rotation and translation): their upper 3x3 turns normals too.
    out.normal = (skin * vec4<f32>(v.normal, 0.0)).xyz;
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let to_light = normalize(-camera.light_dir.xyz);
    let diffuse = max(dot(n, to_light), 0.0);
    let hemisphere = 0.5 + 0.5 * n.y;
    let base = material.color.rgb;
    let color = base * (0.30 * hemisphere + 0.70 * diffuse) + vec3<f32>(0.04);
    return vec4<f32>(color, material.color.a);
}
