//! The get-up controller on the shipped humanoid: seeded falls forward (prone) and backward
//! (supine), each pushed at the pelvis in a direction within +-30 degrees and with an impulse
//! within +-20 %, with the supervisor running ragdoll, balance, protective_fall and get_up and
//! no hand-holding. Per trial it measures, from the moment the body lies still, how far the
//! get-up comes: all fours (hands and knees, trunk off the ground), kneeling upright (on the
//! shins, hands off the ground), kneeling tall (up on the knees), on the feet, standing
//! (balance active, the COM above 90 % of its standing height and over the support polygon
//! for a second).

use marionette_controllers::{ControllerRegistry, Push, SceneFile, Simulation};

mod common;
use common::Seeds;

const CONTROLLERS: [&str; 4] = ["ragdoll", "balance", "protective_fall", "get_up"];

/// What one trial reached; times in seconds after the body first lay still.
#[derive(Debug, Default)]
struct Trial {
    direction_deg: f32,
    impulse_ns: f32,
    /// Face down when it first lay still (the pelvis's forward axis below the horizontal).
    prone: Option<bool>,
    /// The body first lay still (s after the push).
    lying_at: Option<f32>,
    /// Face down (the pelvis's forward axis within 45 degrees of straight down).
    face_down: Option<f32>,
    /// The trunk lifted off the ground with hands and knees (or feet) under it.
    all_fours: Option<f32>,
    /// Kneeling upright: the pelvis within 25 degrees of upright, the hands and the trunk
    /// off the ground (only shins, knees and feet touching, a shin or thigh among them: a
    /// body standing on its feet alone is not kneeling), the chest above 0.6 m, held for half
    /// a second (the time is the start of that half second).
    kneeling: Option<f32>,
    /// Kneeling tall: kneeling as above with the head above 1.1 m (sitting on the heels it
    /// is at 0.95-1.05 m, up on the knees at 1.13-1.17 m), held for half a second.
    tall_kneel: Option<f32>,
    /// Both feet on the ground carrying it, nothing but the hands touching besides.
    on_feet: Option<f32>,
    /// Standing: balance active, COM above 90 % of standing height and over the polygon,
    /// held for a second (the time is the start of that second).
    standing: Option<f32>,
    /// Highest COM after lying still (m).
    max_com: f32,
    /// The active controller when the body first lay still, then each that took over, in
    /// order.
    switches: Vec<String>,
    /// Drives the supervisor found left over when get_up handed the body on (its
    /// `deactivate` must reset every drive it set: 0).
    leftovers: usize,
}

