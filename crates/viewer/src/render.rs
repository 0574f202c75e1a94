//! Rendering the scene with wgpu: skinned meshes, the floor, debug lines.
//!
//! This module owns the GPU side. [`Gpu`] is the device (a hardware adapter if there is one,
//! else a software one such as Mesa's lavapipe). [`SceneRenderer`] holds the pipelines, the
//! meshes uploaded once (each with its own bone buffer and colour) and the per-frame uniforms,
//! and records one frame into any colour target: the window's surface or an offscreen
//! texture. [`OffscreenRenderer`] adds the texture and the read-back into RGBA bytes.
//! Nothing here touches the simulation: rendering a frame changes nothing.
//!
//! Draw order: floor, opaque meshes, depth-tested lines, translucent meshes (no depth write,
//! so the skinned mesh shows through the hulls and the hulls through each other), then the
//! lines drawn on top of everything (COM, support polygon, capture point).

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec2, Vec3};
use marionette_rig::SkinnedMesh;
use wgpu::util::DeviceExt;

use crate::error::ViewerError;
use crate::shaders;

/// The colour format of offscreen pictures.
pub const OFFSCREEN_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The sky's colour (linear), also the clear colour.
pub const SKY: [f64; 3] = [0.45, 0.55, 0.72];
/// Blob shadows the floor draws (one per character; more are ignored).
pub const MAX_SHADOWS: usize = 8;
/// The colour of the skinned character.
pub const SKIN: [f32; 4] = [0.80, 0.60, 0.48, 1.0];

/// A look-at camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position (m).
    pub eye: Vec3,
    /// The point looked at (m).
    pub target: Vec3,
    /// Vertical field of view (rad).
    pub fov_y: f32,
}

impl Camera {
    /// The near clipping plane (m).
    pub const NEAR: f32 = 0.05;
    /// The far clipping plane (m).
    pub const FAR: f32 = 200.0;

    /// World to clip space for an aspect ratio (width / height).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        // wgpu's clip space: Z in [0, 1], Y up (glam's "directx" convention).
        let proj =
            glam::camera::rh::proj::directx::perspective(self.fov_y, aspect, Self::NEAR, Self::FAR);
        proj * glam::camera::rh::view::look_at_mat4(self.eye, self.target, Vec3::Y)
    }
}

/// A soft round shadow on the floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlobShadow {
    /// Centre on the floor (x, z) (m).
    pub centre: Vec2,
    /// Radius (m).
    pub radius: f32,
    /// Darkness at the centre, 0 to 1.
    pub darkness: f32,
}

/// What one frame shows besides the meshes: the camera, the floor and its shadows.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameSettings {
    /// The camera.
    pub camera: Camera,
    /// Floor height (m); `None` draws no floor.
    pub floor_y: Option<f32>,
    /// Blob shadows (the first [`MAX_SHADOWS`]).
    pub shadows: Vec<BlobShadow>,
}

/// One vertex of a debug line list.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct LineVertex {
    /// World position (m).
    pub position: [f32; 3],
    /// RGBA colour, components in [0, 1].
    pub color: [f32; 4],
}

/// A mesh uploaded to a [`SceneRenderer`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MeshId(usize);

/// One mesh to draw this frame.
#[derive(Clone, Copy, Debug)]
pub struct DrawMesh<'a> {
    /// The mesh.
    pub mesh: MeshId,
    /// Its skinning matrices (bone to world times the inverse bind matrix), one per bone.
    pub skinning: &'a [Mat4],
    /// RGBA colour; alpha below 1 draws it translucent.
    pub color: [f32; 4],
}

