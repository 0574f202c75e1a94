//! Side-by-side bench: Marionette against rapier3d 0.36 on the scenes of `BENCH_SCENES.md`.
//!
//! `cargo bench -p marionette-peers` builds pile160 (and the hang variant) in both engines from
//! the same data (`capsule_humanoid_parts`, `pile160_placements`, the ground box), times every
//! step of one run per engine with `Instant`, alternates the engines over the repetitions so
//! that a noisy machine penalises both alike, and prints p50 / p99, the ratio of the medians
//! (on a line that begins `ratio ours/rapier3d:`) and both engines' quality figures after the
//! last step. Options: `-- --quick`, and the `MARIONETTE_PILE_*` variables of `USAGE`.

use std::f32::consts::TAU;
use std::hint::black_box;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use marionette_peers::{
    BenchConfig, DT, Quality, QualityAccumulator, StepStats, USAGE, Variant, describe_settings,
    ours_quality,
};
use marionette_physics::glam::{Quat, Vec3};
use marionette_physics::scenes::{
    self, BENCH_FRICTION, HumanoidPart, PartLimits, PartShape, PileVariant, Scene,
};

// Named imports only: the rapier prelude shadows `Aabb`, `Ray`, `Pose` and friends.
use rapier3d::dynamics::{
    GenericJoint, IntegrationParameters, JointAxis, RevoluteJointBuilder, RigidBodyBuilder,
    RigidBodyHandle, SphericalJointBuilder,
};
use rapier3d::geometry::ColliderBuilder;
use rapier3d::math::{Pose as RPose, Rotation as RRotation, Vector as RVector};
use rapier3d::pipeline::PhysicsWorld;

// rapier3d is on glam 0.33 (through glamx), we are on 0.34: convert through arrays.
fn rv(v: Vec3) -> RVector {
    RVector::from_array(v.to_array())
}

fn rq(q: Quat) -> RRotation {
    RRotation::from_array(q.to_array())
}

fn arr(v: RVector) -> [f32; 3] {
    v.to_array()
}

/// A rapier world and its dynamic bodies.
struct RapierScene {
    world: PhysicsWorld,
    bodies: Vec<RigidBodyHandle>,
}

impl RapierScene {
    fn new(config: &BenchConfig) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = RVector::new(0.0, -9.81, 0.0);
        // In rapier the solver iterations are the substeps; internal PGS and stabilisation
        // iterations stay at their default of 1.
        world.integration_parameters = IntegrationParameters {
            dt: DT,
            num_solver_iterations: config.substeps as usize,
            // 0 turns off rapier's automatic CCD of fast bodies against fixed colliders.
            max_ccd_substeps: usize::from(config.rapier_auto_ccd),
            ..IntegrationParameters::default()
        };
        // The ground box: half-extents (100, 1, 100), top face at y = 0.
        world.insert(
            RigidBodyBuilder::fixed().translation(RVector::new(0.0, -1.0, 0.0)),
            ColliderBuilder::cuboid(100.0, 1.0, 100.0)
                .friction(BENCH_FRICTION)
                .restitution(0.0),
        );
        Self {
            world,
            bodies: Vec::new(),
        }
    }

    fn step(&mut self) {
        self.world.step();
    }

    /// Joint gaps, speeds and energy, by the same definition as `ours_quality`.
    fn quality(&self) -> Quality {
        let mut acc = QualityAccumulator::new();
        for &h in &self.bodies {
            let Some(b) = self.world.bodies.get(h) else {
                continue;
            };
            if b.is_dynamic() {
                acc.add_body(
                    arr(b.linvel()),
                    arr(b.angvel()),
                    f64::from(b.kinetic_energy()),
                );
            }
        }
        for (_, joint) in self.world.impulse_joints.iter() {
            let (Some(a), Some(b)) = (
                self.world.bodies.get(joint.body1()),
                self.world.bodies.get(joint.body2()),
            ) else {
                continue;
            };
            let anchor_a = a
                .position()
                .transform_point(joint.data.local_frame1.translation);
            let anchor_b = b
                .position()
                .transform_point(joint.data.local_frame2.translation);
            acc.add_joint_anchors(arr(anchor_a), arr(anchor_b));
        }
        acc.finish()
    }
}

