//! The supervisor's rules on the shipped humanoid: loop safety against a controller that
//! bids high and fails at once, deactivate leaves no drive, weights and goals start rounds
//! and change the winner, a controller's NaN is refused and costs it control, plug-ins work
//! by name from a scene file.

mod common;

use common::*;
use glam::Vec3;
use marionette_controllers::{
    BalanceController, ControlContext, Controller, ControllerError, ControllerRegistry, Goal,
    JointDrives, RoundReason, SceneFile, Status,
};
use marionette_physics::{ExternalForce, Joint};

/// Bids 10, then reports failure as soon as it is active.
#[derive(Clone)]
struct Broken;

impl Controller for Broken {
    fn name(&self) -> &str {
        "broken"
    }
    fn bid(&self, _: &ControlContext, _: &Goal) -> f32 {
        10.0
    }
    fn status(&self, _: &ControlContext) -> Status {
        Status::Failed
    }
    fn activate(&mut self, _: &mut ControlContext) -> Result<(), ControllerError> {
        Ok(())
    }
    fn step(&mut self, _: &mut ControlContext, _: f32) -> Result<(), ControllerError> {
        Ok(())
    }
    fn deactivate(&mut self, _: &mut ControlContext) {}
    fn clone_box(&self) -> Option<Box<dyn Controller>> {
        Some(Box::new(self.clone()))
    }
}

/// Bids high and writes a NaN torque (or an infinite one) in its step.
#[derive(Clone)]
struct WritesNan {
    infinite: bool,
}

impl Controller for WritesNan {
    fn name(&self) -> &str {
        "nan"
    }
    fn bid(&self, _: &ControlContext, _: &Goal) -> f32 {
        5.0
    }
    fn status(&self, _: &ControlContext) -> Status {
        Status::Running
    }
    fn activate(&mut self, _: &mut ControlContext) -> Result<(), ControllerError> {
        Ok(())
    }
    fn step(&mut self, ctx: &mut ControlContext, _: f32) -> Result<(), ControllerError> {
        // A valid torque first, then the bad one: neither may act.
        ctx.add_joint_torque(0, Vec3::new(1.0, 0.0, 0.0))?;
        let bad = if self.infinite {
            f32::INFINITY
        } else {
            f32::NAN
        };
        ctx.add_joint_torque(1, Vec3::new(bad, 0.0, 0.0))
    }
    fn deactivate(&mut self, _: &mut ControlContext) {}
}

fn registry_with_test_controllers() -> ControllerRegistry {
    let mut r = ControllerRegistry::with_builtins();
    r.register("broken", |_| Ok(Box::new(Broken)));
    r.register("nan", |p| {
        Ok(Box::new(WritesNan {
            infinite: p.get("infinite").and_then(|v| v.as_bool()).unwrap_or(false),
        }))
    });
    r
}

fn scene(controllers: &[&str]) -> marionette_controllers::Simulation {
    SceneFile::single("humanoid", controllers)
        .build(&registry_with_test_controllers())
        .unwrap()
}

#[test]
fn a_controller_that_fails_at_once_does_not_flap() {
    // Only the ragdoll to fall back to: rounds every frame, the broken one bids 10 each time.
    let mut sim = scene(&["ragdoll", "broken"]);
    sim.run_for(20.0).unwrap();
    let sup = sim.supervisor(0).unwrap();
    let t = sup.timeline();
    assert!(
        t.max_switches_in(1.0) <= 2,
        "switches: {:?}",
        t.switches.iter().map(|r| r.time).collect::<Vec<_>>()
    );
    // It won at 0 and then after cooldowns of 1, 2, 4, 8 s: five wins, five failures.
    let wins: Vec<f32> = t
        .switches
        .iter()
        .filter(|r| r.winner == "broken")
        .map(|r| r.time)
        .collect();
    assert_eq!(wins.len(), 5, "wins at {wins:?}");
    for pair in wins.windows(2) {
        assert!(
            pair[1] - pair[0] >= 1.0,
            "won again after {} s",
            pair[1] - pair[0]
        );
    }
    for w in wins.windows(3) {
        assert!(w[2] - w[1] > w[1] - w[0], "cooldown did not grow: {wins:?}");
    }
    // Rounds in the cooldown show it cooling down.
    assert!(t.rounds.iter().any(|r| {
        r.bids
            .iter()
            .any(|b| b.controller == "broken" && b.cooling_down)
    }));
}