/// Everything one frame draws.
#[derive(Clone, Debug)]
pub struct SceneFrame<'a> {
    /// Camera, floor, shadows.
    pub settings: FrameSettings,
    /// Meshes.
    pub meshes: Vec<DrawMesh<'a>>,
    /// Line list drawn with the depth test (pairs of vertices).
    pub lines: &'a [LineVertex],
    /// Line list drawn on top of everything.
    pub overlay_lines: &'a [LineVertex],
    /// The part of the target the scene is drawn in, `[x, y, width, height]` in pixels from
    /// the top-left corner (the rest is left to the panels); `None`: all of it.
    pub viewport: Option<[f32; 4]>,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GpuVertex {
    position: [f32; 3],
    normal: [f32; 3],
    joints0: [u32; 4],
    joints1: [u32; 4],
    weights0: [f32; 4],
    weights1: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GpuCamera {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    light_dir: [f32; 4],
    shadows: [[f32; 4]; MAX_SHADOWS],
}

fn vertices_of(mesh: &SkinnedMesh) -> Vec<GpuVertex> {
    (0..mesh.positions.len())
        .map(|i| {
            let inf = &mesh.influences[i];
            let normal = mesh.normals.get(i).copied().unwrap_or(Vec3::Y);
            GpuVertex {
                position: mesh.positions[i].to_array(),
                normal: normal.to_array(),
                joints0: [inf[0].0, inf[1].0, inf[2].0, inf[3].0],
                joints1: [inf[4].0, inf[5].0, inf[6].0, inf[7].0],
                weights0: [inf[0].1, inf[1].1, inf[2].1, inf[3].1],
                weights1: [inf[4].1, inf[5].1, inf[6].1, inf[7].1],
            }
        })
        .collect()
}

/// Checks that a mesh's influences name bones `0..bone_count` and its triangles its vertices.
fn validate_mesh(mesh: &SkinnedMesh, bone_count: usize) -> Result<(), ViewerError> {
    if let Some(bad) = mesh
        .influences
        .iter()
        .flatten()
        .find(|(b, w)| *w != 0.0 && *b as usize >= bone_count)
    {
        return Err(ViewerError::Usage(format!(
            "the mesh names bone {} of {bone_count}",
            bad.0
        )));
    }
    if mesh.influences.len() != mesh.positions.len() {
        return Err(ViewerError::Usage(format!(
            "{} influences for {} vertices",
            mesh.influences.len(),
            mesh.positions.len()
        )));
    }
    let n = mesh.positions.len() as u32;
    if mesh.triangles.iter().flatten().any(|&i| i >= n) {
        return Err(ViewerError::Usage(format!(
            "a triangle names a vertex beyond the mesh's {n}"
        )));
    }
    Ok(())
}

/// The device the viewer renders with.
pub struct Gpu {
    /// The wgpu instance.
    pub instance: wgpu::Instance,
    /// The adapter.
    pub adapter: wgpu::Adapter,
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    name: String,
}

impl Gpu {
    /// A device for offscreen rendering: a hardware adapter if there is one, else a software
    /// one (Mesa's lavapipe or llvmpipe GL).
    ///
    /// Errors: [`ViewerError::NoAdapter`], [`ViewerError::Device`].
    pub fn headless() -> Result<Gpu, ViewerError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN | wgpu::Backends::GL | wgpu::Backends::METAL;
        Self::with_instance(wgpu::Instance::new(desc), None)
    }

    /// A device on `instance` that can present to `surface` (if given); tries a hardware
    /// adapter first, then a software one.
    ///
    /// Errors: [`ViewerError::NoAdapter`], [`ViewerError::Device`].
    pub fn with_instance(
        instance: wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Gpu, ViewerError> {
        let adapter = [false, true]
            .into_iter()
            .find_map(|fallback| {
                pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::HighPerformance,
                    force_fallback_adapter: fallback,
                    compatible_surface: surface,
                    ..Default::default()
                }))
                .ok()
            })
            .ok_or(ViewerError::NoAdapter)?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("marionette"),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| ViewerError::Device(e.to_string()))?;
        Ok(Gpu {
            instance,
            adapter,
            device,
            queue,
            name: format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend),
        })
    }

    /// The adapter in use, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Cpu, Vulkan)`.
    pub fn adapter_name(&self) -> &str {
        &self.name
    }
}

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    bones: wgpu::Buffer,
    bone_count: usize,
    material: wgpu::Buffer,
    group: wgpu::BindGroup,
}

/// A growable vertex buffer of lines.
struct LineBuffer {
    buffer: wgpu::Buffer,
    capacity: usize,
}

