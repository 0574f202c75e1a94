//! Embedding Marionette in a game loop, with no viewer and no window: load the shipped
//! humanoid, step 10 s at 60 Hz under its supervisor, push it hard at 3 s, and print the
//! events the game receives — controller switches, the hands' contacts with the floor (as a
//! game would play a sound or count damage) — and the final state.
//!
//! `cargo run --release --example game_loop`

use marionette::controllers::{ControllerRegistry, SceneFile, SimEvent};
use marionette::physics::{Collider, PhysicsEvent, Shape};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut sim = SceneFile::single("humanoid", &["ragdoll", "balance"])
        .build(&ControllerRegistry::with_builtins())?;
    // The floor: the world's plane collider.
    let floor = sim
        .world
        .query::<(hecs::Entity, &Collider)>()
        .iter()
        .find(|(_, c)| matches!(c.shape, Shape::Plane { .. }))
        .map(|(e, _)| e)
        .ok_or("the scene has no floor")?;
    let (hands, bodies, mass) = {
        let sup = sim.supervisor(0)?;
        let ch = sup.character();
        let hands: Vec<_> = ["hand_l", "hand_r"]
            .iter()
            .filter_map(|n| ch.part(n).map(|i| (ch.bodies[i], *n)))
            .collect();
        (hands, ch.bodies.len(), ch.part_masses.iter().sum::<f32>())
    };
    println!("loaded the shipped humanoid: {bodies} bodies, {mass:.1} kg");
    // A 60 N s shove from behind at the pelvis, over 0.2 s: more than the ankles can hold.
    sim.add_push(0, "3.0:pelvis:0:60:0.2".parse()?)?;
    println!("scheduled: a 60 N s push at the pelvis from behind at t = 3.00 s");
    let hand = |e: hecs::Entity| hands.iter().find(|(h, _)| *h == e).map(|(_, n)| *n);
    for _ in 0..600 {
        sim.step()?;
        let t = sim.time;
        for event in sim.drain_events() {
            match event {
                SimEvent::Switched {
                    from,
                    to,
                    reason,
                    time,
                    ..
                } => {
                    println!("t = {time:.2} s  switch: {from} -> {to} ({reason:?})");
                }
                SimEvent::Physics(PhysicsEvent::ContactBegan {
                    entity_a,
                    entity_b,
                    impulse,
                    point,
                    ..
                }) => {
                    let other = if entity_a == floor {
                        entity_b
                    } else {
                        entity_a
                    };
                    if (entity_a == floor || entity_b == floor)
                        && let Some(name) = hand(other)
                    {
                        println!(
                            "t = {t:.2} s  {name} hits the floor at ({:.2}, {:.2}) with {impulse:.2} N s",
                            point.x, point.z
                        );
                    }
                }
                SimEvent::Physics(PhysicsEvent::ContactEnded { entity_a, entity_b }) => {
                    let other = if entity_a == floor {
                        entity_b
                    } else {
                        entity_a
                    };
                    if (entity_a == floor || entity_b == floor)
                        && let Some(name) = hand(other)
                    {
                        println!("t = {t:.2} s  {name} leaves the floor");
                    }
                }
                _ => {}
            }
        }
    }
    let sup = sim.supervisor(0)?;
    let s = sup.state();
    println!(
        "t = {:.2} s  final: {} active, COM at ({:.2}, {:.2}, {:.2}) m moving {:.3} m/s, trunk tilt {:.0} deg",
        sim.time,
        sup.active_name(),
        s.com.x,
        s.com.y,
        s.com.z,
        s.com_velocity.length(),
        s.trunk_tilt.to_degrees()
    );
    Ok(())
}
