//! Engine-neutral helpers of the peer benchmark (`cargo bench -p marionette-peers`).
//!
//! This library owns what both sides of the comparison must share so that their figures mean
//! the same thing: the step-time statistics ([`StepStats`]), the quality figures after the last
//! step ([`Quality`], accumulated body by body and joint by joint with [`QualityAccumulator`]),
//! the run configuration read from the command line and the environment ([`BenchConfig`]) and
//! the description of our solver settings ([`describe_settings`]).
//!
//! rapier3d is only a dev-dependency of this package (embedding users never compile it), so the
//! rapier side of the scenes lives in `benches/pile.rs`; it feeds the same accumulator as our
//! side does here in [`ours_quality`].
#![deny(missing_docs)]

use std::fmt;
use std::time::Duration;

use marionette_physics::components::{RigidBody, Velocity};
use marionette_physics::math::Pose;
use marionette_physics::scenes::{Scene, joint_gap};
use marionette_physics::settings::Settings;

/// A body faster than this counts as still moving after the last step (m/s), as
/// `BENCH_SCENES.md` defines it.
pub const MOVING_SPEED: f32 = 0.1;

/// The pile runs 500 steps, the hang variant 600 (`BENCH_SCENES.md`).
pub const PILE_STEPS: usize = 500;
/// Steps of the hang variant.
pub const HANG_STEPS: usize = 600;
/// Repetitions of each engine in a full run (alternating the engines).
pub const REPETITIONS: usize = 3;
/// The step of every bench scene (s).
pub const DT: f32 = 1.0 / 60.0;

/// Order statistics of per-step wall times.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepStats {
    /// Step times in seconds, sorted ascending.
    sorted_s: Vec<f64>,
}

impl StepStats {
    /// Statistics of these step times (any order).
    pub fn new(mut times: Vec<Duration>) -> Self {
        times.sort_unstable();
        Self {
            sorted_s: times.iter().map(Duration::as_secs_f64).collect(),
        }
    }

    /// The union of several runs' samples, so that a median over repetitions weighs every
    /// step alike.
    pub fn pooled<'a>(runs: impl IntoIterator<Item = &'a StepStats>) -> Self {
        let mut sorted_s: Vec<f64> = runs
            .into_iter()
            .flat_map(|r| r.sorted_s.iter().copied())
            .collect();
        sorted_s.sort_unstable_by(f64::total_cmp);
        Self { sorted_s }
    }

    /// Number of timed steps.
    pub fn len(&self) -> usize {
        self.sorted_s.len()
    }

    /// True when no step was timed.
    pub fn is_empty(&self) -> bool {
        self.sorted_s.is_empty()
    }

    /// The `q`-quantile (0..=1) by the nearest-rank rule, in milliseconds; 0 when empty.
    ///
    /// Nearest rank returns a sample that was really measured (no interpolation), so p99 of
    /// 500 steps is the 495th fastest step.
    pub fn quantile_ms(&self, q: f64) -> f64 {
        let n = self.sorted_s.len();
        if n == 0 {
            return 0.0;
        }
        let rank = (q.clamp(0.0, 1.0) * n as f64).ceil() as usize;
        self.sorted_s[rank.clamp(1, n) - 1] * 1e3
    }

    /// Median step time (ms).
    pub fn p50_ms(&self) -> f64 {
        self.quantile_ms(0.5)
    }

    /// 99th-percentile step time (ms).
    pub fn p99_ms(&self) -> f64 {
        self.quantile_ms(0.99)
    }

    /// Mean step time (ms).
    pub fn mean_ms(&self) -> f64 {
        if self.sorted_s.is_empty() {
            return 0.0;
        }
        self.sorted_s.iter().sum::<f64>() / self.sorted_s.len() as f64 * 1e3
    }
}