impl LineBuffer {
    fn new(device: &wgpu::Device, label: &str, capacity: usize) -> LineBuffer {
        LineBuffer {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (capacity * std::mem::size_of::<LineVertex>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            capacity,
        }
    }

    /// Uploads `lines`; grows (doubling) when they do not fit.
    fn upload(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, lines: &[LineVertex]) {
        if lines.len() > self.capacity {
            *self = LineBuffer::new(device, "lines", lines.len().next_power_of_two());
        }
        if !lines.is_empty() {
            queue.write_buffer(&self.buffer, 0, bytemuck::cast_slice(lines));
        }
    }
}

/// The pipelines and meshes of the scene, drawn into any colour target of its format.
pub struct SceneRenderer {
    format: wgpu::TextureFormat,
    opaque: wgpu::RenderPipeline,
    translucent: wgpu::RenderPipeline,
    ground: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    overlay: wgpu::RenderPipeline,
    skinned_layout: wgpu::BindGroupLayout,
    camera: wgpu::Buffer,
    camera_group: wgpu::BindGroup,
    meshes: Vec<GpuMesh>,
    line_buffer: LineBuffer,
    overlay_buffer: LineBuffer,
    depth: Option<(wgpu::TextureView, u32, u32)>,
}

impl SceneRenderer {
    /// Pipelines for targets of `format`.
    pub fn new(gpu: &Gpu, format: wgpu::TextureFormat) -> SceneRenderer {
        let device = &gpu.device;
        let camera = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera"),
            size: std::mem::size_of::<GpuCamera>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_entry = |binding: u32| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let skinned_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("skinned"),
            entries: &[
                uniform_entry(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::VERTEX,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: true },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                uniform_entry(2),
            ],
        });
        let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[uniform_entry(0)],
        });
        let camera_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("camera"),
            layout: &camera_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: camera.as_entire_binding(),
            }],
        });

        struct Spec<'a> {
            label: &'a str,
            source: &'a str,
            vs: &'a str,
            fs: &'a str,
            layout: &'a wgpu::BindGroupLayout,
            buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
            topology: wgpu::PrimitiveTopology,
            blend: Option<wgpu::BlendState>,
            depth_write: bool,
            depth_compare: wgpu::CompareFunction,
        }
        let pipeline = |spec: Spec| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(spec.label),
                source: wgpu::ShaderSource::Wgsl(spec.source.into()),
            });
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(spec.label),
                bind_group_layouts: &[Some(spec.layout)],
                immediate_size: 0,
            });
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(spec.label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(spec.vs),
                    compilation_options: Default::default(),
                    buffers: spec.buffers,
                },
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(spec.fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend: spec.blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                primitive: wgpu::PrimitiveState {
                    topology: spec.topology,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(spec.depth_write),
                    depth_compare: Some(spec.depth_compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState::default(),
                multiview_mask: None,
                cache: None,
            })
        };
        let skinned_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<GpuVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![
                0 => Float32x3, 1 => Float32x3, 2 => Uint32x4, 3 => Uint32x4,
                4 => Float32x4, 5 => Float32x4
            ],
        })];
        let line_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<LineVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4],
        })];
        let skinned = |label, blend, depth_write| Spec {
            label,
            source: shaders::SKINNED,
            vs: "vs_main",
            fs: "fs_main",
            layout: &skinned_layout,
            buffers: &skinned_buffers,
            topology: wgpu::PrimitiveTopology::TriangleList,
            blend,
            depth_write,
            depth_compare: wgpu::CompareFunction::Less,
        };
        let lines = |label, compare| Spec {
            label,
            source: shaders::LINES,
            vs: "vs_line",
            fs: "fs_line",
            layout: &camera_layout,
            buffers: &line_buffers,
            topology: wgpu::PrimitiveTopology::LineList,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
            depth_write: false,
            depth_compare: compare,
        };
        let opaque = pipeline(skinned("opaque", None, true));
        let translucent = pipeline(skinned(
            "translucent",
            Some(wgpu::BlendState::ALPHA_BLENDING),
            false,
        ));
        let ground = pipeline(Spec {
            label: "ground",
            source: shaders::GROUND,
            vs: "vs_ground",
            fs: "fs_ground",
            layout: &camera_layout,
            buffers: &[],
            topology: wgpu::PrimitiveTopology::TriangleList,
            blend: None,
            depth_write: true,
            depth_compare: wgpu::CompareFunction::Less,
        });
        let lines_pipeline = pipeline(lines("lines", wgpu::CompareFunction::LessEqual));
        let overlay = pipeline(lines("overlay", wgpu::CompareFunction::Always));
        SceneRenderer {
            format,
            opaque,
            translucent,
            ground,
            lines: lines_pipeline,
            overlay,
            skinned_layout,
            camera,
            camera_group,
            meshes: Vec::new(),
            line_buffer: LineBuffer::new(device, "lines", 4096),
            overlay_buffer: LineBuffer::new(device, "overlay", 1024),
            depth: None,
        }
    }

    /// The colour format this renderer draws.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// Uploads a mesh whose influences name bones `0..bone_count`.
    ///
    /// Errors: a mesh that names a bone out of range, or an index out of range.
    pub fn add_mesh(
        &mut self,
        gpu: &Gpu,
        mesh: &SkinnedMesh,
        bone_count: usize,
    ) -> Result<MeshId, ViewerError> {
        validate_mesh(mesh, bone_count)?;
        let device = &gpu.device;
        // An empty buffer cannot be bound: keep one dummy vertex and index.
        let mut vertex_data = vertices_of(mesh);
        if vertex_data.is_empty() {
            vertex_data.push(GpuVertex::zeroed());
        }
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("vertices"),
            contents: bytemuck::cast_slice(&vertex_data),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let mut index_data: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
        let index_count = index_data.len() as u32;
        if index_data.is_empty() {
            index_data.extend([0, 0, 0]);
        }
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("indices"),
            contents: bytemuck::cast_slice(&index_data),
            usage: wgpu::BufferUsages::INDEX,
        });
        let bones = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("bones"),
            size: (bone_count.max(1) * 64) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let material = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("material"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("skinned"),
            layout: &self.skinned_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.camera.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: bones.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: material.as_entire_binding(),
                },
            ],
        });
        self.meshes.push(GpuMesh {
            vertices,
            indices,
            index_count,
            bones,
            bone_count,
            material,
            group,
        });
        Ok(MeshId(self.meshes.len() - 1))
    }

    /// Drops every mesh (their ids become invalid): before loading another scene.
    pub fn clear_meshes(&mut self) {
        self.meshes.clear();
    }

    /// The depth buffer for a target of this size, made when the size changes.
    fn depth_view(&mut self, device: &wgpu::Device, width: u32, height: u32) -> wgpu::TextureView {
        match &self.depth {
            Some((view, w, h)) if *w == width && *h == height => view.clone(),
            _ => {
                let view = device
                    .create_texture(&wgpu::TextureDescriptor {
                        label: Some("depth"),
                        size: wgpu::Extent3d {
                            width,
                            height,
                            depth_or_array_layers: 1,
                        },
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format: DEPTH_FORMAT,
                        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                        view_formats: &[],
                    })
                    .create_view(&wgpu::TextureViewDescriptor::default());
                self.depth = Some((view.clone(), width, height));
                view
            }
        }
    }

    /// Records one frame into `target` (`width x height`, of this renderer's format).
    ///
    /// Errors: an unknown mesh, or the wrong number of skinning matrices for a mesh.
    pub fn draw(
        &mut self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        width: u32,
        height: u32,
        frame: &SceneFrame<'_>,
    ) -> Result<(), ViewerError> {
        for m in &frame.meshes {
            let mesh = self
                .meshes
                .get(m.mesh.0)
                .ok_or_else(|| ViewerError::Usage(format!("no mesh {:?}", m.mesh)))?;
            if m.skinning.len() != mesh.bone_count {
                return Err(ViewerError::Usage(format!(
                    "{} skinning matrices for {} bones",
                    m.skinning.len(),
                    mesh.bone_count
                )));
            }
            let bones: Vec<[[f32; 4]; 4]> =
                m.skinning.iter().map(|x| x.to_cols_array_2d()).collect();
            if !bones.is_empty() {
                gpu.queue
                    .write_buffer(&mesh.bones, 0, bytemuck::cast_slice(&bones));
            }
            gpu.queue
                .write_buffer(&mesh.material, 0, bytemuck::cast_slice(&m.color));
        }
        let full = [0.0, 0.0, width as f32, height as f32];
        let viewport = frame
            .viewport
            .filter(|v| v[2] >= 1.0 && v[3] >= 1.0 && v[0] >= 0.0 && v[1] >= 0.0)
            .map(|v| {
                [
                    v[0],
                    v[1],
                    v[2].min(full[2] - v[0]),
                    v[3].min(full[3] - v[1]),
                ]
            })
            .filter(|v| v[2] >= 1.0 && v[3] >= 1.0)
            .unwrap_or(full);
        let aspect = viewport[2] / viewport[3];
        let s = &frame.settings;
        let mut shadows = [[0.0f32; 4]; MAX_SHADOWS];
        for (slot, b) in shadows.iter_mut().zip(&s.shadows) {
            *slot = [b.centre.x, b.centre.y, b.radius, b.darkness];
        }
        let uniform = GpuCamera {
            view_proj: s.camera.view_proj(aspect).to_cols_array_2d(),
            eye: [
                s.camera.eye.x,
                s.camera.eye.y,
                s.camera.eye.z,
                s.floor_y.unwrap_or(0.0),
            ],
            light_dir: Vec3::new(-0.4, -1.0, -0.3)
                .normalize()
                .extend(0.0)
                .to_array(),
            shadows,
        };
        gpu.queue
            .write_buffer(&self.camera, 0, bytemuck::bytes_of(&uniform));
        self.line_buffer
            .upload(&gpu.device, &gpu.queue, frame.lines);
        self.overlay_buffer
            .upload(&gpu.device, &gpu.queue, frame.overlay_lines);
        let depth = self.depth_view(&gpu.device, width, height);

        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: SKY[0],
                        g: SKY[1],
                        b: SKY[2],
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_viewport(viewport[0], viewport[1], viewport[2], viewport[3], 0.0, 1.0);
        if s.floor_y.is_some() {
            pass.set_pipeline(&self.ground);
            pass.set_bind_group(0, &self.camera_group, &[]);
            pass.draw(0..6, 0..1);
        }
        let draw_meshes = |pass: &mut wgpu::RenderPass<'_>, translucent: bool| {
            for m in frame
                .meshes
                .iter()
                .filter(|m| (m.color[3] < 1.0) == translucent)
            {
                let mesh = &self.meshes[m.mesh.0];
                if mesh.index_count == 0 {
                    continue;
                }
                pass.set_bind_group(0, &mesh.group, &[]);
                pass.set_vertex_buffer(0, mesh.vertices.slice(..));
                pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..mesh.index_count, 0, 0..1);
            }
        };
        pass.set_pipeline(&self.opaque);
        draw_meshes(&mut pass, false);
        if !frame.lines.is_empty() {
            pass.set_pipeline(&self.lines);
            pass.set_bind_group(0, &self.camera_group, &[]);
            pass.set_vertex_buffer(0, self.line_buffer.buffer.slice(..));
            pass.draw(0..frame.lines.len() as u32, 0..1);
        }
        pass.set_pipeline(&self.translucent);
        draw_meshes(&mut pass, true);
        if !frame.overlay_lines.is_empty() {
            pass.set_pipeline(&self.overlay);
            pass.set_bind_group(0, &self.camera_group, &[]);
            pass.set_vertex_buffer(0, self.overlay_buffer.buffer.slice(..));
            pass.draw(0..frame.overlay_lines.len() as u32, 0..1);
        }
        Ok(())
    }
}

