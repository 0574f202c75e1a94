//! Quiet stance of the shipped humanoid under the balance controller, and the state the
//! controllers read, checked against physics.

mod common;

use common::*;

/// 60 s of quiet stance: after the initial hand-over to balance, no switch; the COM height
/// stays within 2 cm of its start; the feet do not creep.
#[test]
fn sixty_seconds_of_quiet_stance() {
    let mut sim = humanoid(&["ragdoll", "balance"]);
    // The state is first computed by the first frame's update, before its step: the start.
    sim.step().unwrap();
    let start_height = sim.supervisor(0).unwrap().state().com.y;
    assert!(start_height > 0.9);
    sim.run_for(5.0).unwrap();
    let settled = sim.supervisor(0).unwrap().state().com;
    let mut worst_height = 0.0f32;
    let (mut worst_speed, mut worst_accel) = (0.0f32, 0.0f32);
    for _ in 0..(55.0 / sim.dt) as usize {
        sim.step().unwrap();
        let sup = sim.supervisor(0).unwrap();
        let s = sup.state();
        worst_height = worst_height.max((s.com.y - start_height).abs());
        worst_speed = worst_speed.max(s.com_velocity.length());
        worst_accel = worst_accel.max(s.com_acceleration_filtered.length());
    }
    eprintln!(
        "quiet stance: COM speed <= {worst_speed} m/s, filtered acceleration <= {worst_accel} m/s^2"
    );
    // Balance's own preconditions keep holding in its quiet stance, with room to spare: the
    // sway stays well under the bid's 0.3 m/s and 2 m/s^2.
    let limits = marionette_controllers::BalanceParams::default();
    assert!(
        worst_speed < 0.25 * limits.max_com_speed,
        "sway {worst_speed} m/s"
    );
    assert!(
        worst_accel < 0.5 * limits.max_com_acceleration,
        "sway {worst_accel} m/s^2"
    );
    let sup = sim.supervisor(0).unwrap();
    let switches = &sup.timeline().switches;
    assert_eq!(switches.len(), 1, "switches: {switches:?}");
    assert_eq!(switches[0].time, 0.0);
    assert_eq!(switches[0].winner, "balance");
    assert_eq!(sup.active_name(), "balance");
    assert!(worst_height < 0.02, "COM height moved {worst_height} m");
    // Creep: the COM (and with it the feet) may not wander. 5 mm in 55 s is 0.1 mm/s; the
    // shipped settings measure well below that.
    let drift = (sup.state().com - settled) * glam::Vec3::new(1.0, 0.0, 1.0);
    assert!(
        drift.length() < 0.005,
        "the stance drifted {} m",
        drift.length()
    );
    assert!(sup.state().capture_point_to_support_edge > 0.05);
    assert!(sup.state().com_velocity.length() < 0.02);
}

/// The state's quantities agree with Newton: in quiet stance the ground carries the weight,
/// the COM's projection and the capture point lie inside the support polygon, both feet
/// carry load, and the joints stay closed.
#[test]
fn state_in_quiet_stance_obeys_newton() {
    let mut sim = humanoid(&["ragdoll", "balance"]);
    sim.run_for(3.0).unwrap();
    // Newton over a second of quiet stance: the mean ground reaction is m (g + mean a), and
    // the mean acceleration is the change of the COM velocity over the second (~0). Each
    // frame's reaction is one substep's, so single frames scatter by the sway's acceleration
    // (up to 0.3 m/s^2, 3 % of g); the mean may not.
    let v0 = sim.supervisor(0).unwrap().state().com_velocity;
    let mut grf_sum = glam::Vec3::ZERO;
    let frames = 60;
    // The centre of pressure relative to the COM's ground projection, each frame.
    let mut cop_offsets = Vec::new();
    for _ in 0..frames {
        sim.step().unwrap();
        let sup = sim.supervisor(0).unwrap();
        let s = sup.state();
        grf_sum += s.ground_reaction_force;
        let com = glam::Vec2::new(s.com.x, s.com.z);
        cop_offsets.push(s.centre_of_pressure.unwrap() - com);
    }
    let sup = sim.supervisor(0).unwrap();
    let s = sup.state();
    let mean_a = (s.com_velocity - v0) / (frames as f32 * sim.dt);
    let expected = s.mass * (mean_a + glam::Vec3::new(0.0, 9.81, 0.0));
    let grf = grf_sum / frames as f32;
    let weight = s.mass * 9.81;
    assert!(
        (grf - expected).length() < 0.015 * weight,
        "mean ground reaction {grf} vs m (g + a) {expected}"
    );
    assert!(s.com_acceleration_filtered.length() < 0.3);
    assert!(s.feet_on_ground.iter().all(|&f| f));
    assert!(s.support.vertices.len() >= 4);
    assert!(
        s.com_to_support_edge > 0.05,
        "COM {} from the edge",
        s.com_to_support_edge
    );
    assert!(s.com_to_support_centre < 0.03);
    // omega = sqrt(g / h) with the COM about a metre up.
    assert!((s.omega - (9.81f32 / s.com_height).sqrt()).abs() < 1e-4);
    assert!((0.9..1.1).contains(&s.com_height));
    // The centre of pressure lies under the COM on average (static equilibrium). In a single
    // frame it leads the COM by (h / g) times the sway's horizontal acceleration (inverted
    // pendulum): up to 1 m / 9.81 m/s^2 * 0.3 m/s^2 = 3 cm, plus a centimetre for the contact
    // patch's resolution; the balance controller's sway moves it 1-3 cm each way.
    let mean_offset = cop_offsets.iter().sum::<glam::Vec2>() / frames as f32;
    assert!(mean_offset.length() < 0.01, "mean COP - COM {mean_offset}");
    let worst = cop_offsets.iter().map(|d| d.length()).fold(0.0, f32::max);
    assert!(worst < 0.04, "COP {worst} m from the COM in one frame");
    // Joints closed to within a few millimetres under the body's weight.
    assert!(
        s.max_joint_separation < 0.005,
        "joint error {}",
        s.max_joint_separation
    );
    // One entry per joint, angles and rates finite.
    assert_eq!(s.joints.len(), sup.character().joints.len());
    assert_eq!(s.state_vector().len(), 6 * s.joints.len());
    assert!(s.state_vector().iter().all(|x| x.is_finite()));
}

/// The COM velocity is the momentum over the mass, and its acceleration in free fall is g.
#[test]
fn com_velocity_and_acceleration_in_free_fall() {
    let mut sim = humanoid(&["ragdoll"]);
    // Lift everything 2 m so the ragdoll falls freely for a while.
    for (_, pose) in sim
        .world
        .query_mut::<(
            &marionette_physics::RigidBody,
            &mut marionette_physics::Pose,
        )>()
        .into_iter()
        .filter(|(b, _)| b.is_dynamic())
    {
        pose.position.y += 2.0;
    }
    sim.physics.detect_contacts(&mut sim.world).unwrap();
    for _ in 0..10 {
        sim.step().unwrap();
    }
    let sup = sim.supervisor(0).unwrap();
    let s = sup.state();
    assert!(s.support.is_empty());
    // Free fall for 9 frames (the state lags the step by one).
    let expected_v = -9.81 * 9.0 * sim.dt;
    assert!(
        (s.com_velocity.y - expected_v).abs() < 0.01,
        "v {}",
        s.com_velocity.y
    );
    assert!(
        (s.com_acceleration.y + 9.81).abs() < 0.05,
        "a {}",
        s.com_acceleration.y
    );
    assert!(s.ground_reaction_force.length() < 1e-3);
}