/// Quality figures of a scene after its last step, computed alike for every engine.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Quality {
    /// Root mean square of the distance between each joint's two world anchors (m).
    pub rms_joint_gap: f32,
    /// Largest anchor distance of any joint (m).
    pub peak_joint_gap: f32,
    /// Largest linear speed of a dynamic body's centre of mass (m/s).
    pub max_linear_speed: f32,
    /// Largest angular speed of a dynamic body (rad/s).
    pub max_angular_speed: f32,
    /// Dynamic bodies faster than [`MOVING_SPEED`].
    pub moving_bodies: usize,
    /// Dynamic bodies counted.
    pub bodies: usize,
    /// Joints counted.
    pub joints: usize,
    /// Total kinetic energy of the dynamic bodies (J).
    pub kinetic_energy: f64,
    /// True when some velocity, gap or energy was NaN or infinite.
    pub non_finite: bool,
}

impl fmt::Display for Quality {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "RMS joint gap {:.3} mm, peak joint gap {:.3} mm, max |v| {:.3} m/s, max |w| {:.3} rad/s, \
             {} of {} bodies > {} m/s, kinetic energy {:.4} J ({} joints)",
            self.rms_joint_gap * 1e3,
            self.peak_joint_gap * 1e3,
            self.max_linear_speed,
            self.max_angular_speed,
            self.moving_bodies,
            self.bodies,
            MOVING_SPEED,
            self.kinetic_energy,
            self.joints,
        )?;
        if self.non_finite {
            write!(f, " [NON-FINITE VALUES]")?;
        }
        Ok(())
    }
}

/// Builds a [`Quality`] from one engine's bodies and joints, fed one at a time.
#[derive(Clone, Debug, Default)]
pub struct QualityAccumulator {
    quality: Quality,
    // f64: 3,000 squared millimetre gaps summed in f32 would lose the small ones.
    gap_squares: f64,
}

impl QualityAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a dynamic body: world linear velocity of its centre of mass (m/s), world angular
    /// velocity (rad/s), and its kinetic energy (J).
    pub fn add_body(&mut self, linear: [f32; 3], angular: [f32; 3], kinetic_energy: f64) {
        let q = &mut self.quality;
        let v = norm(linear);
        let w = norm(angular);
        if !(v.is_finite() && w.is_finite() && kinetic_energy.is_finite()) {
            q.non_finite = true;
        }
        q.bodies += 1;
        // `max` drops NaN, which `non_finite` already records.
        q.max_linear_speed = q.max_linear_speed.max(v);
        q.max_angular_speed = q.max_angular_speed.max(w);
        if v > MOVING_SPEED {
            q.moving_bodies += 1;
        }
        q.kinetic_energy += kinetic_energy;
    }

    /// Adds a joint from its two world anchor points (m).
    pub fn add_joint_anchors(&mut self, world_anchor_a: [f32; 3], world_anchor_b: [f32; 3]) {
        let d = [
            world_anchor_a[0] - world_anchor_b[0],
            world_anchor_a[1] - world_anchor_b[1],
            world_anchor_a[2] - world_anchor_b[2],
        ];
        self.add_joint_gap(norm(d));
    }

    /// Adds a joint from the distance between its two world anchors (m).
    pub fn add_joint_gap(&mut self, gap: f32) {
        let q = &mut self.quality;
        if !gap.is_finite() {
            q.non_finite = true;
        }
        q.joints += 1;
        q.peak_joint_gap = q.peak_joint_gap.max(gap);
        self.gap_squares += f64::from(gap) * f64::from(gap);
    }

    /// The figures of everything added.
    pub fn finish(self) -> Quality {
        let mut q = self.quality;
        if q.joints > 0 {
            q.rms_joint_gap = (self.gap_squares / q.joints as f64).sqrt() as f32;
        }
        q
    }
}

