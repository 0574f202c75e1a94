//! The soak: a long headless run of characters pushed at random, falling and being stood up
//! again, that checks after every frame that the world stays finite and no body leaves (with
//! the physics step checks on, in release builds too: no body at the solver's speed bounds,
//! nothing zeroed by the solver), and tracks the physics buffers. This module owns
//! [`SoakOptions`], [`SoakReport`] and [`run_soak`]; `marionette soak` runs it for an hour,
//! `cargo test` for a minute.
//!
//! Every few seconds (uniformly `push_every_s` to 5/3 of it) one character, chosen by a seeded
//! sequence, is pushed at the pelvis for 0.2 s in a random direction with a random impulse;
//! a character that has lain still on the ragdoll for a second is placed standing at its spawn
//! point (its bind pose on the floor: the get-up controller stands in about half of the seeded
//! forward falls and none within 4 s, so the soak does not rely on it; its default set leaves
//! it out).

use glam::Vec2;
use serde::Serialize;

use crate::error::ControllerError;
use crate::registry::ControllerRegistry;
use crate::scene::SceneFile;
use crate::sim::Push;

/// How a soak runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SoakOptions {
    /// Simulated time (s).
    pub seconds: f32,
    /// Characters, on a 2 m grid.
    pub characters: usize,
    /// Their controllers (the first is the default).
    pub controllers: Vec<String>,
    /// Least time between pushes (s).
    pub push_every_s: f32,
    /// Impulses are uniform in this range (N s).
    pub impulse_ns: (f32, f32),
    /// Seed of the pushes.
    pub seed: u64,
    /// No body may go farther than this from its character's spawn point (m).
    pub max_distance_m: f32,
}

impl Default for SoakOptions {
    fn default() -> Self {
        SoakOptions {
            seconds: 60.0,
            characters: 1,
            controllers: ["ragdoll", "balance", "protective_fall"]
                .map(String::from)
                .into(),
            push_every_s: 3.0,
            impulse_ns: (10.0, 80.0),
            seed: 42,
            max_distance_m: 20.0,
        }
    }
}

/// What a soak saw.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SoakReport {
    /// Frames run.
    pub frames: u64,
    /// Pushes given.
    pub pushes: usize,
    /// Falls the protective-fall controller took (switches to it).
    pub protected_falls: usize,
    /// Times a character was stood up again.
    pub stand_ups: usize,
    /// Stand-ups after which the balance controller held the character within a second (the
    /// others fell again at once: balance was often still cooling down after failing at the
    /// pushes before, so the ragdoll held the body).
    pub stand_ups_balanced: usize,
    /// Physics buffers after the first frame and at the end (bytes).
    pub buffer_bytes: (usize, usize),
    /// Most contact manifolds held at once.
    pub peak_manifolds: usize,
    /// Bytes per manifold in the solver's arrays.
    pub bytes_per_manifold: usize,
}

/// splitmix64: a seeded sequence in [0, 1).
fn next(state: &mut u64) -> f32 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
}

