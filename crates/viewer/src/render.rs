//! Offscreen rendering of a skinned character on a floor with wgpu.
//!
//! This module owns the GPU side: the device (a hardware adapter if there is one, else a
//! software one such as Mesa's lavapipe), the skinned-mesh and floor pipelines, the per-frame
//! uniforms (camera, light, blob shadow) and bone matrices, and the read-back of a frame into
//! RGBA bytes. It never touches the simulation: rendering a frame changes nothing.

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec2, Vec3};
use marionette_rig::SkinnedMesh;
use wgpu::util::DeviceExt;

use crate::error::ViewerError;
use crate::shaders;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The sky's colour (linear), also the clear colour.
pub const SKY: [f64; 3] = [0.45, 0.55, 0.72];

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
    /// World to clip space for an aspect ratio (width / height).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        // wgpu's clip space: Z in [0, 1], Y up (glam's "directx" convention).
        let proj = glam::camera::rh::proj::directx::perspective(self.fov_y, aspect, 0.05, 100.0);
        proj * glam::camera::rh::view::look_at_mat4(self.eye, self.target, Vec3::Y)
    }
}

/// What one frame shows besides the mesh: the floor height and the blob shadow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSettings {
    /// The camera.
    pub camera: Camera,
    /// Floor height (m).
    pub floor_y: f32,
    /// Centre of the blob shadow on the floor (x, z) and its radius (m).
    pub shadow_centre: Vec2,
    /// Radius of the blob shadow (m).
    pub shadow_radius: f32,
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
    shadow: [f32; 4],
}

/// An offscreen renderer of one skinned mesh.
pub struct OffscreenRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    width: u32,
    height: u32,
    color: wgpu::Texture,
    depth: wgpu::TextureView,
    skinned: wgpu::RenderPipeline,
    ground: wgpu::RenderPipeline,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    bones: wgpu::Buffer,
    bone_count: usize,
    camera: wgpu::Buffer,
    skinned_group: wgpu::BindGroup,
    ground_group: wgpu::BindGroup,
    readback: wgpu::Buffer,
    padded_row: u32,
    adapter: String,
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

impl OffscreenRenderer {
    /// A renderer of `mesh` (whose influences name bones `0..bone_count`) into a
    /// `width x height` picture. Tries a hardware adapter first, then a software one.
    ///
    /// Errors: no adapter ([`ViewerError::NoAdapter`]), no device, a size of 0 or above the
    /// device's limit, a mesh that names a bone out of range.
    pub fn new(
        mesh: &SkinnedMesh,
        bone_count: usize,
        width: u32,
        height: u32,
    ) -> Result<OffscreenRenderer, ViewerError> {
        if width == 0 || height == 0 {
            return Err(ViewerError::Usage(format!(
                "a picture of {width}x{height} pixels"
            )));
        }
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
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN | wgpu::Backends::GL | wgpu::Backends::METAL;
        let instance = wgpu::Instance::new(desc);
        let adapter = [false, true]
            .into_iter()
            .find_map(|fallback| {
                pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::HighPerformance,
                    force_fallback_adapter: fallback,
                    compatible_surface: None,
                    ..Default::default()
                }))
                .ok()
            })
            .ok_or(ViewerError::NoAdapter)?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        if width > limits.max_texture_dimension_2d || height > limits.max_texture_dimension_2d {
            return Err(ViewerError::Usage(format!(
                "{width}x{height} exceeds the adapter's {} pixels",
                limits.max_texture_dimension_2d
            )));
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("marionette"),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| ViewerError::Device(e.to_string()))?;

        let color = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("color"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: COLOR_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let depth = device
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

        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("vertices"),
            contents: bytemuck::cast_slice(&vertices_of(mesh)),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let index_data: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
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
        let camera = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera"),
            size: std::mem::size_of::<GpuCamera>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        let uniform_entry = wgpu::BindGroupLayoutEntry {
            binding: 0,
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
                uniform_entry,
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
            ],
        });
        let ground_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ground"),
            entries: &[uniform_entry],
        });
        let skinned_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("skinned"),
            layout: &skinned_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: camera.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: bones.as_entire_binding(),
                },
            ],
        });
        let ground_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("ground"),
            layout: &ground_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: camera.as_entire_binding(),
            }],
        });

        let pipeline = |label: &str,
                        source: &str,
                        vs: &str,
                        fs: &str,
                        layout: &wgpu::BindGroupLayout,
                        buffers: &[Option<wgpu::VertexBufferLayout>]| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(layout)],
                immediate_size: 0,
            });
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState::default(),
                multiview_mask: None,
                cache: None,
            })
        };
        let skinned = pipeline(
            "skinned",
            shaders::SKINNED,
            "vs_main",
            "fs_main",
            &skinned_layout,
            &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<GpuVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![
                    0 => Float32x3, 1 => Float32x3, 2 => Uint32x4, 3 => Uint32x4,
                    4 => Float32x4, 5 => Float32x4
                ],
            })],
        );
        let ground = pipeline(
            "ground",
            shaders::GROUND,
            "vs_ground",
            "fs_ground",
            &ground_layout,
            &[],
        );

        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_row * height) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Ok(OffscreenRenderer {
            device,
            queue,
            width,
            height,
            color,
            depth,
            skinned,
            ground,
            vertices,
            indices,
            index_count: index_data.len() as u32,
            bones,
            bone_count,
            camera,
            skinned_group,
            ground_group,
            readback,
            padded_row,
            adapter: format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend),
        })
    }

    /// The adapter in use, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Cpu, Vulkan)`.
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Renders one frame with these skinning matrices (bone to world, times the inverse bind
    /// matrix, one per bone) and returns it as RGBA bytes, rows top to bottom.
    ///
    /// Errors: the wrong number of matrices, a read-back failure.
    pub fn render(&self, skinning: &[Mat4], frame: &FrameSettings) -> Result<Vec<u8>, ViewerError> {
        if skinning.len() != self.bone_count {
            return Err(ViewerError::Usage(format!(
                "{} skinning matrices for {} bones",
                skinning.len(),
                self.bone_count
            )));
        }
        let bones: Vec<[[f32; 4]; 4]> = skinning.iter().map(|m| m.to_cols_array_2d()).collect();
        self.queue
            .write_buffer(&self.bones, 0, bytemuck::cast_slice(&bones));
        let aspect = self.width as f32 / self.height as f32;
        let cam = &frame.camera;
        let uniform = GpuCamera {
            view_proj: cam.view_proj(aspect).to_cols_array_2d(),
            eye: [cam.eye.x, cam.eye.y, cam.eye.z, frame.floor_y],
            light_dir: Vec3::new(-0.4, -1.0, -0.3)
                .normalize()
                .extend(0.0)
                .to_array(),
            shadow: [
                frame.shadow_centre.x,
                frame.shadow_centre.y,
                frame.shadow_radius,
                0.55,
            ],
        };
        self.queue
            .write_buffer(&self.camera, 0, bytemuck::bytes_of(&uniform));

        let view = self
            .color
            .create_view(&wgpu::TextureViewDescriptor::default());
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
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
                    view: &self.depth,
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
            pass.set_pipeline(&self.ground);
            pass.set_bind_group(0, &self.ground_group, &[]);
            pass.draw(0..6, 0..1);
            pass.set_pipeline(&self.skinned);
            pass.set_bind_group(0, &self.skinned_group, &[]);
            pass.set_vertex_buffer(0, self.vertices.slice(..));
            pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.index_count, 0, 0..1);
        }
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
        self.queue.submit([encoder.finish()]);

        let (tx, rx) = std::sync::mpsc::channel();
        self.readback.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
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
