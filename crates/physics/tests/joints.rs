//! Joint checks with tolerances from the physics: pendulum period, drive response, chains,
//! limits, fixed joints.

mod common;
use common::*;

use marionette_physics::glam::{Quat, Vec3};
use marionette_physics::joint::{AxisMotion, Drive, JointAxis, Spring, SwingLimit};
use marionette_physics::{Joint, PhysicsContext, Pose, Settings, Shape};
use std::f64::consts::PI;

/// A physical pendulum (a 0.05 m ball on a 1 m massless arm, 0.1 rad amplitude) swings with
/// the period of theory within 1 %: T = 2 pi sqrt(I_pivot / (m g L)) (1 + theta0^2 / 16).
#[test]
fn pendulum_period_matches_theory() {
    let mut world = hecs::World::new();
    let (l, r, m, theta0) = (1.0f32, 0.05f32, 1.0f32, 0.1f32);
    let pivot = static_body(&mut world, Vec3::new(0.0, 2.0, 0.0));
    let start = Vec3::new(l * theta0.sin(), 2.0 - l * theta0.cos(), 0.0);
    let bob = dynamic_body(
        &mut world,
        &Shape::sphere(r),
        m,
        Pose::from_translation(start),
    );
    let joint = Joint::at_world_frame(
        pivot,
        &pose(&world, pivot),
        bob,
        &pose(&world, bob),
        Vec3::new(0.0, 2.0, 0.0),
        Quat::IDENTITY,
    );
    world.spawn((joint,));
    let mut ctx = PhysicsContext::new(no_sleep());
    // Zero crossings of x from + to - and back: each half period.
    let dt = 1.0 / 60.0;
    let mut crossings = Vec::new();
    let mut prev_x = start.x as f64;
    for step in 0..(60 * 12) {
        ctx.step(&mut world, dt).unwrap();
        let x = pose(&world, bob).position.x as f64;
        if (prev_x > 0.0) != (x > 0.0) {
            // Linear interpolation of the crossing time.
            let t = (step as f64 + prev_x / (prev_x - x)) * dt as f64;
            crossings.push(t);
        }
        prev_x = x;
    }
    assert!(crossings.len() >= 10, "the pendulum swings: {crossings:?}");
    let half_periods = crossings.len() - 1;
    let measured = 2.0 * (crossings[half_periods] - crossings[0]) / half_periods as f64;
    let g = 9.81f64;
    let (l, r, theta0) = (l as f64, r as f64, theta0 as f64);
    let i_pivot = 0.4 * r * r + l * l;
    let theory = 2.0 * PI * (i_pivot / (g * l)).sqrt() * (1.0 + theta0 * theta0 / 16.0);
    let err = (measured - theory).abs() / theory;
    assert!(
        err < 0.01,
        "period {measured:.5} s vs theory {theory:.5} s ({:.3} %)",
        err * 100.0
    );
}

/// One body on a linear drive along X (other axes locked), no gravity, released 0.1 m from the
/// target. Checks the discrete recursion of the drive's own spring (to 1e-4 m) and the
/// continuous damped spring (within 2 % of the initial offset).
fn drive_response(hertz: f64, zeta: f64, substeps: u32) -> (f64, f64) {
    let mut world = hecs::World::new();
    let anchor = static_body(&mut world, Vec3::ZERO);
    let x0 = 0.1f32;
    let body = dynamic_body(
        &mut world,
        &Shape::sphere(0.1),
        2.0,
        Pose::from_translation(Vec3::new(x0, 0.0, 0.0)),
    );
    let drive = Drive {
        target_position: 0.0,
        target_velocity: 0.0,
        spring: Spring::Frequency {
            hertz: hertz as f32,
            damping_ratio: zeta as f32,
        },
        max_force: f32::INFINITY,
    };
    // Frames at each body's origin: the X offset is the drive's error.
    let joint = Joint::fixed(anchor, body, Pose::IDENTITY, Pose::IDENTITY).with_linear([
        JointAxis {
            motion: AxisMotion::Free,
            drive: Some(drive),
        },
        JointAxis::LOCKED,
        JointAxis::LOCKED,
    ]);
    world.spawn((joint,));
    let settings = Settings {
        gravity: Vec3::ZERO,
        substeps,
        sleeping: false,
        ..Settings::default()
    };
    let mut ctx = PhysicsContext::new(settings);
    let dt = 1.0f64 / 60.0;
    let h = dt / substeps as f64;
    // The drive's discrete recursion, written out independently: per substep the exact map
    // of x'' + 2 z w x' + w^2 x = 0 split over the solve and relax passes.
    let w = 2.0 * PI * hertz;
    let (b, a) = (w * w, 2.0 * zeta * w);
    let m = marionette_physics::solver::softness::oscillator_map(b, a, h);
    let (mut x, mut v) = (x0 as f64, 0.0f64);
    let (mut worst_discrete, mut worst_continuous) = (0.0f64, 0.0f64);
    for step in 1..=(3 * 60) {
        ctx.step(&mut world, dt as f32).unwrap();
        for _ in 0..substeps {
            let (nx, nv) = (m[0] * x + m[1] * v, m[2] * x + m[3] * v);
            x = nx;
            v = nv;
        }
        let sim = pose(&world, body).position.x as f64;
        worst_discrete = worst_discrete.max((sim - x).abs());
        // The continuous solution from rest at x0.
        let t = step as f64 * dt;
        let xc = if zeta < 1.0 {
            let wd = w * (1.0 - zeta * zeta).sqrt();
            x0 as f64 * (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin())
        } else if zeta == 1.0 {
            x0 as f64 * (1.0 + w * t) * (-w * t).exp()
        } else {
            let s = (zeta * zeta - 1.0).sqrt();
            let (l1, l2) = (-w * (zeta - s), -w * (zeta + s));
            x0 as f64 * (l2 * (l1 * t).exp() - l1 * (l2 * t).exp()) / (l2 - l1)
        };
        worst_continuous = worst_continuous.max((sim - xc).abs() / x0 as f64);
    }
    (worst_discrete, worst_continuous)
}

