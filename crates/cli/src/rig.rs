//! `marionette rig`: load a skinned model, build its ragdoll and report bones, bodies,
//! joints and limits, and what was skipped or repaired and why.

use std::path::PathBuf;

use serde::Serialize;

use marionette_rig::build::{BuildOptions, build_ragdoll};
use marionette_rig::gltf_loader::{GltfOptions, load_gltf};
use marionette_rig::limits::LimitsFile;
use marionette_rig::obj_loader::{ObjOptions, load_obj_skinned};
use marionette_rig::{JointLimits, PartShape, RagdollSettings, SkinnedModel};

#[derive(clap::Args)]
pub struct RigArgs {
    /// The model: .gltf, .glb, or .obj (with --skeleton).
    #[arg(long)]
    model: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// A limits file (TOML) to apply.
    #[arg(long)]
    limits: Option<PathBuf>,
    /// Write a default limits file for this model here (every rotation free, translations locked).
    #[arg(long)]
    write_default_limits: Option<PathBuf>,
    /// Scale all masses so the total is this (kg).
    #[arg(long)]
    target_mass: Option<f32>,
    /// Scale a glTF model uniformly to this height (m).
    #[arg(long)]
    target_height: Option<f32>,
    /// The skeleton file of an OBJ model.
    #[arg(long)]
    skeleton: Option<PathBuf>,
    /// The OBJ group or object that is the skin (e.g. `body`).
    #[arg(long)]
    group: Option<String>,
    /// Scale of the OBJ's units to metres (e.g. 0.1 for decimetres).
    #[arg(long, default_value_t = 1.0)]
    scale: f32,
}

#[derive(Serialize)]
struct BoneReport {
    name: String,
    parent: Option<String>,
    head_m: [f32; 3],
    body: Option<String>,
}

#[derive(Serialize)]
struct BodyReport {
    name: String,
    bone: String,
    mass_kg: f32,
    volume_m3: f32,
    shape: &'static str,
    hull_vertices: usize,
    model_vertices: usize,
    collides: bool,
    repairs: Vec<String>,
}

#[derive(Serialize)]
struct JointReport {
    parent: String,
    child: String,
    limits: JointLimits,
}

#[derive(Serialize)]
struct SkipReport {
    bone: String,
    why: String,
}

#[derive(Serialize)]
struct RigReport {
    model: String,
    bones: Vec<BoneReport>,
    bodies: Vec<BodyReport>,
    joints: Vec<JointReport>,
    skipped: Vec<SkipReport>,
    excluded_pairs: Vec<[String; 2]>,
    total_mass_kg: f32,
}

fn load_model(args: &RigArgs) -> Result<SkinnedModel, String> {
    let ext = args
        .model
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "gltf" | "glb" => {
            let options = GltfOptions {
                target_height: args.target_height,
                ..GltfOptions::default()
            };
            load_gltf(&args.model, &options).map_err(|e| e.to_string())
        }
        "obj" => {
            let skeleton = args.skeleton.as_ref().ok_or_else(|| {
                format!(
                    "{}: an OBJ model needs --skeleton FILE",
                    args.model.display()
                )
            })?;
            let options = ObjOptions {
                group: args.group.clone(),
                scale: args.scale,
            };
            load_obj_skinned(&args.model, skeleton, &options).map_err(|e| e.to_string())
        }
        _ => Err(format!(
            "{}: unknown model format (expected .gltf, .glb or .obj)",
            args.model.display()
        )),
    }
}

fn hull_volume(shape: &PartShape) -> (f32, usize, &'static str) {
    match shape {
        PartShape::Hull { points } => {
            let volume = marionette_physics::ConvexHull::from_points(points)
                .map(|h| h.volume())
                .unwrap_or(0.0);
            (volume, points.len(), "hull")
        }
        PartShape::Capsule {
            half_height,
            radius,
            ..
        } => {
            let r = *radius;
            let volume = std::f32::consts::PI * r * r * (2.0 * half_height + 4.0 / 3.0 * r);
            (volume, 0, "capsule")
        }
    }
}

