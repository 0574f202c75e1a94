//! The viewer without a window or GPU: the fixed 60 Hz clock, rendering-side reads that
//! never change the simulation, the push tool, load errors that keep what was loaded,
//! reset, several characters with OBJ scenery, and the egui panels run headless.

use glam::{Vec2, Vec3};
use marionette_controllers::{ControllerRegistry, SceneFile};
use marionette_physics::state_hash;
use marionette_viewer::overlay::{LineList, Overlays, draw_overlays};
use marionette_viewer::session::{Source, ViewerSession};
use marionette_viewer::tool::PushDrag;
use marionette_viewer::ui::{ViewState, panels};

fn humanoid() -> ViewerSession {
    ViewerSession::open(Source::Model("humanoid".into())).unwrap()
}

fn scene_path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/scenes")
        .join(name)
}

/// Runs the panels for `frames` frames on a headless egui context, one simulation frame
/// before each when `step`.
fn run_panels(
    session: &mut ViewerSession,
    view: &mut ViewState,
    frames: usize,
    step: bool,
) -> usize {
    let ctx = egui::Context::default();
    let mut shapes = 0;
    for k in 0..frames {
        if step {
            session.run_frames(1);
        }
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(
                egui::Pos2::ZERO,
                egui::vec2(1280.0, 720.0),
            )),
            time: Some(k as f64 / 60.0),
            ..Default::default()
        };
        view.sample_bids(session);
        let mut out = ctx.run_ui(input, |ui| panels(ui, session, view));
        shapes = out.shapes.len();
        out.textures_delta.clear();
    }
    shapes
}

/// Whatever the wall clock does, and whatever the window reads (overlays, bids, picking, the
/// panels), the session's world after N frames is bit-identical to a plain simulation's.
#[test]
fn rendering_and_the_wall_clock_never_change_the_simulation() {
    let mut session = humanoid();
    let mut view = ViewState::new(&session);
    view.overlays = Overlays {
        hull_wireframes: true,
        hull_solids: true,
        skeleton: true,
        joints: true,
        contacts: true,
        ..Overlays::default()
    };
    let wall = [0.007, 0.031, 0.0166, 0.05, 0.002, 0.1, 0.0167, 0.021];
    let (mut lines, mut on_top) = (LineList::default(), LineList::default());
    let mut k = 0;
    while session.frames() < 90 {
        session.advance(wall[k % wall.len()]);
        k += 1;
        lines.clear();
        on_top.clear();
        draw_overlays(
            &session.sim.world,
            &session.sim.physics,
            &session.sim.characters,
            &view.overlays,
            &mut lines,
            &mut on_top,
        );
        let ray = view
            .camera
            .ray(Vec2::new(640.0, 300.0), Vec2::new(1280.0, 720.0));
        let _ = session.pick(&ray);
        run_panels(&mut session, &mut view, 1, false);
    }
    // No steps were dropped (at most 4 per call, and no call asked for more).
    let frames = session.frames() as usize;
    let mut plain = SceneFile::single("humanoid", &["ragdoll", "balance"])
        .build(&ControllerRegistry::with_builtins())
        .unwrap();
    for _ in 0..frames {
        plain.step().unwrap();
    }
    assert_eq!(
        state_hash(&session.sim.world),
        state_hash(&plain.world),
        "after {frames} frames"
    );
    assert!(lines.segments() > 500, "{} lines", lines.segments());
}

#[test]
fn the_clock_takes_whole_frames_and_caps_catching_up() {
    let mut session = humanoid();
    // 2.5 frames of wall clock: two frames, the half waits.
    assert_eq!(session.advance(2.5 / 60.0), 2);
    assert_eq!(session.advance(0.5 / 60.0 + 1e-5), 1);
    // A 1 s stall takes at most 4 frames and drops the backlog.
    assert_eq!(session.advance(1.0), ViewerSession::MAX_STEPS_PER_FRAME);
    assert!(session.advance(1.0 / 60.0) <= 2);
    // Time scale 0.5: two wall frames per simulated frame.
    let before = session.frames();
    session.time_scale = 0.5;
    for _ in 0..20 {
        session.advance(1.0 / 60.0);
    }
    let taken = session.frames() - before;
    assert!((9..=11).contains(&taken), "{taken} frames at half speed");
    // A non-finite time scale runs at 1.
    session.time_scale = f32::NAN;
    assert_eq!(session.advance(1.0 / 60.0 + 1e-5), 1);
}

