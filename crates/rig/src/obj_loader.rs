//! OBJ loading: a skinned model from an OBJ mesh and a skeleton text file of ours, and static
//! scenery (floors, stairs, ramps, terrain) as a triangle-mesh collider.
//!
//! This module owns the skeleton text format, the binding of OBJ vertices to its bones, and
//! the OBJ-to-[`TriMesh`] path. OBJ files are parsed by `tobj` (faces triangulated, points
//! and lines ignored, materials never read).
//!
//! # The skeleton text format
//!
//! One bone per line, eight fields separated by white space:
//!
//! ```text
//! # name     parent  head_x head_y head_z   tail_x tail_y tail_z
//! pelvis     -       0.0    1.00   0.0      0.0    1.10   0.0
//! spine      pelvis  0.0    1.10   0.0      0.0    1.40   0.0
//! thigh_l    pelvis  0.1    0.95   0.0      0.1    0.50   0.0
//! ```
//!
//! - `name`: unique, no white space. `parent`: the name of another bone, or `-` for a root.
//!   A parent may be defined before or after its children.
//! - `head` (the joint, where the bone starts) and `tail` (where it ends): in the OBJ's units
//!   (the same [`ObjOptions::scale`] is applied to both); they must differ.
//! - `#` starts a comment that runs to the end of the line; blank lines are ignored.
//!
//! Errors name the file and the line: a wrong number of fields, a field that is not a finite
//! number, a duplicate name, an unknown parent, a zero-length bone, a cycle of parents.
//!
//! # Bone frames
//!
//! Each bone's frame has its origin at the head and its +X axis along `tail - head`. The roll
//! about that axis is chosen by parallel transport, so that a chain does not twist for no
//! reason: a root's rotation is the least rotation taking +X to its direction; a child's is
//! its parent's rotation followed by the least rotation taking the parent's direction to the
//! child's. When the two directions are exactly opposite, the half turn is about the parent's
//! +Y axis (about +Y for a root pointing along -X). Bones are ordered parents first: the file
//! order, except that a bone whose parent has not been placed yet is preceded by its unplaced
//! ancestors (root first).
//! `bind_transform` is that frame in model space; `rest_local` is it relative to the parent's
//! (the root's: relative to model space), so the rest pose is the bind pose.
//!
//! # Binding vertices
//!
//! Each vertex is bound with weight 1 to the bone whose segment (head to tail) is nearest to
//! it; on an exact tie the bone that comes first in bone order (a parent before its child)
//! wins.

use std::io::BufReader;
use std::path::Path;

use glam::{Mat4, Quat, Vec3};
use marionette_physics::{PhysicsError, TriMesh};

use crate::error::RigError;
use crate::model::{
    Bone, MAX_BONES, MAX_INFLUENCES, MAX_OBJ_BINDINGS, MAX_VERTICES, Skeleton, SkinnedMesh,
    SkinnedModel,
};

/// What to load from an OBJ file for a skinned model.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjOptions {
    /// Only the OBJ groups/objects (`g` or `o` lines) with this name, merged (e.g. `"body"`
    /// for MakeHuman). Default: every face in the file.
    pub group: Option<String>,
    /// Factor from the file's units to metres (e.g. 0.1 for decimetres), applied to the mesh
    /// and to the skeleton. Default 1.
    pub scale: f32,
}

impl Default for ObjOptions {
    fn default() -> Self {
        ObjOptions {
            group: None,
            scale: 1.0,
        }
    }
}

/// One parsed line of a skeleton file.
struct BoneLine {
    line: usize,
    name: String,
    parent: Option<String>,
    head: Vec3,
    tail: Vec3,
}

