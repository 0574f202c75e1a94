//! The push test: its figure on the shipped humanoid (the goal), determinism, and
//! bad input.

use marionette_controllers::{
    ControllerError, ControllerRegistry, Push, PushTestOptions, SceneFile, run_push_test,
};

fn humanoid_scene() -> SceneFile {
    SceneFile::single("humanoid", &["ragdoll", "balance"])
}

/// The figure: with the ankle strategy the shipped humanoid survives at least 60 % of the
/// capture-point bound `m omega d` and at least 10 N s in each of 8 directions (protocol of
/// the issue: 0.2 s at the pelvis, 2 N s steps, bisection to 0.5 N s).
#[test]
fn push_test_reaches_sixty_percent_of_the_bound_in_every_direction() {
    let report = run_push_test(
        &humanoid_scene(),
        &ControllerRegistry::with_builtins(),
        &PushTestOptions::default(),
        |_| {},
    )
    .unwrap();
    assert!((report.mass_kg - 70.0).abs() < 0.7);
    // omega = sqrt(g / h) for a COM about a metre up: about 3.1 1/s.
    assert!((3.0..3.3).contains(&report.omega), "omega {}", report.omega);
    assert_eq!(report.directions.len(), 8);
    for d in &report.directions {
        let table = format!(
            "{} deg: {} N s of a {} N s bound",
            d.direction_deg, d.max_impulse_ns, d.bound_ns
        );
        assert!(!d.capped, "{table}: the search hit its cap");
        assert!(d.max_impulse_ns >= 10.0, "{table}");
        assert!(d.fraction_of_bound >= 0.6, "{table}");
        // The bound from 10-16 cm to the edge: 22-35 N s.
        assert!((20.0..36.0).contains(&d.bound_ns), "{table}");
        assert!((d.delta_v_mps - d.max_impulse_ns / report.mass_kg).abs() < 1e-5);
        // The search brackets the answer: a survived trial at it, a failure within 0.5 N s.
        assert!(
            d.trials
                .iter()
                .any(|t| t.survived && t.impulse_ns == d.max_impulse_ns)
        );
        let fail = d
            .trials
            .iter()
            .filter(|t| !t.survived)
            .map(|t| t.impulse_ns)
            .fold(f32::INFINITY, f32::min);
        assert!(
            fail > d.max_impulse_ns && fail - d.max_impulse_ns <= 0.5 + 1e-4,
            "{table}"
        );
        // Survivors never had their capture point outside the support polygon.
        for t in d.trials.iter().filter(|t| t.survived) {
            assert_eq!(t.capture_excursion_m, 0.0, "{table}: {t:?}");
        }
    }
}

/// The same push test twice gives identical numbers (a coarse search keeps it short).
#[test]
fn push_test_is_deterministic() {
    let options = PushTestOptions {
        angles: Some(vec![0.0, 135.0]),
        step_ns: 8.0,
        resolution_ns: 4.0,
        max_impulse_ns: 40.0,
        ..PushTestOptions::default()
    };
    let registry = ControllerRegistry::with_builtins();
    let a = run_push_test(&humanoid_scene(), &registry, &options, |_| {}).unwrap();
    let b = run_push_test(&humanoid_scene(), &registry, &options, |_| {}).unwrap();
    assert_eq!(a, b);
    assert!(a.directions.iter().all(|d| d.trials.len() >= 2));
}

/// A simulation with pushes, run twice, ends in bit-identical states; a snapshot restored
/// continues bit-identically.
#[test]
fn simulation_is_deterministic_and_restores_bit_identically() {
    let registry = ControllerRegistry::with_builtins();
    let run = || {
        let mut sim = humanoid_scene().build(&registry).unwrap();
        sim.add_push(0, "1.0:pelvis:45:15:0.2".parse().unwrap())
            .unwrap();
        sim.run_for(3.0).unwrap();
        marionette_physics::state_hash(&sim.world)
    };
    assert_eq!(run(), run());

    let mut sim = humanoid_scene().build(&registry).unwrap();
    sim.run_for(1.0).unwrap();
    let snap = sim.snapshot().unwrap();
    sim.run_for(1.0).unwrap();
    let first = marionette_physics::state_hash(&sim.world);
    let active = sim.supervisor(0).unwrap().active_name().to_owned();
    sim.restore(&snap).unwrap();
    sim.run_for(1.0).unwrap();
    assert_eq!(marionette_physics::state_hash(&sim.world), first);
    assert_eq!(sim.supervisor(0).unwrap().active_name(), active);
}

