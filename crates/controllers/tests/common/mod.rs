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