/// Runs a soak of the shipped humanoid. `progress` is called once per simulated second
/// with the time. Errors (the soak's failures): a non-finite world, a body beyond
/// `max_distance_m`, or an error of the simulation itself; each says when and which.
///
/// ```no_run
/// use marionette_controllers::soak::{SoakOptions, run_soak};
///
/// let report = run_soak(&SoakOptions { seconds: 10.0, ..Default::default() }, |_| {}).unwrap();
/// assert!(report.pushes >= 2);
/// ```
pub fn run_soak(
    options: &SoakOptions,
    mut progress: impl FnMut(f32),
) -> Result<SoakReport, ControllerError> {
    if !(options.seconds.is_finite() && options.seconds > 0.0)
        || options.characters == 0
        || !(options.push_every_s.is_finite() && options.push_every_s > 0.0)
        || !(options.impulse_ns.0.is_finite() && options.impulse_ns.1 >= options.impulse_ns.0)
    {
        return Err(ControllerError::config(format!(
            "soak options out of range: {options:?}"
        )));
    }
    let registry = ControllerRegistry::with_builtins();
    let names: Vec<&str> = options.controllers.iter().map(String::as_str).collect();
    let mut scene = SceneFile::single("humanoid", &names);
    let side = (options.characters as f32).sqrt().ceil() as usize;
    let template = scene.characters[0].clone();
    scene.characters = (0..options.characters)
        .map(|k| {
            let mut c = template.clone();
            c.name = Some(format!("character{k}"));
            c.position = [2.0 * (k % side) as f32, 2.0 * (k / side) as f32];
            c
        })
        .collect();
    let spawn: Vec<Vec2> = scene
        .characters
        .iter()
        .map(|c| Vec2::from_array(c.position))
        .collect();
    let (mut sim, models) = scene.build_with_models(&registry)?;
    // The step checks run in every build here: a soak is where a rare blow-up shows.
    sim.physics.settings.checks.enabled = true;
    let (model, settings) = &models[0];
    let clip = model
        .animations
        .first()
        .map(|a| a.name.clone())
        .ok_or_else(|| ControllerError::config("the humanoid has no clip to stand up in"))?;
    let mut seed = options.seed;
    let mut next_push = 2.0f32;
    let mut lying_since: Vec<Option<f32>> = vec![None; options.characters];
    let mut stood_at: Vec<Option<f32>> = vec![None; options.characters];
    let mut report = SoakReport::default();
    let frames = (options.seconds / sim.dt).round() as u64;
    for frame in 0..frames {
        if sim.time >= next_push {
            let who = ((next(&mut seed) * options.characters as f32) as usize)
                .min(options.characters - 1);
            let (lo, hi) = options.impulse_ns;
            let push = Push {
                start: sim.time,
                body: "pelvis".into(),
                direction_deg: 360.0 * next(&mut seed),
                impulse_ns: lo + (hi - lo) * next(&mut seed),
                duration: 0.2,
            };
            sim.add_push(who, push)?;
            report.pushes += 1;
            next_push = sim.time + options.push_every_s * (1.0 + next(&mut seed) * 2.0 / 3.0);
        }
        sim.step()?;
        if !sim.is_finite() {
            return Err(ControllerError::config(format!(
                "soak: the world is not finite at frame {frame} ({} s)",
                sim.time
            )));
        }
        for i in 0..options.characters {
            let (down, character) = {
                let sup = sim.supervisor(i)?;
                let s = sup.state();
                for (k, p) in s.body_poses.iter().enumerate() {
                    let away = Vec2::new(p.position.x, p.position.z).distance(spawn[i]);
                    if away > options.max_distance_m || p.position.y < -0.5 {
                        return Err(ControllerError::config(format!(
                            "soak: body {k} ('{}') of character {i} escaped to {} at {} s",
                            sup.character().part_names[k],
                            p.position,
                            sim.time
                        )));
                    }
                }
                if let Some(t) = stood_at[i] {
                    if sup.active_name() == "balance" {
                        report.stand_ups_balanced += 1;
                        stood_at[i] = None;
                    } else if sim.time - t > 1.0 {
                        stood_at[i] = None;
                    }
                }
                let down = sup.active_name() == "ragdoll"
                    && !s.non_foot_contacts.is_empty()
                    && s.com_velocity.length() < 0.2;
                (down, down.then(|| sup.character().clone()))
            };
            match (character, lying_since[i]) {
                (Some(_), None) => lying_since[i] = Some(sim.time),
                (Some(c), Some(t)) if sim.time - t > 1.0 => {
                    c.place_in_animation(
                        &mut sim.world,
                        &mut sim.physics,
                        settings,
                        model,
                        (&clip, 0.0),
                        0.0,
                    )?;
                    // Back to its spawn point: fall after fall would otherwise walk it off
                    // by a random walk of a metre or two per fall.
                    let root = sim
                        .world
                        .get::<&marionette_physics::Pose>(c.bodies[0])
                        .map(|p| Vec2::new(p.position.x, p.position.z))
                        .map_err(|_| ControllerError::MissingEntity(c.part_names[0].clone()))?;
                    let shift = spawn[i] - root;
                    for &e in &c.bodies {
                        if let Ok(mut p) = sim.world.get::<&mut marionette_physics::Pose>(e) {
                            p.position += glam::Vec3::new(shift.x, 0.0, shift.y);
                        }
                    }
                    sim.physics.detect_contacts(&mut sim.world)?;
                    lying_since[i] = None;
                    stood_at[i] = Some(sim.time);
                    report.stand_ups += 1;
                }
                _ if !down => lying_since[i] = None,
                _ => {}
            }
        }
        let m = sim.physics.memory_report();
        if frame == 0 {
            report.buffer_bytes.0 = m.buffer_bytes;
        }
        report.peak_manifolds = report.peak_manifolds.max(m.manifolds);
        report.bytes_per_manifold = m.bytes_per_manifold;
        report.buffer_bytes.1 = m.buffer_bytes;
        report.frames = frame + 1;
        if (frame + 1) % 60 == 0 {
            progress(sim.time);
        }
    }
    for i in 0..options.characters {
        report.protected_falls += sim
            .supervisor(i)?
            .timeline()
            .switches
            .iter()
            .filter(|r| r.winner == "protective_fall")
            .count();
    }
    Ok(report)
}
