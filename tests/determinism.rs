//! Determinism of the whole pipeline (model loading, rig, supervisors, controllers, physics):
//! the same scene gives bit-identical states run after run, serial or in parallel on any
//! number of threads, and the state after 2.5 s matches a recorded hash, so that a change
//! that alters the motion cannot pass unnoticed. (The viewer's side — a session drawn in a
//! window evolves as a plain simulation does — is `crates/viewer/tests/session.rs`.)

use marionette::controllers::{ControllerRegistry, Push, SceneFile, Simulation};
use marionette::physics::state_hash;

/// The hash of the state after the run below, recorded on x86_64 Linux (glibc's libm: the
/// solver's sines, cosines and square roots come from the platform, so another platform may
/// differ in the last bits and only checks run-to-run and thread-count equality).
const EXPECTED: u64 = 0x1f96_8259_c6ed_df5c;

/// Two characters of the shipped humanoid with every built-in standing and falling
/// controller; one is pushed hard enough to fall, the other lightly.
fn scene() -> Simulation {
    let mut scene = SceneFile::single("humanoid", &["ragdoll", "balance", "protective_fall"]);
    let mut second = scene.characters[0].clone();
    second.name = Some("second".into());
    second.position = [2.0, 0.5];
    second.facing_deg = 60.0;
    scene.characters.push(second);
    let mut sim = scene.build(&ControllerRegistry::with_builtins()).unwrap();
    for (character, start, direction_deg, impulse_ns) in
        [(0, 0.5, 20.0, 70.0), (1, 0.8, 200.0, 15.0)]
    {
        sim.add_push(
            character,
            Push {
                start,
                body: "pelvis".into(),
                direction_deg,
                impulse_ns,
                duration: 0.2,
            },
        )
        .unwrap();
    }
    sim
}

/// Runs the scene for 2.5 s, serial or parallel, inside a pool of `threads`; the state hash
/// after every 0.5 s.
fn run(parallel: bool, threads: usize) -> Vec<u64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = scene();
        sim.physics.settings.parallel = parallel;
        (0..5)
            .map(|_| {
                sim.run_for(0.5).unwrap();
                state_hash(&sim.world)
            })
            .collect()
    })
}

#[test]
fn the_pipeline_is_bit_identical_across_runs_threads_and_platform_runs() {
    let serial = run(false, 1);
    assert_eq!(serial, run(false, 1), "two serial runs differ");
    for threads in [1, 2, 4] {
        assert_eq!(
            run(true, threads),
            serial,
            "the parallel run on {threads} threads differs from the serial one"
        );
    }
    let last = *serial.last().unwrap();
    println!("state hash after 2.5 s: {last:#018x}");
    if cfg!(all(target_arch = "x86_64", target_os = "linux")) {
        assert_eq!(
            last, EXPECTED,
            "the simulated motion changed: the state after 2.5 s hashes to {last:#018x}, \
             recorded {EXPECTED:#018x}. If the change is meant (a solver, controller, rig or \
             asset change that alters the motion), set EXPECTED in tests/determinism.rs to \
             {last:#018x} and say so in the commit message; if not, something became \
             non-deterministic or changed behaviour by accident."
        );
    }
}
