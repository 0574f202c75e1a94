//! What a viewer frame costs, split as the issue asks: the simulation frame (supervisor,
//! controllers and physics; the same work as the facade's `supervised` bench) and the
//! render of the frame at 1280x720 (scene, overlays and the egui panels, recorded,
//! submitted and read back), on whatever adapter is found — Mesa's lavapipe on a machine
//! without a GPU. Without an adapter the render benches are skipped with a message.
//!
//! `cargo bench -p marionette-viewer --bench frame`

use criterion::{Criterion, criterion_group, criterion_main};
use marionette_viewer::egui_paint::EguiPainter;
use marionette_viewer::frame::SceneMeshes;
use marionette_viewer::render::{OFFSCREEN_FORMAT, OffscreenRenderer};
use marionette_viewer::session::{Source, ViewerSession};
use marionette_viewer::ui::{ViewState, panels};

const SIZE: (u32, u32) = (1280, 720);

fn session() -> ViewerSession {
    let mut s = ViewerSession::open(Source::Model("humanoid".into())).unwrap();
    s.run_frames(60);
    s
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("viewer_frame");
    group.sample_size(30);
    let mut sim = session();
    group.bench_function("simulate_60hz_frame", |b| {
        b.iter(|| assert!(sim.step_once()));
    });
    let session = session();
    let mut renderer = match OffscreenRenderer::empty(SIZE.0, SIZE.1) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("no renderer ({e}): the render benches are skipped");
            return;
        }
    };
    eprintln!("adapter: {}", renderer.adapter());
    let mut meshes = {
        let (gpu, scene) = renderer.scene_mut();
        SceneMeshes::upload(gpu, scene, &session).unwrap()
    };
    let mut view = ViewState::new(&session);
    group.bench_function("render_1280x720_scene", |b| {
        b.iter(|| {
            let frame = meshes.frame(&session, &view).unwrap();
            renderer.render_frame(&frame).unwrap()
        });
    });
    // With the panels, as the window draws them: egui's pass, tessellation and paint too.
    let mut session = session;
    let ctx = egui::Context::default();
    let mut painter = EguiPainter::new(renderer.gpu(), OFFSCREEN_FORMAT);
    let mut t = 0.0f64;
    group.bench_function("render_1280x720_scene_and_panels", |b| {
        b.iter(|| {
            t += 1.0 / 60.0;
            view.sample_bids(&mut session);
            let input = egui::RawInput {
                screen_rect: Some(egui::Rect::from_min_size(
                    egui::Pos2::ZERO,
                    egui::vec2(SIZE.0 as f32, SIZE.1 as f32),
                )),
                time: Some(t),
                ..Default::default()
            };
            let output = ctx.run_ui(input, |ui| panels(ui, &mut session, &mut view));
            let frame = meshes.frame(&session, &view).unwrap();
            renderer
                .render_frame_with(&frame, |gpu, encoder, target| {
                    let extra = painter.paint(gpu, &ctx, output, encoder, target, [SIZE.0, SIZE.1]);
                    gpu.queue.submit(extra);
                })
                .unwrap()
        });
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