#[test]
fn drive_matches_its_recursion_and_the_continuous_spring() {
    for (hertz, zeta) in [(4.0, 0.5), (4.0, 1.0), (2.0, 0.7), (1.0, 2.0), (4.0, 0.1)] {
        let (discrete, continuous) = drive_response(hertz, zeta, 4);
        assert!(
            discrete < 1e-4,
            "{hertz} Hz, zeta {zeta}: {discrete} m from the discrete recursion"
        );
        if zeta >= 0.5 {
            assert!(
                continuous < 0.02,
                "{hertz} Hz, zeta {zeta}: {:.3} % from the continuous spring",
                continuous * 100.0
            );
        }
    }
}

/// A 20-link chain of 1 kg, 0.2 m capsule links hanging from a fixed point, released
/// `release_deg` from the vertical: the largest joint separation over seconds 4 to 8, and
/// over the whole run.
fn chain_gap(substeps: u32, heavy_end: f32, release_deg: f32) -> (f32, f32) {
    chain_gap_with(
        Settings {
            substeps,
            sleeping: false,
            ..Settings::default()
        },
        heavy_end,
        release_deg,
    )
}

fn chain_gap_with(settings: Settings, heavy_end: f32, release_deg: f32) -> (f32, f32) {
    let mut world = hecs::World::new();
    let top = Vec3::new(0.0, 10.0, 0.0);
    let anchor = static_body(&mut world, top);
    let link = 0.2f32;
    let dir = Vec3::new(
        release_deg.to_radians().sin(),
        -release_deg.to_radians().cos(),
        0.0,
    );
    let rot = Quat::from_rotation_arc(Vec3::Y, -dir);
    let mut prev = anchor;
    let mut joints = Vec::new();
    for i in 0..20 {
        let center = top + dir * link * (i as f32 + 0.5);
        let mass = if i == 19 { heavy_end } else { 1.0 };
        let e = dynamic_body(
            &mut world,
            &Shape::capsule(0.5 * link - 0.03, 0.03),
            mass,
            Pose::new(center, rot),
        );
        let joint_point = top + dir * link * i as f32;
        let j = Joint::at_world_frame(
            prev,
            &pose(&world, prev),
            e,
            &pose(&world, e),
            joint_point,
            Quat::IDENTITY,
        );
        joints.push(world.spawn((j,)));
        prev = e;
    }
    let mut ctx = PhysicsContext::new(settings);
    let mut worst_late = 0.0f32;
    let mut worst = 0.0f32;
    for step in 0..(60 * 8) {
        if let Err(e) = ctx.step(&mut world, 1.0 / 60.0) {
            let v: Vec<_> = joints.iter().map(|&j| gap(&world, j)).collect();
            panic!("step {step}: {e}; gaps {v:?}");
        }
        let g = joints.iter().map(|&j| gap(&world, j)).fold(0.0, f32::max);
        assert!(g.is_finite());
        worst = worst.max(g);
        if step >= 60 * 4 {
            worst_late = worst_late.max(g);
        }
    }
    (worst_late, worst)
}

