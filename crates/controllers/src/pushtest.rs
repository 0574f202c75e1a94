//! The push test: for each horizontal direction, the largest impulse the character survives.
//!
//! Protocol (every trial restored from one snapshot of quiet stance taken after
//! [`PushTestOptions::settle_s`] of settling):
//!
//! - a horizontal force at the pushed body's centre of mass for `duration`, in the direction
//!   measured from the character's facing, counter-clockwise seen from above;
//! - **survived** means, over [`PushTestOptions::observe_s`]: no body but the feet touches
//!   anything outside the character, the COM ends slower than 0.05 m/s, the supervisor is on
//!   the standing controller (`balance`) from 3 s after the push on, and no 1 s window holds
//!   more than 2 switches;
//! - **search**: up by 2 N s until the first failure, then bisection between the last success
//!   and it down to 0.5 N s. A controller set whose survival is not monotonic in the impulse
//!   (a stepping controller takes a big push with a step, while a middling one, which the
//!   ankles give up on late, falls) is searched with [`PushTestOptions::scan_past_ns`]: the
//!   upward scan stops only after failing over that many N s in a row, and the bisection
//!   then starts from the largest impulse survived on the way.
//!
//! Each direction also reports `delta_v = J / m` and the capture-point bound `m omega d`,
//! `d` the distance from the COM projection to the support polygon's edge in that direction.

use glam::Vec2;
use serde::Serialize;

use crate::error::ControllerError;
use crate::registry::ControllerRegistry;
use crate::scene::SceneFile;
use crate::sim::{Push, Simulation, SimulationSnapshot};
use crate::supervisor::max_in_window;

/// How the push test runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PushTestOptions {
    /// The body pushed.
    pub body: String,
    /// Push duration (s).
    pub duration: f32,
    /// Number of directions, evenly spaced from 0 (the facing).
    pub directions: usize,
    /// Explicit directions (degrees) to test instead of `directions` evenly spaced ones.
    pub angles: Option<Vec<f32>>,
    /// Settling time before the snapshot (s).
    pub settle_s: f32,
    /// Observation time after the push starts (s).
    pub observe_s: f32,
    /// The controller that must hold the character from `recover_s` after the push on.
    pub standing_controller: String,
    /// Time after the push by which the standing controller must be back (s).
    pub recover_s: f32,
    /// The COM must end slower than this (m/s).
    pub final_speed_mps: f32,
    /// Most switches in any 1 s window.
    pub max_switches_per_s: usize,
    /// Step of the upward search (N s).
    pub step_ns: f32,
    /// Resolution of the bisection (N s).
    pub resolution_ns: f32,
    /// The search stops here; a direction that survives it reports it with `capped`.
    pub max_impulse_ns: f32,
    /// How far (N s) the upward scan goes on failing before it stops (0: at the first
    /// failure); a success on the way resets it.
    pub scan_past_ns: f32,
}

impl Default for PushTestOptions {
    fn default() -> Self {
        PushTestOptions {
            body: "pelvis".to_owned(),
            duration: 0.2,
            directions: 8,
            angles: None,
            settle_s: 2.0,
            observe_s: 5.0,
            standing_controller: "balance".to_owned(),
            recover_s: 3.0,
            final_speed_mps: 0.05,
            max_switches_per_s: 2,
            step_ns: 2.0,
            resolution_ns: 0.5,
            max_impulse_ns: 200.0,
            scan_past_ns: 0.0,
        }
    }
}

/// The outcome of one trial.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Trial {
    /// Impulse (N s).
    pub impulse_ns: f32,
    /// Whether the character survived.
    pub survived: bool,
    /// Why not, when it did not.
    pub failure: Option<String>,
    /// Controller switches during the trial.
    pub switches: usize,
    /// Farthest the capture point went outside the support polygon while the standing
    /// controller held the character (m; 0 if it stayed inside): the recoverable region's
    /// measure.
    pub capture_excursion_m: f32,
}