fn trial(direction_deg: f32, impulse_ns: f32, seconds: f32) -> Trial {
    let mut sim = common::pushed_humanoid(&CONTROLLERS, direction_deg, impulse_ns);
    let standing_height = sim.supervisor(0).unwrap().state().com_height;
    let t0 = sim.time;
    let (pelvis, trunk, spine_frame) = {
        let sup = sim.supervisor(0).unwrap();
        let c = sup.character();
        let part = |n: &str| c.part(n).unwrap();
        let pelvis = part("pelvis");
        let spine_joint = c.joint_of_child(part("spine")).unwrap();
        let frame = sim
            .world
            .get::<&marionette_physics::Joint>(c.joints[spine_joint])
            .unwrap()
            .local_frame_a
            .rotation;
        (
            pelvis,
            [part("pelvis"), part("spine"), part("chest"), part("head")],
            frame,
        )
    };
    let mut out = Trial {
        direction_deg,
        impulse_ns,
        ..Default::default()
    };
    let mut upright_since: Option<f32> = None;
    let mut kneeling_since: Option<f32> = None;
    let mut tall_since: Option<f32> = None;
    let mut last_active = String::new();
    for _ in 0..(seconds * 60.0) as usize {
        sim.step().unwrap();
        let sup = sim.supervisor(0).unwrap();
        let s = sup.state();
        let c = sup.character();
        let t = sim.time - t0;
        let active = sup.active_name().to_owned();
        let Some(lying_at) = out.lying_at else {
            let still = !s.non_foot_contacts.is_empty()
                && s.com_height < 0.4
                && s.com_velocity.length() < 0.2;
            if still {
                out.lying_at = Some(t);
                let forward = s.body_poses[pelvis].rotation * spine_frame * glam::Vec3::Z;
                out.prone = Some(forward.y < 0.0);
                out.switches.push(active.clone());
                last_active = active;
            }
            continue;
        };
        let since = t - lying_at;
        if active != last_active {
            out.switches.push(active.clone());
            last_active = active.clone();
        }
        out.max_com = out.max_com.max(s.com_height);
        let forward = s.body_poses[pelvis].rotation * spine_frame * glam::Vec3::Z;
        if out.face_down.is_none() && forward.y < -std::f32::consts::FRAC_1_SQRT_2 {
            out.face_down = Some(since);
        }
        let trunk_free = trunk.iter().all(|k| !s.non_foot_contacts.contains(k));
        if out.all_fours.is_none()
            && trunk_free
            && s.body_coms[trunk[0]].y > 0.35
            && s.body_coms[trunk[2]].y > 0.3
        {
            out.all_fours = Some(since);
        }
        let on_knees = |n: &str| n.starts_with("shin") || n.starts_with("thigh");
        let kneels = trunk_free
            && s.trunk_tilt < 25f32.to_radians()
            && s.body_coms[trunk[2]].y > 0.6
            && s.non_foot_contacts
                .iter()
                .any(|&k| on_knees(&c.part_names[k]))
            && s.non_foot_contacts.iter().all(|&k| {
                let n = &c.part_names[k];
                on_knees(n) || n.starts_with("foot")
            });
        if kneels {
            let from = *kneeling_since.get_or_insert(since);
            if out.kneeling.is_none() && since - from >= 0.5 {
                out.kneeling = Some(from);
            }
        } else {
            kneeling_since = None;
        }
        if kneels && s.body_coms[trunk[3]].y > 1.1 {
            let from = *tall_since.get_or_insert(since);
            if out.tall_kneel.is_none() && since - from >= 0.5 {
                out.tall_kneel = Some(from);
            }
        } else {
            tall_since = None;
        }
        let feet = !s.feet_on_ground.is_empty() && s.feet_on_ground.iter().all(|&f| f);
        let only_hands = s
            .non_foot_contacts
            .iter()
            .all(|&k| c.part_names[k].starts_with("hand"));
        if out.on_feet.is_none() && feet && only_hands && trunk_free && s.com_height > 0.45 {
            out.on_feet = Some(since);
        }
        let upright = active == "balance"
            && s.com_height > 0.9 * standing_height
            && s.com_to_support_edge > 0.0;
        if upright {
            let from = *upright_since.get_or_insert(since);
            if out.standing.is_none() && since - from >= 1.0 {
                out.standing = Some(from);
            }
        } else {
            upright_since = None;
        }
    }
    let sup = sim.supervisor(0).unwrap();
    out.leftovers = sup
        .timeline()
        .switches
        .iter()
        .filter(|r| r.previous == "get_up")
        .map(|r| r.leftover_drives)
        .sum();
    out
}

fn falls(seed: u64, centre_deg: f32) -> Vec<Trial> {
    let mut seeds = Seeds(seed);
    (0..10)
        .map(|_| {
            let direction = centre_deg + 30.0 * seeds.next_signed();
            let impulse = 70.0 * (1.0 + 0.2 * seeds.next_signed());
            trial(direction, impulse, 14.0)
        })
        .collect()
}

