//! A simulated minute of the shipped humanoid pushed at random every few seconds
//! (`marionette_controllers::soak`): it recovers or falls (protected), and is stood up again
//! after lying a second. The soak itself fails on a non-finite world or a body leaving; here
//! the physics buffers must also stay flat. The hour-long version with a crowd is
//! `marionette soak --minutes 60 --characters 21`.

use marionette_controllers::soak::{SoakOptions, run_soak};

#[test]
fn a_minute_of_pushes_falls_and_standing_up() {
    let r = run_soak(&SoakOptions::default(), |_| {}).unwrap();
    eprintln!("{r:?}");
    assert_eq!(r.frames, 3600);
    assert!(
        r.pushes >= 10 && r.protected_falls >= 2 && r.stand_ups >= 2,
        "{r:?}"
    );
    // Flat: the buffers grow with the most contacts ever held at once (a fall), never with
    // time. A vector's capacity stays under twice its peak length, so the buffers stay under
    // the standing start plus twice the peak manifolds' bytes (each manifold's double buffers
    // and group copy are in `bytes_per_manifold`).
    let (start, end) = r.buffer_bytes;
    let bound = start + 2 * r.peak_manifolds * r.bytes_per_manifold;
    assert!(
        end <= bound,
        "buffers {start} -> {end} B, over {bound} B: {r:?}"
    );
}

/// Options out of range are refused before anything runs.
#[test]
fn bad_options_are_refused() {
    for bad in [
        SoakOptions {
            seconds: f32::NAN,
            ..Default::default()
        },
        SoakOptions {
            characters: 0,
            ..Default::default()
        },
        SoakOptions {
            impulse_ns: (50.0, 10.0),
            ..Default::default()
        },
    ] {
        assert!(run_soak(&bad, |_| {}).is_err());
    }
}