#[test]
fn a_failing_bidder_hands_over_to_balance_which_keeps_the_stance() {
    let mut sim = scene(&["ragdoll", "balance", "broken"]);
    sim.run_for(10.0).unwrap();
    let sup = sim.supervisor(0).unwrap();
    let t = sup.timeline();
    let path: Vec<(&str, &str)> = t
        .switches
        .iter()
        .map(|r| (r.previous.as_str(), r.winner.as_str()))
        .collect();
    assert_eq!(
        path,
        [("ragdoll", "broken"), ("broken", "balance")],
        "{path:?}"
    );
    assert_eq!(t.switches[1].reason, RoundReason::Failed);
    assert_eq!(sup.active_name(), "balance");
    assert!(sup.state().non_foot_contacts.is_empty());
    assert!(sup.state().com.y > 0.9);
}

#[test]
fn deactivate_leaves_no_drive_behind() {
    let mut sim = humanoid(&["ragdoll"]);
    sim.step().unwrap();
    let sup = std::mem::take(&mut *sim.supervisor_mut(0).unwrap());
    let (character, state, goal) = (sup.character().clone(), sup.state().clone(), Goal::Stand);
    let mut balance = BalanceController::default();
    let mut ctx = ControlContext::new(
        &mut sim.world,
        &sim.physics,
        &character,
        &state,
        &goal,
        "balance",
    );
    balance.activate(&mut ctx).unwrap();
    balance.step(&mut ctx, sim.dt).unwrap();
    drop(ctx);
    let driven = character
        .joints
        .iter()
        .filter(|&&e| {
            sim.world
                .get::<&Joint>(e)
                .unwrap()
                .orientation_drive
                .is_some()
        })
        .count();
    assert_eq!(driven, character.joints.len(), "balance drives every joint");
    let mut ctx = ControlContext::new(
        &mut sim.world,
        &sim.physics,
        &character,
        &state,
        &goal,
        "balance",
    );
    balance.deactivate(&mut ctx);
    drop(ctx);
    // The controller's own deactivate (not the supervisor's restore) removed them all.
    for (j, &e) in character.joints.iter().enumerate() {
        let joint = sim.world.get::<&Joint>(e).unwrap();
        assert_eq!(
            JointDrives::of(&joint),
            character.baseline_drives[j],
            "joint {j}"
        );
        assert!(JointDrives::of(&joint).is_empty());
    }
    // Its last step's ankle torques are this frame's only; the physics step consumes them.
    sim.physics.step(&mut sim.world, sim.dt).unwrap();
    for &e in &character.bodies {
        if let Ok(f) = sim.world.get::<&ExternalForce>(e) {
            assert_eq!(*f, ExternalForce::default());
        }
    }
}

#[test]
fn weights_change_the_winner_and_start_a_round() {
    let mut sim = humanoid(&["ragdoll", "balance"]);
    sim.run_for(1.0).unwrap();
    assert_eq!(sim.supervisor(0).unwrap().active_name(), "balance");
    // Balance bids at most 1; weighted 0.05 it is below the ragdoll's 0.1.
    sim.supervisor_mut(0)
        .unwrap()
        .set_weight("balance", 0.05)
        .unwrap();
    sim.step().unwrap();
    {
        let sup = sim.supervisor(0).unwrap();
        let last = sup.timeline().switches.back().unwrap();
        assert_eq!(last.reason, RoundReason::WeightChanged);
        assert_eq!(last.winner, "ragdoll");
        let b = last
            .bids
            .iter()
            .find(|b| b.controller == "balance")
            .unwrap();
        assert!((b.effective - 0.05 * b.bid).abs() < 1e-6 && b.effective < 0.1);
    }
    // Back to weight 1: the ragdoll holds rounds every frame, balance wins the next one.
    sim.supervisor_mut(0)
        .unwrap()
        .set_weight("balance", 1.0)
        .unwrap();
    sim.step().unwrap();
    {
        let sup = sim.supervisor(0).unwrap();
        assert_eq!(sup.active_name(), "balance");
        assert_eq!(sup.weight("balance"), Some(1.0));
    }
    assert!(
        sim.supervisor_mut(0)
            .unwrap()
            .set_weight("balance", f32::NAN)
            .is_err()
    );
    assert!(
        sim.supervisor_mut(0)
            .unwrap()
            .set_weight("nobody", 1.0)
            .is_err()
    );
}