fn norm(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Quality of one of our scenes, read from its world's components (the same definition the
/// rapier side uses; a missing body or joint is skipped).
pub fn ours_quality(scene: &Scene) -> Quality {
    let mut acc = QualityAccumulator::new();
    for &e in &scene.bodies {
        let (Ok(body), Ok(vel), Ok(pose)) = (
            scene.world.get::<&RigidBody>(e),
            scene.world.get::<&Velocity>(e),
            scene.world.get::<&Pose>(e),
        ) else {
            continue;
        };
        if !body.is_dynamic() {
            continue;
        }
        let inertia = body.world_inertia(&pose);
        let energy = 0.5 * f64::from(body.mass()) * f64::from(vel.linear.length_squared())
            + 0.5 * f64::from(vel.angular.dot(inertia * vel.angular));
        acc.add_body(vel.linear.to_array(), vel.angular.to_array(), energy);
    }
    for &j in &scene.joints {
        if let Some(gap) = joint_gap(&scene.world, j) {
            acc.add_joint_gap(gap);
        }
    }
    acc.finish()
}

/// One line describing our solver settings, for the report (stiffnesses as used at 60 Hz,
/// after the cap at a quarter of the substep rate).
pub fn describe_settings(s: &Settings) -> String {
    format!(
        "substeps {}, solve iterations {} and relax iterations {} per substep, \
         joint {} Hz / damping ratio {}, contact {} Hz / damping ratio {}, \
         contact push-out cap {} m/s, slop {} m, speculative distance {} m, warm starting {}, sleeping {}",
        s.substeps,
        s.solve_iterations,
        s.relax_iterations,
        s.effective_joint_hertz(DT),
        s.joint_damping_ratio,
        s.effective_contact_hertz(DT),
        s.contact_damping_ratio,
        s.contact_push_max_velocity,
        s.contact_slop,
        s.speculative_distance,
        if s.warm_starting { "on" } else { "off" },
        if s.sleeping { "on" } else { "off" },
    )
}

/// A scene the peer bench can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// pile160 L: limp ragdolls.
    Limp,
    /// pile160 P: every angular axis driven to the T-pose (4 Hz, damping ratio 1).
    Powered,
    /// H: one ragdoll hanging by both hands.
    Hang,
}

impl Variant {
    /// The letter `BENCH_SCENES.md` names the variant by.
    pub fn letter(self) -> char {
        match self {
            Variant::Limp => 'L',
            Variant::Powered => 'P',
            Variant::Hang => 'H',
        }
    }

    fn from_letter(s: &str) -> Option<Self> {
        match s.trim().to_ascii_uppercase().as_str() {
            "L" => Some(Variant::Limp),
            "P" => Some(Variant::Powered),
            "H" => Some(Variant::Hang),
            _ => None,
        }
    }
}

/// What one invocation of the peer bench runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BenchConfig {
    /// Steps of each pile run.
    pub pile_steps: usize,
    /// Steps of each hang run.
    pub hang_steps: usize,
    /// Repetitions per engine, alternating the engines.
    pub repetitions: usize,
    /// Solver substeps of both engines (rapier: `num_solver_iterations`).
    pub substeps: u32,
    /// Scenes to run, in order.
    pub variants: Vec<Variant>,
    /// Keep rapier's automatic CCD of fast bodies against fixed colliders (its default,
    /// `max_ccd_substeps = 1`); off by default, since the comparison is specified without CCD
    /// and our engine has only speculative contacts.
    pub rapier_auto_ccd: bool,
    /// Threads of our parallel run (the islands solved in parallel), in the same repetitions;
    /// 0 or 1: no parallel run.
    pub threads: usize,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            pile_steps: PILE_STEPS,
            hang_steps: HANG_STEPS,
            repetitions: REPETITIONS,
            substeps: 4,
            variants: vec![Variant::Limp, Variant::Hang],
            rapier_auto_ccd: false,
            threads: 2,
        }
    }
}

/// Usage of the peer bench's options.
pub const USAGE: &str = "\
options (after `cargo bench -p marionette-peers --`):
  --quick                  one repetition instead of three