/// Spawns the capsule humanoid of `parts` into `scene` with its T-pose mapped by
/// (`position`, `rotation`) about the pelvis centre, as `scenes::spawn_capsule_humanoid` does.
/// `powered`: drive every free angular axis to the T-pose, `(stiffness, damping)`.
fn rapier_humanoid(
    scene: &mut RapierScene,
    parts: &[HumanoidPart],
    position: Vec3,
    rotation: Quat,
    powered: Option<(f32, f32)>,
) -> Vec<RigidBodyHandle> {
    let pelvis_center = parts[0].center;
    let mut handles = Vec::with_capacity(parts.len());
    for part in parts {
        let center = position + rotation * (part.center - pelvis_center);
        let body = RigidBodyBuilder::dynamic()
            .pose(RPose::from_parts(rv(center), rq(rotation)))
            .can_sleep(false)
            .ccd_enabled(false);
        // Body frames are the T-pose's world axes, so the capsules lie along those axes.
        let collider = match part.shape {
            PartShape::Capsule {
                axis,
                half_height,
                radius,
            } => {
                if axis == Vec3::X {
                    ColliderBuilder::capsule_x(half_height, radius)
                } else if axis == Vec3::Y {
                    ColliderBuilder::capsule_y(half_height, radius)
                } else if axis == Vec3::Z {
                    ColliderBuilder::capsule_z(half_height, radius)
                } else {
                    // Not in the table, kept general: a Y capsule turned onto the axis.
                    ColliderBuilder::capsule_y(half_height, radius).rotation(rv(
                        Quat::from_rotation_arc(Vec3::Y, axis.normalize()).to_scaled_axis(),
                    ))
                }
            }
            PartShape::Sphere { radius } => ColliderBuilder::ball(radius),
        }
        .mass(part.mass)
        .friction(BENCH_FRICTION)
        .restitution(0.0);
        let (handle, _) = scene.world.insert(body, collider);
        handles.push(handle);
    }
    for (i, part) in parts.iter().enumerate() {
        let Some(parent) = part.parent else { continue };
        // Joint frames are aligned with the body frames (the T-pose's world axes), so only
        // the anchors differ: the T-pose anchor relative to each body's centre.
        let anchor_a = rv(part.joint_anchor - parts[parent].center);
        let anchor_b = rv(part.joint_anchor - part.center);
        let joint: GenericJoint = match part.limits {
            PartLimits::Spherical(l) => {
                let axes = [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ];
                let mut builder = SphericalJointBuilder::new()
                    .local_anchor1(anchor_a)
                    .local_anchor2(anchor_b)
                    .contacts_enabled(false);
                for (axis, limits) in axes.into_iter().zip(l) {
                    builder = builder.limits(axis, limits);
                    if let Some((stiffness, damping)) = powered {
                        builder = builder.motor_position(axis, 0.0, stiffness, damping);
                    }
                }
                builder.build().into()
            }
            PartLimits::Hinge { axis, range } => {
                let hinge_axis = [Vec3::X, Vec3::Y, Vec3::Z][axis.min(2)];
                let mut builder = RevoluteJointBuilder::new(rv(hinge_axis))
                    .local_anchor1(anchor_a)
                    .local_anchor2(anchor_b)
                    .limits(range)
                    .contacts_enabled(false);
                if let Some((stiffness, damping)) = powered {
                    builder = builder.motor_position(0.0, stiffness, damping);
                }
                builder.build().into()
            }
        };
        scene
            .world
            .insert_impulse_joint(handles[parent], handles[i], joint);
    }
    handles
}

/// pile160 in rapier3d, from the same placements as ours.
fn rapier_pile(variant: PileVariant, config: &BenchConfig) -> RapierScene {
    let mut scene = RapierScene::new(config);
    let parts = scenes::capsule_humanoid_parts();
    // The powered variant: a 4 Hz spring of damping ratio 1, as stiffness and damping of
    // rapier's acceleration-based motor.
    let omega = TAU * 4.0;
    let powered = (variant == PileVariant::Powered).then_some((omega * omega, 2.0 * omega));
    for placement in scenes::pile160_placements() {
        let handles = rapier_humanoid(
            &mut scene,
            &parts,
            placement.position,
            placement.rotation,
            powered,
        );
        scene.bodies.extend(handles);
    }
    scene
}

