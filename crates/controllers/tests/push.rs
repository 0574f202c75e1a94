//! Pushes on the shipped humanoid: a small one is recovered with no switch; a large one
//! makes balance fail, the supervisor hands the body to the ragdoll in the same frame, with
//! no velocity jump, and the character falls.

mod common;

use common::*;
use marionette_controllers::{ControlContext, Push, Status};

fn push(start: f32, deg: f32, ns: f32) -> Push {
    Push {
        start,
        body: "pelvis".into(),
        direction_deg: deg,
        impulse_ns: ns,
        duration: 0.2,
    }
}

#[test]
fn small_push_is_recovered_without_a_switch() {
    for deg in [0.0, 90.0, 180.0, 270.0] {
        let mut sim = humanoid(&["ragdoll", "balance"]);
        sim.run_for(2.0).unwrap();
        sim.add_push(0, push(2.0, deg, 10.0)).unwrap();
        let mut peak_speed = 0.0f32;
        for _ in 0..(5.0 / sim.dt) as usize {
            sim.step().unwrap();
            let sup = sim.supervisor(0).unwrap();
            peak_speed = peak_speed.max(sup.state().com_velocity.length());
            assert!(sup.state().non_foot_contacts.is_empty(), "{deg} deg: fell");
        }
        let sup = sim.supervisor(0).unwrap();
        // 10 N s on 70 kg would be 0.14 m/s on a free body; the ankles start to brake
        // during the push, so the COM peaks lower, but well above quiet-stance sway
        // (below 0.005 m/s).
        assert!(
            peak_speed > 0.03,
            "{deg} deg: the push did nothing ({peak_speed} m/s)"
        );
        assert_eq!(
            sup.timeline().switches.len(),
            1,
            "{deg} deg: {:?}",
            sup.timeline().switches
        );
        assert_eq!(sup.active_name(), "balance");
        assert!(sup.state().com_velocity.length() < 0.05);
    }
}

#[test]
fn large_push_hands_over_to_the_ragdoll_in_one_frame_without_a_pop() {
    let mut sim = humanoid(&["ragdoll", "balance"]);
    sim.run_for(2.0).unwrap();
    sim.add_push(0, push(2.0, 0.0, 60.0)).unwrap();
    let mut history: Vec<Vec<glam::Vec3>> = vec![body_velocities(&sim)];
    let mut first_failed_at = None;
    let mut switch_frame = None;
    for frame in 0..(5.0 / sim.dt) as usize {
        // Ask balance itself, with the same state the supervisor will see, whether it fails.
        if first_failed_at.is_none() {
            let mut sup = std::mem::take(&mut *sim.supervisor_mut(0).unwrap());
            let (character, state, goal) = (
                sup.character().clone(),
                sup.state().clone(),
                sup.goal().clone(),
            );
            if sup.active_name() == "balance" {
                // The state as the next update will compute it.
                let mut next = state.clone();
                next.update(
                    &character,
                    &sim.world,
                    &sim.physics,
                    sim.physics.settings.gravity,
                    sim.dt,
                )
                .unwrap();
                let ctx = ControlContext::new(
                    &mut sim.world,
                    &sim.physics,
                    &character,
                    &next,
                    &goal,
                    "balance",
                );
                let balance = sup.controller("balance").unwrap();
                if balance.status(&ctx) == Status::Failed {
                    first_failed_at = Some(frame);
                }
            }
            *sim.supervisor_mut(0).unwrap() = std::mem::take(&mut sup);
        }
        let before = sim.supervisor(0).unwrap().timeline().switches.len();
        sim.step().unwrap();
        history.push(body_velocities(&sim));
        if switch_frame.is_none() && sim.supervisor(0).unwrap().timeline().switches.len() > before {
            switch_frame = Some(frame);
        }
    }
    let sup = sim.supervisor(0).unwrap();
    let switches = &sup.timeline().switches;
    assert_eq!(switches.len(), 2, "{switches:?}");
    assert_eq!(switches[1].winner, "ragdoll");
    let (failed, switched) = (first_failed_at.unwrap(), switch_frame.unwrap());
    assert!(failed > 0, "balance failed before the push");
    assert_eq!(
        switched,
        failed,
        "the switch came {} frames after the failure",
        switched - failed
    );
    // No pop: at the switch no body's velocity change exceeds twice its largest change in
    // the 5 frames before, plus 0.05 m/s. history[k] is after frame k - 1.
    let dv = |k: usize, b: usize| (history[k + 1][b] - history[k][b]).length();
    for b in 0..history[0].len() {
        let before = (switched - 5..switched)
            .map(|k| dv(k, b))
            .fold(0.0f32, f32::max);
        let at = dv(switched, b);
        assert!(
            at <= 2.0 * before + 0.05,
            "body {b}: {at} m/s at the switch, {before} before"
        );
    }
    // And the character falls like a ragdoll, not frozen.
    assert!(
        sup.state().com.y < 0.5,
        "COM still {} m high",
        sup.state().com.y
    );
    assert_eq!(sup.active_name(), "ragdoll");
    assert!(sim.is_finite());
    // The hand-over blend has ended: every joint is back to its spawned drives.
    assert!(!sup.is_blending());
    for (j, &e) in sup.character().joints.iter().enumerate() {
        let joint = sim.world.get::<&marionette_physics::Joint>(e).unwrap();
        assert_eq!(
            marionette_controllers::JointDrives::of(&joint),
            sup.character().baseline_drives[j]
        );
    }
}