#[test]
fn a_goal_change_starts_a_round() {
    let mut sim = humanoid(&["ragdoll", "balance"]);
    sim.run_for(1.0).unwrap();
    let rounds_before = sim.supervisor(0).unwrap().timeline().total_rounds;
    sim.supervisor_mut(0).unwrap().set_goal(Goal::LieStill);
    sim.step().unwrap();
    let sup = sim.supervisor(0).unwrap();
    let t = sup.timeline();
    assert_eq!(t.total_rounds, rounds_before + 1);
    let round = t.rounds.back().unwrap();
    assert_eq!(round.reason, RoundReason::GoalChanged);
    // Balance cannot make the body lie still: it bids 0, the ragdoll wins.
    assert_eq!(
        round
            .bids
            .iter()
            .find(|b| b.controller == "balance")
            .unwrap()
            .bid,
        0.0
    );
    assert_eq!(round.winner, "ragdoll");
}

#[test]
fn a_nan_or_infinite_torque_is_refused_and_the_world_stays_finite() {
    for infinite in [false, true] {
        let mut reg = registry_with_test_controllers();
        reg.register("nan", move |_| Ok(Box::new(WritesNan { infinite })));
        let mut sim = SceneFile::single("humanoid", &["ragdoll", "nan"])
            .build(&reg)
            .unwrap();
        sim.run_for(2.0).unwrap();
        assert!(sim.is_finite());
        let sup = sim.supervisor(0).unwrap();
        assert!(!sup.errors().is_empty());
        assert!(
            sup.errors()[0].contains("non-finite"),
            "{}",
            sup.errors()[0]
        );
        assert!(
            sup.timeline()
                .switches
                .iter()
                .any(|r| matches!(r.reason, RoundReason::ControllerError(_)))
        );
        assert_eq!(sup.timeline().max_switches_in(1.0), 2);
    }
    // Directly: the context refuses and writes nothing, not even the valid torque before.
    let mut sim = humanoid(&["ragdoll"]);
    sim.step().unwrap();
    let sup = std::mem::take(&mut *sim.supervisor_mut(0).unwrap());
    let (character, state, goal) = (sup.character().clone(), sup.state().clone(), Goal::Stand);
    let mut ctx = ControlContext::new(&mut sim.world, &sim.physics, &character, &state, &goal, "t");
    let err = ctx
        .add_joint_torque(0, Vec3::new(f32::NAN, 0.0, 0.0))
        .unwrap_err();
    assert!(matches!(err, ControllerError::NonFinite { .. }));
    assert!(ctx.add_body_force(0, Vec3::INFINITY, Vec3::ZERO).is_err());
    assert!(matches!(
        ctx.add_joint_torque(999, Vec3::X),
        Err(ControllerError::OutOfRange { .. })
    ));
    // Drives: a NaN target is refused, an index out of range is named as such.
    let nan_drive = marionette_physics::OrientationDrive {
        target: glam::Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0),
        target_angular_velocity: Vec3::ZERO,
        spring: marionette_physics::Spring::Stiffness {
            stiffness: 100.0,
            damping: 10.0,
        },
        max_torque: 50.0,
    };
    assert!(matches!(
        ctx.set_orientation_drive(0, Some(nan_drive)),
        Err(ControllerError::NonFinite { .. })
    ));
    assert!(matches!(
        ctx.set_orientation_drive(999, Some(nan_drive)),
        Err(ControllerError::OutOfRange { .. })
    ));
    ctx.add_joint_torque(0, Vec3::X).unwrap();
    ctx.undo_forces();
    drop(ctx);
    for &e in &character.bodies {
        if let Ok(f) = sim.world.get::<&ExternalForce>(e) {
            assert!(f.torque.length() < 1e-6, "a torque was left: {f:?}");
        }
    }
    let joint = sim.world.get::<&Joint>(character.joints[0]).unwrap();
    assert!(
        joint.orientation_drive.is_none(),
        "the NaN drive was written"
    );
}