/// Press on the pelvis, drag 0.5 m sideways in the view plane, release: the tool pushes the
/// pelvis with 25 N s along the drag. Over the 0.1 s of the push the whole body's momentum
/// along it grows by most of that: a pendulum pivoting on its feet, pushed near its COM,
/// takes all but the part the foot friction holds back (a uniform rod pushed at its middle
/// keeps 3/4; the humanoid, whose mass is nearer its COM, more). It cannot take more than the
/// impulse, since gravity and the floor's normal force are vertical and friction opposes.
#[test]
fn push_tool_picks_the_pelvis_and_pushes_it() {
    let mut session = humanoid();
    session.run_frames(30);
    let mut control = humanoid();
    control.run_frames(30);
    let view = ViewState::new(&session);
    let size = Vec2::new(1280.0, 720.0);
    let (pelvis_com, mass) = {
        let sup = session.sim.supervisor(0).unwrap();
        let p = sup.character().require_part("pelvis").unwrap();
        (sup.state().body_coms[p], sup.state().mass)
    };
    let pixel = view.camera.project(pelvis_com, size).unwrap();
    let (body, point) = session.pick(&view.camera.ray(pixel, size)).expect("a hit");
    assert_eq!(session.body(body).unwrap().1, "pelvis");
    // Drag 0.5 m to the camera's right, at the grab point's depth.
    let mut drag = PushDrag::start(body, point, point - view.camera.eye());
    let right = (point - view.camera.eye()).cross(Vec3::Y).normalize();
    let aim = view.camera.project(point + right * 0.5, size).unwrap();
    drag.update(&view.camera.ray(aim, size));
    let impulse = drag.impulse();
    assert!((impulse.length() - 25.0).abs() < 0.5, "{impulse}");
    session.push_body(body, impulse).unwrap();
    let momentum = |s: &ViewerSession| {
        let st = s.sim.supervisor(0).unwrap().state().clone();
        st.com_velocity * st.mass
    };
    session.run_frames(6);
    control.run_frames(6);
    let gained = (momentum(&session) - momentum(&control)).dot(impulse.normalize());
    assert!(
        gained > 0.6 * impulse.length() && gained < 1.02 * impulse.length(),
        "momentum gained along the push {gained} N s of {} (mass {mass} kg)",
        impulse.length()
    );
}

#[test]
fn push_buttons_push_like_the_push_test() {
    let mut session = humanoid();
    session.run_frames(30);
    session.push.impulse_ns = 60.0;
    session.push.direction_deg = 0.0;
    session.push_button(0).unwrap();
    session.run_frames(300);
    // 60 N s from behind is beyond the ankle strategy: the character falls and lies on the
    // ground, held by the ragdoll or already by the get-up (steps hold the fall off for a
    // while first: 5 s).
    let sup = session.sim.supervisor(0).unwrap();
    assert!(
        ["ragdoll", "get_up"].contains(&sup.active_name()),
        "{}",
        sup.active_name()
    );
    assert!(!sup.state().non_foot_contacts.is_empty(), "on the ground");
    drop(sup);
    // An unknown body is an error with a message, nothing scheduled.
    session.push.body = "tail".into();
    assert!(session.push_button(0).is_err());
    assert!(session.message.as_ref().unwrap().error);
    assert!(
        session
            .push_body(
                marionette_viewer::session::BodyRef {
                    character: 0,
                    part: 999
                },
                Vec3::X
            )
            .is_err()
    );
}

