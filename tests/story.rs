//! The story scene (`assets/scenes/story.toml`), run as it ships, with no hand-holding: one
//! humanoid with every controller (ragdoll, balance, stepping, protective fall, get-up) is
//! pushed harder and harder at the pelvis at fixed times of the scene, and the supervisor
//! alone decides who holds the body. The evidence is the supervisor's timeline and what the
//! body did between its switches:
//!
//! 1. it stands on balance (12 N s forward at 2 s and 20 N s from the left at 5 s, both
//!    within the ankles' bound, 27.5 and 25.5 N s in the push test: balance keeps the body,
//!    nothing but the feet touches the ground, the feet stay where they are);
//! 2. 32 N s from the left at 8 s, past the ankles' bound but within stepping's (36.5 N s):
//!    balance gives up, stepping takes a real step (a foot lifts and lands elsewhere) and hands
//!    back to balance, still standing, before the next push;
//! 3. 70 N s forward at 13 s, far past anything: the body goes down with the protective fall
//!    holding it, and its hands touch the ground before its chest or head;
//! 4. get-up takes the body from the ground once it lies still and gets it onto hands and
//!    knees.
//!
//! Not in the story yet: standing up again for good. The get-up controller stands up in 6
//! of 10 seeded forward falls (issue 8 is open on the rest); in this story it comes up onto
//! its feet (the head at 1.62 m, 23 s into the scene) and falls forward again before it
//! hands over to balance, so the last act checked is that get-up takes the body and lifts
//! the trunk off the ground.

use marionette::controllers::{ControllerRegistry, SceneFile, Simulation};

const SECONDS: f32 = 30.0;

/// What happened, frame by frame, reduced to what the acts are judged by.
#[derive(Debug, Default)]
struct Story {
    /// (time, previous, winner) of every switch.
    switches: Vec<(f32, String, String)>,
    /// The scene's push times (s), in order.
    pushes: Vec<f32>,
    /// When and which body other than a foot first touched the ground.
    first_non_foot_contact: Option<(f32, String)>,
    /// Largest distance a foot moved horizontally before the third push (m).
    feet_drift_before_step: f32,
    /// Largest horizontal distance a foot moved between the third and the fourth push (m).
    step_length: f32,
    /// A foot was off the ground between the third and the fourth push.
    foot_lifted: bool,
    /// First time a hand touched the ground after the fourth push.
    hands_down: Option<f32>,
    /// First time the chest, head or spine touched the ground after the fourth push.
    trunk_down: Option<f32>,
    /// After get_up took the body: the trunk off the ground with hands and knees under it.
    all_fours: Option<f32>,
    /// Highest head after get_up took the body (m).
    max_head_after_get_up: f32,
    /// The active controller at each whole second.
    active_each_second: Vec<String>,
    /// Largest COM speed in the second before each push (m/s).
    com_speed_before: Vec<f32>,
    /// Switches within any one second, at most.
    max_switches_in_1s: usize,
}

