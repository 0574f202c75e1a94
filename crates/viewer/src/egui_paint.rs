//! Drawing egui's output with wgpu into a colour target, after the scene: shared by the
//! window and the headless screenshot (which shows the panels too).

use crate::render::Gpu;

/// egui's renderer for targets of one format.
pub struct EguiPainter {
    renderer: egui_wgpu::Renderer,
}

impl EguiPainter {
    /// A painter for targets of `format`.
    pub fn new(gpu: &Gpu, format: wgpu::TextureFormat) -> EguiPainter {
        EguiPainter {
            renderer: egui_wgpu::Renderer::new(&gpu.device, format, Default::default()),
        }
    }

    /// Uploads the output's texture changes, tessellates it and records a pass that draws it
    /// over `target` (`size` pixels). Returns command buffers to submit before `encoder`'s.
    /// Textures egui freed are freed after recording.
    pub fn paint(
        &mut self,
        gpu: &Gpu,
        ctx: &egui::Context,
        output: egui::FullOutput,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size: [u32; 2],
    ) -> Vec<wgpu::CommandBuffer> {
        // Apply the texture changes and empty the delta: egui insists that none is dropped
        // unapplied.
        let mut textures = output.textures_delta;
        for (id, deltas) in textures.set.drain() {
            for delta in &deltas {
                self.renderer
                    .update_texture(&gpu.device, &gpu.queue, id, delta);
            }
        }
        let freed: Vec<egui::TextureId> = textures.free.drain().collect();
        let paint_jobs = ctx.tessellate(output.shapes, output.pixels_per_point);
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: size,
            pixels_per_point: output.pixels_per_point,
        };
        let extra =
            self.renderer
                .update_buffers(&gpu.device, &gpu.queue, encoder, &paint_jobs, &screen);
        {
            let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("egui"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let mut pass = pass.forget_lifetime();
            self.renderer.render(&mut pass, &paint_jobs, &screen);
        }
        for id in &freed {
            self.renderer.free_texture(id);
        }
        extra
    }
}