/// One direction's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DirectionResult {
    /// Direction (degrees from the facing, counter-clockwise seen from above).
    pub direction_deg: f32,
    /// Largest impulse survived (N s).
    pub max_impulse_ns: f32,
    /// `max_impulse_ns / mass` (m/s).
    pub delta_v_mps: f32,
    /// The capture-point bound `m omega d` (N s).
    pub bound_ns: f32,
    /// `max_impulse_ns / bound_ns`.
    pub fraction_of_bound: f32,
    /// `d`: distance from the COM projection to the support edge in this direction (m).
    pub edge_distance_m: f32,
    /// True when the search reached `max_impulse_ns` without a failure.
    pub capped: bool,
    /// The smallest impulse that failed (N s); below `max_impulse_ns` when survival is not
    /// monotonic (see [`PushTestOptions::scan_past_ns`]).
    pub first_failure_ns: Option<f32>,
    /// Every trial, in the order run.
    pub trials: Vec<Trial>,
}

/// The whole report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PushTestReport {
    /// Character mass (kg).
    pub mass_kg: f32,
    /// COM height above the ground in the quiet stance (m).
    pub com_height_m: f32,
    /// `sqrt(g / h)` (1/s).
    pub omega: f32,
    /// The options used.
    pub options: PushTestOptions,
    /// Per direction.
    pub directions: Vec<DirectionResult>,
}

/// The search of one direction (see the module documentation): `survives(j)` runs a trial
/// of impulse `j`. Returns the largest impulse survived and whether the search was capped
/// (no failure above it).
fn search(
    options: &PushTestOptions,
    mut survives: impl FnMut(f32) -> Result<bool, ControllerError>,
) -> Result<(f32, bool), ControllerError> {
    // Up in steps until it has failed over `scan_past_ns` in a row (0: the first failure).
    let mut last_ok = 0.0f32;
    // The first failure above the largest success so far.
    let mut fail_above: Option<f32> = None;
    let mut j = options.step_ns;
    while j <= options.max_impulse_ns + 1e-3 {
        if let Some(f) = fail_above
            && j > f + options.scan_past_ns + 1e-3
        {
            break;
        }
        if survives(j)? {
            last_ok = j;
            fail_above = None;
        } else {
            fail_above.get_or_insert(j);
        }
        j += options.step_ns;
    }
    // Then bisect between the largest success and the failure above it.
    let capped = fail_above.is_none();
    if let Some(mut fail) = fail_above {
        while fail - last_ok > options.resolution_ns + 1e-4 {
            let mid = 0.5 * (last_ok + fail);
            if survives(mid)? {
                last_ok = mid;
            } else {
                fail = mid;
            }
        }
    }
    Ok((last_ok, capped))
}

/// Progress of a running push test, for a progress bar.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Direction index (0-based).
    pub direction: usize,
    /// Directions in all.
    pub directions: usize,
    /// Trials run in this direction so far.
    pub trials: usize,
    /// The impulse just tried (N s).
    pub impulse_ns: f32,
    /// Its outcome.
    pub survived: bool,
}

fn check(options: &PushTestOptions) -> Result<(), ControllerError> {
    let pos = |x: f32| x.is_finite() && x > 0.0;
    if options.directions == 0
        || !pos(options.duration)
        || !pos(options.observe_s)
        || !pos(options.step_ns)
        || !pos(options.resolution_ns)
        || !pos(options.max_impulse_ns)
        || !(options.settle_s.is_finite() && options.settle_s >= 0.0)
        || !(options.recover_s.is_finite() && options.recover_s >= 0.0)
        || !(options.scan_past_ns.is_finite() && options.scan_past_ns >= 0.0)
    {
        return Err(ControllerError::config(format!(
            "push test options out of range: {options:?}"
        )));
    }
    Ok(())
}

