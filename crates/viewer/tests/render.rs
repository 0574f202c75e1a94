//! The viewer's shaders validate without a GPU; an offscreen frame of the shipped humanoid
//! puts the character's pixels where the camera says they must be.

use glam::{Mat4, Vec2, Vec3};
use marionette_viewer::render::{Camera, FrameSettings, OffscreenRenderer};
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
    let Some(r) = renderer(&model.mesh, bones, w, h) else {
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
        floor_y: 0.0,
        shadow_centre: Vec2::ZERO,
        shadow_radius: 0.3,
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
    let Some(r) = renderer(&model.mesh, bones, 16, 16) else {
        return;
    };
    let frame = FrameSettings {
        camera: Camera {
            eye: Vec3::new(0.0, 1.0, 3.0),
            target: Vec3::ZERO,
            fov_y: 1.0,
        },
        floor_y: 0.0,
        shadow_centre: Vec2::ZERO,
        shadow_radius: 0.3,
    };
    assert!(matches!(
        r.render(&[Mat4::IDENTITY], &frame),
        Err(ViewerError::Usage(_))
    ));
}