/// An offscreen renderer: a [`SceneRenderer`] drawing into a texture that is read back.
pub struct OffscreenRenderer {
    gpu: Gpu,
    scene: SceneRenderer,
    width: u32,
    height: u32,
    color: wgpu::Texture,
    readback: wgpu::Buffer,
    padded_row: u32,
    character: Option<MeshId>,
}

impl OffscreenRenderer {
    /// A renderer into a `width x height` picture with no mesh yet (add them with
    /// [`scene_mut`](Self::scene_mut)).
    ///
    /// Errors: no adapter ([`ViewerError::NoAdapter`]), no device, a size of 0 or above the
    /// device's limit.
    pub fn empty(width: u32, height: u32) -> Result<OffscreenRenderer, ViewerError> {
        if width == 0 || height == 0 {
            return Err(ViewerError::Usage(format!(
                "a picture of {width}x{height} pixels"
            )));
        }
        let gpu = Gpu::headless()?;
        let max = gpu.device.limits().max_texture_dimension_2d;
        if width > max || height > max {
            return Err(ViewerError::Usage(format!(
                "{width}x{height} exceeds the adapter's {max} pixels"
            )));
        }
        let color = gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("color"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: OFFSCREEN_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_row * height) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let scene = SceneRenderer::new(&gpu, OFFSCREEN_FORMAT);
        Ok(OffscreenRenderer {
            gpu,
            scene,
            width,
            height,
            color,
            readback,
            padded_row,
            character: None,
        })
    }