/// The chain hangs (released 10 degrees off the vertical and swinging gently). With the
/// default joint stiffness (120 Hz, clamped to a quarter of the substep rate: 60 Hz at 4
/// substeps, 120 Hz at 8) the soft rows sag under the chain's weight by about
/// `W / (m w^2)` at the top joint (~2.7 mm at 60 Hz, a quarter of that at 120 Hz).
#[test]
fn chain_holds_together() {
    let (late4, all4) = chain_gap(4, 1.0, 10.0);
    let (late8, all8) = chain_gap(8, 1.0, 10.0);
    let (swing4, _) = chain_gap(4, 1.0, 45.0);
    let (swing8, _) = chain_gap(8, 1.0, 45.0);
    println!(
        "hanging chain gap: 4 substeps {late4:.5} m (whole run {all4:.5}), 8 substeps {late8:.5} m (whole run {all8:.5})"
    );
    println!("swinging chain (45 degrees) gap: 4 substeps {swing4:.5} m, 8 substeps {swing8:.5} m");
    assert!(late4 < 0.003, "4 substeps: {late4} m");
    assert!(late8 < 0.001, "8 substeps: {late8} m");
    // Swinging loads the joints with centripetal force too; still well under a centimetre.
    assert!(
        swing4 < 0.006 && swing8 < 0.0015,
        "swinging: {swing4} m, {swing8} m"
    );
}

/// A 100 kg weight at the end of a chain of 1 kg links: finite, and the gap does not grow.
#[test]
fn chain_with_mass_ratio_1_to_100_stays_bounded() {
    let (late, all) = chain_gap(4, 100.0, 45.0);
    println!("1:100 chain gap: late {late:.4} m, whole run {all:.4} m");
    // Bounded: no link leaves its neighbour by more than a quarter of its 0.2 m length.
    assert!(all < 0.05, "gap {all} m");
}

/// A hinge with an upper limit holds a 1 m, 10 kg bar against gravity within 1 degree.
#[test]
fn limits_hold_under_load() {
    let mut world = hecs::World::new();
    let pivot = static_body(&mut world, Vec3::new(0.0, 5.0, 0.0));
    // The bar lies along +X from the pivot; the hinge turns about Z, limited to [-0.3, 0.3] rad.
    let bar = dynamic_body(
        &mut world,
        &Shape::cuboid(Vec3::new(0.5, 0.05, 0.05)),
        10.0,
        Pose::from_translation(Vec3::new(0.5, 5.0, 0.0)),
    );
    let joint = Joint::at_world_frame(
        pivot,
        &pose(&world, pivot),
        bar,
        &pose(&world, bar),
        Vec3::new(0.0, 5.0, 0.0),
        Quat::IDENTITY,
    )
    .with_angular([
        JointAxis::LOCKED,
        JointAxis::LOCKED,
        JointAxis::limited(-0.3, 0.3),
    ]);
    let j = world.spawn((joint,));
    let mut ctx = PhysicsContext::new(no_sleep());
    let mut worst = 0.0f32;
    for step in 0..240 {
        ctx.step(&mut world, 1.0 / 60.0).unwrap();
        let q = joint_relative(&world, j);
        let (_, angle) = (
            q.to_axis_angle().0,
            marionette_physics::math::rotation_vector(q),
        );
        if step > 30 {
            worst = worst.max(angle.length() - 0.3);
        }
    }
    assert!(
        worst < 1f32.to_radians(),
        "limit exceeded by {} degrees",
        worst.to_degrees()
    );
    // And the bar came to rest on the limit (not stuck above it).
    let angle = marionette_physics::math::rotation_vector(joint_relative(&world, j));
    assert!(
        (angle.z + 0.3).abs() < 1f32.to_radians(),
        "resting angle {}",
        angle.z
    );
}