environment:
  MARIONETTE_PILE_STEPS=N  steps of each pile run (default 500); also caps the hang run
  MARIONETTE_HANG_STEPS=N  steps of each hang run (default 600)
  MARIONETTE_PILE_REPS=N   repetitions per engine (default 3)
  MARIONETTE_PILE_QUICK=1  same as --quick
  MARIONETTE_PILE_SUBSTEPS=N  substeps of both engines (default 4; the spec also runs 8)
  MARIONETTE_PILE_VARIANTS=L,P,H  scenes to run (default L,H)
  MARIONETTE_RAPIER_CCD=1  keep rapier's default automatic CCD against fixed colliders
  MARIONETTE_PILE_THREADS=N  threads of our parallel run (default 2; 1: none)";

impl BenchConfig {
    /// The configuration from command-line arguments (without the program name) and an
    /// environment lookup. Arguments cargo passes to every bench (`--bench`) and filters are
    /// ignored; a malformed value is an error.
    pub fn from_args_and_env<I, S, F>(args: I, env: F) -> Result<Self, String>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
        F: Fn(&str) -> Option<String>,
    {
        let mut c = BenchConfig::default();
        let positive = |name: &str| -> Result<Option<usize>, String> {
            match env(name) {
                None => Ok(None),
                Some(v) => match v.trim().parse::<usize>() {
                    Ok(n) if n > 0 => Ok(Some(n)),
                    _ => Err(format!("{name}={v:?}: expected a positive integer")),
                },
            }
        };
        if let Some(n) = positive("MARIONETTE_PILE_STEPS")? {
            c.pile_steps = n;
            c.hang_steps = c.hang_steps.min(n);
        }
        if let Some(n) = positive("MARIONETTE_HANG_STEPS")? {
            c.hang_steps = n;
        }
        if let Some(n) = positive("MARIONETTE_PILE_REPS")? {
            c.repetitions = n;
        }
        if let Some(n) = positive("MARIONETTE_PILE_THREADS")? {
            c.threads = n;
        }
        if let Some(n) = positive("MARIONETTE_PILE_SUBSTEPS")? {
            c.substeps = u32::try_from(n).map_err(|_| format!("substeps {n} too large"))?;
        }
        let flag = |name: &str| env(name).is_some_and(|v| !matches!(v.trim(), "" | "0"));
        if flag("MARIONETTE_PILE_QUICK") {
            c.repetitions = 1;
        }
        c.rapier_auto_ccd = flag("MARIONETTE_RAPIER_CCD");
        if let Some(list) = env("MARIONETTE_PILE_VARIANTS") {
            let mut variants = Vec::new();
            for item in list.split(',').filter(|s| !s.trim().is_empty()) {
                let v = Variant::from_letter(item).ok_or_else(|| {
                    format!("MARIONETTE_PILE_VARIANTS: unknown variant {item:?} (L, P or H)")
                })?;
                if !variants.contains(&v) {
                    variants.push(v);
                }
            }
            if variants.is_empty() {
                return Err("MARIONETTE_PILE_VARIANTS is empty".into());
            }
            c.variants = variants;
        }
        for arg in args {
            match arg.as_ref() {
                "--quick" => c.repetitions = 1,
                "--help" | "-h" => return Err(USAGE.into()),
                // cargo bench passes `--bench`; ignore it and criterion-style filters.
                _ => {}
            }
        }
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use marionette_physics::scenes;

    fn ms(v: &[u64]) -> Vec<Duration> {
        v.iter().map(|&m| Duration::from_millis(m)).collect()
    }

    #[test]
    fn nearest_rank_quantiles() {
        // 1..=100 ms: the median is the 50th sample, p99 the 99th.
        let s = StepStats::new(ms(&(1..=100).rev().collect::<Vec<_>>()));
        assert_eq!(s.len(), 100);
        assert!((s.p50_ms() - 50.0).abs() < 1e-9);
        assert!((s.p99_ms() - 99.0).abs() < 1e-9);
        assert!((s.quantile_ms(1.0) - 100.0).abs() < 1e-9);
        assert!((s.quantile_ms(0.0) - 1.0).abs() < 1e-9);
        assert!((s.mean_ms() - 50.5).abs() < 1e-9);
        assert_eq!(StepStats::new(Vec::new()).p50_ms(), 0.0);
    }

    #[test]
    fn pooling_merges_samples() {
        let a = StepStats::new(ms(&[1, 2, 3]));
        let b = StepStats::new(ms(&[10, 20, 30]));
        let p = StepStats::pooled([&a, &b]);
        assert_eq!(p.len(), 6);
        // Nearest rank 3 of 6.
        assert!((p.p50_ms() - 3.0).abs() < 1e-9);
    }

    #[test]
    fn accumulator_figures() {
        let mut acc = QualityAccumulator::new();
        acc.add_body([3.0, 4.0, 0.0], [0.0, 0.0, 2.0], 1.5);
        acc.add_body([0.0, 0.05, 0.0], [0.0, 0.0, 0.0], 0.25);
        acc.add_joint_anchors([0.0, 0.0, 0.0], [0.003, 0.0, 0.004]);
        acc.add_joint_gap(0.0);
        let q = acc.finish();
        assert_eq!(q.bodies, 2);
        assert_eq!(q.moving_bodies, 1);
        assert!((q.max_linear_speed - 5.0).abs() < 1e-6);
        assert!((q.max_angular_speed - 2.0).abs() < 1e-6);
        assert!((q.peak_joint_gap - 0.005).abs() < 1e-7);
        // sqrt((0.005^2 + 0) / 2)
        assert!((q.rms_joint_gap - 0.005 / 2f32.sqrt()).abs() < 1e-7);
        assert!((q.kinetic_energy - 1.75).abs() < 1e-12);
        assert!(!q.non_finite);
    }

    #[test]
    fn accumulator_flags_nan() {
        let mut acc = QualityAccumulator::new();
        acc.add_body([f32::NAN, 0.0, 0.0], [0.0; 3], 0.0);
        assert!(acc.finish().non_finite);
    }

    #[test]
    fn ours_quality_agrees_with_the_scene_definition() {
        // At spawn everything is at rest and every joint closed: both definitions give zero
        // speeds, and gaps at the f32 rounding of the anchors (~1e-7 m at 5 m from the origin).
        let scene = scenes::pile160(scenes::PileVariant::Limp, 4);
        let ours = ours_quality(&scene);
        let theirs = scene.quality();
        assert_eq!(ours.bodies, 160 * 19);
        assert_eq!(ours.joints, 160 * 18);
        assert_eq!(ours.moving_bodies, theirs.moving_bodies);
        assert!((ours.rms_joint_gap - theirs.rms_joint_gap).abs() < 1e-6);
        assert!((ours.peak_joint_gap - theirs.peak_joint_gap).abs() < 1e-6);
        assert!(ours.peak_joint_gap < 1e-5);
    }

    #[test]
    fn config_from_env_and_args() {
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        let c = BenchConfig::from_args_and_env(["--bench"], env(&[])).unwrap();
        assert_eq!(c, BenchConfig::default());
        let c = BenchConfig::from_args_and_env(
            ["--bench", "--quick"],
            env(&[
                ("MARIONETTE_PILE_STEPS", "50"),
                ("MARIONETTE_PILE_VARIANTS", "p,l,p"),
            ]),
        )
        .unwrap();
        assert_eq!(c.pile_steps, 50);
        assert_eq!(c.hang_steps, 50);
        assert_eq!(c.repetitions, 1);
        assert_eq!(c.variants, vec![Variant::Powered, Variant::Limp]);
        assert!(
            BenchConfig::from_args_and_env(
                Vec::<String>::new(),
                env(&[("MARIONETTE_PILE_STEPS", "0")])
            )
            .is_err()
        );
        assert!(
            BenchConfig::from_args_and_env(
                Vec::<String>::new(),
                env(&[("MARIONETTE_PILE_VARIANTS", "X")])
            )
            .is_err()
        );
    }
}