fn run() -> Story {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/story.toml");
    let scene = SceneFile::load(path).unwrap();
    let pushes: Vec<f32> = scene.characters[0].pushes.iter().map(|p| p.at).collect();
    assert_eq!(pushes.len(), 4, "the story has four pushes");
    assert!(pushes.windows(2).all(|w| w[0] < w[1]));
    let (step_push, fall_push) = (pushes[2], pushes[3]);
    let mut sim: Simulation = scene.build(&ControllerRegistry::with_builtins()).unwrap();
    let (feet, hands, trunk, head) = {
        let sup = sim.supervisor(0).unwrap();
        let c = sup.character();
        let p = |n: &str| c.require_part(n).unwrap();
        (
            [p("foot_l"), p("foot_r")],
            [p("hand_l"), p("hand_r")],
            [p("spine"), p("chest"), p("head"), p("pelvis")],
            p("head"),
        )
    };
    let mut story = Story {
        com_speed_before: vec![0.0; pushes.len()],
        pushes: pushes.clone(),
        ..Default::default()
    };
    // The state is first read in the first step.
    sim.step().unwrap();
    let feet_at_start: [glam::Vec3; 2] = {
        let sup = sim.supervisor(0).unwrap();
        let s = sup.state();
        feet.map(|f| s.body_coms[f])
    };
    // Where the feet stood just before the third push.
    let mut feet_before_step = feet_at_start;
    let mut get_up_at: Option<f32> = None;
    for frame in 1..(SECONDS * 60.0) as usize {
        sim.step().unwrap();
        let t = sim.time;
        let sup = sim.supervisor(0).unwrap();
        let s = sup.state();
        let c = sup.character();
        if frame % 60 == 59 {
            story.active_each_second.push(sup.active_name().to_owned());
            eprintln!(
                "{t:5.2} s {:16} COM {:.2} m {:.2} m/s head {:.2} contacts {:?}",
                sup.active_name(),
                s.com_height,
                s.com_velocity.length(),
                s.body_coms[head].y,
                s.non_foot_contacts
                    .iter()
                    .map(|&k| c.part_names[k].as_str())
                    .collect::<Vec<_>>()
            );
        }
        for (k, &p) in pushes.iter().enumerate() {
            if t > p - 1.0 && t <= p {
                let v = s.com_velocity.length();
                story.com_speed_before[k] = story.com_speed_before[k].max(v);
            }
        }
        if story.first_non_foot_contact.is_none()
            && let Some(&k) = s.non_foot_contacts.first()
        {
            story.first_non_foot_contact = Some((t, c.part_names[k].clone()));
        }
        let horizontal =
            |a: glam::Vec3, b: glam::Vec3| glam::Vec2::new(a.x - b.x, a.z - b.z).length();
        if t < step_push {
            for (i, &f) in feet.iter().enumerate() {
                story.feet_drift_before_step = story
                    .feet_drift_before_step
                    .max(horizontal(s.body_coms[f], feet_at_start[i]));
            }
            feet_before_step = feet.map(|f| s.body_coms[f]);
        } else if t < fall_push {
            for (i, &f) in feet.iter().enumerate() {
                story.step_length = story
                    .step_length
                    .max(horizontal(s.body_coms[f], feet_before_step[i]));
            }
            story.foot_lifted |= s.feet_on_ground.iter().any(|&on| !on);
        } else {
            if story.hands_down.is_none() && hands.iter().any(|h| s.non_foot_contacts.contains(h)) {
                story.hands_down = Some(t);
            }
            if story.trunk_down.is_none()
                && trunk[..3].iter().any(|b| s.non_foot_contacts.contains(b))
            {
                story.trunk_down = Some(t);
            }
        }
        if get_up_at.is_none() && sup.active_name() == "get_up" {
            get_up_at = Some(t);
        }
        if get_up_at.is_some() {
            story.max_head_after_get_up = story.max_head_after_get_up.max(s.body_coms[head].y);
            let trunk_free = trunk.iter().all(|k| !s.non_foot_contacts.contains(k));
            if story.all_fours.is_none()
                && trunk_free
                && s.body_coms[trunk[3]].y > 0.35
                && s.body_coms[trunk[1]].y > 0.3
            {
                story.all_fours = Some(t);
            }
        }
    }
    let sup = sim.supervisor(0).unwrap();
    story.switches = sup
        .timeline()
        .switches
        .iter()
        .map(|r| (r.time, r.previous.clone(), r.winner.clone()))
        .collect();
    story.max_switches_in_1s = sup.timeline().max_switches_in(1.0);
    story
}

/// The index of the first switch to `winner` at or after `from` seconds, if any.
fn switch_to(story: &Story, winner: &str, from: f32) -> Option<usize> {
    story
        .switches
        .iter()
        .position(|(t, _, w)| *t >= from && w == winner)
}

