//! Run-time hand-offs of a character: spawned from a running animation with its momentum,
//! gravity scale, and switching its bodies between kinematic and dynamic.

use marionette_controllers::Character;
use marionette_controllers::scene::load_model;
use marionette_physics::glam::{Quat, Vec2, Vec3};
use marionette_physics::{BodyKind, PhysicsContext, Pose, RigidBody, Velocity};

type Setup = (
    hecs::World,
    PhysicsContext,
    marionette_rig::SkinnedModel,
    marionette_rig::RagdollSettings,
    Character,
);

fn setup() -> Setup {
    setup_with(marionette_controllers::character_settings())
}

/// The shipped humanoid standing on the floor (y = 0) of a world with these physics settings.
fn setup_with(physics_settings: marionette_physics::Settings) -> Setup {
    let (model, settings) = load_model("humanoid", None, None).unwrap();
    let mut world = hecs::World::new();
    let mut physics = PhysicsContext::new(physics_settings);
    let ch = Character::spawn_standing(
        "runner",
        &mut world,
        &mut physics,
        &settings,
        0.0,
        Vec2::ZERO,
        0.0,
    )
    .unwrap();
    (world, physics, model, settings, ch)
}

fn momentum(world: &hecs::World, ch: &Character) -> (Vec3, f32) {
    let mut p = Vec3::ZERO;
    let mut m = 0.0;
    for &e in &ch.bodies {
        let b = world.get::<&RigidBody>(e).unwrap();
        p += world.get::<&Velocity>(e).unwrap().linear * b.mass();
        m += b.mass();
    }
    (p, m)
}

fn world_com(world: &hecs::World, ch: &Character) -> Vec3 {
    let mut sum = Vec3::ZERO;
    let mut m = 0.0;
    for &e in &ch.bodies {
        let b = world.get::<&RigidBody>(e).unwrap();
        sum += b.world_com(&world.get::<&Pose>(e).unwrap()) * b.mass();
        m += b.mass();
    }
    sum / m
}

/// The placement at time `t` of a root moving at `v` and turning at `w` from `start`.
fn placement_at(start: &Pose, v: Vec3, w: Vec3, t: f32) -> Pose {
    Pose::new(
        start.position + v * t,
        (Quat::from_scaled_axis(w * t) * start.rotation).normalize(),
    )
}

/// A character placed in its clip mid-motion while its root runs at 3 m/s and turns at
/// 0.8 rad/s: the bodies' momentum is the animation's, M dx_com/dt, measured independently
/// from the poses 1/120 s either side (a central difference of the whole body's COM), within
/// 1 %. In place (no root motion) the limbs' momentum alone (12 N s, mostly vertical in
/// this frame of the clip) agrees within 1 % of itself too.
#[test]
fn spawned_from_a_running_animation_keeps_the_animations_momentum() {
    let (mut world, mut physics, model, settings, ch) = setup();
    let clip = model.animations[0].name.clone();
    let t = 2.3;
    let start = Pose::new(Vec3::new(0.0, 0.3, 0.0), Quat::from_rotation_y(0.4));
    let h = 1.0 / 120.0;
    for (v, w) in [
        (Vec3::new(3.0, 0.0, 0.5), Vec3::new(0.0, 0.8, 0.0)),
        (Vec3::ZERO, Vec3::ZERO),
    ] {
        // The reference: the whole body's COM either side of t.
        let mut com = [Vec3::ZERO; 2];
        for (k, dt) in [-h, h].into_iter().enumerate() {
            ch.place_in_motion(
                &mut world,
                &mut physics,
                &settings,
                &model,
                (&clip, t + dt),
                &placement_at(&start, v, w, dt),
                (v, w),
            )
            .unwrap();
            com[k] = world_com(&world, &ch);
        }
        ch.place_in_motion(
            &mut world,
            &mut physics,
            &settings,
            &model,
            (&clip, t),
            &start,
            (v, w),
        )
        .unwrap();
        let (p, mass) = momentum(&world, &ch);
        let expected = mass * (com[1] - com[0]) / (2.0 * h);
        assert!(
            (p - expected).length() <= 0.01 * expected.length(),
            "momentum {p} N s, the animation's {expected} N s"
        );
    }
    // Bad numbers are refused.
    assert!(
        ch.place_in_motion(
            &mut world,
            &mut physics,
            &settings,
            &model,
            (&clip, t),
            &start,
            (Vec3::NAN, Vec3::ZERO),
        )
        .is_err()
    );
    assert!(
        ch.place_in_motion(
            &mut world,
            &mut physics,
            &settings,
            &model,
            ("no such clip", t),
            &start,
            (Vec3::ZERO, Vec3::ZERO),
        )
        .is_err()
    );
}