#[test]
fn bad_files_leave_what_was_loaded_running() {
    let dir = std::env::temp_dir().join(format!("marionette-viewer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad_toml = dir.join("bad.toml");
    std::fs::write(&bad_toml, "[[character]\nmodel = ").unwrap();
    let bad_limits = dir.join("bad.limits.toml");
    std::fs::write(&bad_limits, "this is = not [ a limits file").unwrap();
    let with_bad_limits = dir.join("limits.toml");
    std::fs::write(
        &with_bad_limits,
        format!(
            "[floor]\n[[character]]\nmodel = {:?}\nlimits = {:?}\n",
            marionette_rig::humanoid::humanoid_model_path()
                .display()
                .to_string(),
            bad_limits.display().to_string()
        ),
    )
    .unwrap();
    let garbage_glb = dir.join("garbage.glb");
    std::fs::write(&garbage_glb, b"glTF\x02\0\0\0garbage").unwrap();

    let mut session = humanoid();
    session.run_frames(10);
    let hash = state_hash(&session.sim.world);
    let generation = session.generation;
    for source in [
        Source::Model("no/such/model.glb".into()),
        Source::Model(garbage_glb.display().to_string()),
        Source::Scene(dir.join("missing.toml")),
        Source::Scene(bad_toml.clone()),
        Source::Scene(with_bad_limits.clone()),
    ] {
        let label = source.label();
        assert!(session.load(source).is_err(), "{label} loaded");
        let m = session.message.clone().unwrap();
        assert!(m.error && m.text.contains("cannot load"), "{}", m.text);
        assert_eq!(session.generation, generation);
        assert_eq!(
            state_hash(&session.sim.world),
            hash,
            "{label} changed the world"
        );
    }
    // And it keeps running.
    assert_eq!(session.advance(1.0 / 60.0 + 1e-5), 1);
    // Non-finite settings are refused.
    session.set_gravity(Vec3::new(0.0, f32::NAN, 0.0));
    assert!(session.sim.physics.settings.gravity.is_finite());
    assert!(session.message.as_ref().unwrap().error);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn reset_and_reload_start_over() {
    let mut session = humanoid();
    session.run_frames(30);
    let at_30 = state_hash(&session.sim.world);
    session.push_button(0).unwrap();
    session.run_frames(60);
    session.reset().unwrap();
    assert_eq!(session.frames(), 0);
    session.run_frames(30);
    assert_eq!(
        state_hash(&session.sim.world),
        at_30,
        "reset is not the start"
    );
    let generation = session.generation;
    session.reload().unwrap();
    assert_eq!(session.generation, generation + 1);
    session.run_frames(30);
    assert_eq!(
        state_hash(&session.sim.world),
        at_30,
        "reload is not the start"
    );
}

#[test]
fn playground_has_two_characters_and_obj_scenery() {
    let mut session = ViewerSession::open(Source::from_arg(
        scene_path("playground.toml").to_str().unwrap(),
    ))
    .unwrap();
    assert_eq!(session.characters.len(), 2);
    let scenery = marionette_viewer::shapes::scenery_mesh(&session.sim.world);
    // Stairs (60 triangles), the ramp (12), the terrain (1152).
    assert_eq!(scenery.triangles.len(), 60 + 12 + 1152);
    session.run_frames(120);
    for i in 0..2 {
        let sup = session.sim.supervisor(i).unwrap();
        assert_eq!(sup.active_name(), "balance", "character {i}");
        assert!(sup.state().com.y > 0.9);
    }
    // The panels show the second character too.
    let mut view = ViewState::new(&session);
    view.character = 1;
    run_panels(&mut session, &mut view, 2, false);
    assert_eq!(view.bids.len(), 2);
}

/// The story scene plays in the viewer with its scheduled pushes: the sideways push at 8 s
/// makes the humanoid step, and a reset plays the same story again, to the bit.
#[test]
fn the_story_scene_plays_and_replays_after_a_reset() {
    let mut session =
        ViewerSession::open(Source::from_arg(scene_path("story.toml").to_str().unwrap())).unwrap();
    assert_eq!(
        session.sim.supervisor(0).unwrap().names(),
        [
            "ragdoll",
            "balance",
            "stepping",
            "protective_fall",
            "get_up"
        ]
    );
    assert_eq!(session.sim.pending_pushes(), 4);
    session.run_frames(9 * 60);
    let stepped = |s: &ViewerSession| {
        s.sim
            .supervisor(0)
            .unwrap()
            .timeline()
            .switches
            .iter()
            .any(|r| r.winner == "stepping")
    };
    assert!(stepped(&session));
    let at_9 = state_hash(&session.sim.world);
    session.reset().unwrap();
    assert_eq!(session.sim.pending_pushes(), 4);
    session.run_frames(9 * 60);
    assert_eq!(
        state_hash(&session.sim.world),
        at_9,
        "the story changed on reset"
    );
}

/// The panels run on a headless egui context: they draw, leave the left of the window to
/// the scene, and show live bids of every controller.
#[test]
fn panels_run_headless_and_leave_room_for_the_scene() {
    let mut session = humanoid();
    session.run_frames(20);
    let mut view = ViewState::new(&session);
    let shapes = run_panels(&mut session, &mut view, 5, true);
    assert!(shapes > 50, "{shapes} shapes");
    let [x, y, w, h] = view.viewport.unwrap();
    assert_eq!((x, y), (0.0, 0.0));
    assert!(w > 700.0 && w < 1100.0, "scene width {w}");
    assert_eq!(h, 720.0);
    let names: Vec<&str> = view.bids.iter().map(|b| b.controller.as_str()).collect();
    assert_eq!(
        names,
        [
            "ragdoll",
            "balance",
            "stepping",
            "protective_fall",
            "get_up",
            "pose_tracking"
        ]
    );
    // Balance is active and bids 1 with weight 1; the ragdoll bids its constant 0.1;
    // stepping, the protective fall and the get-up bid nothing on a quiet stance, the tracker
    // nothing for the goal Stand.
    for k in 2..6 {
        assert_eq!(view.bids[k].effective, 0.0, "{}", view.bids[k].controller);
    }
    assert!((view.bids[1].effective - 1.0).abs() < 1e-6);
    assert!((view.bids[0].effective - 0.1).abs() < 1e-6);
    assert!(view.bid_history.len() >= 5);
}

/// A model with a clip gets a pose tracker: choosing the goal "follow" in the supervisor
/// panel hands the body to it (the upper body follows the clip while the legs balance), and
/// a push from the push buttons beyond what it rides out hands the body to the protective
/// fall.
#[test]
fn follow_goal_hands_the_body_to_the_pose_tracker_and_a_push_ends_it_in_a_protected_fall() {
    use marionette_controllers::Goal;
    let mut session = humanoid();
    session.run_frames(30);
    {
        let sup = session.sim.supervisor(0).unwrap();
        assert!(sup.names().iter().any(|n| n == "pose_tracking"));
        assert_eq!(sup.active_name(), "balance");
    }
    let clip = session.characters[0].model.animations[0].name.clone();
    session
        .sim
        .supervisor_mut(0)
        .unwrap()
        .set_goal(Goal::FollowAnimation { name: clip });
    session.run_frames(120);
    {
        let sup = session.sim.supervisor(0).unwrap();
        assert_eq!(sup.active_name(), "pose_tracking");
        assert!(sup.state().non_foot_contacts.is_empty(), "still standing");
    }
    session.push.impulse_ns = 80.0;
    session.push.direction_deg = 90.0;
    session.push_button(0).unwrap();
    session.run_frames(120);
    // The tracker gives up and the fall is caught by the protective-fall controller.
    let sup = session.sim.supervisor(0).unwrap();
    let away = sup
        .timeline()
        .switches
        .iter()
        .find(|r| r.previous == "pose_tracking")
        .expect("the tracker hands over");
    assert_eq!(away.winner, "protective_fall");
}

/// The push buttons knock the character down and the get-up takes it from the ground: a
/// 90 N s push from behind is beyond every strategy, the protective fall catches it, and once
/// the body lies still the get-up bids and wins (how far it gets is measured in the
/// controllers' tests).
#[test]
fn a_push_from_the_buttons_ends_on_the_ground_and_the_get_up_takes_over() {
    let mut session = humanoid();
    session.run_frames(30);
    session.push.impulse_ns = 90.0;
    session.push.direction_deg = 0.0;
    session.push_button(0).unwrap();
    // Falling takes about a second, lying still another; give it five.
    session.run_frames(300);
    let sup = session.sim.supervisor(0).unwrap();
    let winners: Vec<&str> = sup
        .timeline()
        .switches
        .iter()
        .map(|r| r.winner.as_str())
        .collect();
    let fall = winners.iter().position(|&w| w == "protective_fall");
    let get_up = winners.iter().position(|&w| w == "get_up");
    assert!(
        matches!((fall, get_up), (Some(f), Some(g)) if f < g),
        "switches {winners:?}"
    );
}

/// The push buttons trigger stepping: 34 N s to the left (the push test: balance alone falls
/// from 25.5 N s on, with stepping it stands up to 35.5 N s) hands the body to stepping, which
/// puts a foot down and gives it back to balance standing.
#[test]
fn a_sideways_push_from_the_buttons_is_caught_by_a_step() {
    let mut session = humanoid();
    // The push test's settling time: stepping's recoveries depend on the state it starts in.
    session.run_frames(120);
    session.push.impulse_ns = 34.0;
    session.push.direction_deg = 90.0;
    session.push_button(0).unwrap();
    session.run_frames(300);
    let sup = session.sim.supervisor(0).unwrap();
    let winners: Vec<&str> = sup
        .timeline()
        .switches
        .iter()
        .map(|r| r.winner.as_str())
        .collect();
    assert!(winners.contains(&"stepping"), "switches {winners:?}");
    assert_eq!(sup.active_name(), "balance", "switches {winners:?}");
    assert!(sup.state().non_foot_contacts.is_empty(), "standing");
}