    /// A renderer of one skinned `mesh` (whose influences name bones `0..bone_count`) into
    /// a `width x height` picture, for [`render`](Self::render).
    ///
    /// Errors: as [`empty`](Self::empty), and a mesh that names a bone out of range.
    pub fn new(
        mesh: &SkinnedMesh,
        bone_count: usize,
        width: u32,
        height: u32,
    ) -> Result<OffscreenRenderer, ViewerError> {
        // Bad input fails before any GPU work.
        validate_mesh(mesh, bone_count)?;
        if width == 0 || height == 0 {
            return Err(ViewerError::Usage(format!(
                "a picture of {width}x{height} pixels"
            )));
        }
        let mut r = Self::empty(width, height)?;
        let id = r.scene.add_mesh(&r.gpu, mesh, bone_count)?;
        r.character = Some(id);
        Ok(r)
    }

    /// The adapter in use, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Cpu, Vulkan)`.
    pub fn adapter(&self) -> &str {
        self.gpu.adapter_name()
    }

    /// The device.
    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// The picture's size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The scene renderer, to add meshes; returns the device too.
    pub fn scene_mut(&mut self) -> (&Gpu, &mut SceneRenderer) {
        (&self.gpu, &mut self.scene)
    }

    /// Renders the mesh given to [`new`](Self::new) with these skinning matrices (bone to
    /// world, times the inverse bind matrix, one per bone) and returns RGBA bytes, rows top
    /// to bottom.
    ///
    /// Errors: no mesh, the wrong number of matrices, a read-back failure.
    pub fn render(
        &mut self,
        skinning: &[Mat4],
        frame: &FrameSettings,
    ) -> Result<Vec<u8>, ViewerError> {
        let mesh = self
            .character
            .ok_or_else(|| ViewerError::Usage("no mesh to render".into()))?;
        self.render_frame(&SceneFrame {
            settings: frame.clone(),
            meshes: vec![DrawMesh {
                mesh,
                skinning,
                color: SKIN,
            }],
            lines: &[],
            overlay_lines: &[],
            viewport: None,
        })
    }