/// Reads a skeleton text file (format in the [module documentation](self)), positions as in
/// the file.
///
/// ```no_run
/// use marionette_rig::obj_loader::load_skeleton_text;
/// use std::path::Path;
///
/// let skeleton = load_skeleton_text(Path::new("human.skel"))?;
/// println!("{} bones", skeleton.bones.len());
/// # Ok::<(), marionette_rig::RigError>(())
/// ```
pub fn load_skeleton_text(path: &Path) -> Result<Skeleton, RigError> {
    let text = std::fs::read_to_string(path).map_err(|source| RigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_skeleton_text(&text, path)
}

/// Parses the text of a skeleton file; `path` names it in errors.
pub fn parse_skeleton_text(text: &str, path: &Path) -> Result<Skeleton, RigError> {
    parse_skeleton(text, path).map(|(skeleton, _tails)| skeleton)
}

/// The skeleton and each bone's tail (in bone order), as in the file.
fn parse_skeleton(text: &str, path: &Path) -> Result<(Skeleton, Vec<Vec3>), RigError> {
    let err =
        |line: usize, message: String| RigError::settings(path, format!("line {line}: {message}"));
    let mut lines: Vec<BoneLine> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let content = raw.split('#').next().unwrap_or("");
        let fields: Vec<&str> = content.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() != 8 {
            return Err(err(
                line,
                format!(
                    "expected 8 fields (name parent head_x head_y head_z tail_x tail_y tail_z), found {}",
                    fields.len()
                ),
            ));
        }
        const AXES: [&str; 6] = ["head_x", "head_y", "head_z", "tail_x", "tail_y", "tail_z"];
        let mut numbers = [0.0f32; 6];
        for (i, value) in numbers.iter_mut().enumerate() {
            let field = fields[2 + i];
            *value = field
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    err(
                        line,
                        format!("{} '{field}' is not a finite number", AXES[i]),
                    )
                })?;
        }
        let name = fields[0].to_string();
        // Before the bone is kept: the name checks below are linear in the bones so far.
        RigError::check_size(path, "bones", lines.len() + 1, MAX_BONES)?;
        if let Some(first) = lines.iter().find(|b| b.name == name) {
            return Err(err(
                line,
                format!("bone '{name}' is already defined on line {}", first.line),
            ));
        }
        let head = Vec3::new(numbers[0], numbers[1], numbers[2]);
        let tail = Vec3::new(numbers[3], numbers[4], numbers[5]);
        if !((tail - head).length_squared() > 0.0) {
            return Err(err(
                line,
                format!("bone '{name}' has zero length (head = tail)"),
            ));
        }
        lines.push(BoneLine {
            line,
            name,
            parent: (fields[1] != "-").then(|| fields[1].to_string()),
            head,
            tail,
        });
    }
    if lines.is_empty() {
        return Err(RigError::settings(
            path,
            "the skeleton file defines no bone",
        ));
    }
    let mut parent_of: Vec<Option<usize>> = Vec::with_capacity(lines.len());
    for b in &lines {
        parent_of.push(match &b.parent {
            None => None,
            Some(p) => Some(lines.iter().position(|c| &c.name == p).ok_or_else(|| {
                err(
                    b.line,
                    format!("bone '{}' has an unknown parent '{p}'", b.name),
                )
            })?),
        });
    }
    // A walk up that takes more steps than there are bones has gone round a cycle.
    for (i, b) in lines.iter().enumerate() {
        let mut at = i;
        let mut steps = 0;
        while let Some(p) = parent_of[at] {
            steps += 1;
            if steps > lines.len() {
                return Err(err(
                    b.line,
                    format!("bone '{}' is in a cycle of parents", b.name),
                ));
            }
            at = p;
        }
    }
    // Parents first, otherwise file order.
    let mut emitted = vec![false; lines.len()];
    let mut order = Vec::with_capacity(lines.len());
    for i in 0..lines.len() {
        let mut chain = Vec::new();
        let mut at = Some(i);
        while let Some(k) = at {
            if emitted[k] {
                break;
            }
            chain.push(k);
            at = parent_of[k];
        }
        for &k in chain.iter().rev() {
            emitted[k] = true;
            order.push(k);
        }
    }
    let mut bone_of_line = vec![0usize; lines.len()];
    for (b, &i) in order.iter().enumerate() {
        bone_of_line[i] = b;
    }
    let tails: Vec<Vec3> = order.iter().map(|&i| lines[i].tail).collect();
    let mut rotations: Vec<Quat> = Vec::with_capacity(order.len());
    let mut bones: Vec<Bone> = Vec::with_capacity(order.len());
    for &i in &order {
        let b = &lines[i];
        let dir = (b.tail - b.head).normalize();
        let parent = parent_of[i].map(|p| bone_of_line[p]);
        let rotation = match parent {
            None => least_rotation(Vec3::X, dir, Vec3::Y),
            Some(p) => {
                let q_parent = rotations[p];
                least_rotation(q_parent * Vec3::X, dir, q_parent * Vec3::Y) * q_parent
            }
        }
        .normalize();
        rotations.push(rotation);
        let bind_transform = Mat4::from_rotation_translation(rotation, b.head);
        let rest_local = match parent {
            None => bind_transform,
            Some(p) => bones[p].bind_transform.inverse() * bind_transform,
        };
        bones.push(Bone {
            name: b.name.clone(),
            parent,
            bind_transform,
            rest_local,
        });
    }
    Ok((Skeleton { bones }, tails))
}

