//! The stepping controller on the shipped humanoid, pushed at the pelvis for 0.2 s (the
//! push-test protocol): what it does is measured from the physics — the feet's bodies, the
//! contacts, the COM and the pelvis — not from what the controller reports about itself.

use marionette_controllers::{
    ControllerRegistry, PushTestOptions, SceneFile, SteppingController, SteppingParams,
    run_push_test,
};

mod common;

const WITH: [&str; 4] = ["ragdoll", "balance", "protective_fall", "stepping"];
const WITHOUT: [&str; 3] = ["ragdoll", "balance", "protective_fall"];

/// What one pushed run did, from the physics.
#[derive(Debug, PartialEq)]
struct Outcome {
    /// A body other than a foot touched the ground (s after the push), if one did.
    fell_at: Option<f32>,
    /// The active controller at the end.
    active: String,
    /// COM speed at the end (m/s).
    final_speed: f32,
    /// Both feet on the ground at the end.
    feet_down: bool,
    /// Pelvis tilt at the end (degrees).
    final_tilt_deg: f32,
    /// Farthest either foot's body travelled along the push, horizontally, before any fall
    /// (m).
    foot_travel: f32,
    /// Highest either foot's body rose above where it stood, before any fall (m).
    foot_lift: f32,
    /// Frames in which a foot was off the ground.
    frames_foot_up: usize,
    /// Drives the supervisor found left over when stepping handed the body on.
    stepping_leftovers: usize,
    /// Whether stepping held the body at any time.
    stepped: bool,
    /// Every body's pose at the end, printed (for determinism).
    poses: String,
}

fn run(controllers: &[&str], direction_deg: f32, impulse_ns: f32, seconds: f32) -> Outcome {
    let mut sim = common::pushed_humanoid(controllers, direction_deg, impulse_ns);
    let t0 = sim.time;
    let (feet, dir, start) = {
        let sup = sim.supervisor(0).unwrap();
        let c = sup.character();
        let d = c.direction(direction_deg);
        let start: Vec<glam::Vec3> = c
            .feet
            .iter()
            .map(|&f| sup.state().body_poses[f].position)
            .collect();
        (c.feet.clone(), glam::Vec2::new(d.x, d.z), start)
    };
    let mut out = Outcome {
        fell_at: None,
        active: String::new(),
        final_speed: 0.0,
        feet_down: false,
        final_tilt_deg: 0.0,
        foot_travel: 0.0,
        foot_lift: 0.0,
        frames_foot_up: 0,
        stepping_leftovers: 0,
        stepped: false,
        poses: String::new(),
    };
    for _ in 0..(seconds / sim.dt).round() as usize {
        sim.step().unwrap();
        let sup = sim.supervisor(0).unwrap();
        let s = sup.state();
        if out.fell_at.is_none() && !s.non_foot_contacts.is_empty() {
            out.fell_at = Some(sim.time - t0);
        }
        out.stepped |= sup.active_name() == "stepping";
        if s.feet_on_ground.iter().any(|&f| !f) {
            out.frames_foot_up += 1;
        }
        for (k, &f) in feet.iter().enumerate() {
            if out.fell_at.is_some() {
                break;
            }
            let p = s.body_poses[f].position;
            let moved = glam::Vec2::new(p.x - start[k].x, p.z - start[k].z);
            out.foot_travel = out.foot_travel.max(moved.dot(dir));
            out.foot_lift = out.foot_lift.max(p.y - start[k].y);
        }
    }
    let sup = sim.supervisor(0).unwrap();
    let s = sup.state();
    out.active = sup.active_name().to_owned();
    out.final_speed = s.com_velocity.length();
    out.feet_down = s.feet_on_ground.iter().all(|&f| f);
    out.final_tilt_deg = s.trunk_tilt.to_degrees();
    out.stepping_leftovers = sup
        .timeline()
        .switches
        .iter()
        .filter(|r| r.previous == "stepping")
        .map(|r| r.leftover_drives)
        .sum();
    out.poses = format!("{:?}", s.body_poses);
    out
}

/// A push past what the ankles can take: balance alone does not move a foot and falls,
/// while stepping lifts a foot and puts it down ahead along the push, and hands the body on
/// with every drive it set reset.
#[test]
fn a_push_past_the_ankle_bound_makes_it_step() {
    // Forward, 35 N s: the ankle strategy's bound is 27.5 N s (the push test at main).
    let without = run(&WITHOUT, 0.0, 35.0, 5.0);
    let with = run(&WITH, 0.0, 35.0, 5.0);
    eprintln!("without stepping: {without:?}\nwith stepping: {with:?}");
    assert!(without.fell_at.is_some(), "{without:?}");
    assert!(without.foot_travel < 0.05, "{without:?}");
    assert!(with.stepped, "{with:?}");
    // A real step: a foot off the ground for at least a fifth of a second, raised, and
    // moved on along the push by more than a foot's width.
    assert!(with.frames_foot_up >= 12, "{with:?}");
    assert!(with.foot_lift > 0.02, "{with:?}");
    assert!(with.foot_travel > 0.2, "{with:?}");
    assert_eq!(with.stepping_leftovers, 0, "{with:?}");
}

