//! Marionette viewer. The wgpu + egui window is not built yet (see the viewer issue); until
//! then this binary runs the shipped humanoid headless under its supervisor (ragdoll and
//! balance), pushes it at 3 s and at 6 s, and prints each second what holds it and how high
//! its centre of mass is.

use marionette_controllers::{ControllerRegistry, Push, SceneFile};

fn main() {
    println!(
        "Marionette viewer: the window is not built yet (viewer issue); running the shipped \
         humanoid headless with its supervisor."
    );
    let registry = ControllerRegistry::with_builtins();
    let mut sim = match SceneFile::single("humanoid", &["ragdoll", "balance"]).build(&registry) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("cannot build the scene: {e}");
            std::process::exit(1);
        }
    };
    let pushes = [
        ("3.0:pelvis:0:15:0.2", "a 15 N s push from behind"),
        ("6.0:pelvis:90:60:0.2", "a 60 N s push from its right"),
    ];
    for (push, what) in pushes {
        let push: Push = match push.parse() {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        println!("at {:.0} s: {what}", push.start);
        if let Err(e) = sim.add_push(0, push) {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
    for second in 1..=9 {
        if let Err(e) = sim.run_for(1.0) {
            eprintln!("step failed: {e}");
            std::process::exit(1);
        }
        let Ok(sup) = sim.supervisor(0) else {
            std::process::exit(1);
        };
        let s = sup.state();
        println!(
            "t = {second} s  {:8}  COM {:.3} m high, {:.3} m/s",
            sup.active_name(),
            s.com.y,
            s.com_velocity.length()
        );
    }
    let Ok(sup) = sim.supervisor(0) else {
        std::process::exit(1);
    };
    for r in &sup.timeline().switches {
        println!(
            "switch at {:.3} s: {} -> {} ({:?})",
            r.time, r.previous, r.winner, r.reason
        );
    }
}