/// The hang variant in rapier3d: the humanoid upright with its pelvis at 1.95 m, both hands
/// pinned at their centres to fixed bodies by free spherical joints (as `scenes::hang`).
fn rapier_hang(config: &BenchConfig) -> RapierScene {
    let mut scene = RapierScene::new(config);
    let parts = scenes::capsule_humanoid_parts();
    let position = Vec3::new(0.0, 1.95, 0.0);
    let handles = rapier_humanoid(&mut scene, &parts, position, Quat::IDENTITY, None);
    for (i, part) in parts.iter().enumerate() {
        if !part.name.starts_with("hand") {
            continue;
        }
        let pin_point = position + (part.center - parts[0].center);
        let pin = scene
            .world
            .insert_body(RigidBodyBuilder::fixed().translation(rv(pin_point)));
        let joint = SphericalJointBuilder::new()
            .local_anchor1(RVector::ZERO)
            .local_anchor2(RVector::ZERO)
            .contacts_enabled(false);
        scene.world.insert_impulse_joint(pin, handles[i], joint);
    }
    scene.bodies.extend(handles);
    scene
}

/// One engine's run: its step times and the quality after the last step.
struct Run {
    stats: StepStats,
    quality: Quality,
    /// Our world's state hash after the last step (0 for rapier3d).
    hash: u64,
}

fn time_steps(
    steps: usize,
    mut step: impl FnMut() -> Result<(), String>,
) -> Result<StepStats, String> {
    let mut times = Vec::with_capacity(steps);
    for i in 0..steps {
        let start = Instant::now();
        step().map_err(|e| format!("step {i}: {e}"))?;
        times.push(start.elapsed());
    }
    Ok(StepStats::new(times))
}

/// Our run: on the calling thread (`threads` 0: `Settings::parallel` off), or in a rayon pool
/// of `threads` threads with the islands solved in parallel.
fn run_ours(variant: Variant, config: &BenchConfig, threads: usize) -> Result<Run, String> {
    if threads > 0 {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| e.to_string())?;
        return pool.install(|| run_ours_here(variant, config, true));
    }
    run_ours_here(variant, config, false)
}

fn run_ours_here(variant: Variant, config: &BenchConfig, parallel: bool) -> Result<Run, String> {
    let (mut scene, steps): (Scene, usize) = match variant {
        Variant::Limp => (
            scenes::pile160(PileVariant::Limp, config.substeps),
            config.pile_steps,
        ),
        Variant::Powered => (
            scenes::pile160(PileVariant::Powered, config.substeps),
            config.pile_steps,
        ),
        Variant::Hang => (scenes::hang(config.substeps), config.hang_steps),
    };
    scene.context.settings.parallel = parallel;
    let stats = time_steps(steps, || {
        scene.step(black_box(DT)).map_err(|e| e.to_string())
    })?;
    Ok(Run {
        stats,
        quality: ours_quality(&scene),
        hash: marionette_physics::state_hash(&scene.world),
    })
}

fn run_rapier(variant: Variant, config: &BenchConfig) -> Result<Run, String> {
    let (mut scene, steps) = match variant {
        Variant::Limp => (rapier_pile(PileVariant::Limp, config), config.pile_steps),
        Variant::Powered => (rapier_pile(PileVariant::Powered, config), config.pile_steps),
        Variant::Hang => (rapier_hang(config), config.hang_steps),
    };
    let stats = time_steps(steps, || {
        scene.step();
        Ok(())
    })?;
    Ok(Run {
        stats,
        quality: scene.quality(),
        hash: 0,
    })
}

fn scene_name(variant: Variant) -> &'static str {
    match variant {
        Variant::Limp => "pile160 L (limp)",
        Variant::Powered => "pile160 P (powered, 4 Hz, damping ratio 1)",
        Variant::Hang => "H (hang by both hands)",
    }
}

