//! The window: a winit event loop, a wgpu surface, egui on top of the scene.
//!
//! Each redraw: advance the session by the wall-clock time (whole 60 Hz frames), sample the
//! bids, move the camera, run the panels, draw the scene and the panels, present. Input goes
//! to egui first; what egui does not take drives the camera and the push tool. A minimised
//! window draws nothing and keeps simulating; a resized one reconfigures its surface; a lost
//! or outdated surface is configured again; a frame that times out is skipped. None of
//! these panics.

use std::sync::Arc;
use std::time::Instant;

use glam::Vec2;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use crate::egui_paint::EguiPainter;
use crate::error::ViewerError;
use crate::frame::SceneMeshes;
use crate::render::{Gpu, SceneRenderer};
use crate::session::ViewerSession;
use crate::tool::PushDrag;
use crate::ui::{self, ViewState};

/// How the window runs.
#[derive(Clone, Debug, Default)]
pub struct WindowOptions {
    /// Close after this many drawn frames (for smoke tests); `None` runs until closed.
    pub exit_after_frames: Option<u64>,
    /// Window size in logical pixels.
    pub size: Option<(u32, u32)>,
    /// Resize the window half-way through an `exit_after_frames` run (tests recovery).
    pub exercise_resize: bool,
    /// Start with the translucent hulls and the skeleton shown.
    pub hulls: bool,
}

/// What a window run measured, printed when it ends.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WindowReport {
    /// Frames drawn.
    pub frames_drawn: u64,
    /// Simulation frames taken.
    pub sim_frames: u64,
    /// Median physics, controllers and render times per drawn frame (ms).
    pub median: crate::session::FrameSample,
    /// Surface reconfigurations (resizes, lost or outdated surfaces).
    pub reconfigurations: u64,
    /// The adapter.
    pub adapter: String,
}

struct Gfx {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    gpu: Gpu,
    scene: SceneRenderer,
    meshes: SceneMeshes,
    egui_ctx: egui::Context,
    egui_state: egui_winit::State,
    egui: EguiPainter,
}

#[derive(Default)]
struct Mouse {
    position: Vec2,
    orbiting: bool,
    panning: bool,
}

struct App {
    session: ViewerSession,
    view: ViewState,
    options: WindowOptions,
    gfx: Option<Gfx>,
    fatal: Option<ViewerError>,
    last: Instant,
    mouse: Mouse,
    report: WindowReport,
    minimized: bool,
}

/// Opens the window on `session` and runs until it is closed.
///
/// Errors: no display, no adapter, no device.
pub fn run_window(
    session: ViewerSession,
    options: WindowOptions,
) -> Result<WindowReport, ViewerError> {
    let event_loop = EventLoop::new().map_err(|e| ViewerError::Window(e.to_string()))?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut view = ViewState::new(&session);
    if options.hulls {
        view.overlays.hull_solids = true;
        view.overlays.skeleton = true;
    }
    let mut app = App {
        session,
        view,
        options,
        gfx: None,
        fatal: None,
        last: Instant::now(),
        mouse: Mouse::default(),
        report: WindowReport::default(),
        minimized: false,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| ViewerError::Window(e.to_string()))?;
    if let Some(e) = app.fatal {
        return Err(e);
    }
    app.report.median = app.session.median_times();
    Ok(app.report)
}