#[test]
fn bad_push_test_input_is_an_error() {
    let registry = ControllerRegistry::with_builtins();
    let scene = humanoid_scene();
    let bad = |options: PushTestOptions| run_push_test(&scene, &registry, &options, |_| {});
    assert!(matches!(
        bad(PushTestOptions {
            directions: 0,
            ..Default::default()
        }),
        Err(ControllerError::InvalidConfig(_))
    ));
    assert!(matches!(
        bad(PushTestOptions {
            duration: f32::NAN,
            ..Default::default()
        }),
        Err(ControllerError::InvalidConfig(_))
    ));
    assert!(matches!(
        bad(PushTestOptions { body: "tail".into(), ..Default::default() }),
        Err(ControllerError::MissingBody(name)) if name == "tail"
    ));
    // Push strings.
    for s in [
        "",
        "1:pelvis:0:10",
        "x:pelvis:0:10:0.2",
        "1::0:10:0.2",
        "1:pelvis:0:-3:0.2",
        "1:pelvis:0:10:0",
        "1:pelvis:nan:10:0.2",
    ] {
        assert!(s.parse::<Push>().is_err(), "'{s}' parsed");
    }
    let p: Push = "2.5:head:90:12:0.1".parse().unwrap();
    assert_eq!(
        (
            p.start,
            p.body.as_str(),
            p.direction_deg,
            p.impulse_ns,
            p.duration
        ),
        (2.5, "head", 90.0, 12.0, 0.1)
    );
    // A push on a body the character lacks.
    let mut sim = scene.build(&registry).unwrap();
    assert!(matches!(
        sim.add_push(0, "0:tail:0:1:0.1".parse().unwrap()),
        Err(ControllerError::MissingBody(_))
    ));
}

#[test]
fn bad_scene_files_are_clear_errors() {
    let path = std::path::Path::new("bad.toml");
    let parse = |text: &str| SceneFile::from_toml_str(text, path);
    let registry = ControllerRegistry::with_builtins();
    // Not TOML, an unknown field, a missing model.
    for text in [
        "[floor",
        "[floor]\nheigth = 1.0\n",
        "[[character]]\nname = \"x\"\n",
    ] {
        let err = parse(text).unwrap_err();
        assert!(
            matches!(err, ControllerError::Scene { .. }),
            "{text}: {err}"
        );
        assert!(err.to_string().contains("bad.toml"));
    }
    let build = |text: &str| {
        parse(text)
            .unwrap()
            .build(&registry)
            .err()
            .map(|e| e.to_string())
    };
    let e = build("[[character]]\nmodel = \"humanoid\"\ngoal = \"dance\"\n").unwrap();
    assert!(e.contains("unknown goal 'dance'"), "{e}");
    let e = build("[[scenery]]\nshape = \"box\"\nhalf_extents = [1.0, -1.0, 1.0]\n").unwrap();
    assert!(e.contains("half_extents"), "{e}");
    let e = build("[[scenery]]\nshape = \"torus\"\n").unwrap();
    assert!(e.contains("unknown shape 'torus'"), "{e}");
    let e = build("[[character]]\nmodel = \"no/such/model.glb\"\n").unwrap();
    assert!(e.contains("no/such/model.glb"), "{e}");
    let e = build("[[character]]\nmodel = \"humanoid\"\n[[character.controllers]]\nname = \"balance\"\nparams = { com_herz = 1.0 }\n").unwrap();
    assert!(e.contains("com_herz"), "{e}");
    let e = build("dt = -1.0\n").unwrap();
    assert!(e.contains("time step"), "{e}");
    // Non-finite and absurd numbers (TOML writes nan and inf) are refused at build, named.
    for (text, expected) in [
        ("dt = 16.7\n", "at most 0.1 s"),
        ("[physics]\nsubsteps = 100000\n", "substeps"),
        ("[physics]\njoint_hertz = nan\n", "joint_hertz"),
        ("[floor]\nheight = nan\n", "floor"),
        (
            "[[scenery]]\nshape = \"box\"\nhalf_extents = [1.0, 1.0, 1.0]\nposition = [0.0, nan, 0.0]\n",
            "scenery 0",
        ),
        (
            "[[character]]\nmodel = \"humanoid\"\nposition = [inf, 0.0]\n",
            "placement",
        ),
        (
            "[[character]]\nmodel = \"humanoid\"\ngravity_scale = nan\n",
            "gravity scale",
        ),
    ] {
        let e = build(text).unwrap_or_else(|| panic!("{text} was accepted"));
        assert!(e.contains(expected), "{text}: {e}");
    }
}