fn bench_variant(variant: Variant, config: &BenchConfig) -> Result<(), String> {
    let steps = match variant {
        Variant::Hang => config.hang_steps,
        _ => config.pile_steps,
    };
    println!();
    println!(
        "== {}: {} substeps, {} steps of {:.4} s, {} repetition(s) per engine, alternating ==",
        scene_name(variant),
        config.substeps,
        steps,
        DT,
        config.repetitions
    );
    let mut ours = Vec::new();
    let mut rapier = Vec::new();
    let mut parallel = Vec::new();
    for rep in 1..=config.repetitions {
        let o = run_ours(variant, config, 0)?;
        println!(
            "  run {rep} ours:     p50 {:8.3} ms  p99 {:8.3} ms  mean {:8.3} ms",
            o.stats.p50_ms(),
            o.stats.p99_ms(),
            o.stats.mean_ms()
        );
        ours.push(o);
        let r = run_rapier(variant, config)?;
        println!(
            "  run {rep} rapier3d: p50 {:8.3} ms  p99 {:8.3} ms  mean {:8.3} ms",
            r.stats.p50_ms(),
            r.stats.p99_ms(),
            r.stats.mean_ms()
        );
        rapier.push(r);
        if config.threads > 1 {
            let p = run_ours(variant, config, config.threads)?;
            println!(
                "  run {rep} ours, {} threads: p50 {:8.3} ms  p99 {:8.3} ms  mean {:8.3} ms",
                config.threads,
                p.stats.p50_ms(),
                p.stats.p99_ms(),
                p.stats.mean_ms()
            );
            parallel.push(p);
        }
    }
    let ours_all = StepStats::pooled(ours.iter().map(|r| &r.stats));
    let rapier_all = StepStats::pooled(rapier.iter().map(|r| &r.stats));
    // Both engines' runs are deterministic, so the last repetition stands for all of them.
    let (Some(ours_last), Some(rapier_last)) = (ours.last(), rapier.last()) else {
        return Err("no repetition ran".into());
    };
    let bodies = ours_last.quality.bodies.max(1) as f64;
    println!(
        "median ours:     {:.3} ms/step (p99 {:.3} ms, {:.2} us per body-step, {} steps)",
        ours_all.p50_ms(),
        ours_all.p99_ms(),
        ours_all.p50_ms() * 1e3 / bodies,
        ours_all.len()
    );
    let rapier_bodies = rapier_last.quality.bodies.max(1) as f64;
    println!(
        "median rapier3d: {:.3} ms/step (p99 {:.3} ms, {:.2} us per body-step, {} steps)",
        rapier_all.p50_ms(),
        rapier_all.p99_ms(),
        rapier_all.p50_ms() * 1e3 / rapier_bodies,
        rapier_all.len()
    );
    let ratio = if rapier_all.p50_ms() > 0.0 {
        ours_all.p50_ms() / rapier_all.p50_ms()
    } else {
        f64::NAN
    };
    println!(
        "ratio ours/rapier3d: {ratio:.3} ({} median step time)",
        scene_name(variant)
    );
    if !parallel.is_empty() {
        let all = StepStats::pooled(parallel.iter().map(|r| &r.stats));
        println!(
            "median ours, {} threads: {:.3} ms/step (p99 {:.3} ms)",
            config.threads,
            all.p50_ms(),
            all.p99_ms()
        );
        println!(
            "speed-up ours {} threads / 1 thread: {:.3} (median step time); ratio ours {} threads/rapier3d: {:.3}",
            config.threads,
            ours_all.p50_ms() / all.p50_ms(),
            config.threads,
            all.p50_ms() / rapier_all.p50_ms()
        );
        let same = parallel.iter().all(|r| r.hash == ours_last.hash);
        println!(
            "bit-identical to the single-threaded run: {} (state hash {:016x})",
            if same { "yes" } else { "NO" },
            ours_last.hash
        );
    }
    println!(
        "quality ours after {steps} steps:     {}",
        ours_last.quality
    );
    println!(
        "quality rapier3d after {steps} steps: {}",
        rapier_last.quality
    );
    for (name, runs) in [("ours", &ours), ("rapier3d", &rapier)] {
        if runs.windows(2).any(|w| w[0].quality != w[1].quality) {
            println!("note: {name}'s repetitions ended in different states (not deterministic)");
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    let config = match BenchConfig::from_args_and_env(&args, |k| std::env::var(k).ok()) {
        Ok(c) => c,
        Err(message) => {
            eprintln!("{message}");
            return ExitCode::FAILURE;
        }
    };
    println!(
        "marionette-peers: Marionette vs rapier3d 0.36 (single thread, sleeping off; then ours \
         on {} threads)",
        config.threads
    );
    println!(
        "our solver settings: {}",
        describe_settings(&scenes::bench_settings(config.substeps))
    );
    println!(
        "rapier3d settings: IntegrationParameters::default() with num_solver_iterations = {}, \
         internal PGS and stabilisation iterations 1, impulse joints, contacts_enabled(false), \
         can_sleep(false), {}",
        config.substeps,
        if config.rapier_auto_ccd {
            "automatic CCD against fixed colliders on (max_ccd_substeps = 1, rapier's default)"
        } else {
            "no CCD (max_ccd_substeps = 0)"
        }
    );
    let started = Instant::now();
    for &variant in &config.variants {
        if let Err(e) = bench_variant(variant, &config) {
            eprintln!("{}: {e}", scene_name(variant));
            return ExitCode::FAILURE;
        }
    }
    println!();
    println!("total {:.1} s", Duration::as_secs_f64(&started.elapsed()));
    ExitCode::SUCCESS
}