impl App {
    fn create_gfx(&mut self, event_loop: &ActiveEventLoop) -> Result<Gfx, ViewerError> {
        let (w, h) = self.options.size.unwrap_or((1280, 720));
        let attributes = Window::default_attributes()
            .with_title("Marionette")
            .with_inner_size(winit::dpi::LogicalSize::new(w, h));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| ViewerError::Window(e.to_string()))?,
        );
        let desc = wgpu::InstanceDescriptor::new_with_display_handle(Box::new(
            event_loop.owned_display_handle(),
        ));
        let instance = wgpu::Instance::new(desc);
        let surface = instance
            .create_surface(window.clone())
            .map_err(|e| ViewerError::Window(format!("cannot create a surface: {e}")))?;
        let gpu = Gpu::with_instance(instance, Some(&surface))?;
        let size = window.inner_size();
        let caps = surface.get_capabilities(&gpu.adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .ok_or_else(|| ViewerError::Window("the surface offers no format".into()))?;
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: wgpu::SurfaceColorSpace::Auto,
        };
        surface.configure(&gpu.device, &config);
        let mut scene = SceneRenderer::new(&gpu, format);
        let meshes = SceneMeshes::upload(&gpu, &mut scene, &self.session)?;
        let egui_ctx = egui::Context::default();
        let egui_state = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(gpu.device.limits().max_texture_dimension_2d as usize),
        );
        let egui = EguiPainter::new(&gpu, format);
        self.report.adapter = gpu.adapter_name().to_owned();
        Ok(Gfx {
            window,
            surface,
            config,
            gpu,
            scene,
            meshes,
            egui_ctx,
            egui_state,
            egui,
        })
    }

    /// The scene's part of the window: origin and size (physical pixels).
    fn viewport(&self) -> (Vec2, Vec2) {
        let window = self.gfx.as_ref().map_or(Vec2::new(1280.0, 720.0), |g| {
            Vec2::new(g.config.width as f32, g.config.height as f32)
        });
        self.view.viewport_or(window)
    }

    fn reconfigure(&mut self) {
        if let Some(g) = &mut self.gfx {
            let size = g.window.inner_size();
            self.minimized = size.width == 0 || size.height == 0;
            if !self.minimized {
                g.config.width = size.width;
                g.config.height = size.height;
                g.surface.configure(&g.gpu.device, &g.config);
                self.report.reconfigurations += 1;
            }
        }
    }

    fn on_mouse_button(&mut self, button: MouseButton, state: ElementState) {
        let (origin, size) = self.viewport();
        match (button, state) {
            (MouseButton::Left, ElementState::Pressed) => {
                let ray = self.view.camera.ray(self.mouse.position - origin, size);
                match self.session.pick(&ray) {
                    Some((body, point)) => {
                        self.session.selected = Some(body);
                        self.view.drag =
                            Some(PushDrag::start(body, point, point - self.view.camera.eye()));
                    }
                    None => self.mouse.orbiting = true,
                }
            }
            (MouseButton::Left, ElementState::Released) => {
                self.mouse.orbiting = false;
                if let Some(drag) = self.view.drag.take() {
                    let impulse = drag.impulse();
                    // A click without a drag only selects.
                    if impulse.length() >= 0.5 {
                        let _ = self.session.push_body(drag.body, impulse);
                    }
                }
            }
            (MouseButton::Right | MouseButton::Middle, s) => {
                self.mouse.panning = s == ElementState::Pressed;
            }
            _ => {}
        }
    }

    fn on_cursor(&mut self, position: Vec2) {
        let delta = position - self.mouse.position;
        self.mouse.position = position;
        let (origin, size) = self.viewport();
        if let Some(drag) = &mut self.view.drag {
            drag.update(&self.view.camera.ray(position - origin, size));
        } else if self.mouse.orbiting {
            self.view.camera.orbit(delta);
        } else if self.mouse.panning {
            self.view.camera.pan(delta, size.y);
        }
    }

    fn on_key(&mut self, key: &Key) {
        match key {
            Key::Named(NamedKey::Space) => self.session.paused = !self.session.paused,
            Key::Named(NamedKey::Escape) => self.view.drag = None,
            Key::Character(c) => match c.as_str() {
                "." => {
                    self.session.paused = true;
                    self.session.step_once();
                }
                "f" | "F" => self.view.camera.follow = !self.view.camera.follow,
                "r" | "R" => self.view.reset_camera(&self.session),
                "h" | "H" => {
                    self.view.overlays.hull_wireframes = !self.view.overlays.hull_wireframes
                }
                _ => {}
            },
            _ => {}
        }
    }

    fn redraw(&mut self, event_loop: &ActiveEventLoop) {
        let now = Instant::now();
        let wall_dt = (now - self.last).as_secs_f32();
        self.last = now;
        if wall_dt > 0.0 {
            self.view.fps = 0.9 * self.view.fps + 0.1 / wall_dt.max(1e-4);
        }
        let steps = self.session.advance(wall_dt);
        self.report.sim_frames += u64::from(steps);
        self.view.sample_bids(&mut self.session);
        if let Some(p) = self.view.follow_point(&self.session) {
            self.view.camera.follow_point(p, wall_dt);
        }
        if self.minimized {
            return;
        }
        let started = Instant::now();
        if let Err(e) = self.draw() {
            // A frame that cannot be drawn is reported in the window, not fatal.
            self.session.report(&e);
        }
        self.session
            .record_render(started.elapsed().as_secs_f32() * 1000.0);
        self.report.frames_drawn += 1;
        if let Some(n) = self.options.exit_after_frames {
            if self.options.exercise_resize
                && self.report.frames_drawn == n / 2
                && let Some(g) = &self.gfx
            {
                let _ = g
                    .window
                    .request_inner_size(winit::dpi::PhysicalSize::new(640u32, 400u32));
            }
            if self.report.frames_drawn >= n {
                event_loop.exit();
            }
        }
    }

    fn draw(&mut self) -> Result<(), ViewerError> {
        let Some(g) = &mut self.gfx else {
            return Ok(());
        };
        if !g.meshes.is_current(&self.session) {
            g.meshes = SceneMeshes::upload(&g.gpu, &mut g.scene, &self.session)?;
            self.view.reset_camera(&self.session);
        }
        let frame_texture = match g.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Validation => {
                self.reconfigure();
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Lost => {
                // A lost surface is made again from the window, then configured.
                g.surface = g
                    .gpu
                    .instance
                    .create_surface(g.window.clone())
                    .map_err(|e| {
                        ViewerError::Window(format!("cannot recreate the surface: {e}"))
                    })?;
                self.reconfigure();
                return Ok(());
            }
        };
        let target = frame_texture
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        let (width, height) = (g.config.width, g.config.height);

        // The panels.
        let raw_input = g.egui_state.take_egui_input(&g.window);
        let session = &mut self.session;
        let view = &mut self.view;
        let cursor = self.mouse.position;
        let mut output = g.egui_ctx.run_ui(raw_input, |ui| {
            ui::panels(ui, session, view);
            if let Some(d) = &view.drag {
                let ppp = ui.ctx().pixels_per_point();
                ui::drag_label(ui, d, egui::pos2(cursor.x / ppp, cursor.y / ppp));
            }
        });
        g.egui_state
            .handle_platform_output(&g.window, std::mem::take(&mut output.platform_output));

        let mut encoder = g
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("window frame"),
            });
        let scene_result = g.meshes.frame(&self.session, &self.view).and_then(|frame| {
            g.scene
                .draw(&g.gpu, &mut encoder, &target, width, height, &frame)
        });
        // The panels are drawn even when the scene could not be: they show why.
        let extra = g.egui.paint(
            &g.gpu,
            &g.egui_ctx,
            output,
            &mut encoder,
            &target,
            [width, height],
        );
        g.gpu
            .queue
            .submit(extra.into_iter().chain([encoder.finish()]));
        g.window.pre_present_notify();
        g.gpu.queue.present(frame_texture);
        scene_result
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        match self.create_gfx(event_loop) {
            Ok(g) => {
                g.window.request_redraw();
                self.gfx = Some(g);
                self.last = Instant::now();
            }
            Err(e) => {
                self.fatal = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let consumed = match &mut self.gfx {
            Some(g) => g.egui_state.on_window_event(&g.window, &event).consumed,
            None => false,
        };
        let over_ui = self
            .gfx
            .as_ref()
            .is_some_and(|g| g.egui_ctx.egui_wants_pointer_input());
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(_) | WindowEvent::ScaleFactorChanged { .. } => self.reconfigure(),
            WindowEvent::RedrawRequested => {
                self.redraw(event_loop);
                if let Some(g) = &self.gfx {
                    g.window.request_redraw();
                }
            }
            WindowEvent::CursorMoved { position, .. } => {
                self.on_cursor(Vec2::new(position.x as f32, position.y as f32));
            }
            // Releases always reach the tools, so a drag that ends over a panel ends.
            WindowEvent::MouseInput { state, button, .. }
                if state == ElementState::Released || !over_ui =>
            {
                self.on_mouse_button(button, state);
            }
            WindowEvent::MouseWheel { delta, .. } if !over_ui => {
                let notches = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 50.0,
                };
                self.view.camera.zoom(notches);
            }
            WindowEvent::KeyboardInput { event, .. }
                if !consumed && event.state == ElementState::Pressed =>
            {
                self.on_key(&event.logical_key);
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _event_loop: &ActiveEventLoop) {
        // A minimised window gets no redraws: keep the simulation going anyway.
        if self.minimized {
            let now = Instant::now();
            let dt = (now - self.last).as_secs_f32();
            if dt >= self.session.sim.dt {
                self.last = now;
                self.report.sim_frames += u64::from(self.session.advance(dt));
            }
        } else if let Some(g) = &self.gfx {
            g.window.request_redraw();
        }
    }
}
