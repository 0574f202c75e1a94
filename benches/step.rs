//! Criterion benches of one physics step (`cargo bench -p marionette`).
//!
//! Each bench builds its scene from `marionette::physics::scenes` (the scenes the tests and the
//! peer comparison use), steps it in the setup until it is in the state of interest, then times
//! single steps of 1/60 s:
//!
//! - `humanoid_rest`: the 19-body capsule humanoid lying settled on the ground box;
//! - `box_stack_10`: a settled stack of ten 1 m boxes;
//! - `supervised_stance_4` / `supervised_stance_12`: one frame of the shipped humanoid in quiet
//!   stance (supervisor + balance + physics step) at 4 and at 12 substeps (the character
//!   settings), after 1 s of settling, side by side;
//!   Every 120 frames the simulation is restored to its state after the settling second (the
//!   restore is not timed), so every sample is of a standing, balancing character; the
//!   physics runs on the calling thread (`Settings::parallel` off).
//! - `crowd/N` (N = 50, 100, 200, 500, 1000): one frame of N shipped humanoids standing and
//!   balancing on a 2 m grid at the character settings (12 substeps), islands solved in
//!   parallel on the global rayon pool; `crowd_serial/500` the same on one thread. Restored
//!   every 60 frames like the stance; each character is pushed once in every such second, at
//!   a seeded random time and in a random direction, at the pelvis with 15 N s over 0.2 s
//!   (below balance's weakest direction, 21.5 N s: every character recovers with its ankles).
//!   The pushes belong to the snapshot, so every second timed holds all of them.
//!   `crowd_8_substeps/500`: the 500 at 8 substeps, the cheaper setting a crowd can use.
//! - `pile160_step`: pile160 L at 4 substeps after 100 steps, while the ragdolls are landing.
//!   Criterion times consecutive steps, so the samples span roughly steps 100 to 400 of the
//!   pile; `cargo bench -p marionette-peers` times the whole 500-step run step by step.
//!
//! Sleeping is turned off in every scene: a sleeping island would skip the solver, and these
//! benches measure the solver's work.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use marionette::physics::scenes::{self, PileVariant, Scene};

const DT: f32 = 1.0 / 60.0;

/// Steps `scene` `steps` times; a failing step is a broken bench, so it stops the run.
fn advance(scene: &mut Scene, steps: usize, what: &str) {
    for i in 0..steps {
        if let Err(e) = scene.step(DT) {
            panic!("{what}: setup step {i} failed: {e}");
        }
    }
}

/// Times one step of `scene` per iteration.
fn bench_steps(c: &mut Criterion, name: &str, scene: &mut Scene) {
    c.bench_function(name, |b| {
        b.iter(|| {
            if let Err(e) = scene.step(black_box(DT)) {
                panic!("{name}: step failed: {e}");
            }
        })
    });
}

fn humanoid_rest(c: &mut Criterion) {
    // Dropped from 0 m (standing on the ground) it collapses and settles within ~5 s.
    let mut scene = scenes::capsule_humanoid_drop(0.0);
    scene.context.settings.sleeping = false;
    advance(&mut scene, 300, "humanoid_rest");
    bench_steps(c, "humanoid_rest", &mut scene);
}

fn box_stack_10(c: &mut Criterion) {
    let mut scene = scenes::box_stack(10, 0.5);
    scene.context.settings.sleeping = false;
    // One second lets the 1 mm spawn gaps close and the contacts warm up.
    advance(&mut scene, 60, "box_stack_10");
    bench_steps(c, "box_stack_10", &mut scene);
}

/// The impulse of the crowd's pushes (N s): within what balance holds in every direction.
const CROWD_PUSH_NS: f32 = 15.0;

/// splitmix64 in [0, 1): seeded push times and directions.
fn unit(state: &mut u64) -> f32 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

