//! The pose-tracking controller on the shipped humanoid: it follows the range-of-motion
//! clip with its upper body while the legs balance, a hard push makes it fail and hand the
//! body to the ragdoll, and bad parameters are refused.
//!
//! The reference poses come from the rig, not from the controller: a second ragdoll in a
//! world of its own is placed in each frame of the clip (`place_in_pose`) and its joints'
//! relative rotations are read from its bodies.

use marionette_controllers::scene::load_model;
use marionette_controllers::{
    BalanceController, BalanceParams, Character, ControllerRegistry, Goal, ModelContext,
    PoseTrackingController, PoseTrackingParams, RagdollController, Supervisor,
};
use marionette_physics::glam::{Quat, Vec2, Vec3};
use marionette_physics::{
    Collider, ExternalForce, Joint, PhysicsContext, Pose, RigidBody, Shape, Velocity,
};
use marionette_rig::{RagdollSettings, SkinnedModel};

const CLIP: &str = "range_of_motion";
const DT: f32 = 1.0 / 60.0;

/// The clip's joint rotations, as the rig poses a ragdoll in it.
struct Ghost {
    world: hecs::World,
    ragdoll: marionette_rig::ragdoll::Ragdoll,
    clip: usize,
}

impl Ghost {
    fn new(model: &SkinnedModel, settings: &RagdollSettings) -> Ghost {
        let mut world = hecs::World::new();
        let mut physics = PhysicsContext::new(marionette_controllers::character_settings());
        let ragdoll = marionette_rig::ragdoll::spawn_ragdoll(
            &mut world,
            &mut physics,
            settings,
            &Pose::IDENTITY,
        )
        .unwrap();
        let clip = model
            .animations
            .iter()
            .position(|a| a.name == CLIP)
            .unwrap();
        Ghost {
            world,
            ragdoll,
            clip,
        }
    }

    /// Every joint's relative rotation (frame B in frame A) at clip time `t`.
    fn relative(&mut self, model: &SkinnedModel, settings: &RagdollSettings, t: f32) -> Vec<Quat> {
        let bones = marionette_rig::animation::pose_at(model, self.clip, t);
        marionette_rig::ragdoll::place_in_pose(
            &mut self.world,
            &self.ragdoll,
            settings,
            &bones,
            &Pose::IDENTITY,
        )
        .unwrap();
        self.ragdoll
            .joints
            .iter()
            .map(|&e| {
                let j = self.world.get::<&Joint>(e).unwrap();
                let pa = *self.world.get::<&Pose>(j.body_a).unwrap();
                let pb = *self.world.get::<&Pose>(j.body_b).unwrap();
                let qa = pa.rotation * j.local_frame_a.rotation;
                let qb = pb.rotation * j.local_frame_b.rotation;
                (qa.conjugate() * qb).normalize()
            })
            .collect()
    }
}

fn is_leg(name: &str) -> bool {
    ["thigh", "shin", "foot", "toe"]
        .iter()
        .any(|p| name.starts_with(p))
}

struct Run {
    /// Per frame while tracking: the mean over the upper-body joints of the angle between
    /// the joint's rotation and the clip's (rad).
    errors: Vec<f32>,
    /// Frames the pose tracker held the body.
    tracking_frames: usize,
    /// Whether any body but the feet touched the floor.
    fell: bool,
    /// Switches: (time, reason, previous, winner).
    switches: Vec<(f32, String, String, String)>,
}