#[test]
fn the_story_scene_plays_out() {
    let story = run();
    eprintln!("{story:#?}");
    let timeline: Vec<String> = story
        .switches
        .iter()
        .map(|(t, a, b)| format!("{t:.2} s {a} -> {b}"))
        .collect();
    let timeline = timeline.join("\n");

    // Act 1: balance from the first frame to the third push; the two pushes it holds with
    // its ankles leave the feet where they are (a step moves a foot by 0.1 m or more; the
    // feet rock and slide by millimetres) and nothing but the feet touches the ground.
    let [_, _, step_push, fall_push] = story.pushes[..] else {
        unreachable!("four pushes, checked in run")
    };
    let second = |t: f32| t as usize;
    assert!(
        story.active_each_second[..second(step_push)]
            .iter()
            .all(|a| a == "balance"),
        "{:?}\n{timeline}",
        story.active_each_second
    );
    assert!(story.feet_drift_before_step < 0.02, "{story:?}");
    // Each push meets a quiet stance (the push test's protocol asks 0.05 m/s at the end).
    assert!(
        story.com_speed_before.iter().all(|&v| v < 0.05),
        "{story:?}"
    );

    // Act 2: the third push makes balance give up and stepping take over within a second;
    // a foot leaves the ground and lands at least 0.1 m away, and stepping hands back to
    // balance, which holds the body until the last push, with nothing but the feet touching.
    let stepped = switch_to(&story, "stepping", step_push).expect(&timeline);
    let (t, from, _) = &story.switches[stepped];
    assert!(*t < step_push + 1.0 && from == "balance", "{timeline}");
    assert!(story.foot_lifted && story.step_length > 0.1, "{story:?}");
    let back = switch_to(&story, "balance", step_push).expect(&timeline);
    assert!(
        back == stepped + 1 && story.switches[back].0 < fall_push - 1.0,
        "{timeline}"
    );
    // Still on balance over the last second before the fourth push.
    assert_eq!(story.active_each_second[second(fall_push) - 2], "balance");
    assert_eq!(story.active_each_second[second(fall_push) - 1], "balance");
    let first_contact = story
        .first_non_foot_contact
        .as_ref()
        .expect("it never fell");
    assert!(first_contact.0 > fall_push, "{first_contact:?}");

    // Act 3: the last push fells it; the protective fall holds the body as it goes down, and
    // the hands touch the ground before the chest, the spine or the head.
    let fall = switch_to(&story, "protective_fall", fall_push).expect(&timeline);
    let hands = story
        .hands_down
        .expect("the hands never touched the ground");
    let trunk = story.trunk_down.unwrap_or(f32::INFINITY);
    assert!(hands < trunk, "hands at {hands} s, trunk at {trunk} s");
    assert!(story.switches[fall].0 <= hands, "{timeline}");

    // Act 4: get-up takes the body from the protective fall once it lies still and lifts the
    // trunk onto hands and knees. How far it comes after that is chaotic: in the seeded
    // falls of `crates/controllers/tests/get_up.rs` 6 of 10 forward falls go on to stand
    // and are handed to balance; this one rises onto its feet (the head at 1.62 m) but falls
    // forward before the handover, and get_up starts again once the body lies still.
    let get_up = switch_to(&story, "get_up", fall_push).expect(&timeline);
    assert_eq!(get_up, fall + 1, "{timeline}");
    assert!(story.all_fours.is_some(), "{story:?}");
    eprintln!(
        "highest head after get_up took the body: {:.2} m",
        story.max_head_after_get_up
    );

    // The supervisor never thrashes: at most two switches in any second.
    assert!(story.max_switches_in_1s <= 2, "{timeline}");
}

/// The story twice gives the same timeline and the same measurements, to the bit.
#[test]
fn the_story_is_deterministic() {
    assert_eq!(format!("{:?}", run()), format!("{:?}", run()));
}