/// Legs kinematic (held where they are), the rest dynamic: the upper body hangs on the
/// pelvis without falling through; turned dynamic again, the whole body falls as a ragdoll.
/// Gravity scale 0 keeps a ragdoll afloat.
#[test]
fn kinematic_parts_and_gravity_scale() {
    let (mut world, mut physics, _model, _settings, ch) = setup();
    let legs: Vec<usize> = ch
        .part_names
        .iter()
        .enumerate()
        .filter(|(_, n)| {
            n.contains("thigh") || n.contains("shin") || n.contains("foot") || *n == "pelvis"
        })
        .map(|(i, _)| i)
        .collect();
    assert!(legs.len() >= 5, "{:?}", ch.part_names);
    for &i in &legs {
        PhysicsContext::set_body_kind(&mut world, ch.bodies[i], BodyKind::Kinematic).unwrap();
    }
    let pelvis = ch.require_part("pelvis").unwrap();
    let y0 = world.get::<&Pose>(ch.bodies[pelvis]).unwrap().position.y;
    for _ in 0..60 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
    }
    let y1 = world.get::<&Pose>(ch.bodies[pelvis]).unwrap().position.y;
    assert_eq!(y0, y1, "kinematic pelvis with zero velocity stays");
    let head = ch.require_part("head").unwrap();
    let head_y = world.get::<&Pose>(ch.bodies[head]).unwrap().position.y;
    assert!(head_y > y1, "the upper body stays above the held pelvis");
    for &i in &legs {
        PhysicsContext::set_body_kind(&mut world, ch.bodies[i], BodyKind::Dynamic).unwrap();
    }
    for _ in 0..180 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
    }
    let fallen = world.get::<&Pose>(ch.bodies[head]).unwrap().position.y;
    assert!(fallen < 0.5, "a limp ragdoll falls: head at {fallen} m");

    let (mut world, mut physics, _model, _settings, ch) = setup();
    ch.set_gravity_scale(&mut world, 0.0).unwrap();
    // Lift it off the floor first so nothing pushes it.
    for &e in &ch.bodies {
        world.get::<&mut Pose>(e).unwrap().position.y += 0.5;
    }
    let before = world_com(&world, &ch);
    for _ in 0..60 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
    }
    let after = world_com(&world, &ch);
    assert!(
        (after - before).length() < 1e-3,
        "weightless drift {}",
        (after - before).length()
    );
    assert!(ch.set_gravity_scale(&mut world, f32::NAN).is_err());
}

fn com_height(sim: &marionette_controllers::Simulation) -> f32 {
    sim.supervisor(0).unwrap().state().com.y
}

/// A limp ragdoll in slow motion (time scale 0.5) falls as the same ragdoll at full speed,
/// at half the pace: its COM height at world time 2t follows the full-speed one's at t. The
/// contact and joint softness are world-time constants, so in the slowed character's time they
/// act differently and the two falls drift apart by about one frame of motion: within
/// |v_com| dt + 5 mm until the body reaches the floor (0.5 s); after that the collapse on the
/// floor is chaotic, and both only have to lie on it.
#[test]
fn a_slowed_ragdoll_falls_at_half_the_pace() {
    use marionette_controllers::{ControllerRegistry, SceneFile};
    let build = || {
        SceneFile::single("humanoid", &["ragdoll"])
            .build(&ControllerRegistry::with_builtins())
            .unwrap()
    };
    let (mut full, mut slow) = (build(), build());
    slow.set_time_scale(0, 0.5).unwrap();
    for k in 1..=30 {
        full.step().unwrap();
        slow.step().unwrap();
        slow.step().unwrap();
        let d = (com_height(&full) - com_height(&slow)).abs();
        let speed = full.supervisor(0).unwrap().state().com_velocity.length();
        assert!(
            d <= speed * full.dt + 0.005,
            "frame {k}: {d} m apart at {speed} m/s"
        );
    }
    for _ in 0..60 {
        full.step().unwrap();
        slow.step().unwrap();
        slow.step().unwrap();
    }
    assert!(
        com_height(&full) < 0.35 && com_height(&slow) < 0.35,
        "both fell"
    );
    // The slowed character reports its state in its own time: the velocity the state reads
    // at the start of a frame is the world's over 0.5.
    let pelvis_entity = {
        let sup = slow.supervisor(0).unwrap();
        sup.character().bodies[sup.character().require_part("pelvis").unwrap()]
    };
    slow.world
        .get::<&mut Velocity>(pelvis_entity)
        .unwrap()
        .linear = Vec3::new(0.3, 0.0, 0.0);
    slow.step().unwrap();
    let sup = slow.supervisor(0).unwrap();
    let pelvis = sup.character().require_part("pelvis").unwrap();
    let read = sup.state().body_velocities[pelvis].linear;
    assert!((read - Vec3::new(0.6, 0.0, 0.0)).length() < 1e-5, "{read}");
    drop(sup);
    assert!(slow.set_time_scale(0, 0.0).is_err());
    assert!(slow.set_time_scale(0, f32::NAN).is_err());
}