/// Runs one trial from `snapshot`.
fn trial(
    sim: &mut Simulation,
    snapshot: &SimulationSnapshot,
    options: &PushTestOptions,
    direction_deg: f32,
    impulse_ns: f32,
) -> Result<Trial, ControllerError> {
    sim.restore(snapshot)?;
    let t0 = sim.time;
    let switches_before = sim.supervisor(0)?.timeline().switch_count();
    if impulse_ns > 0.0 {
        sim.add_push(
            0,
            Push {
                start: t0,
                body: options.body.clone(),
                direction_deg,
                impulse_ns,
                duration: options.duration,
            },
        )?;
    }
    let frames = (options.observe_s / sim.dt).round() as usize;
    let mut failure = None;
    let mut excursion = 0.0f32;
    for _ in 0..frames {
        sim.step()?;
        let sup = sim.supervisor(0)?;
        let state = sup.state();
        if sup.active_name() == options.standing_controller {
            excursion = excursion.max(-state.capture_point_to_support_edge);
        }
        if !state.non_foot_contacts.is_empty() {
            let names: Vec<&str> = state
                .non_foot_contacts
                .iter()
                .map(|&p| sup.character().part_names[p].as_str())
                .collect();
            failure = Some(format!(
                "{} touched the ground at {:.2} s",
                names.join(", "),
                sim.time - t0
            ));
            break;
        }
        if sim.time - t0 >= options.recover_s - 1e-4
            && sup.active_name() != options.standing_controller
        {
            failure = Some(format!(
                "'{}' active, not '{}', {:.2} s after the push",
                sup.active_name(),
                options.standing_controller,
                sim.time - t0
            ));
            break;
        }
    }
    if !sim.is_finite() {
        return Err(ControllerError::config(
            "the simulation produced a non-finite state",
        ));
    }
    let sup = sim.supervisor(0)?;
    let timeline = sup.timeline();
    let switches = timeline.switch_count() - switches_before;
    if failure.is_none() {
        let speed = sup.state().com_velocity.length();
        if speed >= options.final_speed_mps {
            failure = Some(format!("the COM still moves at {speed:.3} m/s at the end"));
        }
    }
    if failure.is_none() {
        let window: Vec<f32> = timeline
            .switches_since(switches_before)
            .map(|r| r.time)
            .collect();
        let most = max_in_window(&window, 1.0);
        if most > options.max_switches_per_s {
            failure = Some(format!("{most} switches within one second"));
        }
    }
    Ok(Trial {
        impulse_ns,
        survived: failure.is_none(),
        failure,
        switches,
        capture_excursion_m: excursion.max(0.0),
    })
}

