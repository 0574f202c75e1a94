//! The viewer's shaders validate without a GPU; an offscreen frame of the shipped humanoid
//! puts the character's pixels where the camera says they must be.

use glam::{Mat4, Vec2, Vec3};
use marionette_viewer::render::{BlobShadow, Camera, FrameSettings, OffscreenRenderer};
use marionette_viewer::{ViewerError, shaders};

#[test]
fn every_shader_parses_and_validates() {
    for (name, source) in shaders::ALL {
        let module = match naga::front::wgsl::parse_str(source) {
            Ok(m) => m,
            Err(e) => panic!("{name}: {}", e.emit_to_string(source)),
        };
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        );
        if let Err(e) = validator.validate(&module) {
            panic!("{name}: {}", e.emit_to_string(source));
        }
    }
}

/// An adapter, or the reason there is none: in CI (`CI` set) there must be one (lavapipe is
/// installed by `.ci/run`); elsewhere the test says why it cannot run and passes.
fn renderer(
    mesh: &marionette_rig::SkinnedMesh,
    bones: usize,
    w: u32,
    h: u32,
) -> Option<OffscreenRenderer> {
    match OffscreenRenderer::new(mesh, bones, w, h) {
        Ok(r) => Some(r),
        Err(ViewerError::NoAdapter) if std::env::var_os("CI").is_none() => {
            eprintln!("no graphics adapter here: the offscreen check did not run");
            None
        }
        Err(e) => panic!("offscreen renderer: {e}"),
    }
}

/// The shipped humanoid in its bind pose (identity skinning), seen from 4 m in front at the
/// height of its middle: its pixels (skin-coloured, unlike the sky and the grey floor) span
/// the picture's middle, as tall as the projection of 1.75 m says, and symmetric about the
/// centre line.
#[test]
fn offscreen_humanoid_covers_the_expected_region() {
    let model = marionette_rig::gltf_loader::load_gltf(
        &marionette_rig::humanoid::humanoid_model_path(),
        &Default::default(),
    )
    .unwrap();
    let bones = model.skeleton.bones.len();
    let (w, h) = (320u32, 240u32);
    let Some(mut r) = renderer(&model.mesh, bones, w, h) else {
        return;
    };
    let fov = 45f32.to_radians();
    let distance = 4.0;
    let frame = FrameSettings {
        camera: Camera {
            eye: Vec3::new(0.0, 0.875, distance),
            target: Vec3::new(0.0, 0.875, 0.0),
            fov_y: fov,
        },
        floor_y: Some(0.0),
        shadows: vec![BlobShadow {
            centre: Vec2::ZERO,
            radius: 0.3,
            darkness: 0.55,
        }],
    };
    let rgba = r.render(&vec![Mat4::IDENTITY; bones], &frame).unwrap();
    assert_eq!(rgba.len(), (w * h * 4) as usize);
    // Skin: red clearly above blue; the sky is blue, the floor grey.
    let skin = |x: u32, y: u32| {
        let i = ((y * w + x) * 4) as usize;
        let (r, b) = (rgba[i] as i32, rgba[i + 2] as i32);
        r > b + 25
    };
    let (mut min_x, mut max_x, mut min_y, mut max_y, mut count) = (w, 0, h, 0, 0);
    for y in 0..h {
        for x in 0..w {
            if skin(x, y) {
                min_x = min_x.min(x);
                max_x = max_x.max(x);
                min_y = min_y.min(y);
                max_y = max_y.max(y);
                count += 1;
            }
        }
    }
    assert!(count > 500, "only {count} character pixels");
    // Height: 1.75 m at 4 m with a 45 degree field: 1.75 / (2 * 4 * tan 22.5) of the picture.
    let expected = 1.75 / (2.0 * distance * (fov / 2.0).tan()) * h as f32;
    let got = (max_y - min_y + 1) as f32;
    assert!(
        (got - expected).abs() < 0.1 * expected,
        "height {got} px, expected {expected}"
    );
    // The T-pose's arm span (about the height) is centred.
    let centre = 0.5 * (min_x + max_x) as f32;
    assert!(
        (centre - 0.5 * w as f32).abs() < 0.03 * w as f32,
        "centre {centre}"
    );
    assert!((max_x - min_x) as f32 > 0.7 * expected);
    // The chest (1.3 m up) is on the centre line; the top-left corner is sky.
    let chest_row =
        0.5 * h as f32 - (1.3 - 0.875) / (2.0 * distance * (fov / 2.0).tan()) * h as f32;
    assert!(skin(w / 2, chest_row as u32), "no character at the chest");
    let i = 0;
    assert!(rgba[i + 2] > rgba[i], "top-left is not sky");
}