/// Balance keeps standing in slow motion and sped up: 10 s of world time at 0.5 and at 2,
/// no switch away from balance, the COM stays up.
#[test]
fn balance_stands_at_other_time_scales() {
    use marionette_controllers::{ControllerRegistry, SceneFile};
    for s in [0.5, 2.0] {
        let mut sim = SceneFile::single("humanoid", &["ragdoll", "balance"])
            .build(&ControllerRegistry::with_builtins())
            .unwrap();
        sim.run_for(0.5).unwrap();
        sim.set_time_scale(0, s).unwrap();
        sim.run_for(10.0).unwrap();
        let sup = sim.supervisor(0).unwrap();
        assert_eq!(sup.active_name(), "balance", "time scale {s}");
        assert_eq!(sup.timeline().switches.len(), 1, "time scale {s}");
        assert!(
            sup.state().com.y > 0.95,
            "time scale {s}: COM {}",
            sup.state().com.y
        );
    }
}

/// RMS and peak joint gap (m) of the humanoid hanging by its kinematic hands 1.5 m up, at 4
/// substeps, over the last of three seconds, with mass-ratio conditioning `max_ratio`.
fn hanging_gaps(max_ratio: Option<f32>) -> (f32, f32) {
    use marionette_physics::{Settings, scenes};
    let (mut world, mut physics, _model, _settings, ch) = setup_with(Settings {
        substeps: 4,
        sleeping: false,
        ..Settings::default()
    });
    for &e in &ch.bodies {
        world.get::<&mut Pose>(e).unwrap().position.y += 1.5;
    }
    ch.set_mass_conditioning(&mut world, max_ratio).unwrap();
    for (i, n) in ch.part_names.iter().enumerate() {
        if n.contains("hand") {
            PhysicsContext::set_body_kind(&mut world, ch.bodies[i], BodyKind::Kinematic).unwrap();
        }
    }
    let (mut sum, mut n, mut peak) = (0.0f64, 0, 0.0f32);
    for step in 0..180 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
        if step >= 120 {
            for &j in &ch.joints {
                let g = scenes::joint_gap(&world, j).unwrap();
                assert!(g.is_finite());
                sum += (g * g) as f64;
                n += 1;
                peak = peak.max(g);
            }
        }
    }
    (((sum / n as f64).sqrt()) as f32, peak)
}

/// The mass-ratio conditioning switch on the shipped humanoid hanging by its hands at 4
/// substeps (its 70 kg on 0.45 kg hands is the solver's worst case): conditioned to 4:1 the
/// arms hold together markedly better, RMS and peak gap at most 0.7 times the plain run's;
/// switched off again, every joint sees the true masses.
#[test]
fn mass_conditioning_holds_a_hanging_humanoid_together() {
    let (plain_rms, plain_peak) = hanging_gaps(None);
    let (rms, peak) = hanging_gaps(Some(4.0));
    println!(
        "hanging at 4 substeps: RMS gap {:.2} -> {:.2} mm, peak {:.2} -> {:.2} mm",
        plain_rms * 1e3,
        rms * 1e3,
        plain_peak * 1e3,
        peak * 1e3
    );
    assert!(rms < 0.7 * plain_rms, "RMS gap {rms} m vs {plain_rms} m");
    assert!(
        peak < 0.7 * plain_peak,
        "peak gap {peak} m vs {plain_peak} m"
    );

    let (mut world, _physics, _model, _settings, ch) = setup();
    for bad in [f32::NAN, 0.5, f32::INFINITY] {
        assert!(
            ch.set_mass_conditioning(&mut world, Some(bad)).is_err(),
            "{bad}"
        );
    }
    ch.set_mass_conditioning(&mut world, Some(1.0)).unwrap();
    let scaled = ch
        .joints
        .iter()
        .filter(|&&j| {
            !world
                .get::<&marionette_physics::Joint>(j)
                .unwrap()
                .mass_scale
                .is_none()
        })
        .count();
    assert!(
        scaled >= ch.joints.len() / 2,
        "{scaled} of {}",
        ch.joints.len()
    );
    ch.set_mass_conditioning(&mut world, None).unwrap();
    assert!(ch.joints.iter().all(|&j| {
        world
            .get::<&marionette_physics::Joint>(j)
            .unwrap()
            .mass_scale
            .is_none()
    }));
}