/// Runs the push test on the first character of `scene`.
///
/// ```no_run
/// use marionette_controllers::{ControllerRegistry, PushTestOptions, SceneFile, run_push_test};
///
/// let scene = SceneFile::single("humanoid", &["ragdoll", "balance"]);
/// let report = run_push_test(
///     &scene,
///     &ControllerRegistry::with_builtins(),
///     &PushTestOptions::default(),
///     |p| eprintln!("direction {} trial {}: {} N s", p.direction, p.trials, p.impulse_ns),
/// )
/// .unwrap();
/// for d in &report.directions {
///     println!("{} deg: {} N s of {} N s", d.direction_deg, d.max_impulse_ns, d.bound_ns);
/// }
/// ```
///
/// Errors: the scene does not build, has no character, lacks the pushed body; the
/// character does not stand quietly on the standing controller after settling; options
/// out of range.
pub fn run_push_test(
    scene: &SceneFile,
    registry: &ControllerRegistry,
    options: &PushTestOptions,
    mut progress: impl FnMut(Progress),
) -> Result<PushTestReport, ControllerError> {
    check(options)?;
    let mut sim = scene.build(registry)?;
    if sim.characters.is_empty() {
        return Err(ControllerError::config("the scene has no character"));
    }
    sim.supervisor(0)?.character().require_part(&options.body)?;
    sim.run_for(options.settle_s)?;
    {
        let sup = sim.supervisor(0)?;
        if sup.active_name() != options.standing_controller {
            return Err(ControllerError::config(format!(
                "after {} s of settling '{}' holds the character, not '{}': no quiet stance \
                 to push",
                options.settle_s,
                sup.active_name(),
                options.standing_controller
            )));
        }
    }
    let snapshot = sim.snapshot()?;
    let (mass, com_height, omega, com_xz, support, facing) = {
        let sup = sim.supervisor(0)?;
        let s = sup.state();
        (
            s.mass,
            s.com_height,
            s.omega,
            Vec2::new(s.com.x, s.com.z),
            s.support.clone(),
            sup.character().facing_yaw,
        )
    };
    let angles: Vec<f32> = match &options.angles {
        Some(a) => a.clone(),
        None => (0..options.directions)
            .map(|d| 360.0 * d as f32 / options.directions as f32)
            .collect(),
    };
    if angles.is_empty() || angles.iter().any(|a| !a.is_finite()) {
        return Err(ControllerError::config(
            "push test directions must be finite and given",
        ));
    }
    let mut directions = Vec::with_capacity(angles.len());
    for (d, &deg) in angles.iter().enumerate() {
        let dir3 = glam::Quat::from_rotation_y(facing + deg.to_radians()) * glam::Vec3::Z;
        let edge = support.distance_along(com_xz, Vec2::new(dir3.x, dir3.z));
        let mut trials = Vec::new();
        let mut run = |j: f32, trials: &mut Vec<Trial>| -> Result<bool, ControllerError> {
            let t = trial(&mut sim, &snapshot, options, deg, j)?;
            let ok = t.survived;
            trials.push(t);
            progress(Progress {
                direction: d,
                directions: angles.len(),
                trials: trials.len(),
                impulse_ns: j,
                survived: ok,
            });
            Ok(ok)
        };
        let (last_ok, capped) = search(options, |j| run(j, &mut trials))?;
        let bound = mass * omega * edge;
        directions.push(DirectionResult {
            direction_deg: deg,
            max_impulse_ns: last_ok,
            delta_v_mps: last_ok / mass,
            bound_ns: bound,
            fraction_of_bound: if bound > 0.0 { last_ok / bound } else { 0.0 },
            edge_distance_m: edge,
            capped,
            first_failure_ns: trials
                .iter()
                .filter(|t| !t.survived)
                .map(|t| t.impulse_ns)
                .reduce(f32::min),
            trials,
        });
    }
    Ok(PushTestReport {
        mass_kg: mass,
        com_height_m: com_height,
        omega,
        options: options.clone(),
        directions,
    })
}

#[cfg(test)]
mod search_tests {
    use super::*;

    fn find(options: &PushTestOptions, survives: impl Fn(f32) -> bool) -> (f32, bool, usize) {
        let mut trials = 0;
        let (j, capped) = search(options, |j| {
            trials += 1;
            Ok(survives(j))
        })
        .unwrap();
        (j, capped, trials)
    }

    /// A threshold is found to the resolution, from below, with or without a scan past it.
    #[test]
    fn monotonic_survival_is_bisected_to_the_resolution() {
        let options = PushTestOptions::default();
        for scan in [0.0, 10.0] {
            let o = PushTestOptions {
                scan_past_ns: scan,
                ..options.clone()
            };
            let (j, capped, _) = find(&o, |j| j <= 27.3);
            assert!(!capped);
            assert!(j <= 27.3 && 27.3 - j <= o.resolution_ns, "{j}");
        }
        let (j, capped, _) = find(&options, |_| true);
        assert!(capped && (j - options.max_impulse_ns).abs() < 1e-3);
    }

    /// Survival with a gap (falls between 28 and 32 N s, survives to 44): the plain search
    /// stops at the gap, a scan past it finds the larger range and bisects its top.
    #[test]
    fn a_scan_past_the_first_failure_finds_survival_beyond_a_gap() {
        let gap = |j: f32| j < 28.0 || (32.0..=44.2).contains(&j);
        let (j, _, plain) = find(&PushTestOptions::default(), gap);
        assert!((27.5..28.0).contains(&j), "{j}");
        let o = PushTestOptions {
            scan_past_ns: 8.0,
            ..PushTestOptions::default()
        };
        let (j, capped, scanned) = find(&o, gap);
        assert!(!capped);
        assert!((43.7..=44.2).contains(&j), "{j}");
        assert!(scanned > plain);
        // A scan too short to cross the gap reports the plain result.
        let o = PushTestOptions {
            scan_past_ns: 2.0,
            ..PushTestOptions::default()
        };
        assert_eq!(find(&o, gap).0, find(&PushTestOptions::default(), gap).0);
    }
}
