//! The protective-fall controller on the shipped humanoid: in seeded forward falls (a push at
//! the pelvis beyond what the ankles hold, its direction within +-30 degrees of straight ahead
//! and its impulse within +-20 %), the hands meet the ground before the chest.

use marionette_controllers::ControllerRegistry;

mod common;
use common::Seeds;

/// What touched the ground first in one fall.
#[derive(Debug)]
struct Fall {
    direction_deg: f32,
    impulse_ns: f32,
    /// First time a hand touched the ground (s after the push).
    hands: Option<f32>,
    /// First time the chest (or the head) touched it.
    chest: Option<f32>,
    /// Whether the protective controller held the body at some point.
    protected: bool,
    /// The head's speed when it first touched the ground (m/s), if it did.
    head_impact: Option<f32>,
}

fn fall(controllers: &[&str], direction_deg: f32, impulse_ns: f32) -> Fall {
    let mut sim = common::pushed_humanoid(controllers, direction_deg, impulse_ns);
    let t0 = sim.time;
    let (hands, chest) = {
        let sup = sim.supervisor(0).unwrap();
        let c = sup.character();
        let part = |n: &str| c.part(n).unwrap();
        (
            [part("hand_l"), part("hand_r")],
            [part("chest"), part("head")],
        )
    };
    let mut out = Fall {
        direction_deg,
        impulse_ns,
        hands: None,
        chest: None,
        protected: false,
        head_impact: None,
    };
    let head = chest[1];
    let mut head_speed = 0.0;
    for _ in 0..(4.0 * 60.0) as usize {
        sim.step().unwrap();
        let sup = sim.supervisor(0).unwrap();
        let t = sim.time - t0;
        let touching = &sup.state().non_foot_contacts;
        if out.hands.is_none() && hands.iter().any(|h| touching.contains(h)) {
            out.hands = Some(t);
        }
        if out.chest.is_none() && chest.iter().any(|h| touching.contains(h)) {
            out.chest = Some(t);
        }
        out.protected |= sup.active_name() == "protective_fall";
        if out.head_impact.is_none() && touching.contains(&head) {
            // The speed it arrived with: the frame before the contact stopped it.
            out.head_impact = Some(head_speed);
        }
        head_speed = sup.state().body_velocities[head].linear.length();
    }
    out
}

/// The hands land first when they touch at least this long before the chest (s): three
/// frames. Limp arms hang by the body and meet the ground with the chest, within a frame or
/// two of it, which is not the arms taking the fall.
const HANDS_LEAD: f32 = 0.05;

fn hands_first(f: &Fall) -> bool {
    match (f.hands, f.chest) {
        (Some(h), Some(c)) => h + HANDS_LEAD <= c,
        (Some(_), None) => true,
        _ => false,
    }
}

fn trials(controllers: &[&str]) -> Vec<Fall> {
    let mut seeds = Seeds(8);
    (0..10)
        .map(|_| {
            let direction = 30.0 * seeds.next_signed();
            let impulse = 70.0 * (1.0 + 0.2 * seeds.next_signed());
            fall(controllers, direction, impulse)
        })
        .collect()
}

/// A head arriving slower than this has been caught: less than 40 % of the free-fall speed
/// from its standing height (sqrt(2 g 1.6 m) = 5.6 m/s).
const CAUGHT_HEAD_SPEED: f32 = 2.0;

fn head_caught(f: &Fall) -> bool {
    f.head_impact.is_none_or(|v| v < CAUGHT_HEAD_SPEED)
}

/// Ten seeded forward falls with and without the controller: with it the hands land first
/// in at least 7 (the figure) and the head is caught in at least 7; without it the
/// hands and the chest land together and the head whips into the ground faster than any
/// protected head arrives (measured: hands at most a frame ahead, every head at 5.0-5.6 m/s;
/// protected: heads 4.2 m/s at worst, 4 of 10 never touching).
#[test]
fn hands_meet_the_ground_before_the_chest_in_forward_falls() {
    let protected = trials(&["ragdoll", "balance", "protective_fall"]);
    let limp = trials(&["ragdoll", "balance"]);
    let count = |falls: &[Fall], f: fn(&Fall) -> bool| falls.iter().filter(|x| f(x)).count();
    let report = |falls: &[Fall]| {
        falls
            .iter()
            .map(|f| {
                format!(
                    "{:.0} deg {:.1} N s: hands {:?} chest {:?} head {:?}",
                    f.direction_deg, f.impulse_ns, f.hands, f.chest, f.head_impact
                )
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert!(
        protected.iter().all(|f| f.protected),
        "the controller took every fall:\n{}",
        report(&protected)
    );
    let (hands, heads) = (
        count(&protected, hands_first),
        count(&protected, head_caught),
    );
    eprintln!("protected: hands first in {hands} of 10, head caught in {heads} of 10");
    assert!(
        hands >= 7,
        "hands first in {hands} of 10:\n{}",
        report(&protected)
    );
    assert!(
        heads >= 7,
        "head caught in {heads} of 10:\n{}",
        report(&protected)
    );
    // Without it the body falls as a plank: the controller is what puts the hands first.
    let (limp_hands, limp_heads) = (count(&limp, hands_first), count(&limp, head_caught));
    eprintln!("without: hands first in {limp_hands} of 10, head caught in {limp_heads} of 10");
    eprintln!(
        "each fall with it:\n{}\nwithout:\n{}",
        report(&protected),
        report(&limp)
    );
    let worst_head = |falls: &[Fall]| {
        falls
            .iter()
            .filter_map(|f| f.head_impact)
            .fold(0.0f32, f32::max)
    };
    let untouched = |falls: &[Fall]| falls.iter().filter(|f| f.head_impact.is_none()).count();
    assert!(
        limp_hands < hands
            && limp_heads <= heads
            && worst_head(&protected) < worst_head(&limp)
            && untouched(&protected) > untouched(&limp),
        "without:\n{}",
        report(&limp)
    );
}

/// Parameters out of range and unknown ones are refused with a typed error.
#[test]
fn bad_parameters_are_refused() {
    use marionette_controllers::{ControllerError, ProtectiveFallController, ProtectiveFallParams};
    for bad in [
        ProtectiveFallParams {
            reach_down_deg: f32::NAN,
            ..Default::default()
        },
        ProtectiveFallParams {
            max_time_s: -1.0,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            ProtectiveFallController::new(bad),
            Err(ControllerError::InvalidConfig(_))
        ));
    }
    let registry = ControllerRegistry::with_builtins();
    let mut table = toml::Table::new();
    table.insert("arm_hz".into(), 4.0.into());
    assert!(registry.create("protective_fall", &table).is_err());
    assert!(
        registry
            .create("protective_fall", &toml::Table::new())
            .is_ok()
    );
}