/// The per-character settings from a scene file: gravity scale, time scale and mass-ratio
/// conditioning reach the bodies, the supervisor and the joints; bad values are refused with
/// the character named.
#[test]
fn per_character_settings_from_a_scene_file() {
    use marionette_controllers::{ControllerRegistry, SceneFile};
    let registry = ControllerRegistry::with_builtins();
    let text = r#"
        [floor]
        [[character]]
        name = "slow"
        model = "humanoid"
        gravity_scale = 0.5
        time_scale = 0.5
        mass_conditioning = 4.0
        [[character]]
        name = "plain"
        model = "humanoid"
        position = [2.0, 0.0]
    "#;
    let sim = SceneFile::from_toml_str(text, std::path::Path::new("scene.toml"))
        .unwrap()
        .build(&registry)
        .unwrap();
    let slow = sim.supervisor(0).unwrap();
    assert_eq!(slow.time_scale(), 0.5);
    let ch = slow.character();
    for &e in &ch.bodies {
        // 0.5 in the character's time is 0.5 * 0.5^2 in the world's.
        assert_eq!(sim.world.get::<&RigidBody>(e).unwrap().gravity_scale, 0.125);
    }
    assert!(ch.joints.iter().any(|&j| {
        !sim.world
            .get::<&marionette_physics::Joint>(j)
            .unwrap()
            .mass_scale
            .is_none()
    }));
    let plain = sim.supervisor(1).unwrap();
    assert_eq!(plain.time_scale(), 1.0);
    assert!(plain.character().joints.iter().all(|&j| {
        sim.world
            .get::<&marionette_physics::Joint>(j)
            .unwrap()
            .mass_scale
            .is_none()
    }));
    for (field, value) in [
        ("mass_conditioning", "0.5"),
        ("time_scale", "-1.0"),
        ("gravity_scale", "nan"),
    ] {
        let bad =
            format!("[[character]]\nname = \"bad\"\nmodel = \"humanoid\"\n{field} = {value}\n");
        let err = match SceneFile::from_toml_str(&bad, std::path::Path::new("scene.toml")) {
            Ok(scene) => scene
                .build(&registry)
                .err()
                .expect("a bad value must be refused"),
            Err(e) => e,
        };
        assert!(err.to_string().contains("bad"), "{field}: {err}");
    }
}

/// A character flung past the solver's speed bound trips the check after the step (on in
/// tests); the simulation's error names the character and the part, not only an entity.
#[test]
fn a_step_check_names_the_character_and_part() {
    use marionette_controllers::{ControllerError, ControllerRegistry, SceneFile};
    let mut sim = SceneFile::single("humanoid", &["ragdoll"])
        .build(&ControllerRegistry::with_builtins())
        .unwrap();
    sim.physics.settings.checks.enabled = true;
    sim.step().unwrap();
    // The whole character thrown at 300 m/s: the solver clamps every body to 100 m/s.
    let bodies = sim.supervisor(0).unwrap().character().bodies.clone();
    let names = sim.supervisor(0).unwrap().character().part_names.clone();
    for &b in &bodies {
        sim.world.get::<&mut Velocity>(b).unwrap().linear = Vec3::new(300.0, 0.0, 0.0);
    }
    match sim.step() {
        Err(ControllerError::BodyCheck {
            character,
            part,
            source,
        }) => {
            assert_eq!(character, "character0");
            assert!(names.contains(&part), "{part}");
            assert!(source.to_string().contains("linear speed"), "{source}");
        }
        other => panic!("expected a body check, got {other:?}"),
    }
}