/// Stepping recovers pushes the ankles alone cannot, by the push test itself (its protocol:
/// settle 2 s, 0.2 s at the pelvis, survival judged 3 s later; `scan_past_ns` 10, since
/// survival with stepping is not monotonic in the impulse). Sideways and backwards it adds at
/// least 5 N s to balance's figure (measured: +12 to +14 N s), and forwards it takes
/// nothing away. Single hand-made trials proved fragile: a rounding change in the contact
/// solver turned a backward 32 N s recovery after 1 s of settling into a fall.
#[test]
fn stepping_raises_the_push_test_figure_sideways_and_backwards() {
    let registry = ControllerRegistry::with_builtins();
    let options = PushTestOptions {
        angles: Some(vec![0.0, 90.0, 180.0, 270.0]),
        scan_past_ns: 10.0,
        ..PushTestOptions::default()
    };
    let figure = |controllers: &[&str]| {
        let scene = SceneFile::single("humanoid", controllers);
        run_push_test(&scene, &registry, &options, |_| {})
            .unwrap()
            .directions
            .iter()
            .map(|d| d.max_impulse_ns)
            .collect::<Vec<f32>>()
    };
    let without = figure(&WITHOUT);
    let with = figure(&WITH);
    eprintln!("0, 90, 180, 270 deg: balance {without:?} N s, with stepping {with:?} N s");
    assert!(with[0] >= without[0], "forward: {with:?} vs {without:?}");
    for k in 1..4 {
        assert!(
            with[k] >= without[k] + 5.0,
            "{} deg: {with:?} vs {without:?}",
            90 * k
        );
    }
}

/// A quietly standing character never gets a bid from stepping: the capture point stays
/// inside the polygon.
#[test]
fn stepping_never_bids_on_a_quiet_stance() {
    let mut sim = common::humanoid(&WITH);
    for _ in 0..(4.0 * 60.0) as usize {
        sim.step().unwrap();
        let bids = sim.current_bids(0).unwrap();
        let stepping = bids.iter().find(|b| b.controller == "stepping").unwrap();
        assert_eq!(stepping.bid, 0.0);
    }
    assert_eq!(sim.supervisor(0).unwrap().active_name(), "balance");
}

/// The same push twice gives the same motion to the bit.
#[test]
fn a_step_is_deterministic() {
    let a = run(&WITH, 0.0, 35.0, 3.0);
    let b = run(&WITH, 0.0, 35.0, 3.0);
    assert!(a.stepped);
    assert_eq!(a, b);
}

/// Parameters out of range and unknown ones are refused with a typed error.
#[test]
fn bad_stepping_parameters_are_refused() {
    use marionette_controllers::ControllerError;
    for bad in [
        SteppingParams {
            swing_s: 0.0,
            ..Default::default()
        },
        SteppingParams {
            clearance: f32::NAN,
            ..Default::default()
        },
        SteppingParams {
            lateral_margin: -1.0,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            SteppingController::new(bad),
            Err(ControllerError::InvalidConfig(_))
        ));
    }
    let registry = ControllerRegistry::with_builtins();
    let mut table = toml::Table::new();
    table.insert("swing_time".into(), 0.3.into());
    assert!(registry.create("stepping", &table).is_err());
    assert!(registry.create("stepping", &toml::Table::new()).is_ok());
}

/// After a long step the feet make a split stance (soles 0.45-0.8 m apart along a slanted
/// line), and balance (stepping's inner one and balance itself after the hand-over) brings
/// the COM onto the line between the soles (`BalanceParams::split_stance_distance`) instead
/// of to the contact polygon's centre, which lies off that line when a heel or an edge lifts:
/// the COM pulled there left the band over the trailing foot. By the push test's protocol,
/// with the push test's controller set, at 45 degrees (forward left): measured 46 N s with
/// the split-stance target, 35 N s without (balance alone: 35). The figure hangs on the
/// state the push meets (after 2.5 or 3 s of settling instead of 2 the gain at 45 degrees
/// is gone, and others appear: ARCHITECTURE.md), so this pins the measured case.
#[test]
fn the_split_stance_target_raises_the_forward_diagonal_figure() {
    let registry = ControllerRegistry::with_builtins();
    let options = PushTestOptions {
        angles: Some(vec![45.0]),
        scan_past_ns: 10.0,
        ..PushTestOptions::default()
    };
    let figure = |split_off: bool| {
        let set = [
            "ragdoll",
            "balance",
            "protective_fall",
            "get_up",
            "stepping",
        ];
        let mut scene = SceneFile::single("humanoid", &set);
        if split_off {
            let off: toml::Table = toml::from_str("split_stance_distance = inf").unwrap();
            scene.characters[0].controllers[1].params = off.clone();
            let mut stepping = toml::Table::new();
            stepping.insert("balance".into(), toml::Value::Table(off));
            scene.characters[0].controllers[4].params = stepping;
        }
        run_push_test(&scene, &registry, &options, |_| {})
            .unwrap()
            .directions[0]
            .max_impulse_ns
    };
    let (with, without) = (figure(false), figure(true));
    eprintln!("45 deg: {with} N s with the split-stance target, {without} N s without");
    assert!(with >= without + 5.0, "{with} vs {without}");
}
