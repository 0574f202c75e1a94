//! Where the time of a pile160 step goes: per-stage wall-clock milliseconds over N steps
//! (default 300) from `StepStats::timings`, the most islands and solver groups of a step, and
//! the memory report after the last step. A profiling aid; the timings to report come from the
//! criterion benches and `cargo bench -p marionette-peers`.
//!
//! `cargo run --release -p marionette-physics --example pile_stage_timings -- 300 [parallel]`
use marionette_physics::StageTimings;
use marionette_physics::scenes::{self, PileVariant};
fn main() {
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(300);
    let parallel = std::env::args().nth(2).is_some_and(|a| a == "parallel");
    let mut scene = scenes::pile160(PileVariant::Limp, 4);
    scene.context.settings.parallel = parallel;
    let mut sum = StageTimings::default();
    let mut pairs = 0;
    let mut points = 0;
    let (mut groups, mut islands) = (0, 0);
    for _ in 0..steps {
        let st = scene.context.step(&mut scene.world, 1.0 / 60.0).unwrap();
        let t = st.timings;
        sum.gather += t.gather;
        sum.broadphase += t.broadphase;
        sum.narrowphase += t.narrowphase;
        sum.islands += t.islands;
        sum.prepare += t.prepare;
        sum.solve += t.solve;
        sum.finish += t.finish;
        pairs += st.candidate_pairs;
        groups = groups.max(st.solver_groups);
        islands = islands.max(st.islands);
        points += st.contact_points;
    }
    let n = steps as f32 / 1000.0;
    println!(
        "ms/step: gather {:.2} broad {:.2} narrow {:.2} islands {:.2} prepare {:.2} solve {:.2} finish {:.2} total {:.2} | pairs {} points {}",
        sum.gather / n,
        sum.broadphase / n,
        sum.narrowphase / n,
        sum.islands / n,
        sum.prepare / n,
        sum.solve / n,
        sum.finish / n,
        sum.total() / n,
        pairs / steps,
        points / steps
    );
    println!("largest island and group counts: {islands} islands, {groups} solver groups");
    let m = scene.context.memory_report();
    println!(
        "memory: {} bodies x {} B, {} joints x {} B, {} manifolds x {} B in the solver's arrays; buffers hold {:.2} MiB",
        m.bodies,
        m.bytes_per_body,
        m.joints,
        m.bytes_per_joint,
        m.manifolds,
        m.bytes_per_manifold,
        m.buffer_bytes as f64 / (1024.0 * 1024.0)
    );
}