/// A swing cone limit holds a heavy bar too.
#[test]
fn cone_limit_holds_under_load() {
    let mut world = hecs::World::new();
    let pivot = static_body(&mut world, Vec3::new(0.0, 5.0, 0.0));
    let bar = dynamic_body(
        &mut world,
        &Shape::cuboid(Vec3::new(0.5, 0.05, 0.05)),
        10.0,
        Pose::from_translation(Vec3::new(0.5, 5.0, 0.0)),
    );
    let joint = Joint::at_world_frame(
        pivot,
        &pose(&world, pivot),
        bar,
        &pose(&world, bar),
        Vec3::new(0.0, 5.0, 0.0),
        Quat::IDENTITY,
    )
    .with_angular([
        JointAxis::limited(-0.2, 0.2),
        JointAxis::limited(-0.4, 0.4),
        JointAxis::limited(-0.4, 0.4),
    ])
    .with_swing_limit(SwingLimit::Cone);
    let j = world.spawn((joint,));
    let mut ctx = PhysicsContext::new(no_sleep());
    let mut worst = 0.0f32;
    for step in 0..240 {
        ctx.step(&mut world, 1.0 / 60.0).unwrap();
        let (swing, _) = marionette_physics::solver::joint::swing_twist(joint_relative(&world, j));
        let s = marionette_physics::math::rotation_vector(swing);
        if step > 30 {
            worst = worst.max(s.length() - 0.4);
        }
    }
    assert!(
        worst < 1f32.to_radians(),
        "cone exceeded by {} degrees",
        worst.to_degrees()
    );
}

/// A fully locked 6-DOF joint holds a cantilever: the bar neither drops nor turns.
#[test]
fn locked_joint_is_a_fixed_joint() {
    let mut world = hecs::World::new();
    let wall = static_body(&mut world, Vec3::new(0.0, 5.0, 0.0));
    let bar = dynamic_body(
        &mut world,
        &Shape::cuboid(Vec3::new(0.5, 0.05, 0.05)),
        5.0,
        Pose::from_translation(Vec3::new(0.5, 5.0, 0.0)),
    );
    let j = world.spawn((Joint::at_world_frame(
        wall,
        &pose(&world, wall),
        bar,
        &pose(&world, bar),
        Vec3::new(0.0, 5.0, 0.0),
        Quat::IDENTITY,
    )
    .with_angular([JointAxis::LOCKED; 3]),));
    let mut ctx = PhysicsContext::new(no_sleep());
    run(&mut ctx, &mut world, 300);
    let angle = marionette_physics::math::rotation_vector(joint_relative(&world, j)).length();
    let g = gap(&world, j);
    // Soft rows sag under load by about g / w^2 per unit of load ratio: well under 1 mm, 0.5 degree.
    assert!(g < 1e-3, "gap {g} m");
    assert!(
        angle < 0.5f32.to_radians(),
        "cantilever turned {} degrees",
        angle.to_degrees()
    );
}

/// An angular drive turns a free hinge to its target.
#[test]
fn driven_joint_reaches_its_target() {
    let mut world = hecs::World::new();
    let base = static_body(&mut world, Vec3::ZERO);
    let arm = dynamic_body(
        &mut world,
        &Shape::cuboid(Vec3::new(0.3, 0.05, 0.05)),
        2.0,
        Pose::from_translation(Vec3::new(0.3, 0.0, 0.0)),
    );
    let drive = Drive::position(1.0, 2.0, 1.0);
    let j = world.spawn((Joint::at_world_frame(
        base,
        &pose(&world, base),
        arm,
        &pose(&world, arm),
        Vec3::ZERO,
        Quat::IDENTITY,
    )
    .with_angular([
        JointAxis::LOCKED,
        JointAxis::LOCKED,
        JointAxis {
            motion: AxisMotion::Free,
            drive: Some(drive),
        },
    ]),));
    let mut ctx = PhysicsContext::new(Settings {
        gravity: Vec3::ZERO,
        sleeping: false,
        ..Settings::default()
    });
    run(&mut ctx, &mut world, 180);
    let angle = marionette_physics::math::rotation_vector(joint_relative(&world, j)).z;
    assert!(
        (angle - 1.0).abs() < 0.01,
        "angle {angle} rad, target 1 rad"
    );
}

/// The whole-orientation drive turns a free ball joint to a target rotation.
#[test]
fn orientation_drive_reaches_its_target() {
    let mut world = hecs::World::new();
    let base = static_body(&mut world, Vec3::ZERO);
    let arm = dynamic_body(
        &mut world,
        &Shape::cuboid(Vec3::new(0.3, 0.05, 0.1)),
        2.0,
        Pose::from_translation(Vec3::new(0.3, 0.0, 0.0)),
    );
    let target = Quat::from_euler(marionette_physics::glam::EulerRot::XYZ, 0.4, -0.6, 0.8);
    let drive = marionette_physics::OrientationDrive {
        target,
        target_angular_velocity: Vec3::ZERO,
        spring: Spring::Frequency {
            hertz: 2.0,
            damping_ratio: 1.0,
        },
        max_torque: f32::INFINITY,
    };
    let j = world.spawn((Joint::at_world_frame(
        base,
        &pose(&world, base),
        arm,
        &pose(&world, arm),
        Vec3::ZERO,
        Quat::IDENTITY,
    )
    .with_orientation_drive(drive),));
    let mut ctx = PhysicsContext::new(Settings {
        gravity: Vec3::ZERO,
        sleeping: false,
        ..Settings::default()
    });
    run(&mut ctx, &mut world, 240);
    let err =
        marionette_physics::math::rotation_vector(target.conjugate() * joint_relative(&world, j))
            .length();
    assert!(err < 0.01, "orientation error {err} rad");
}