/// The least rotation taking unit `from` to unit `to`; a half turn about `fallback` (a unit
/// axis perpendicular to `from`) when they are opposite.
fn least_rotation(from: Vec3, to: Vec3, fallback: Vec3) -> Quat {
    if from.dot(to) < -1.0 + 1e-6 {
        Quat::from_axis_angle(fallback, std::f32::consts::PI)
    } else {
        Quat::from_rotation_arc(from, to)
    }
}

/// The models of an OBJ file: triangulated, points and lines ignored, materials not read.
fn read_obj(path: &Path) -> Result<Vec<tobj::Model>, RigError> {
    let bytes = std::fs::read(path).map_err(|source| RigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_obj(&bytes, path)
}

/// Parses OBJ bytes; `path` names them in errors.
fn parse_obj(bytes: &[u8], path: &Path) -> Result<Vec<tobj::Model>, RigError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // Materials are not needed: refuse to read them rather than touch other files.
    let (models, _materials) = tobj::load_obj_buf(&mut BufReader::new(bytes), &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| RigError::Obj {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(models)
}

/// OBJ models merged into one indexed triangle mesh.
struct Merged {
    /// Positions, scaled to metres.
    positions: Vec<Vec3>,
    /// Per-vertex unit normals, or empty.
    normals: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
}

/// Merges `models`, positions multiplied by `scale`.
fn merge_models(models: &[&tobj::Model], scale: f32, path: &Path) -> Result<Merged, RigError> {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut normals_ok = true;
    let mut triangles = Vec::new();
    for model in models {
        let mesh = &model.mesh;
        let base = positions.len();
        let count = mesh.positions.len() / 3;
        for v in 0..count {
            let p = Vec3::new(
                mesh.positions[3 * v],
                mesh.positions[3 * v + 1],
                mesh.positions[3 * v + 2],
            );
            if !p.is_finite() {
                return Err(RigError::model(
                    path,
                    format!("object '{}': vertex {v} is not finite: {p:?}", model.name),
                ));
            }
            positions.push(p * scale);
        }
        // Normals are indexed apart from positions: each vertex takes the normal of the
        // first face corner that uses it.
        let mut vertex_normals: Vec<Option<Vec3>> = vec![None; count];
        if mesh.normal_indices.len() == mesh.indices.len() && !mesh.normals.is_empty() {
            for (&vi, &ni) in mesh.indices.iter().zip(&mesh.normal_indices) {
                let (vi, ni) = (vi as usize, ni as usize);
                if vi < count && vertex_normals[vi].is_none() && 3 * ni + 2 < mesh.normals.len() {
                    let n = Vec3::new(
                        mesh.normals[3 * ni],
                        mesh.normals[3 * ni + 1],
                        mesh.normals[3 * ni + 2],
                    );
                    vertex_normals[vi] = n.try_normalize();
                }
            }
        }
        if normals_ok && vertex_normals.iter().all(Option::is_some) {
            normals.extend(vertex_normals.into_iter().flatten());
        } else {
            normals_ok = false;
        }
        for (t, tri) in mesh.indices.chunks_exact(3).enumerate() {
            if let Some(&i) = tri.iter().find(|&&i| i as usize >= count) {
                return Err(RigError::model(
                    path,
                    format!(
                        "object '{}': triangle {t} uses vertex {i} of {count}",
                        model.name
                    ),
                ));
            }
            let b = base as u32;
            triangles.push([tri[0] + b, tri[1] + b, tri[2] + b]);
        }
        if u32::try_from(positions.len()).is_err() {
            return Err(RigError::model(
                path,
                "more vertices than 32-bit indices allow",
            ));
        }
    }
    if !normals_ok {
        normals.clear();
    }
    Ok(Merged {
        positions,
        normals,
        triangles,
    })
}

fn check_scale(scale: f32, path: &Path) -> Result<(), RigError> {
    if scale.is_finite() && scale > 0.0 {
        Ok(())
    } else {
        Err(RigError::settings(
            path,
            format!("scale must be finite and positive, got {scale}"),
        ))
    }
}

/// Distance squared from `p` to the segment `a`-`b`.
fn segment_distance_sq(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let ab = b - a;
    let len_sq = ab.length_squared();
    let t = if len_sq > 0.0 {
        ((p - a).dot(ab) / len_sq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).length_squared()
}

/// Loads a skinned model from an OBJ mesh and a skeleton text file (both in the same units,
/// scaled by [`ObjOptions::scale`]). Each vertex is bound with weight 1 to the bone whose
/// segment is nearest (see the [module documentation](self)). The model has no animation.
///
/// ```no_run
/// use marionette_rig::obj_loader::{ObjOptions, load_obj_skinned};
/// use std::path::Path;
///
/// let options = ObjOptions { group: Some("body".into()), scale: 0.1 };
/// let human = load_obj_skinned(Path::new("base.obj"), Path::new("base.skel"), &options)?;
/// println!("{} vertices", human.mesh.positions.len());
/// # Ok::<(), marionette_rig::RigError>(())
/// ```
pub fn load_obj_skinned(
    obj_path: &Path,
    skeleton_path: &Path,
    options: &ObjOptions,
) -> Result<SkinnedModel, RigError> {
    check_scale(options.scale, obj_path)?;
    let text = std::fs::read_to_string(skeleton_path).map_err(|source| RigError::Io {
        path: skeleton_path.to_path_buf(),
        source,
    })?;
    let skeleton = parse_skeleton(&text, skeleton_path)?;
    let models = read_obj(obj_path)?;
    bind_obj_skin(models, skeleton, obj_path, options)
}

/// [`load_obj_skinned`] on files held in memory: the OBJ's bytes and the skeleton file's
/// text. `name` identifies the model in errors and in [`SkinnedModel::source`]; material
/// libraries are never read.
///
/// ```
/// use marionette_rig::obj_loader::{ObjOptions, load_obj_skinned_from_memory};
///
/// let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n";
/// let skeleton = "root - 0 0 0  1 0 0\n";
/// let options = ObjOptions { group: None, scale: 1.0 };
/// let model = load_obj_skinned_from_memory(obj, skeleton, "tetra", &options)?;
/// assert_eq!(model.mesh.positions.len(), 4);
/// # Ok::<(), marionette_rig::RigError>(())
/// ```
pub fn load_obj_skinned_from_memory(
    obj: &[u8],
    skeleton_text: &str,
    name: &str,
    options: &ObjOptions,
) -> Result<SkinnedModel, RigError> {
    let path = Path::new(name);
    check_scale(options.scale, path)?;
    let skeleton = parse_skeleton(skeleton_text, path)?;
    let models = parse_obj(obj, path)?;
    bind_obj_skin(models, skeleton, path, options)
}

/// The shared tail of the OBJ skin loaders: scale the skeleton, pick and merge the OBJ's
/// groups, bind every vertex to its nearest bone segment.
fn bind_obj_skin(
    models: Vec<tobj::Model>,
    (mut skeleton, tails): (Skeleton, Vec<Vec3>),
    obj_path: &Path,
    options: &ObjOptions,
) -> Result<SkinnedModel, RigError> {
    for bone in &mut skeleton.bones {
        bone.bind_transform.w_axis =
            (bone.bind_transform.w_axis.truncate() * options.scale).extend(1.0);
        bone.rest_local.w_axis = (bone.rest_local.w_axis.truncate() * options.scale).extend(1.0);
    }
    let chosen: Vec<&tobj::Model> = match &options.group {
        Some(group) => models.iter().filter(|m| &m.name == group).collect(),
        None => models.iter().collect(),
    };
    if chosen.is_empty() {
        let mut names: Vec<&str> = models.iter().map(|m| m.name.as_str()).collect();
        names.dedup();
        let shown = names.len().min(12);
        let more = if names.len() > shown {
            format!(", ... ({} in all)", names.len())
        } else {
            String::new()
        };
        let message = match &options.group {
            Some(group) => format!(
                "no group or object named '{group}' (found: {}{more})",
                names[..shown].join(", ")
            ),
            None => "the file has no faces".to_string(),
        };
        return Err(RigError::model(obj_path, message));
    }
    let Merged {
        positions,
        normals,
        triangles,
    } = merge_models(&chosen, options.scale, obj_path)?;
    if triangles.is_empty() {
        return Err(RigError::model(
            obj_path,
            "the chosen mesh has no triangles",
        ));
    }
    RigError::check_size(obj_path, "bones", skeleton.bones.len(), MAX_BONES)?;
    RigError::check_size(obj_path, "vertices", positions.len(), MAX_VERTICES)?;
    RigError::check_size(
        obj_path,
        "vertex-to-bone distance tests (vertices x bones, nearest-bone binding)",
        positions.len() * skeleton.bones.len(),
        MAX_OBJ_BINDINGS,
    )?;
    let segments: Vec<(Vec3, Vec3)> = skeleton
        .bones
        .iter()
        .zip(&tails)
        .map(|(bone, &tail)| (bone.head(), tail * options.scale))
        .collect();
    let influences = positions
        .iter()
        .map(|&p| {
            let mut best = (0usize, f32::INFINITY);
            for (i, &(a, b)) in segments.iter().enumerate() {
                let d = segment_distance_sq(p, a, b);
                if d < best.1 {
                    best = (i, d);
                }
            }
            let mut list = [(0u32, 0.0f32); MAX_INFLUENCES];
            list[0] = (best.0 as u32, 1.0);
            list
        })
        .collect();
    Ok(SkinnedModel {
        source: obj_path.display().to_string(),
        skeleton,
        mesh: SkinnedMesh {
            positions,
            normals,
            influences,
            triangles,
        },
        animations: Vec::new(),
    })
}

/// Loads static scenery (a floor, stairs, a ramp, terrain) from an OBJ file as one triangle
/// mesh collider: every object of the file merged, positions multiplied by `scale` (file
/// units to metres). Zero-area triangles are dropped by [`TriMesh::new`].
///
/// ```no_run
/// use marionette_rig::obj_loader::load_obj_static;
/// use std::path::Path;
///
/// let stairs = load_obj_static(Path::new("stairs.obj"), 1.0)?;
/// println!("{} triangles", stairs.triangle_count());
/// # Ok::<(), marionette_rig::RigError>(())
/// ```
pub fn load_obj_static(path: &Path, scale: f32) -> Result<TriMesh, RigError> {
    check_scale(scale, path)?;
    let models = read_obj(path)?;
    let all: Vec<&tobj::Model> = models.iter().collect();
    let merged = merge_models(&all, scale, path)?;
    TriMesh::new(merged.positions, merged.triangles).map_err(|e| RigError::Physics {
        context: format!("triangle mesh from {}", path.display()),
        source: PhysicsError::TriMesh(e),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat3;
    use std::path::PathBuf;

    /// A fresh temporary folder, removed on drop.
    struct TempDir(PathBuf);

    impl TempDir {
        fn new(tag: &str) -> TempDir {
            let dir =
                std::env::temp_dir().join(format!("marionette-obj-{tag}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            TempDir(dir)
        }

        fn write(&self, name: &str, text: &str) -> PathBuf {
            let path = self.0.join(name);
            std::fs::write(&path, text).unwrap();
            path
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A shared reference file, `None` when `MARIONETTE_SHARED_MODELS` is unset; a missing
    /// file while it is set is a failure.
    fn shared(relative: &str) -> Option<PathBuf> {
        let root = std::env::var_os("MARIONETTE_SHARED_MODELS")?;
        let path = Path::new(&root).join(relative);
        assert!(path.is_file(), "{} is missing", path.display());
        Some(path)
    }

    /// An arm in decimetres: upper arm along +X from 0 to 10, forearm on to 20, then a hand
    /// bent up (+Y) from (20, 0) to (20, 5). The hand is listed first, before its parent.
    const ARM_SKELETON: &str = "\
# name parent head tail
hand    forearm  20 0 0   20 5 0   # bent up
upper   -         0 0 0   10 0 0

forearm upper    10 0 0   20 0 0
";

    /// A thin box around each bone, in two groups: `arm` (upper arm and forearm, as quads)
    /// and `hand`.
    const ARM_OBJ: &str = "\
o arm
v 1 -1 -1
v 1 1 -1
v 1 1 1
v 1 -1 1
v 19 -1 -1
v 19 1 -1
v 19 1 1
v 19 -1 1
f 1 2 3 4
f 5 8 7 6
f 1 5 6 2
f 2 6 7 3
f 3 7 8 4
f 4 8 5 1
g hand
v 19.5 1 0
v 20.5 1 0
v 20 4.5 0.5
f 9 10 11
";

    #[test]
    fn skeleton_frames_and_order() {
        let dir = TempDir::new("frames");
        let path = dir.write("arm.skel", ARM_SKELETON);
        let skeleton = load_skeleton_text(&path).unwrap();
        let names: Vec<&str> = skeleton.bones.iter().map(|b| b.name.as_str()).collect();
        // Parents first: the hand moves after the forearm.
        assert_eq!(names, ["upper", "forearm", "hand"]);
        assert_eq!(
            skeleton.bones.iter().map(|b| b.parent).collect::<Vec<_>>(),
            [None, Some(0), Some(1)]
        );
        let [upper, forearm, hand] = [0, 1, 2].map(|i| &skeleton.bones[i]);
        // Bones along +X keep the model axes.
        assert!(upper.bind_transform.abs_diff_eq(Mat4::IDENTITY, 1e-6));
        assert!(
            forearm
                .bind_transform
                .abs_diff_eq(Mat4::from_translation(10.0 * Vec3::X), 1e-6)
        );
        assert!(
            forearm
                .rest_local
                .abs_diff_eq(Mat4::from_translation(10.0 * Vec3::X), 1e-6)
        );
        // The hand: +X along its direction (+Y), rolled by the least rotation from the
        // forearm (a quarter turn about +Z), head at (20, 0, 0).
        let expected = Mat4::from_rotation_translation(
            Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
            20.0 * Vec3::X,
        );
        assert!(
            hand.bind_transform.abs_diff_eq(expected, 1e-5),
            "{:?}",
            hand.bind_transform
        );
        assert!(
            hand.bind_transform
                .x_axis
                .truncate()
                .abs_diff_eq(Vec3::Y, 1e-6)
        );
        // Composing rest_local gives the bind pose.
        let composed = upper.rest_local * forearm.rest_local * hand.rest_local;
        assert!(composed.abs_diff_eq(hand.bind_transform, 1e-5));
    }

    #[test]
    fn roll_rules_for_opposite_directions() {
        // A root along -X: a half turn about +Y (Y stays up). A child that doubles back
        // along its parent: a half turn about the parent's +Y.
        let text = "a - 0 0 0 -1 0 0\nb a -1 0 0 0 0 0\nc - 0 0 0 0 0 1\n";
        let s = parse_skeleton_text(text, Path::new("roll.skel")).unwrap();
        let a = Mat3::from_mat4(s.bones[0].bind_transform);
        assert!(a.abs_diff_eq(Mat3::from_rotation_y(std::f32::consts::PI), 1e-6));
        let b = Mat3::from_mat4(s.bones[1].bind_transform);
        assert!(b.abs_diff_eq(Mat3::IDENTITY, 1e-6), "{b:?}");
        // Along +Z: the least rotation from +X is a quarter turn about -Y.
        let c = Mat3::from_mat4(s.bones[2].bind_transform);
        assert!(c.abs_diff_eq(Mat3::from_rotation_y(-std::f32::consts::FRAC_PI_2), 1e-6));
        for bone in &s.bones {
            let m = Mat3::from_mat4(bone.bind_transform);
            assert!((m.transpose() * m).abs_diff_eq(Mat3::IDENTITY, 1e-5));
            assert!((m.determinant() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn obj_binds_vertices_to_the_nearest_segment() {
        let dir = TempDir::new("bind");
        let obj = dir.write("arm.obj", ARM_OBJ);
        let skel = dir.write("arm.skel", ARM_SKELETON);
        let options = ObjOptions {
            group: None,
            scale: 0.1,
        };
        let model = load_obj_skinned(&obj, &skel, &options).unwrap();
        assert_eq!(model.mesh.positions.len(), 11);
        // 6 quads -> 12 triangles, plus the hand's one.
        assert_eq!(model.mesh.triangles.len(), 13);
        assert!(model.mesh.normals.is_empty());
        // Decimetres to metres for the mesh and the skeleton alike.
        assert!(model.mesh.positions[4].abs_diff_eq(Vec3::new(1.9, -0.1, -0.1), 1e-6));
        assert!(
            model.skeleton.bones[2]
                .head()
                .abs_diff_eq(Vec3::new(2.0, 0.0, 0.0), 1e-6)
        );
        let bone_of = |v: usize| model.mesh.influences[v][0];
        for v in 0..4 {
            assert_eq!(bone_of(v), (0, 1.0), "vertex {v}");
        }
        for v in 4..8 {
            assert_eq!(bone_of(v), (1, 1.0), "vertex {v}");
        }
        // (19.5, 1, 0): 0.5 from the hand's segment x = 20, 1.0 from the forearm's y = 0.
        assert_eq!(bone_of(8), (2, 1.0));
        assert_eq!(bone_of(10), (2, 1.0));
        for inf in &model.mesh.influences {
            assert!(inf[1..].iter().all(|&(b, w)| b == 0 && w == 0.0));
        }
        // Only the hand group.
        let hand = ObjOptions {
            group: Some("hand".into()),
            scale: 0.1,
        };
        let model = load_obj_skinned(&obj, &skel, &hand).unwrap();
        assert_eq!(model.mesh.positions.len(), 3);
        assert_eq!(model.mesh.triangles, vec![[0, 1, 2]]);
    }

    #[test]
    fn ties_go_to_the_earlier_bone() {
        let dir = TempDir::new("ties");
        // A vertex exactly at the joint between the upper arm and the forearm.
        let obj = dir.write("tie.obj", "v 10 0 0\nv 10 1 0\nv 11 0 1\nf 1 2 3\n");
        let skel = dir.write("arm.skel", ARM_SKELETON);
        let model = load_obj_skinned(&obj, &skel, &ObjOptions::default()).unwrap();
        assert_eq!(model.mesh.influences[0][0], (0, 1.0));
        // (10, 1, 0): also equidistant from both; (11, 0, 1) is on the forearm's side.
        assert_eq!(model.mesh.influences[1][0], (0, 1.0));
        assert_eq!(model.mesh.influences[2][0], (1, 1.0));
    }

    fn settings_error(text: &str, needle: &str) {
        match parse_skeleton_text(text, Path::new("bad.skel")) {
            Err(RigError::InvalidSettings { path, message }) => {
                assert_eq!(path, PathBuf::from("bad.skel"));
                assert!(message.contains(needle), "'{message}' lacks '{needle}'");
            }
            other => panic!("expected InvalidSettings with '{needle}', got {other:?}"),
        }
    }

    #[test]
    fn skeleton_file_errors_name_the_line() {
        settings_error("a - 0 0 0 1 0\n", "line 1: expected 8 fields");
        settings_error(
            "a - 0 0 0 1 0 0\nb a 1 0 x 2 0 0\n",
            "line 2: head_z 'x' is not a finite number",
        );
        settings_error(
            "a - 0 0 0 1 0 NaN\n",
            "line 1: tail_z 'NaN' is not a finite number",
        );
        settings_error("a - 0 0 0 1 0 inf\n", "not a finite number");
        settings_error(
            "# header\na - 0 0 0 1 0 0\n\na - 1 0 0 2 0 0\n",
            "line 4: bone 'a' is already defined on line 2",
        );
        settings_error(
            "a - 0 0 0 1 0 0\nb c 1 0 0 2 0 0\n",
            "line 2: bone 'b' has an unknown parent 'c'",
        );
        settings_error(
            "r - 0 0 0 0 1 0\na b 0 0 0 1 0 0\nb a 1 0 0 2 0 0\n",
            "line 2: bone 'a' is in a cycle of parents",
        );
        settings_error("a a 0 0 0 1 0 0\n", "cycle");
        settings_error("a - 1 2 3 1 2 3\n", "line 1: bone 'a' has zero length");
        settings_error("# nothing\n\n", "defines no bone");
        assert!(matches!(
            load_skeleton_text(Path::new("/nonexistent/marionette.skel")),
            Err(RigError::Io { .. })
        ));
    }

    #[test]
    fn obj_errors() {
        let dir = TempDir::new("errors");
        let skel = dir.write("arm.skel", ARM_SKELETON);
        let obj = dir.write("arm.obj", ARM_OBJ);
        let missing = dir.0.join("missing.obj");
        let r = load_obj_skinned(&missing, &skel, &ObjOptions::default());
        assert!(
            matches!(&r, Err(RigError::Io { path, .. }) if path == &missing),
            "{r:?}"
        );
        assert!(matches!(
            load_obj_static(&missing, 1.0),
            Err(RigError::Io { .. })
        ));
        let bad_skel = dir.write("bad.skel", "upper - 0 0 0 ten 0 0\n");
        match load_obj_skinned(&obj, &bad_skel, &ObjOptions::default()) {
            Err(RigError::InvalidSettings { path, message }) => {
                assert_eq!(path, bad_skel);
                assert!(message.contains("line 1"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        let options = ObjOptions {
            group: Some("leg".into()),
            scale: 1.0,
        };
        match load_obj_skinned(&obj, &skel, &options) {
            Err(RigError::InvalidModel { path, message }) => {
                assert_eq!(path, obj);
                assert!(
                    message.contains("no group or object named 'leg'"),
                    "{message}"
                );
                assert!(message.contains("arm, hand"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        for scale in [0.0, -1.0, f32::NAN] {
            let options = ObjOptions { group: None, scale };
            assert!(matches!(
                load_obj_skinned(&obj, &skel, &options),
                Err(RigError::InvalidSettings { .. })
            ));
            assert!(load_obj_static(&obj, scale).is_err());
        }
        // Malformed OBJ: a face naming a vertex that does not exist, a non-number.
        let broken = dir.write("broken.obj", "v 0 0 0\nv 1 0 0\nf 1 2 7\n");
        assert!(matches!(
            load_obj_static(&broken, 1.0),
            Err(RigError::Obj { .. })
        ));
        let broken = dir.write("broken2.obj", "v 0 zero 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        assert!(matches!(
            load_obj_static(&broken, 1.0),
            Err(RigError::Obj { .. })
        ));
        let nan = dir.write("nan.obj", "v 0 nan 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        match load_obj_static(&nan, 1.0) {
            Err(RigError::InvalidModel { message, .. }) => {
                assert!(message.contains("vertex 0 is not finite"), "{message}")
            }
            other => panic!("{other:?}"),
        }
        // Nothing but degenerate triangles, and no faces at all.
        let flat = dir.write("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");
        assert!(matches!(
            load_obj_static(&flat, 1.0),
            Err(RigError::Physics { .. })
        ));
        let empty = dir.write("empty.obj", "# nothing\nv 0 0 0\n");
        assert!(load_obj_static(&empty, 1.0).is_err());
        assert!(load_obj_skinned(&empty, &skel, &ObjOptions::default()).is_err());
    }

    #[test]
    fn malformed_obj_lines_do_not_panic() {
        let dir = TempDir::new("malformed");
        let skel = dir.write("arm.skel", ARM_SKELETON);
        let cases = [
            "f\n",
            "v 0 0 0\nf 1\n",
            "v 0 0 0\nv 1 0 0\nf 1 2\n",
            "v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1/1/1 2 3\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -9\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0\nf 1//1 2//1 3//1\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/5 2/5 3/5\n",
            "g\no\nusemtl x\nmtllib none.mtl\nv 1e39 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            "\u{0}\u{1}garbage\n",
        ];
        for (i, text) in cases.iter().enumerate() {
            let obj = dir.write(&format!("case{i}.obj"), text);
            // Either outcome is fine; neither may panic or yield non-finite geometry.
            if let Ok(m) = load_obj_skinned(&obj, &skel, &ObjOptions::default()) {
                assert!(m.mesh.positions.iter().all(|p| p.is_finite()), "case {i}");
            }
            let _ = load_obj_static(&obj, 1.0);
        }
    }

    #[test]
    fn static_obj_as_trimesh() {
        let dir = TempDir::new("static");
        let obj = dir.write("arm.obj", ARM_OBJ);
        let mesh = load_obj_static(&obj, 0.1).unwrap();
        assert_eq!(mesh.triangle_count(), 13);
        let aabb = mesh.local_aabb();
        assert!(aabb.min.abs_diff_eq(Vec3::new(0.1, -0.1, -0.1), 1e-6));
        assert!(aabb.max.abs_diff_eq(Vec3::new(2.05, 0.45, 0.1), 1e-6));
    }

    #[test]
    fn shared_scenery_loads_as_trimesh() {
        let Some(stairs) = shared("env-generated/stairs.obj") else {
            return;
        };
        let stairs = load_obj_static(&stairs, 1.0).unwrap();
        // 5 boxes: 60 triangles, 0.75 m high, 1.5 m deep, 1 m wide.
        assert_eq!(stairs.triangle_count(), 60);
        let b = stairs.local_aabb();
        assert!(b.min.abs_diff_eq(Vec3::new(-0.5, 0.0, 0.0), 1e-5));
        assert!(b.max.abs_diff_eq(Vec3::new(0.5, 0.75, 1.5), 1e-5));
        // Dropping a ray on the third step lands on its top, 3 rises up.
        let (t, _, normal) = stairs
            .ray_cast(Vec3::new(0.0, 2.0, 0.75), -Vec3::Y, 10.0)
            .unwrap();
        assert!((2.0 - t - 0.45).abs() < 1e-5 && normal.abs_diff_eq(Vec3::Y, 1e-5));

        let ramp = load_obj_static(&shared("env-generated/ramp.obj").unwrap(), 1.0).unwrap();
        assert_eq!(ramp.triangle_count(), 8);
        // Halfway up the 2 m ramp, the surface is at half of 0.35 m, tilted by atan(0.175).
        let (t, _, normal) = ramp
            .ray_cast(Vec3::new(0.0, 1.0, 1.0), -Vec3::Y, 10.0)
            .unwrap();
        assert!((1.0 - t - 0.175).abs() < 1e-5, "hit at {}", 1.0 - t);
        let slope = normal.angle_between(Vec3::Y).to_degrees();
        assert!(
            (slope - 0.35f32.atan2(2.0).to_degrees()).abs() < 0.01,
            "{slope}"
        );

        let terrain = load_obj_static(&shared("env-generated/terrain.obj").unwrap(), 1.0).unwrap();
        assert_eq!(terrain.triangle_count(), 2048);
        let b = terrain.local_aabb();
        assert!(b.min.x == -2.0 && b.max.x == 2.0 && b.min.z == -2.0 && b.max.z == 2.0);
        assert!(b.min.y >= -0.06 - 1e-6 && b.max.y <= 0.06 + 1e-6);
    }
}
