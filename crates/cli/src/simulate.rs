//! `marionette simulate`: run a model or a scene headless with the supervisor and pushes,
//! then print a summary (JSON with `--json`): whether each character fell, each switch of
//! controller, the COM path, the largest joint error, and whether anything went non-finite.
//! With `--export`, one character's motion is recorded every frame and written as a glTF
//! animation of its skinned model (`marionette_rig::export`).

use std::path::{Path, PathBuf};

use glam::Vec3;
use marionette_controllers::{ControllerRegistry, Push, SceneFile};
use marionette_rig::BakedClip;
use serde::Serialize;

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// A model: `humanoid` (the shipped one) or a .glb / .gltf path. Mutually exclusive with
    /// --scene.
    #[arg(long, conflicts_with = "scene", required_unless_present = "scene")]
    model: Option<String>,
    /// A scene file (TOML, see the README).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Simulated time (s).
    #[arg(long, default_value_t = 10.0)]
    seconds: f32,
    /// A push `T:BODY:DEG:NS:DUR` on the first character: start time (s), body, direction
    /// (degrees from the facing, counter-clockwise seen from above), impulse (N s), duration
    /// (s). Repeatable.
    #[arg(long = "push")]
    pushes: Vec<String>,
    /// Controllers of a --model character, the default (fallback) first.
    #[arg(long, value_delimiter = ',', default_value = "ragdoll,balance")]
    controllers: Vec<String>,
    /// Include every bidding round (not only the switches) in the output.
    #[arg(long)]
    timeline: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Write the skinned model with the simulated motion (every frame) as a glTF animation
    /// to this .glb file.
    #[arg(long, value_name = "PATH.glb")]
    export: Option<PathBuf>,
    /// The character --export records (its index in the scene; 0 is the first).
    #[arg(long, default_value_t = 0, requires = "export", value_name = "N")]
    export_character: usize,
}

#[derive(Serialize)]
struct ExportOut {
    path: String,
    character: String,
    frames: usize,
    bones: usize,
    bytes: usize,
}

#[derive(Serialize)]
struct BidOut {
    controller: String,
    bid: f32,
    weight: f32,
    effective: f32,
}

#[derive(Serialize)]
struct SwitchOut {
    time_s: f32,
    from: String,
    to: String,
    reason: String,
    bids: Vec<BidOut>,
}

#[derive(Serialize)]
struct ComPath {
    start_m: [f32; 3],
    end_m: [f32; 3],
    min_height_m: f32,
    max_height_m: f32,
    max_speed_mps: f32,
    path_length_m: f32,
    max_horizontal_offset_m: f32,
}

#[derive(Serialize)]
struct CharacterOut {
    name: String,
    fell: bool,
    first_ground_touch_s: Option<f32>,
    final_controller: String,
    switches: Vec<SwitchOut>,
    bidding_rounds: usize,
    max_switches_in_1s: usize,
    com: ComPath,
    max_joint_error_mm: f32,
    controller_errors: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    timeline: Option<Vec<SwitchOut>>,
}

#[derive(Serialize)]
struct Summary {
    seconds: f32,
    dt: f32,
    substeps: u32,
    steps: usize,
    characters: Vec<CharacterOut>,
    non_finite: bool,
    wall_s: f32,
    #[serde(skip_serializing_if = "Option::is_none")]
    export: Option<ExportOut>,
}

fn round_out(r: &marionette_controllers::BiddingRound) -> SwitchOut {
    SwitchOut {
        time_s: r.time,
        from: r.previous.clone(),
        to: r.winner.clone(),
        reason: format!("{:?}", r.reason),
        bids: r
            .bids
            .iter()
            .map(|b| BidOut {
                controller: b.controller.clone(),
                bid: b.bid,
                weight: b.weight,
                effective: b.effective,
            })
            .collect(),
    }
}

struct Track {
    start: Vec3,
    last: Vec3,
    min_h: f32,
    max_h: f32,
    max_speed: f32,
    length: f32,
    max_off: f32,
    touch: Option<f32>,
    max_sep: f32,
}