/// Runs the humanoid for `seconds` with the goal of following the clip; `push` is an
/// impulse (N s) at the pelvis from 2 s over 0.2 s, towards the character's left.
fn run(params: PoseTrackingParams, seconds: f32, push: f32) -> Run {
    let (model, settings) = load_model("humanoid", None, None).unwrap();
    let mut ghost = Ghost::new(&model, &settings);
    let mut world = hecs::World::new();
    let mut physics = PhysicsContext::new(marionette_controllers::character_settings());
    world.spawn((
        RigidBody::fixed(),
        Pose::IDENTITY,
        Velocity::default(),
        Collider::new(Shape::plane(Vec3::Y)).with_friction(0.8),
    ));
    let character = Character::spawn_standing(
        "dancer",
        &mut world,
        &mut physics,
        &settings,
        0.0,
        Vec2::ZERO,
        0.0,
    )
    .unwrap();
    let pelvis = character.part("pelvis").unwrap();
    let upper: Vec<usize> = (0..character.joints.len())
        .filter(|&j| !is_leg(&character.part_names[character.joint_parts[j].1]))
        .collect();
    let (speed, offset) = (params.playback_speed, params.start_s);
    let mut sup = Supervisor::new(character, Box::new(RagdollController));
    sup.add(
        Box::new(BalanceController::new(BalanceParams::default())),
        1.0,
    )
    .unwrap();
    let tracker = PoseTrackingController::new(&model, &settings, params).unwrap();
    sup.add(Box::new(tracker), 1.0).unwrap();
    sup.set_goal(Goal::FollowAnimation { name: CLIP.into() });
    let mut out = Run {
        errors: vec![],
        tracking_frames: 0,
        fell: false,
        switches: vec![],
    };
    let mut start = None;
    let frames = (seconds / DT).round() as usize;
    for i in 0..frames {
        sup.update(&mut world, &physics, DT).unwrap();
        if sup.active_name() == "pose_tracking" {
            let t = sup.state().time;
            let t0 = *start.get_or_insert(t);
            // The pose the last step reached against the clip at this time.
            let reference = ghost.relative(&model, &settings, offset + (t - t0) * speed);
            let joints = &sup.state().joints;
            let e: f32 = upper
                .iter()
                .map(|&j| joints[j].relative.angle_between(reference[j]))
                .sum::<f32>()
                / upper.len() as f32;
            if t > t0 {
                out.errors.push(e);
            }
            out.tracking_frames += 1;
        }
        let t = i as f32 * DT;
        if push > 0.0 && (2.0..2.2).contains(&t) {
            let e = sup.character().bodies[pelvis];
            let f = sup.character().direction(90.0) * push / 0.2;
            if world.get::<&ExternalForce>(e).is_err() {
                world.insert_one(e, ExternalForce::default()).unwrap();
            }
            world.get::<&mut ExternalForce>(e).unwrap().force += f;
        }
        physics.step(&mut world, DT).unwrap();
        out.fell |= !sup.state().non_foot_contacts.is_empty();
    }
    out.switches = sup
        .timeline()
        .switches
        .iter()
        .map(|r| {
            (
                r.time,
                format!("{:?}", r.reason),
                r.previous.clone(),
                r.winner.clone(),
            )
        })
        .collect();
    out
}

fn rms(v: &[f32]) -> f32 {
    (v.iter().map(|e| e * e).sum::<f32>() / v.len().max(1) as f32).sqrt()
}

fn params() -> PoseTrackingParams {
    PoseTrackingParams {
        clip: CLIP.into(),
        ..Default::default()
    }
}

/// The clip's arm section: abduction, horizontal and sagittal swings of 60-90 degrees, elbow
/// flexion to 118 degrees and wrist motions, from 1.75 s to 6.75 s of the clip.
fn arms() -> PoseTrackingParams {
    PoseTrackingParams {
        start_s: 1.75,
        looping: false,
        ..params()
    }
}