#[test]
fn unknown_controller_in_a_scene_file_is_a_clear_error() {
    let text = r#"
[floor]
[[character]]
model = "humanoid"
[[character.controllers]]
name = "ragdoll"
[[character.controllers]]
name = "moonwalk"
"#;
    let scene = SceneFile::from_toml_str(text, std::path::Path::new("test.toml")).unwrap();
    let err = match scene.build(&ControllerRegistry::with_builtins()) {
        Err(e) => e,
        Ok(_) => panic!("an unknown controller built"),
    };
    match &err {
        ControllerError::UnknownController { name, known } => {
            assert_eq!(name, "moonwalk");
            assert!(known.contains("balance") && known.contains("ragdoll"));
        }
        other => panic!("wrong error: {other}"),
    }
    assert!(err.to_string().contains("moonwalk"));
}

#[test]
fn a_plugin_controller_works_by_name_from_a_scene_file() {
    let text = r#"
dt = 0.016666668
[physics]
substeps = 12
[floor]
height = 0.0
[[scenery]]
shape = "box"
half_extents = [0.2, 0.1, 0.2]
position = [1.0, 0.1, 1.0]
[[character]]
name = "hero"
model = "humanoid"
facing_deg = 90.0
[[character.controllers]]
name = "ragdoll"
[[character.controllers]]
name = "balance"
weight = 1.0
params = { com_hertz = 0.7 }
[[character.controllers]]
name = "broken"
weight = 0.0
"#;
    let scene = SceneFile::from_toml_str(text, std::path::Path::new("test.toml")).unwrap();
    let mut sim = scene.build(&registry_with_test_controllers()).unwrap();
    sim.run_for(2.0).unwrap();
    let sup = sim.supervisor(0).unwrap();
    assert_eq!(sup.names(), ["ragdoll", "balance", "broken"]);
    // Weight 0: the plug-in bids 10 but never wins.
    assert_eq!(sup.active_name(), "balance");
    assert_eq!(sup.character().name, "hero");
    assert!((sup.character().facing() - Vec3::X).length() < 1e-5);
}

/// The scene the project ships builds, and its character stands.
#[test]
fn the_shipped_scene_builds_and_stands() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes/stand.toml");
    let scene = SceneFile::load(&path).unwrap();
    let mut sim = scene.build(&ControllerRegistry::with_builtins()).unwrap();
    assert_eq!(sim.physics.settings.substeps, 12);
    sim.run_for(3.0).unwrap();
    let sup = sim.supervisor(0).unwrap();
    assert_eq!(sup.character().name, "hero");
    assert_eq!(sup.active_name(), "balance");
    assert!(sup.state().com.y > 0.95);
}

/// A character can start in a frame of its model's animation, on the floor; an animation
/// the model lacks is a clear error.
#[test]
fn a_scene_character_starts_in_an_animation_pose() {
    let text = |anim: &str| {
        format!(
            "[floor]\n[[character]]\nmodel = \"humanoid\"\ncontrollers = [{{ name = \"ragdoll\" }}]\n\
             pose = {{ animation = \"{anim}\", time = 2.0 }}\n"
        )
    };
    let registry = ControllerRegistry::with_builtins();
    let path = std::path::Path::new("pose.toml");
    let bind = SceneFile::single("humanoid", &["ragdoll"])
        .build(&registry)
        .unwrap();
    let posed = SceneFile::from_toml_str(&text("range_of_motion"), path)
        .unwrap()
        .build(&registry)
        .unwrap();
    let poses = |sim: &marionette_controllers::Simulation| -> Vec<marionette_physics::Pose> {
        let sup = sim.supervisor(0).unwrap();
        sup.character()
            .bodies
            .iter()
            .map(|&e| *sim.world.get::<&marionette_physics::Pose>(e).unwrap())
            .collect()
    };
    let (a, b) = (poses(&bind), poses(&posed));
    let moved = a
        .iter()
        .zip(&b)
        .map(|(p, q)| p.rotation.angle_between(q.rotation))
        .fold(0.0f32, f32::max);
    assert!(
        moved > 0.2,
        "the animation frame did not change the pose ({moved} rad)"
    );
    // On the floor: the contacts see the lowest body touching it.
    assert!(posed.physics.contacts().iter().any(|c| {
        c.manifold
            .points()
            .iter()
            .any(|p| p.separation.abs() < 0.003)
    }));
    let err = SceneFile::from_toml_str(&text("moonwalk"), path)
        .unwrap()
        .build(&registry)
        .err()
        .unwrap();
    assert!(err.to_string().contains("no animation 'moonwalk'"), "{err}");
    assert!(err.to_string().contains("range_of_motion"), "{err}");
}