fn show(label: &str, trials: &[Trial]) {
    let f = |t: Option<f32>| t.map_or("-".to_owned(), |t| format!("{t:.2}"));
    eprintln!(
        "{label}: dir deg | impulse N s | lay still at | prone | face down | all fours | kneeling | tall kneel | on feet | standing | max COM | controllers from lying still"
    );
    for t in trials {
        eprintln!(
            "  {:7.1} | {:5.1} | {} | {:?} | {} | {} | {} | {} | {} | {} | {:.2} | {}",
            t.direction_deg,
            t.impulse_ns,
            f(t.lying_at),
            t.prone,
            f(t.face_down),
            f(t.all_fours),
            f(t.kneeling),
            f(t.tall_kneel),
            f(t.on_feet),
            f(t.standing),
            t.max_com,
            t.switches.join(" > ")
        );
    }
}

fn count(trials: &[Trial], f: impl Fn(&Trial) -> Option<f32>, within: f32) -> usize {
    trials
        .iter()
        .filter(|t| f(t).is_some_and(|x| x <= within))
        .count()
}

/// Prints the figures of `prone` and `supine` (run with `--nocapture`) and checks what every
/// trial must do whatever it reaches: lie still, be taken by get_up and handed on clean.
fn report(prone: &[Trial], supine: &[Trial]) {
    show("forward falls", prone);
    show("backward falls", supine);
    for (label, trials) in [("forward", prone), ("backward", supine)] {
        eprintln!(
            "{label}: lay still {} of 10, face down {}, all fours {} (within 4 s {}), kneeling {} (within 4 s {}), tall kneel {} (within 4 s {}), on feet {} (within 4 s {}), standing {} (within 4 s {})",
            trials.iter().filter(|t| t.lying_at.is_some()).count(),
            count(trials, |t| t.face_down, f32::INFINITY),
            count(trials, |t| t.all_fours, f32::INFINITY),
            count(trials, |t| t.all_fours, 4.0),
            count(trials, |t| t.kneeling, f32::INFINITY),
            count(trials, |t| t.kneeling, 4.0),
            count(trials, |t| t.tall_kneel, f32::INFINITY),
            count(trials, |t| t.tall_kneel, 4.0),
            count(trials, |t| t.on_feet, f32::INFINITY),
            count(trials, |t| t.on_feet, 4.0),
            count(trials, |t| t.standing, f32::INFINITY),
            count(trials, |t| t.standing, 4.0),
        );
    }
    for t in prone.iter().chain(supine) {
        // Every fall ends lying still and get_up takes the body, and hands it on clean.
        assert!(t.lying_at.is_some(), "{t:?}");
        assert!(t.switches.iter().any(|n| n == "get_up"), "{t:?}");
        assert_eq!(t.leftovers, 0, "{t:?}");
    }
    // The forward falls lie face down (by the pelvis), the backward ones face up; a fall
    // may roll over on landing (one backward fall of ten did after the contact rows were
    // precomputed; after the balance controller's COP split was fixed two of seed 101's
    // forward falls and two of seed 82's backward ones did: these falls are chaotic), so eight
    // of ten each way.
    assert!(prone.iter().filter(|t| t.prone == Some(true)).count() >= 8);
    assert!(supine.iter().filter(|t| t.prone == Some(false)).count() >= 8);
}

/// Ten forward and ten backward seeded falls (seeds 81 and 82, the ones the phases were
/// tuned on). The goal (standing, balance taking over, in 9 of 10 within 4 s) is
/// reached in part: of the forward falls 9 reach all fours (all within 4 s), 7 get onto
/// their feet and 6 stand (balance holding them), 7.2-9.9 s after lying still, none within
/// 4 s; of the backward falls 7 turn face down, 5 reach all fours (2 within 4 s), 3 get onto
/// their feet and 1 stands (one that landed face down, 7.4 s after lying still). Kneeling
/// (a shin or thigh touching) and the tall kneel are no longer stages of the sequence (0
/// here; before the squat rise: forward 7 and 7, backward 2 and 2). The counts move by a
/// trial or two with any change anywhere in the simulation (the falls are chaotic), so the
/// assertions are a trial or two below the measured counts.
#[test]
fn get_up_after_seeded_falls() {
    let prone = falls(81, 0.0);
    let supine = falls(82, 180.0);
    report(&prone, &supine);
    assert!(count(&prone, |t| t.all_fours, f32::INFINITY) >= 6);
    assert!(count(&prone, |t| t.on_feet, f32::INFINITY) >= 5);
    assert!(count(&prone, |t| t.standing, f32::INFINITY) >= 4);
    assert!(count(&supine, |t| t.face_down, f32::INFINITY) >= 6);
    assert!(count(&supine, |t| t.all_fours, f32::INFINITY) >= 3);
}