/// The upper body follows the clip's arm motions at full speed while the legs keep the
/// character standing. The bound: a critically damped drive with the target's velocity fed
/// forward lags by the error that carries the arms' weight and their acceleration; the
/// static sag alone (arms held out in the T-pose) measures 1.5 degrees mean, and the swings
/// are 60-120 degrees, so a mean error under 5 degrees RMS (12 at worst) follows the clip
/// to within a few percent of its motion. With every drive at strength 0 the arms drop and
/// the error passes the 30 degrees failure threshold: that is what tracking buys.
#[test]
fn follows_the_arm_motions_while_the_legs_balance() {
    let r = run(arms(), 5.0, 0.0);
    assert_eq!(
        r.switches.len(),
        1,
        "one switch (to the tracker), none away: {:?}",
        r.switches
    );
    assert_eq!(r.switches[0].3, "pose_tracking");
    assert_eq!(r.tracking_frames, 300, "tracking every frame of 5 s");
    assert!(!r.fell, "only the feet touch the floor");
    let (rms_deg, max_deg) = (
        rms(&r.errors).to_degrees(),
        r.errors.iter().cloned().fold(0.0, f32::max).to_degrees(),
    );
    eprintln!("arm section: mean joint error {rms_deg:.2} deg RMS, {max_deg:.2} at worst");
    assert!(rms_deg < 5.0, "mean joint error {rms_deg:.2} deg RMS");
    assert!(max_deg < 12.0, "mean joint error {max_deg:.2} deg at worst");

    let mut limp = arms();
    limp.strength.insert(String::new(), 0.0);
    let r = run(limp, 5.0, 0.0);
    let limp_rms = rms(&r.errors).to_degrees();
    eprintln!("without drives: {limp_rms:.2} deg RMS");
    assert!(
        limp_rms > 4.0 * rms_deg,
        "without drives the error is {limp_rms:.2} deg RMS, tracking {rms_deg:.2}"
    );
    let failed = r.switches.iter().find(|s| s.2 == "pose_tracking").unwrap();
    assert!(failed.1.contains("Failed") && failed.3 == "ragdoll");
}

/// Pushes it rides out keep it tracking; a hard one makes it fail and hand the body to the
/// ragdoll right after the push (loop safety keeps it from bidding again at once).
#[test]
fn a_hard_push_hands_over_to_the_ragdoll() {
    let r = run(arms(), 5.0, 20.0);
    assert_eq!(
        r.tracking_frames, 300,
        "20 N s from the side: still tracking"
    );
    assert!(!r.fell);
    assert!(rms(&r.errors).to_degrees() < 5.0);

    let r = run(arms(), 5.0, 60.0);
    let (time, reason, previous, winner) = r
        .switches
        .iter()
        .find(|s| s.2 == "pose_tracking")
        .expect("the tracker gives up")
        .clone();
    assert!(reason.contains("Failed"), "{reason}");
    assert_eq!(
        (previous.as_str(), winner.as_str()),
        ("pose_tracking", "ragdoll")
    );
    assert!(
        (2.0..3.0).contains(&time),
        "fails within a second of the push at 2 s, at {time} s"
    );
}

/// Bad parameters and missing clips are refused with typed errors; the registry builds the
/// tracker only with a model, and a scene file can name it.
#[test]
fn bad_input_is_refused() {
    use marionette_controllers::ControllerError;
    let (model, settings) = load_model("humanoid", None, None).unwrap();
    let config = |p: PoseTrackingParams| {
        matches!(
            PoseTrackingController::new(&model, &settings, p),
            Err(ControllerError::InvalidConfig(_))
        )
    };
    assert!(config(PoseTrackingParams {
        clip: "moonwalk".into(),
        ..Default::default()
    }));
    assert!(config(PoseTrackingParams {
        playback_speed: f32::NAN,
        ..params()
    }));
    assert!(config(PoseTrackingParams {
        playback_speed: -1.0,
        ..params()
    }));
    assert!(config(PoseTrackingParams {
        start_s: f32::INFINITY,
        ..params()
    }));
    let mut p = params();
    p.strength.insert("forearm".into(), f32::NAN);
    assert!(config(p));
    // A clip whose last key lies far in the future (its duration comes from the file) is
    // refused before its samples are allocated, not resampled into memory exhaustion.
    let mut long = model.clone();
    let clip = long.animations[0].name.clone();
    long.animations[0].duration = 1.0e9;
    match marionette_controllers::JointClip::from_model(&long, &settings, &clip, 60.0) {
        Err(ControllerError::InvalidConfig(m)) => assert!(m.contains("lasts"), "{m}"),
        other => panic!(
            "a 1e9 s clip was not refused: {:?}",
            other.map(|c| c.duration)
        ),
    }
    long.animations[0].duration = f32::INFINITY;
    assert!(marionette_controllers::JointClip::from_model(&long, &settings, &clip, 60.0).is_err());
    let mut p = params();
    p.strength.insert("hand".into(), -1.0);
    assert!(config(p));

    let registry = ControllerRegistry::with_builtins();
    let mut table = toml::Table::new();
    table.insert("clip".into(), CLIP.into());
    assert!(registry.needs_model("pose_tracking"));
    assert!(matches!(
        registry.create("pose_tracking", &table),
        Err(ControllerError::InvalidConfig(_))
    ));
    let m = ModelContext {
        model: &model,
        settings: &settings,
    };
    let c = registry
        .create_for_model("pose_tracking", &table, m)
        .unwrap();
    assert_eq!(c.name(), "pose_tracking");
    table.insert("stiffnes_scale".into(), 2.0.into());
    assert!(
        registry
            .create_for_model("pose_tracking", &table, m)
            .is_err()
    );

    let scene: marionette_controllers::SceneFile = toml::from_str(&format!(
        r#"
        [floor]
        [[character]]
        model = "humanoid"
        goal = "follow_animation:{CLIP}"
        [[character.controllers]]
        name = "ragdoll"
        [[character.controllers]]
        name = "pose_tracking"
        params = {{ clip = "{CLIP}", start_s = 1.75, strength = {{ hand = 0.5 }} }}
        "#
    ))
    .unwrap();
    let mut sim = scene.build(&registry).unwrap();
    for _ in 0..30 {
        sim.step().unwrap();
    }
    assert_eq!(sim.supervisor(0).unwrap().active_name(), "pose_tracking");
}

