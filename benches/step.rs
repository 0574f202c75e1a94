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

/// One supervised frame of the shipped humanoid standing, at `substeps`.
fn supervised_stance(c: &mut Criterion, substeps: u32) {
    use marionette::controllers::{ControllerRegistry, SceneFile};
    let name = format!("supervised_stance_{substeps}");
    let mut scene = SceneFile::single("humanoid", &["ragdoll", "balance"]);
    scene.physics.substeps = Some(substeps);
    let mut sim = match scene.build(&ControllerRegistry::with_builtins()) {
        Ok(sim) => sim,
        Err(e) => panic!("{name}: {e}"),
    };
    sim.physics.settings.sleeping = false;
    if let Err(e) = sim.run_for(1.0) {
        panic!("{name}: setup failed: {e}");
    }
    c.bench_function(&name, |b| {
        b.iter(|| {
            if let Err(e) = black_box(&mut sim).step() {
                panic!("{name}: step failed: {e}");
            }
        })
    });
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

criterion_main!(small, pile);
