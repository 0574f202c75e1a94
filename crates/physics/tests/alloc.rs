//! Once the world has stopped changing, a step allocates nothing: every scratch array keeps
//! its memory from step to step. A counting global allocator measures it (this test binary
//! only).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use marionette_physics::glam::{Quat, Vec3};
use marionette_physics::scenes::{self, HumanoidOptions};
use marionette_physics::{PhysicsContext, Pose, Settings};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
/// The counter is process-wide: the tests of this file take turns, or one counts what the
/// other allocates meanwhile (12 allocations once, from the memory report of the other test).
static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Three ragdolls in a heap, never sleeping (so every stage runs every step), powered joints
/// (drives), joint force reports: after they settle, 120 steps allocate nothing.
#[test]
fn a_settled_heap_steps_without_allocating() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let mut world = hecs::World::new();
    scenes::spawn_ground(&mut world);
    let options = HumanoidOptions {
        powered: Some((2.0, 1.0)),
        can_sleep: false,
        ..HumanoidOptions::default()
    };
    // Two heaps 10 m apart: two islands, solved in parallel (rayon's hand-off is covered).
    for k in 0..6 {
        let x = if k < 3 { 0.0 } else { 10.0 };
        let k = k % 3;
        let at = Pose::new(
            Vec3::new(x + 0.2 * k as f32, 0.6 + 0.5 * k as f32, 0.0),
            Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        );
        let h = scenes::spawn_capsule_humanoid(&mut world, &at, options).unwrap();
        for &j in &h.joints {
            world
                .get::<&mut marionette_physics::Joint>(j)
                .unwrap()
                .report_force_above = Some(1e6);
        }
    }
    let mut physics = PhysicsContext::new(Settings {
        sleeping: false,
        ..Settings::default()
    });
    for _ in 0..600 {
        physics.step(&mut world, 1.0 / 60.0).unwrap();
        physics.drain_events().for_each(drop);
    }
    // Serial, on the calling thread.
    physics.settings.parallel = false;
    let (n, _) = count_allocations(|| steps(&mut physics, &mut world));
    assert_eq!(
        n, 0,
        "{n} allocations in 120 serial steps of a settled world"
    );
    // In parallel, the loop running inside a rayon pool (as a game loop would: from outside,
    // each step's hand-off to the pool goes through rayon's global queue, which allocates a
    // block every 63 hand-offs).
    physics.settings.parallel = true;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let (n, groups) = pool.install(|| {
        // The pool's threads start (and allocate) in the background: let them settle first.
        steps(&mut physics, &mut world);
        count_allocations(|| steps(&mut physics, &mut world))
    });
    assert!(
        groups >= 2,
        "two heaps should make two solver groups: {groups}"
    );
    assert_eq!(
        n, 0,
        "{n} allocations in 120 parallel steps of a settled world"
    );
}

/// A world large enough for the parallel pair search and the parallel contact preparation
/// (30 ragdolls in ten heaps: over 512 proxies, over 256 manifolds) steps in a rayon pool
/// without allocating once settled, as the small heap does.
#[test]
fn a_large_settled_world_steps_in_parallel_without_allocating() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let options = HumanoidOptions {
        can_sleep: false,
        ..HumanoidOptions::default()
    };
    let scenes::Scene {
        mut world,
        context: mut physics,
        ..
    } = scenes::ragdoll_heaps(30, options);
    physics.settings.parallel = true;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let colliders = world
        .query::<&marionette_physics::Collider>()
        .iter()
        .count();
    let (n, stats) = pool.install(|| {
        for _ in 0..3 {
            steps(&mut physics, &mut world);
        }
        count_allocations(|| {
            steps(&mut physics, &mut world);
            physics.step(&mut world, 1.0 / 60.0).unwrap()
        })
    });
    assert!(
        colliders > 512 && stats.manifolds > 256,
        "the world must be large enough for the parallel paths: {colliders} colliders, {} manifolds",
        stats.manifolds
    );
    assert_eq!(
        n, 0,
        "{n} allocations in 121 parallel steps of a large settled world"
    );
}

/// The buffers stop growing once the world stops changing: the memory report's buffer bytes
/// are the same after 120 more steps of a settled heap, and the per-item figures are those of
/// the solver's arrays.
#[test]
fn buffers_stay_flat_once_settled() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let mut world = hecs::World::new();
    scenes::spawn_ground(&mut world);
    for k in 0..3 {
        let at = Pose::new(
            Vec3::new(0.2 * k as f32, 0.6 + 0.5 * k as f32, 0.0),
            Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        );
        scenes::spawn_capsule_humanoid(&mut world, &at, HumanoidOptions::default()).unwrap();
    }
    let mut physics = PhysicsContext::new(Settings {
        sleeping: false,
        ..Settings::default()
    });
    steps(&mut physics, &mut world);
    steps(&mut physics, &mut world);
    let before = physics.memory_report();
    steps(&mut physics, &mut world);
    let after = physics.memory_report();
    println!("{after:?}");
    assert_eq!(after.buffer_bytes, before.buffer_bytes, "the buffers grew");
    assert_eq!(
        (after.bodies, after.joints),
        (58, 54),
        "ground + 3 x 19 bodies, 3 x 18 joints"
    );
    // Everything the report counts per item is held at least once in the buffers.
    let items = after.bodies * after.bytes_per_body / 2
        + after.joints * after.bytes_per_joint / 2
        + after.manifolds * after.bytes_per_manifold / 2;
    assert!(
        after.buffer_bytes >= items,
        "{} < {items}",
        after.buffer_bytes
    );
}

/// 120 steps; returns the most solver groups of a step.
fn steps(physics: &mut PhysicsContext, world: &mut hecs::World) -> usize {
    let mut groups = 0;
    for _ in 0..120 {
        groups = groups.max(physics.step(world, 1.0 / 60.0).unwrap().solver_groups);
        physics.drain_events().for_each(drop);
    }
    groups
}

fn count_allocations<T>(f: impl FnOnce() -> T) -> (usize, T) {
    ALLOCATIONS.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    let out = f();
    COUNTING.store(false, Ordering::Relaxed);
    (ALLOCATIONS.load(Ordering::Relaxed), out)
}