/// A drive with a force cap never pushes harder than the cap: against gravity a capped drive
/// cannot hold a weight heavier than the cap.
#[test]
fn drive_respects_its_force_cap() {
    let mut world = hecs::World::new();
    let anchor = static_body(&mut world, Vec3::new(0.0, 5.0, 0.0));
    let body = dynamic_body(
        &mut world,
        &Shape::sphere(0.1),
        2.0,
        Pose::from_translation(Vec3::new(0.0, 5.0, 0.0)),
    );
    // Vertical drive capped at 10 N: less than the 19.6 N weight, so the body sinks with
    // a = (10 - 19.62) / 2 m/s^2.
    let drive = Drive {
        target_position: 0.0,
        target_velocity: 0.0,
        spring: Spring::Frequency {
            hertz: 5.0,
            damping_ratio: 1.0,
        },
        max_force: 10.0,
    };
    world.spawn((
        Joint::fixed(anchor, body, Pose::IDENTITY, Pose::IDENTITY).with_linear([
            JointAxis::LOCKED,
            JointAxis {
                motion: AxisMotion::Free,
                drive: Some(drive),
            },
            JointAxis::LOCKED,
        ]),
    ));
    let mut ctx = PhysicsContext::new(no_sleep());
    run(&mut ctx, &mut world, 60);
    let a = velocity(&world, body).linear.y / 1.0;
    let expected = (10.0 - 2.0 * 9.81) / 2.0;
    assert!(
        (a - expected).abs() < 0.05 * expected.abs(),
        "velocity after 1 s {a} m/s, expected {expected} m/s"
    );
}

/// Drives far stiffer than the substep can resolve are capped like locked rows, so a chain of
/// light and heavy links driven at 5000 N m/rad stays together instead of flying apart
/// (measured before the cap: this chain opened 4.4 m, the rigged humanoid so driven blew up
/// within a second).
#[test]
fn very_stiff_drives_on_a_mixed_chain_stay_bounded() {
    use marionette_physics::{OrientationDrive, Spring};
    let mut world = hecs::World::new();
    let anchor = static_body(&mut world, Vec3::new(0.0, 3.0, 0.0));
    let mut prev = anchor;
    let mut joints = Vec::new();
    for i in 0..8 {
        // Alternate 10 kg and 0.1 kg links, 0.2 m long, hanging down.
        let mass = if i % 2 == 0 { 10.0 } else { 0.1 };
        let y = 3.0 - 0.2 * (i as f32 + 0.5);
        let shape = Shape::capsule(0.08, 0.02);
        let b = dynamic_body(
            &mut world,
            &shape,
            mass,
            Pose::from_translation(Vec3::new(0.0, y, 0.0)),
        );
        let joint = Joint::spherical(
            prev,
            b,
            Pose::from_translation(if i == 0 {
                Vec3::ZERO
            } else {
                Vec3::new(0.0, -0.1, 0.0)
            }),
            Pose::from_translation(Vec3::new(0.0, 0.1, 0.0)),
        )
        .with_orientation_drive(OrientationDrive {
            target: marionette_physics::glam::Quat::from_rotation_z(0.3),
            target_angular_velocity: Vec3::ZERO,
            spring: Spring::Stiffness {
                stiffness: 5000.0,
                damping: 50.0,
            },
            max_torque: f32::INFINITY,
        });
        joints.push(world.spawn((joint,)));
        prev = b;
    }
    let mut ctx = PhysicsContext::new(no_sleep());
    run(&mut ctx, &mut world, 300);
    for &j in &joints {
        let g = gap(&world, j);
        // The 1:100 chain's own bound (the light links' soft rows sag under the heavy ones);
        // uncapped, the same chain opens 4.4 m.
        assert!(g < 0.05, "a joint opened {g} m");
    }
    for v in world.query_mut::<&marionette_physics::Velocity>() {
        assert!(
            v.linear.length() < 1.0 && v.angular.length() < 5.0,
            "still moving: {v:?}"
        );
    }
}