/// The strength of a part is its longest matching prefix's.
#[test]
fn strength_by_longest_prefix() {
    let mut p = params();
    p.strength.insert("fore".into(), 0.2);
    p.strength.insert("forearm_l".into(), 0.7);
    assert_eq!(p.strength_of("forearm_l"), 0.7);
    assert_eq!(p.strength_of("forearm_r"), 0.2);
    assert_eq!(p.strength_of("hand_l"), 1.0);
}

/// The resampled clip's joint targets are the rig's own placement of the clip (the ghost),
/// between samples too (slerp of 60 Hz samples against the clip's own interpolation).
#[test]
fn joint_clip_matches_the_rig() {
    let (model, settings) = load_model("humanoid", None, None).unwrap();
    let mut ghost = Ghost::new(&model, &settings);
    let clip =
        marionette_controllers::JointClip::from_model(&model, &settings, CLIP, 60.0).unwrap();
    let mut worst = |times: &mut dyn Iterator<Item = f32>| {
        let mut worst: f32 = 0.0;
        for t in times {
            let reference = ghost.relative(&model, &settings, t);
            for (j, &e) in ghost.ragdoll.joints.iter().enumerate() {
                let joint = ghost.world.get::<&Joint>(e).unwrap();
                let js = &settings.joints[j];
                let qa = clip.body_rotation(js.parent, t) * joint.local_frame_a.rotation;
                let qb = clip.body_rotation(js.child, t) * joint.local_frame_b.rotation;
                worst = worst.max((qa.conjugate() * qb).angle_between(reference[j]));
            }
        }
        worst.to_degrees()
    };
    // On the samples: the same rotations to f32 round-off, which `angle_between` (an acos of
    // a dot product within a few ulp of 1) reads as up to ~2e-3 rad.
    let on = worst(&mut (0..700).step_by(7).map(|k| k as f32 / 60.0));
    assert!(on < 0.12, "on the samples: {on:.4} deg");
    // Between them both interpolate spherically, per body (the clip) against per bone (the
    // rig, then composed down the chain): they differ at second order, about (w h)^2 rad for
    // the relative angular speed w over a sample h = 1/60 s; the clip's fastest joints turn
    // at about 10 rad/s, (10/60)^2 rad = 1.6 degrees.
    let between = worst(&mut (0..120).map(|k| k as f32 * 0.1037));
    assert!(between < 1.6, "between samples: {between:.4} deg");
}
