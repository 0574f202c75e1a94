//! Helpers shared by the controllers' integration tests.
#![allow(dead_code)]

use marionette_controllers::{ControllerRegistry, SceneFile, Simulation};

/// The shipped humanoid standing on a floor with `controllers` (the first is the default).
pub fn humanoid(controllers: &[&str]) -> Simulation {
    SceneFile::single("humanoid", controllers)
        .build(&ControllerRegistry::with_builtins())
        .unwrap()
}

/// Linear velocities of every body of character 0.
pub fn body_velocities(sim: &Simulation) -> Vec<glam::Vec3> {
    let sup = sim.supervisor(0).unwrap();
    sup.character()
        .bodies
        .iter()
        .map(|&e| {
            sim.world
                .get::<&marionette_physics::Velocity>(e)
                .unwrap()
                .linear
        })
        .collect()
}

/// splitmix64: a seeded sequence, so that a deterministic simulation still sees varied falls.
pub struct Seeds(pub u64);

impl Seeds {
    /// Uniform in [0, 1).
    pub fn next_unit(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Uniform in [-1, 1).
    pub fn next_signed(&mut self) -> f32 {
        2.0 * self.next_unit() - 1.0
    }
}

/// The shipped humanoid with `controllers`, standing for a second, then pushed at the pelvis
/// for 0.2 s with `impulse_ns` towards `direction_deg`: the simulation at the push's start.
pub fn pushed_humanoid(controllers: &[&str], direction_deg: f32, impulse_ns: f32) -> Simulation {
    let mut sim = humanoid(controllers);
    sim.run_for(1.0).unwrap();
    let start = sim.time;
    sim.add_push(
        0,
        marionette_controllers::Push {
            start,
            body: "pelvis".into(),
            direction_deg,
            impulse_ns,
            duration: 0.2,
        },
    )
    .unwrap();
    sim
}