/// The same on seeds 101 and 102, never tuned on: what the sequence does on falls it was not
/// fitted to. Measured at this commit: forward 8 of 10 reach all fours (7 within 4 s), 6 get
/// onto their feet and 5 stand, 7.3-8.1 s after lying still; backward 9 turn face down, 8
/// reach all fours (2 within 4 s), 2 get onto their feet late in the 14 s, none stands.
/// Asserted: a trial or two below.
#[test]
fn get_up_after_untuned_seeded_falls() {
    let prone = falls(101, 0.0);
    let supine = falls(102, 180.0);
    report(&prone, &supine);
    assert!(count(&prone, |t| t.all_fours, f32::INFINITY) >= 7);
    assert!(count(&prone, |t| t.on_feet, f32::INFINITY) >= 4);
    assert!(count(&prone, |t| t.standing, f32::INFINITY) >= 3);
    assert!(count(&supine, |t| t.face_down, f32::INFINITY) >= 7);
    assert!(count(&supine, |t| t.all_fours, f32::INFINITY) >= 4);
}

/// A standing character with get_up in its set: get_up never bids, standing quietly or
/// recovering from a push balance holds, so it cannot change the push test's figures.
#[test]
fn get_up_never_bids_on_a_standing_body() {
    let registry = ControllerRegistry::with_builtins();
    let mut sim: Simulation = SceneFile::single("humanoid", &CONTROLLERS)
        .build(&registry)
        .unwrap();
    sim.run_for(1.0).unwrap();
    sim.add_push(
        0,
        Push {
            start: sim.time,
            body: "pelvis".into(),
            direction_deg: 0.0,
            impulse_ns: 15.0,
            duration: 0.2,
        },
    )
    .unwrap();
    for _ in 0..(4.0 * 60.0) as usize {
        sim.step().unwrap();
        let bids = sim.current_bids(0).unwrap();
        let get_up = bids.iter().find(|b| b.controller == "get_up").unwrap();
        assert_eq!(get_up.bid, 0.0);
        assert_eq!(sim.supervisor(0).unwrap().active_name(), "balance");
    }
}

/// The same fall twice gives the same figures to the bit.
#[test]
fn a_get_up_is_deterministic() {
    let a = format!("{:?}", trial(10.0, 70.0, 6.0));
    let b = format!("{:?}", trial(10.0, 70.0, 6.0));
    assert_eq!(a, b);
}

/// Parameters out of range and unknown ones are refused with a typed error.
#[test]
fn bad_get_up_parameters_are_refused() {
    use marionette_controllers::{ControllerError, GetUpController, GetUpParams};
    for bad in [
        GetUpParams {
            trunk_hertz: f32::NAN,
            ..Default::default()
        },
        GetUpParams {
            rest_speed: -1.0,
            ..Default::default()
        },
        GetUpParams {
            max_time_s: 0.0,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            GetUpController::new(bad),
            Err(ControllerError::InvalidConfig(_))
        ));
    }
    let registry = ControllerRegistry::with_builtins();
    let mut table = toml::Table::new();
    table.insert("trunk_hz".into(), 2.0.into());
    assert!(registry.create("get_up", &table).is_err());
    assert!(registry.create("get_up", &toml::Table::new()).is_ok());
}
