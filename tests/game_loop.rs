//! What `examples/game_loop.rs` shows, checked: a supervised humanoid pushed hard at 3 s
//! switches from balance to the ragdoll, its hands reach the floor (contact events with a
//! positive impulse), and the whole event log is the same in every run.

use marionette::controllers::{ControllerRegistry, SceneFile, SimEvent};
use marionette::physics::{Collider, PhysicsEvent, Shape};

fn run() -> Vec<String> {
    let mut sim = SceneFile::single("humanoid", &["ragdoll", "balance"])
        .build(&ControllerRegistry::with_builtins())
        .unwrap();
    let floor = sim
        .world
        .query::<(hecs::Entity, &Collider)>()
        .iter()
        .find(|(_, c)| matches!(c.shape, Shape::Plane { .. }))
        .map(|(e, _)| e)
        .unwrap();
    let hands: Vec<hecs::Entity> = {
        let sup = sim.supervisor(0).unwrap();
        let ch = sup.character();
        ["hand_l", "hand_r"]
            .iter()
            .map(|n| ch.bodies[ch.require_part(n).unwrap()])
            .collect()
    };
    sim.add_push(0, "3.0:pelvis:0:60:0.2".parse().unwrap())
        .unwrap();
    let mut log = Vec::new();
    let mut hand_hits = 0;
    for _ in 0..360 {
        sim.step().unwrap();
        let t = sim.time;
        for e in sim.drain_events() {
            if let SimEvent::Physics(PhysicsEvent::ContactBegan {
                entity_a,
                entity_b,
                impulse,
                ..
            }) = &e
                && (*entity_a == floor || *entity_b == floor)
                && (hands.contains(entity_a) || hands.contains(entity_b))
            {
                assert!(*impulse > 0.0);
                hand_hits += 1;
            }
            log.push(format!("{t:.4} {e:?}"));
        }
    }
    assert!(hand_hits >= 1, "the hands never reached the floor");
    log
}

#[test]
fn the_game_loop_sees_the_switch_and_the_hands_and_repeats_itself() {
    let a = run();
    let switches: Vec<&String> = a.iter().filter(|l| l.contains("Switched")).collect();
    assert_eq!(switches.len(), 2, "{switches:?}");
    assert!(switches[0].contains("from: \"ragdoll\", to: \"balance\""));
    assert!(switches[1].contains("from: \"balance\", to: \"ragdoll\""));
    assert_eq!(a, run(), "the event log differs between two runs");
}