#[test]
fn bad_renderer_input_is_an_error() {
    let model = marionette_rig::gltf_loader::load_gltf(
        &marionette_rig::humanoid::humanoid_model_path(),
        &Default::default(),
    )
    .unwrap();
    let bones = model.skeleton.bones.len();
    // A size of zero, and a mesh naming more bones than given, fail before any GPU work.
    assert!(matches!(
        OffscreenRenderer::new(&model.mesh, bones, 0, 10),
        Err(ViewerError::Usage(_))
    ));
    assert!(matches!(
        OffscreenRenderer::new(&model.mesh, 1, 10, 10),
        Err(ViewerError::Usage(_))
    ));
    let Some(mut r) = renderer(&model.mesh, bones, 16, 16) else {
        return;
    };
    let frame = FrameSettings {
        camera: Camera {
            eye: Vec3::new(0.0, 1.0, 3.0),
            target: Vec3::ZERO,
            fov_y: 1.0,
        },
        floor_y: Some(0.0),
        shadows: vec![BlobShadow {
            centre: Vec2::ZERO,
            radius: 0.3,
            darkness: 0.55,
        }],
    };
    assert!(matches!(
        r.render(&[Mat4::IDENTITY], &frame),
        Err(ViewerError::Usage(_))
    ));
}

/// The README's screenshot command, offscreen: the panels cover the right of the picture in
/// egui's dark theme, the character stands in the middle of the part left to the scene, and
/// the world is bit-identical to one simulated with no renderer at all.
#[test]
fn screenshot_with_panels_shows_both_and_leaves_the_simulation_alone() {
    use marionette_viewer::screenshot::{ScreenshotOptions, screenshot};
    use marionette_viewer::session::Source;
    let out = std::env::temp_dir().join(format!("marionette-shot-{}.png", std::process::id()));
    let options = ScreenshotOptions {
        frames: 30,
        render_frames: 2,
        size: (960, 540),
        panels: true,
        ..Default::default()
    };
    let report = match screenshot(Source::Model("humanoid".into()), &options, &out) {
        Ok(r) => r,
        Err(ViewerError::NoAdapter) if std::env::var_os("CI").is_none() => {
            eprintln!("no graphics adapter here: the screenshot check did not run");
            return;
        }
        Err(e) => panic!("screenshot: {e}"),
    };
    assert_eq!(report.render_frames, 2);
    let mut plain = marionette_controllers::SceneFile::single("humanoid", &["ragdoll", "balance"])
        .build(&marionette_controllers::ControllerRegistry::with_builtins())
        .unwrap();
    for _ in 0..30 {
        plain.step().unwrap();
    }
    assert_eq!(
        report.state_hash,
        marionette_physics::state_hash(&plain.world)
    );

    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut rgba = vec![0; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut rgba).unwrap();
    let _ = std::fs::remove_file(&out);
    let (w, h) = (960usize, 540usize);
    let px = |x: usize, y: usize| {
        let i = (y * w + x) * 4;
        (rgba[i] as i32, rgba[i + 1] as i32, rgba[i + 2] as i32)
    };
    // The panel: the rightmost column is dark grey (egui's dark theme), no sky.
    let dark = (0..h)
        .filter(|&y| {
            let (r, g, b) = px(w - 3, y);
            r < 70 && g < 70 && b < 70 && (r - b).abs() < 12
        })
        .count();
    assert!(
        dark as f32 > 0.9 * h as f32,
        "{dark} of {h} panel pixels dark"
    );
    // Where the panel starts, on the top row (above its first heading).
    let panel_width = (0..w)
        .rev()
        .take_while(|&x| {
            let (r, g, b) = px(x, 1);
            r < 70 && g < 70 && b < 70
        })
        .count();
    assert!(
        panel_width > w / 8 && panel_width < w / 2,
        "panel {panel_width} px wide"
    );
    let scene_width = w - panel_width;
    // The character: skin pixels, centred in the scene's part and clear of the panel.
    let (mut min_x, mut max_x, mut count) = (w, 0, 0);
    for y in 0..h {
        for x in 0..scene_width {
            let (r, _, b) = px(x, y);
            if r > b + 25 && r > 120 {
                min_x = min_x.min(x);
                max_x = max_x.max(x);
                count += 1;
            }
        }
    }
    assert!(count > 2000, "{count} character pixels");
    let centre = 0.5 * (min_x + max_x) as f32;
    assert!(
        max_x + 10 < scene_width,
        "the character runs under the panel"
    );
    assert!(
        (centre - 0.5 * scene_width as f32).abs() < 0.1 * scene_width as f32,
        "character centre {centre} in a scene {scene_width} px wide"
    );
}