/// Pushes in a scene file are the same pushes as `Simulation::add_push` from code (the state
/// after them is bit-identical), a snapshot keeps them, and bad ones are refused with the
/// character and the push named.
#[test]
fn pushes_from_a_scene_file() {
    use marionette_controllers::{ControllerRegistry, Push, SceneFile};
    let registry = ControllerRegistry::with_builtins();
    let scene = |pushes: &str| {
        format!(
            "[floor]\n[[character]]\nname = \"hero\"\nmodel = \"humanoid\"\n\
             [[character.controllers]]\nname = \"ragdoll\"\n\
             [[character.controllers]]\nname = \"balance\"\n{pushes}"
        )
    };
    let path = std::path::Path::new("scene.toml");
    let text = scene(
        "[[character.pushes]]\nat = 0.5\ndirection_deg = 90.0\nimpulse_ns = 60.0\n\
         [[character.pushes]]\nat = 0.8\nbody = \"chest\"\nimpulse_ns = 10.0\nduration = 0.1\n",
    );
    let mut from_file = SceneFile::from_toml_str(&text, path)
        .unwrap()
        .build(&registry)
        .unwrap();
    let mut from_code = SceneFile::from_toml_str(&scene(""), path)
        .unwrap()
        .build(&registry)
        .unwrap();
    for (start, body, direction_deg, impulse_ns, duration) in [
        (0.5, "pelvis", 90.0, 60.0, 0.2),
        (0.8, "chest", 0.0, 10.0, 0.1),
    ] {
        let push = Push {
            start,
            body: body.into(),
            direction_deg,
            impulse_ns,
            duration,
        };
        from_code.add_push(0, push).unwrap();
    }
    let pelvis = from_file
        .supervisor(0)
        .unwrap()
        .character()
        .part("pelvis")
        .unwrap();
    let speed = |sim: &marionette_controllers::Simulation| {
        let e = sim.supervisor(0).unwrap().character().bodies[pelvis];
        sim.world.get::<&Velocity>(e).unwrap().linear
    };
    from_file.run_for(0.5).unwrap();
    let before = speed(&from_file);
    from_file.run_for(0.7).unwrap();
    from_code.run_for(1.2).unwrap();
    // 60 N s on a 70 kg body: the pelvis is well under way, and both runs are the same.
    assert!((speed(&from_file) - before).length() > 0.3);
    assert_eq!(
        from_file.supervisor(0).unwrap().state().state_vector(),
        from_code.supervisor(0).unwrap().state().state_vector()
    );
    // A snapshot keeps the pushes still to come: restored, the run repeats them to the bit;
    // a push added after the snapshot is dropped by the restore.
    let mut sim = SceneFile::from_toml_str(&text, path)
        .unwrap()
        .build(&registry)
        .unwrap();
    sim.run_for(0.3).unwrap();
    let snapshot = sim.snapshot().unwrap();
    sim.run_for(0.9).unwrap();
    let first = marionette_physics::state_hash(&sim.world);
    sim.restore(&snapshot).unwrap();
    assert_eq!(sim.pending_pushes(), 2);
    sim.run_for(0.9).unwrap();
    assert_eq!(marionette_physics::state_hash(&sim.world), first);
    sim.restore(&snapshot).unwrap();
    sim.add_push(0, "0.4:pelvis:180:30:0.2".parse().unwrap())
        .unwrap();
    assert_eq!(sim.pending_pushes(), 3);
    sim.restore(&snapshot).unwrap();
    assert_eq!(sim.pending_pushes(), 2);
    sim.run_for(0.9).unwrap();
    assert_eq!(marionette_physics::state_hash(&sim.world), first);
    for bad in [
        "[[character.pushes]]\nat = 1.0\nimpulse_ns = -5.0\n",
        "[[character.pushes]]\nat = 1.0\nimpulse_ns = 5.0\nbody = \"tail\"\n",
        "[[character.pushes]]\nat = -1.0\nimpulse_ns = 5.0\n",
        "[[character.pushes]]\nat = 1.0\nimpulse_ns = 5.0\nduration = 0.0\n",
    ] {
        let err = SceneFile::from_toml_str(&scene(bad), path)
            .unwrap()
            .build(&registry)
            .err()
            .expect("a bad push must be refused");
        assert!(err.to_string().contains("hero"), "{bad}: {err}");
        assert!(err.to_string().contains("push 0"), "{bad}: {err}");
    }
    // An unknown field and a missing impulse are refused by the parser, with the file named.
    for bad in [
        "[[character.pushes]]\nat = 1.0\nimpulse_ns = 5.0\nforce = 3.0\n",
        "[[character.pushes]]\nat = 1.0\n",
    ] {
        let err = SceneFile::from_toml_str(&scene(bad), path).unwrap_err();
        assert!(err.to_string().contains("scene.toml"), "{bad}: {err}");
    }
}