pub fn run(args: &SimulateArgs) -> Result<(), String> {
    if !(args.seconds.is_finite() && args.seconds >= 0.0) {
        return Err(format!(
            "--seconds must be finite and >= 0, got {}",
            args.seconds
        ));
    }
    let registry = ControllerRegistry::with_builtins();
    let scene = match (&args.scene, &args.model) {
        (Some(path), _) => SceneFile::load(path).map_err(|e| e.to_string())?,
        (None, Some(model)) => {
            let names: Vec<&str> = args.controllers.iter().map(String::as_str).collect();
            SceneFile::single(model, &names)
        }
        (None, None) => return Err("give --model or --scene".into()),
    };
    if let Some(path) = &args.export {
        check_export_path(path)?;
    }
    eprintln!("building the scene...");
    let (mut sim, models) = scene
        .build_with_models(&registry)
        .map_err(|e| e.to_string())?;
    let mut clip = match &args.export {
        Some(_) if args.export_character >= sim.characters.len() => {
            return Err(format!(
                "--export-character {}: the scene has {} character(s)",
                args.export_character,
                sim.characters.len()
            ));
        }
        Some(_) => {
            let sup = sim
                .supervisor(args.export_character)
                .map_err(|e| e.to_string())?;
            Some(BakedClip::new(sup.character().name.clone()))
        }
        None => None,
    };
    // The first key is the pose the simulation starts from.
    record(&sim, &models, args.export_character, clip.as_mut())?;
    for p in &args.pushes {
        let push: Push = p
            .parse()
            .map_err(|e: marionette_controllers::ControllerError| e.to_string())?;
        sim.add_push(0, push).map_err(|e| e.to_string())?;
    }
    let mut tracks: Vec<Option<Track>> = (0..sim.characters.len()).map(|_| None).collect();
    let frames = (args.seconds / sim.dt).round() as usize;
    let wall = std::time::Instant::now();
    let mut non_finite = false;
    for frame in 0..frames {
        if let Err(e) = sim.step() {
            return Err(format!("at t = {:.3} s: {e}", sim.time));
        }
        if !sim.is_finite() {
            non_finite = true;
        }
        for (i, slot) in tracks.iter_mut().enumerate() {
            let sup = sim.supervisor(i).map_err(|e| e.to_string())?;
            let s = sup.state();
            let t = slot.get_or_insert_with(|| Track {
                start: s.com,
                last: s.com,
                min_h: s.com.y,
                max_h: s.com.y,
                max_speed: 0.0,
                length: 0.0,
                max_off: 0.0,
                touch: None,
                max_sep: 0.0,
            });
            t.length += (s.com - t.last).length();
            t.last = s.com;
            t.min_h = t.min_h.min(s.com.y);
            t.max_h = t.max_h.max(s.com.y);
            t.max_speed = t.max_speed.max(s.com_velocity.length());
            let off = Vec3::new(s.com.x - t.start.x, 0.0, s.com.z - t.start.z).length();
            t.max_off = t.max_off.max(off);
            t.max_sep = t.max_sep.max(s.max_joint_separation);
            if t.touch.is_none() && !s.non_foot_contacts.is_empty() {
                t.touch = Some(sim.time);
            }
        }
        record(&sim, &models, args.export_character, clip.as_mut())?;
        if frame % 60 == 59 {
            eprintln!("t = {:.1} s", sim.time);
        }
    }
    let export = match (&args.export, &clip) {
        (Some(path), Some(clip)) => {
            let (model, _) = &models[args.export_character];
            let bytes = marionette_rig::write_glb_file(path, model, clip)
                .map_err(|e| format!("--export: {e}"))?;
            Some(ExportOut {
                path: path.display().to_string(),
                character: clip.name.clone(),
                frames: clip.frame_count(),
                bones: model.skeleton.bones.len(),
                bytes,
            })
        }
        _ => None,
    };
    let mut characters = Vec::new();
    for (i, t) in tracks.into_iter().enumerate() {
        let sup = sim.supervisor(i).map_err(|e| e.to_string())?;
        let s = sup.state();
        let t = t.unwrap_or(Track {
            start: s.com,
            last: s.com,
            min_h: s.com.y,
            max_h: s.com.y,
            max_speed: 0.0,
            length: 0.0,
            max_off: 0.0,
            touch: None,
            max_sep: s.max_joint_separation,
        });
        let timeline = sup.timeline();
        characters.push(CharacterOut {
            name: sup.character().name.clone(),
            // Fallen: something but a foot touched the ground, or the COM sank below half
            // its starting height.
            fell: t.touch.is_some() || s.com.y < 0.5 * t.start.y,
            first_ground_touch_s: t.touch,
            final_controller: sup.active_name().to_owned(),
            switches: timeline.switches.iter().map(round_out).collect(),
            timeline: args
                .timeline
                .then(|| timeline.rounds.iter().map(round_out).collect()),
            bidding_rounds: timeline.total_rounds,
            max_switches_in_1s: timeline.max_switches_in(1.0),
            com: ComPath {
                start_m: t.start.to_array(),
                end_m: s.com.to_array(),
                min_height_m: t.min_h,
                max_height_m: t.max_h,
                max_speed_mps: t.max_speed,
                path_length_m: t.length,
                max_horizontal_offset_m: t.max_off,
            },
            max_joint_error_mm: t.max_sep * 1000.0,
            controller_errors: sup.errors().to_vec(),
        });
    }
    let summary = Summary {
        seconds: args.seconds,
        dt: sim.dt,
        substeps: sim.physics.settings.substeps,
        steps: frames,
        characters,
        non_finite,
        wall_s: wall.elapsed().as_secs_f32(),
        export,
    };
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?
        );
    } else {
        for c in &summary.characters {
            println!(
                "{}: {} after {:.1} s, on '{}'; COM {:.3} -> {:.3} m high, moved {:.3} m; \
                 largest joint error {:.1} mm",
                c.name,
                if c.fell { "fell" } else { "standing" },
                summary.seconds,
                c.final_controller,
                c.com.start_m[1],
                c.com.end_m[1],
                c.com.max_horizontal_offset_m,
                c.max_joint_error_mm
            );
            let rounds = c.timeline.as_ref().unwrap_or(&c.switches);
            for s in rounds {
                let bids: Vec<String> = s
                    .bids
                    .iter()
                    .map(|b| format!("{} {:.2} x {:.2}", b.controller, b.bid, b.weight))
                    .collect();
                println!(
                    "  {:7.3} s  {} -> {}  ({})  bids: {}",
                    s.time_s,
                    s.from,
                    s.to,
                    s.reason,
                    bids.join(", ")
                );
            }
        }
        if summary.non_finite {
            println!("a body went non-finite");
        }
        if let Some(e) = &summary.export {
            println!(
                "wrote {}: '{}', {} frames ({:.2} s at {:.0} Hz), {} bones, {} bytes",
                e.path,
                e.character,
                e.frames,
                e.frames.saturating_sub(1) as f32 * summary.dt,
                1.0 / summary.dt,
                e.bones,
                e.bytes
            );
        }
    }
    Ok(())
}

/// `--export` writes binary glTF into an existing folder: refused before the simulation runs,
/// not after it.
fn check_export_path(path: &Path) -> Result<(), String> {
    let is_glb = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    if !is_glb {
        return Err(format!(
            "--export {}: the file is binary glTF, give a .glb path",
            path.display()
        ));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(format!(
            "--export {}: no folder {}",
            path.display(),
            dir.display()
        ));
    }
    Ok(())
}

/// Appends the current frame of character `i` to `clip` (when exporting).
fn record(
    sim: &marionette_controllers::Simulation,
    models: &[(
        marionette_rig::SkinnedModel,
        marionette_rig::RagdollSettings,
    )],
    i: usize,
    clip: Option<&mut BakedClip>,
) -> Result<(), String> {
    let Some(clip) = clip else {
        return Ok(());
    };
    let sup = sim.supervisor(i).map_err(|e| e.to_string())?;
    clip.record(sim.time, &sim.world, &sup.character().ragdoll, &models[i].1)
        .map_err(|e| format!("--export: at t = {:.3} s: {e}", sim.time))
}