fn report(settings: &RagdollSettings) -> RigReport {
    let bones = &settings.skeleton.bones;
    let body_of_bone = |b: usize| {
        settings
            .parts
            .iter()
            .find(|p| p.bone == b)
            .map(|p| p.name.clone())
    };
    RigReport {
        model: settings.source.clone(),
        bones: bones
            .iter()
            .enumerate()
            .map(|(i, b)| BoneReport {
                name: b.name.clone(),
                parent: b.parent.map(|p| bones[p].name.clone()),
                head_m: b.head().to_array(),
                body: body_of_bone(i),
            })
            .collect(),
        bodies: settings
            .parts
            .iter()
            .map(|p| {
                let (volume, hull_vertices, shape) = hull_volume(&p.shape);
                BodyReport {
                    name: p.name.clone(),
                    bone: bones
                        .get(p.bone)
                        .map(|b| b.name.clone())
                        .unwrap_or_default(),
                    mass_kg: p.mass,
                    volume_m3: volume,
                    shape,
                    hull_vertices,
                    model_vertices: p.vertex_count,
                    collides: p.collides,
                    repairs: p.repairs.clone(),
                }
            })
            .collect(),
        joints: settings
            .joints
            .iter()
            .map(|j| JointReport {
                parent: settings.parts[j.parent].name.clone(),
                child: settings.parts[j.child].name.clone(),
                limits: j.limits,
            })
            .collect(),
        skipped: settings
            .skipped_bones
            .iter()
            .map(|(bone, why)| SkipReport {
                bone: bone.clone(),
                why: why.clone(),
            })
            .collect(),
        excluded_pairs: settings
            .excluded_pairs
            .iter()
            .map(|&(a, b)| {
                [
                    settings.parts[a].name.clone(),
                    settings.parts[b].name.clone(),
                ]
            })
            .collect(),
        total_mass_kg: settings.total_mass(),
    }
}

fn print_text(r: &RigReport) {
    println!("model: {}", r.model);
    println!(
        "{} bones, {} bodies, {} joints, total mass {:.2} kg",
        r.bones.len(),
        r.bodies.len(),
        r.joints.len(),
        r.total_mass_kg
    );
    println!();
    println!(
        "{:<16} {:>9} {:>11} {:>8} {:>6} {:>8}  repairs",
        "body", "mass kg", "volume m3", "shape", "hull v", "collides"
    );
    for b in &r.bodies {
        println!(
            "{:<16} {:>9.3} {:>11.6} {:>8} {:>6} {:>8}  {}",
            b.name,
            b.mass_kg,
            b.volume_m3,
            b.shape,
            b.hull_vertices,
            if b.collides { "yes" } else { "no" },
            b.repairs.join("; ")
        );
    }
    if !r.skipped.is_empty() {
        println!();
        for s in &r.skipped {
            println!("skipped bone {}: {}", s.bone, s.why);
        }
    }
    println!();
    for j in &r.joints {
        println!("joint {} -> {}: {:?}", j.parent, j.child, j.limits);
    }
}

pub fn run_rig(args: &RigArgs) -> Result<(), String> {
    let model = load_model(args)?;
    let options = BuildOptions {
        target_mass: args.target_mass,
        ..BuildOptions::default()
    };
    let mut settings = build_ragdoll(&model, &options).map_err(|e| e.to_string())?;
    if let Some(path) = &args.write_default_limits {
        let names: Vec<String> = settings
            .joints
            .iter()
            .map(|j| settings.parts[j.child].name.clone())
            .collect();
        LimitsFile::default_for(&names)
            .save(path)
            .map_err(|e| e.to_string())?;
        eprintln!("wrote default limits to {}", path.display());
    }
    if let Some(path) = &args.limits {
        let limits = LimitsFile::load(path).map_err(|e| e.to_string())?;
        limits.apply(&mut settings).map_err(|e| e.to_string())?;
    }
    let r = report(&settings);
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&r).map_err(|e| e.to_string())?
        );
    } else {
        print_text(&r);
    }
    Ok(())
}