/// Builds `count` shipped humanoids on a 2 m grid under ragdoll + balance at `substeps`, lets
/// them settle for 1 s and returns the simulation with its snapshot; with `pushed`, each
/// character has one push scheduled in the second after the snapshot (see the module docs).
fn standing_crowd(
    count: usize,
    substeps: u32,
    parallel: bool,
    pushed: bool,
    name: &str,
) -> (
    marionette::controllers::Simulation,
    marionette::controllers::SimulationSnapshot,
) {
    use marionette::controllers::{ControllerRegistry, SceneFile};
    let mut scene = SceneFile::single("humanoid", &["ragdoll", "balance"]);
    scene.physics.substeps = Some(substeps);
    let side = (count as f32).sqrt().ceil() as usize;
    let template = scene.characters[0].clone();
    scene.characters = (0..count)
        .map(|k| {
            let mut c = template.clone();
            c.name = Some(format!("c{k}"));
            c.position = [2.0 * (k % side) as f32, 2.0 * (k / side) as f32];
            c
        })
        .collect();
    let mut sim = match scene.build(&ControllerRegistry::with_builtins()) {
        Ok(sim) => sim,
        Err(e) => panic!("{name}: {e}"),
    };
    sim.physics.settings.sleeping = false;
    sim.physics.settings.parallel = parallel;
    if let Err(e) = sim.run_for(1.0) {
        panic!("{name}: setup failed: {e}");
    }
    if pushed {
        let mut seed = 0x5eed_u64 ^ count as u64;
        let t0 = sim.time;
        for k in 0..count {
            // Over by the end of the timed second: starts in [0.05, 0.75) s.
            let push = marionette::controllers::Push {
                start: t0 + 0.05 + 0.7 * unit(&mut seed),
                body: "pelvis".into(),
                direction_deg: 360.0 * unit(&mut seed),
                impulse_ns: CROWD_PUSH_NS,
                duration: 0.2,
            };
            if let Err(e) = sim.add_push(k, push) {
                panic!("{name}: push failed: {e}");
            }
        }
    }
    let snapshot = match sim.snapshot() {
        Ok(s) => s,
        Err(e) => panic!("{name}: snapshot failed: {e}"),
    };
    (sim, snapshot)
}

/// Times frames of `sim`, restoring `snapshot` (untimed) every `period` frames.
fn bench_frames(
    b: &mut criterion::Bencher<'_>,
    sim: &mut marionette::controllers::Simulation,
    snapshot: &marionette::controllers::SimulationSnapshot,
    period: u64,
    name: &str,
) {
    let mut frame = 0u64;
    b.iter_custom(|iters| {
        let mut total = Duration::ZERO;
        for _ in 0..iters {
            if frame.is_multiple_of(period)
                && let Err(e) = sim.restore(snapshot)
            {
                panic!("{name}: restore failed: {e}");
            }
            frame += 1;
            let start = std::time::Instant::now();
            if let Err(e) = black_box(&mut *sim).step() {
                panic!("{name}: step failed: {e}");
            }
            total += start.elapsed();
        }
        total
    });
}

/// One supervised frame of the shipped humanoid standing, at `substeps`.
fn supervised_stance(c: &mut Criterion, substeps: u32) {
    let name = format!("supervised_stance_{substeps}");
    let (mut sim, snapshot) = standing_crowd(1, substeps, false, false, &name);
    c.bench_function(&name, |b| bench_frames(b, &mut sim, &snapshot, 120, &name));
}

fn crowd(c: &mut Criterion) {
    let mut group = c.benchmark_group("crowd");
    for count in [50usize, 100, 200, 500, 1000] {
        let name = format!("crowd/{count}");
        let (mut sim, snapshot) = standing_crowd(count, 12, true, true, &name);
        group.bench_function(count.to_string(), |b| {
            bench_frames(b, &mut sim, &snapshot, 60, &name)
        });
    }
    group.finish();
    // The cheaper setting a quiet crowd can use (measured: quiet stance as still as at 12
    // substeps, the push test 0-3.5 N s lower per direction; ARCHITECTURE.md).
    let mut group = c.benchmark_group("crowd_8_substeps");
    let (mut sim, snapshot) = standing_crowd(500, 8, true, true, "crowd_8_substeps/500");
    group.bench_function("500", |b| {
        bench_frames(b, &mut sim, &snapshot, 60, "crowd_8_substeps/500")
    });
    group.finish();
    let mut group = c.benchmark_group("crowd_serial");
    let (mut sim, snapshot) = standing_crowd(500, 12, false, true, "crowd_serial/500");
    group.bench_function("500", |b| {
        bench_frames(b, &mut sim, &snapshot, 60, "crowd_serial/500")
    });
    group.finish();
}

fn supervised_stance_4(c: &mut Criterion) {
    supervised_stance(c, 4);
}

fn supervised_stance_12(c: &mut Criterion) {
    supervised_stance(c, 12);
}

fn pile160_step(c: &mut Criterion) {
    let mut scene = scenes::pile160(PileVariant::Limp, 4);
    advance(&mut scene, 100, "pile160_step");
    bench_steps(c, "pile160_step", &mut scene);
}

criterion_group!(
    name = small;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = humanoid_rest, box_stack_10, supervised_stance_4, supervised_stance_12
);

// About 20 ms a step: few samples and a short window keep `cargo bench` to seconds, not minutes.
criterion_group!(
    name = pile;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    targets = pile160_step
);

// Up to half a second a frame (1000 characters): the fewest samples criterion takes.
criterion_group!(
    name = crowds;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    targets = crowd
);

criterion_main!(small, pile, crowds);