    /// Renders a whole frame and returns RGBA bytes, rows top to bottom.
    ///
    /// Errors: as [`SceneRenderer::draw`], and a read-back failure.
    pub fn render_frame(&mut self, frame: &SceneFrame<'_>) -> Result<Vec<u8>, ViewerError> {
        self.render_frame_with(frame, |_, _, _| {})
    }

    /// Like [`render_frame`](Self::render_frame), with `after` recording more passes into
    /// the same target after the scene (the screenshot draws the egui panels so).
    ///
    /// Errors: as [`SceneRenderer::draw`], and a read-back failure.
    pub fn render_frame_with(
        &mut self,
        frame: &SceneFrame<'_>,
        after: impl FnOnce(&Gpu, &mut wgpu::CommandEncoder, &wgpu::TextureView),
    ) -> Result<Vec<u8>, ViewerError> {
        let view = self
            .color
            .create_view(&wgpu::TextureViewDescriptor::default());
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        self.scene.draw(
            &self.gpu,
            &mut encoder,
            &view,
            self.width,
            self.height,
            frame,
        )?;
        after(&self.gpu, &mut encoder, &view);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        self.gpu.queue.submit([encoder.finish()]);

        let (tx, rx) = std::sync::mpsc::channel();
        self.readback.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.gpu
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| ViewerError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| ViewerError::Readback(e.to_string()))?
            .map_err(|e| ViewerError::Readback(e.to_string()))?;
        let mut rgba = Vec::with_capacity((self.width * self.height * 4) as usize);
        {
            let data = self
                .readback
                .get_mapped_range(..)
                .map_err(|e| ViewerError::Readback(e.to_string()))?;
            for row in 0..self.height as usize {
                let start = row * self.padded_row as usize;
                rgba.extend_from_slice(&data[start..start + self.width as usize * 4]);
            }
        }
        self.readback.unmap();
        Ok(rgba)
    }
}

/// Writes RGBA bytes as a PNG file.
pub fn write_png(
    path: &std::path::Path,
    width: u32,
    height: u32,
    rgba: &[u8],
) -> Result<(), ViewerError> {
    let err = |e: &dyn std::fmt::Display| ViewerError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let file = std::fs::File::create(path).map_err(|e| err(&e))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| err(&e))?;
    writer.write_image_data(rgba).map_err(|e| err(&e))?;
    writer.finish().map_err(|e| err(&e))?;
    Ok(())
}