/// A character without feet (its foot bones named otherwise): balance never bids, the ragdoll
/// keeps it, nothing panics, and the push test says why it cannot run.
#[test]
fn a_character_without_feet_stays_with_the_ragdoll() {
    let mut settings = marionette_rig::humanoid::load_humanoid().unwrap();
    for part in &mut settings.parts {
        if part.name.starts_with("foot") {
            part.name = part.name.replace("foot", "paw");
        }
    }
    let mut sim = marionette_controllers::Simulation::new(
        marionette_controllers::character_settings(),
        1.0 / 60.0,
    )
    .unwrap();
    sim.world.spawn((
        marionette_physics::RigidBody::fixed(),
        marionette_physics::Pose::IDENTITY,
        marionette_physics::Velocity::default(),
        marionette_physics::Collider::new(marionette_physics::Shape::plane(Vec3::Y)),
    ));
    let character = marionette_controllers::Character::spawn_standing(
        "footless",
        &mut sim.world,
        &mut sim.physics,
        &settings,
        0.0,
        glam::Vec2::ZERO,
        0.0,
    )
    .unwrap();
    assert!(character.feet.is_empty());
    let mut sup = marionette_controllers::Supervisor::new(
        character,
        Box::new(marionette_controllers::RagdollController),
    );
    sup.add(Box::new(BalanceController::default()), 1.0)
        .unwrap();
    sim.add_character(sup);
    sim.run_for(2.0).unwrap();
    let sup = sim.supervisor(0).unwrap();
    assert_eq!(sup.active_name(), "ragdoll");
    assert!(sup.timeline().switches.is_empty());
    assert!(sup.state().support.is_empty());
    assert!(sup.timeline().rounds.iter().all(|r| r.bids[1].bid == 0.0));
    assert!(sim.is_finite());
}

/// A supervisor without controllers (its `Default`, the placeholder of the ECS system) is an
/// error to update, not a panic.
#[test]
fn an_empty_supervisor_is_an_error_not_a_panic() {
    let mut sim = humanoid(&["ragdoll"]);
    let mut empty = marionette_controllers::Supervisor::default();
    assert_eq!(empty.active_name(), "");
    let err = empty
        .update(&mut sim.world, &sim.physics, 1.0 / 60.0)
        .unwrap_err();
    assert!(matches!(err, ControllerError::InvalidConfig(_)), "{err}");
}

/// The switch list is bounded: beyond `max_switches` the oldest are dropped and counted, the
/// running count goes on, and the events of a simulation still report every switch once.
#[test]
fn switches_are_bounded_and_still_counted() {
    use marionette_controllers::{SimEvent, SupervisorConfig};
    let mut sim = scene(&["ragdoll", "broken"]);
    sim.supervisor_mut(0).unwrap().set_config(SupervisorConfig {
        max_switches: 3,
        ..Default::default()
    });
    let mut events = 0;
    for _ in 0..20 * 60 {
        sim.step().unwrap();
        events += sim
            .drain_events()
            .filter(|e| matches!(e, SimEvent::Switched { .. }))
            .count();
    }
    let sup = sim.supervisor(0).unwrap();
    let t = sup.timeline();
    // Five wins and five failures of the broken controller (see the test above).
    assert_eq!(t.switch_count(), 10);
    assert_eq!(t.switches.len(), 3);
    assert_eq!(t.switches_dropped, 7);
    assert_eq!(events, 10, "every switch reported once");
    assert_eq!(t.switches_since(8).count(), 2);
    assert_eq!(t.switches_since(2).count(), 3, "the dropped ones are gone");
    assert_eq!(t.switches_since(10).count(), 0);
}
