//! Generates the shipped humanoid, `assets/humanoid.glb`, from our own procedural description:
//! no external model is read or copied. The generator owns the body plan (joint positions from
//! anthropometric proportions), the skin (lofted tubes with smooth multi-bone weights), the
//! range-of-motion clip and the glTF document (the GLB container is `marionette_rig::glb`'s);
//! `main` writes the file and loads it back with the `gltf` crate to check it and print its
//! figures.
//!
//! Run: `cargo run -p marionette-rig --example make_humanoid -- [--out assets/humanoid.glb]`
//! (the default output is the workspace's `assets/humanoid.glb`).
//!
//! The figure: an adult 1.75 m tall in a T-pose (arms horizontal along +-X, palms down), Y up,
//! +Z forward, metres, the soles on y = 0. `_l` is the character's left, +X.
//!
//! Determinism: all geometry is computed in f64 and rounded to f32 only when written, so the
//! last-bit differences a platform's `sin`/`cos` may have are very unlikely to change a byte;
//! JSON objects are written with sorted keys and no map iteration order is involved.

use std::error::Error;
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::PathBuf;

use glam::{DQuat, DVec3};
use marionette_rig::glb::{
    ARRAY_BUFFER, AccessorType, ELEMENT_ARRAY_BUFFER, GlbBuilder, UNSIGNED_INT, UNSIGNED_SHORT,
};
use serde_json::{Value, json};

/// Standing height of the figure (m), sole to vertex.
pub const HEIGHT: f64 = 1.75;

/// The 19 bones, in node order (parents before children).
pub const BONE_NAMES: [&str; 19] = marionette_rig::names::CANONICAL_BONES;

/// Parent of each bone of [`BONE_NAMES`] (index into it), `None` for the root.
pub const BONE_PARENTS: [Option<usize>; 19] = [
    None,
    Some(PELVIS),
    Some(SPINE),
    Some(CHEST),
    Some(NECK),
    Some(CHEST),
    Some(5),
    Some(6),
    Some(7),
    Some(CHEST),
    Some(9),
    Some(10),
    Some(11),
    Some(PELVIS),
    Some(13),
    Some(14),
    Some(PELVIS),
    Some(16),
    Some(17),
];

/// Name of the range-of-motion clip.
pub const CLIP_NAME: &str = "range_of_motion";

const PELVIS: usize = 0;
const SPINE: usize = 1;
const CHEST: usize = 2;
const NECK: usize = 3;
const HEAD: usize = 4;

/// The bones of one side, and the sign of X on that side.
#[derive(Clone, Copy)]
struct Side {
    sign: f64,
    clavicle: usize,
    upper_arm: usize,
    forearm: usize,
    hand: usize,
    thigh: usize,
    shin: usize,
    foot: usize,
}

const LEFT: Side = Side {
    sign: 1.0,
    clavicle: 5,
    upper_arm: 6,
    forearm: 7,
    hand: 8,
    thigh: 13,
    shin: 14,
    foot: 15,
};
const RIGHT: Side = Side {
    sign: -1.0,
    clavicle: 9,
    upper_arm: 10,
    forearm: 11,
    hand: 12,
    thigh: 16,
    shin: 17,
    foot: 18,
};

fn side_of_x(x: f64) -> Side {
    if x >= 0.0 { LEFT } else { RIGHT }
}

// ---------------------------------------------------------------------------------------------
// Body plan.
//
// Heights and segment lengths are the fractions of stature of Drillis & Contini (1966,
// "Body segment parameters", Rep. 1166-03, New York University School of Engineering and
// Science), as tabulated in D. A. Winter, "Biomechanics and Motor Control of Human Movement"
// (4th ed., 2009, fig. 4.1): ankle 0.039 H, knee 0.285 H, hip (greater trochanter) 0.530 H,
// shoulder (acromion) 0.818 H, chin 0.870 H, upper arm 0.186 H, forearm 0.146 H, hand 0.108 H,
// thigh 0.245 H, shank 0.246 H, foot length 0.152 H, foot width 0.055 H, hip width 0.191 H,
// shoulder width 0.259 H. Points the figure does not give are placed as noted.
// ---------------------------------------------------------------------------------------------

const ANKLE_Y: f64 = 0.039 * HEIGHT;
const KNEE_Y: f64 = 0.285 * HEIGHT;
const HIP_Y: f64 = 0.530 * HEIGHT;
/// Glenohumeral centre: about 3 cm below the acromion (0.818 H).
const SHOULDER_Y: f64 = 0.800 * HEIGHT;
/// Cervicothoracic junction (C7/T1), between the acromion (0.818 H) and the chin (0.870 H).
const NECK_Y: f64 = 0.845 * HEIGHT;
/// Atlanto-occipital joint, at about ear level.
const HEAD_Y: f64 = 0.905 * HEIGHT;
/// Lumbar (about L3) and lower thoracic (about T10) levels.
const SPINE_Y: f64 = 0.605 * HEIGHT;
const CHEST_Y: f64 = 0.700 * HEIGHT;
/// The root sits on the midline a little above the hip joints.
const PELVIS_Y: f64 = HIP_Y + 0.03;
/// Hip joint centres: 0.36 of a ~0.25 m inter-ASIS width lateral of the midline (Bell,
/// Pedersen & Brand 1990, J. Biomech. 23(6)).
const HIP_X: f64 = 0.09;
/// Glenohumeral centre lateral offset: half the shoulder width (0.259 H) less the deltoid.
const SHOULDER_X: f64 = 0.175;
/// Sternoclavicular joint.
const CLAVICLE_X: f64 = 0.02;
const UPPER_ARM_LEN: f64 = 0.186 * HEIGHT;
const FOREARM_LEN: f64 = 0.146 * HEIGHT;
const HAND_LEN: f64 = 0.108 * HEIGHT;
const FOOT_LEN: f64 = 0.152 * HEIGHT;
/// The heel's back is this far behind the ankle joint centre.
const HEEL_BACK: f64 = 0.05;
/// The upper body and the knees stand slightly in front of the ankles, as in quiet standing
/// (the line of gravity passes a few cm in front of the ankle), so the centre of mass lies over
/// the middle of the foot rather than over the heel.
const TORSO_Z: f64 = 0.07;
const KNEE_Z: f64 = 0.035;

const ELBOW_S: f64 = SHOULDER_X + UPPER_ARM_LEN;
const WRIST_S: f64 = ELBOW_S + FOREARM_LEN;
const FINGERTIP_S: f64 = WRIST_S + HAND_LEN;

/// World (model) position of each bone's head in the T-pose (m), in [`BONE_NAMES`] order.
pub fn joint_positions() -> [DVec3; 19] {
    let mut p = [DVec3::ZERO; 19];
    p[PELVIS] = DVec3::new(0.0, PELVIS_Y, TORSO_Z);
    p[SPINE] = DVec3::new(0.0, SPINE_Y, TORSO_Z);
    p[CHEST] = DVec3::new(0.0, CHEST_Y, TORSO_Z);
    p[NECK] = DVec3::new(0.0, NECK_Y, TORSO_Z);
    p[HEAD] = DVec3::new(0.0, HEAD_Y, TORSO_Z);
    for side in [LEFT, RIGHT] {
        let x = |s: f64| side.sign * s;
        p[side.clavicle] = DVec3::new(x(CLAVICLE_X), SHOULDER_Y, TORSO_Z);
        p[side.upper_arm] = DVec3::new(x(SHOULDER_X), SHOULDER_Y, TORSO_Z);
        p[side.forearm] = DVec3::new(x(ELBOW_S), SHOULDER_Y, TORSO_Z);
        p[side.hand] = DVec3::new(x(WRIST_S), SHOULDER_Y, TORSO_Z);
        p[side.thigh] = DVec3::new(x(HIP_X), HIP_Y, TORSO_Z);
        p[side.shin] = DVec3::new(x(HIP_X), KNEE_Y, KNEE_Z);
        p[side.foot] = DVec3::new(x(HIP_X), ANKLE_Y, 0.0);
    }
    // Rounded to the micrometre so the JSON translations print short and exact.
    p.map(|v| (v * 1e6).round() / 1e6)
}

// ---------------------------------------------------------------------------------------------
// Lofted tubes: a tube along a straight axis whose cross-section (a superellipse with separate
// half-axes on each side) varies smoothly along it, closed by elliptic domes at both ends.
// ---------------------------------------------------------------------------------------------

/// One cross-section key: `[s, cu, cv, a_pos, a_neg, b_pos, b_neg, n_pos, n_neg]`: position
/// along the axis, centre offset along u and v, half-axes towards +u, -u, +v, -v, and the
/// superellipse exponent on the +v and -v halves (2 = ellipse, larger = boxier).
type Station = [f64; 9];

struct Loft {
    origin: DVec3,
    axis: DVec3,
    u: DVec3,
    v: DVec3,
    stations: Vec<Station>,
    /// Ends of the tube along the axis, and the length of the dome at each end.
    s0: f64,
    s1: f64,
    dome0: f64,
    dome1: f64,
    /// Vertices per ring.
    sides: usize,
}

/// Monotone piecewise-cubic (Fritsch-Carlson style) interpolation: smooth, and never
/// overshoots the keys, so half-axes stay positive between positive keys.
fn monotone_cubic(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let n = xs.len();
    if n == 1 || x <= xs[0] {
        return ys[0];
    }
    if x >= xs[n - 1] {
        return ys[n - 1];
    }
    let i = (0..n - 1).rfind(|&k| xs[k] <= x).unwrap_or(0);
    let slope = |k: usize| (ys[k + 1] - ys[k]) / (xs[k + 1] - xs[k]);
    let tangent = |k: usize| {
        if k == 0 || k == n - 1 {
            return 0.0;
        }
        let (d0, d1) = (slope(k - 1), slope(k));
        if d0 * d1 <= 0.0 {
            0.0
        } else {
            2.0 / (1.0 / d0 + 1.0 / d1)
        }
    };
    let h = xs[i + 1] - xs[i];
    let t = (x - xs[i]) / h;
    let (t2, t3) = (t * t, t * t * t);
    (2.0 * t3 - 3.0 * t2 + 1.0) * ys[i]
        + (t3 - 2.0 * t2 + t) * h * tangent(i)
        + (-2.0 * t3 + 3.0 * t2) * ys[i + 1]
        + (t3 - t2) * h * tangent(i + 1)
}

impl Loft {
    fn section(&self, s: f64) -> Station {
        let xs: Vec<f64> = self.stations.iter().map(|st| st[0]).collect();
        let mut out = [s; 9];
        for (f, slot) in out.iter_mut().enumerate().skip(1) {
            let ys: Vec<f64> = self.stations.iter().map(|st| st[f]).collect();
            *slot = monotone_cubic(&xs, &ys, s);
        }
        out
    }

    /// The point at angle `t` of the section at `s`, its offsets scaled by `m` (the dome).
    fn point(&self, s: f64, t: f64, m: f64) -> DVec3 {
        let [_, cu, cv, a_pos, a_neg, b_pos, b_neg, n_pos, n_neg] = self.section(s);
        let (sin, cos) = t.sin_cos();
        let n = if sin >= 0.0 { n_pos } else { n_neg };
        let e = 2.0 / n;
        let x = cos.signum() * cos.abs().powf(e) * if cos >= 0.0 { a_pos } else { a_neg };
        let y = sin.signum() * sin.abs().powf(e) * if sin >= 0.0 { b_pos } else { b_neg };
        self.origin + self.axis * s + self.u * (cu + m * x) + self.v * (cv + m * y)
    }

    /// Ring positions along the axis with their dome scale: a pole, dome rings spaced by
    /// angle, uniform rings at about `spacing`, dome rings, a pole.
    fn rings(&self, spacing: f64) -> Vec<(f64, f64)> {
        let dome_rings = |d: f64| ((d * FRAC_PI_2 / spacing).ceil() as usize).max(3);
        let (n0, n1) = (dome_rings(self.dome0), dome_rings(self.dome1));
        let (a, b) = (self.s0 + self.dome0, self.s1 - self.dome1);
        let n_mid = (((b - a) / spacing).ceil() as usize).max(1);
        let mut rings = Vec::new();
        for k in 1..=n0 {
            let th = k as f64 / n0 as f64 * FRAC_PI_2;
            rings.push((self.s0 + self.dome0 * (1.0 - th.cos()), th.sin()));
        }
        for i in 1..n_mid {
            rings.push((a + (b - a) * i as f64 / n_mid as f64, 1.0));
        }
        for k in (1..=n1).rev() {
            let th = k as f64 / n1 as f64 * FRAC_PI_2;
            rings.push((self.s1 - self.dome1 * (1.0 - th.cos()), th.sin()));
        }
        rings
    }
}

/// The skinned body being built, in f64 until written.
#[derive(Default)]
struct Body {
    positions: Vec<DVec3>,
    normals: Vec<DVec3>,
    /// Up to 4 `(bone, weight)` per vertex, weights summing to 1 in f32.
    influences: Vec<[(u16, f32); 4]>,
    triangles: Vec<[u32; 3]>,
}

/// Weights: at most 4, heaviest first, renormalized so the f32 weights sum to 1.
fn finish_weights(raw: &[(usize, f64)]) -> [(u16, f32); 4] {
    let mut merged: Vec<(usize, f64)> = Vec::new();
    for &(b, w) in raw {
        if w <= 1e-4 {
            continue;
        }
        match merged.iter_mut().find(|(mb, _)| *mb == b) {
            Some(m) => m.1 += w,
            None => merged.push((b, w)),
        }
    }
    merged.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    merged.truncate(4);
    let total: f64 = merged.iter().map(|m| m.1).sum();
    let mut out = [(0u16, 0.0f32); 4];
    for (slot, &(b, w)) in out.iter_mut().zip(&merged) {
        *slot = (b as u16, (w / total) as f32);
    }
    // Put the f32 rounding residue on the heaviest weight so the stored sum is 1.
    let sum: f32 = out.iter().map(|o| o.1).sum();
    out[0].1 += 1.0 - sum;
    out
}

fn smoothstep(edge0: f64, edge1: f64, x: f64) -> f64 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Weights along a chain of bones: `bounds[k] = (s, half_width)` is the joint between
/// `bones[k]` and `bones[k + 1]`, blended smoothly over `s +- half_width`. The products
/// telescope, so the weights always sum to 1.
fn chain_weights(s: f64, bones: &[usize], bounds: &[(f64, f64)]) -> Vec<(usize, f64)> {
    let mut out = Vec::with_capacity(bones.len());
    let mut carried = 1.0;
    for (k, &bone) in bones.iter().enumerate() {
        match bounds.get(k) {
            Some(&(at, half)) => {
                let t = smoothstep(at - half, at + half, s);
                out.push((bone, carried * (1.0 - t)));
                carried *= t;
            }
            None => out.push((bone, carried)),
        }
    }
    out
}

/// Appends the closed tube `loft` to `body`, outward-facing, with smooth normals and the
/// weights `weights(position, s)`.
fn add_loft(
    body: &mut Body,
    loft: &Loft,
    spacing: f64,
    weights: &dyn Fn(DVec3, f64) -> Vec<(usize, f64)>,
) {
    let base = body.positions.len() as u32;
    let rings = loft.rings(spacing);
    let n = loft.sides as u32;
    let mut verts: Vec<(DVec3, f64)> = Vec::new();
    verts.push((loft.point(loft.s0, 0.0, 0.0), loft.s0));
    for &(s, m) in &rings {
        for j in 0..loft.sides {
            let t = 2.0 * PI * j as f64 / loft.sides as f64;
            verts.push((loft.point(s, t, m), s));
        }
    }
    verts.push((loft.point(loft.s1, 0.0, 0.0), loft.s1));
    let last = verts.len() as u32 - 1;
    let ring = |r: u32, j: u32| 1 + r * n + (j % n);

    let mut tris: Vec<[u32; 3]> = Vec::new();
    for j in 0..n {
        tris.push([0, ring(0, j + 1), ring(0, j)]);
    }
    for r in 0..rings.len() as u32 - 1 {
        for j in 0..n {
            let (a, b, c, d) = (
                ring(r, j),
                ring(r, j + 1),
                ring(r + 1, j),
                ring(r + 1, j + 1),
            );
            tris.push([a, b, d]);
            tris.push([a, d, c]);
        }
    }
    let r_last = rings.len() as u32 - 1;
    for j in 0..n {
        tris.push([last, ring(r_last, j), ring(r_last, j + 1)]);
    }

    // Orientation: whichever way (u, v, axis) turn, make the enclosed volume positive.
    let signed_volume: f64 = tris
        .iter()
        .map(|t| {
            let [p0, p1, p2] = t.map(|i| verts[i as usize].0);
            p0.dot(p1.cross(p2)) / 6.0
        })
        .sum();
    if signed_volume < 0.0 {
        for t in &mut tris {
            t.swap(1, 2);
        }
    }

    // Smooth normals: area-weighted sum of the faces around each vertex.
    let mut normals = vec![DVec3::ZERO; verts.len()];
    for t in &tris {
        let [p0, p1, p2] = t.map(|i| verts[i as usize].0);
        let face = (p1 - p0).cross(p2 - p0);
        for &i in t {
            normals[i as usize] += face;
        }
    }
    for ((p, s), normal) in verts.iter().zip(normals) {
        body.positions.push(*p);
        body.normals.push(normal.normalize_or(loft.axis));
        body.influences.push(finish_weights(&weights(*p, *s)));
    }
    body.triangles
        .extend(tris.iter().map(|t| t.map(|i| i + base)));
}

/// Forward offset (z) of the leg's centre line at height `y`: the hip is a few cm in front of
/// the knee, which is slightly in front of the ankle (see `TORSO_Z`).
fn leg_z(y: f64) -> f64 {
    if y >= HIP_Y {
        TORSO_Z
    } else if y >= KNEE_Y {
        KNEE_Z + (TORSO_Z - KNEE_Z) * (y - KNEE_Y) / (HIP_Y - KNEE_Y)
    } else if y >= ANKLE_Y {
        KNEE_Z * (y - ANKLE_Y) / (KNEE_Y - ANKLE_Y)
    } else {
        0.0
    }
}

/// Ring spacing along the tubes (m).
const SPACING: f64 = 0.022;

fn build_body() -> Body {
    let mut body = Body::default();

    // Trunk, neck and head as one tube along +Y, so the column's skin is continuous.
    // Rows: height, half width, front depth, back depth, z offset of the centre.
    let column_rows: [[f64; 5]; 15] = [
        [0.90, 0.167, 0.093, 0.128, -0.005],
        [0.96, 0.175, 0.105, 0.135, 0.0],
        [1.02, 0.164, 0.105, 0.110, 0.0],
        [1.08, 0.152, 0.108, 0.097, 0.0],
        [1.16, 0.158, 0.120, 0.100, 0.0],
        [1.26, 0.175, 0.133, 0.112, 0.0],
        [1.33, 0.178, 0.126, 0.110, 0.0],
        [1.39, 0.162, 0.102, 0.096, 0.0],
        [1.44, 0.118, 0.072, 0.078, -0.005],
        [1.48, 0.068, 0.055, 0.062, -0.010],
        [1.52, 0.058, 0.052, 0.056, -0.005],
        [1.555, 0.066, 0.080, 0.068, 0.010],
        [1.59, 0.077, 0.099, 0.094, 0.012],
        [1.64, 0.081, 0.105, 0.103, 0.010],
        [1.685, 0.079, 0.102, 0.101, 0.008],
    ];
    let column = Loft {
        origin: DVec3::new(0.0, 0.0, TORSO_Z),
        axis: DVec3::Y,
        u: DVec3::X,
        v: DVec3::Z,
        stations: column_rows
            .iter()
            .map(|&[y, w, f, b, cz]| [y, 0.0, cz, w, w, f, b, 2.0, 2.0])
            .collect(),
        s0: 0.83,
        s1: HEIGHT,
        dome0: 0.07,
        dome1: HEIGHT - 1.685,
        sides: 32,
    };
    add_loft(&mut body, &column, SPACING, &|p, s| {
        // The jaw hangs below the atlanto-occipital joint and moves with the skull, so the
        // neck-to-head blend sits at the chin, 2.5 cm under the joint; the neck's base blends
        // a little below C7 so the neck keeps a body of its own.
        let chain = chain_weights(
            s,
            &[PELVIS, SPINE, CHEST, NECK, HEAD],
            &[
                (SPINE_Y, 0.04),
                (CHEST_Y, 0.05),
                (NECK_Y - 0.01, 0.025),
                (HEAD_Y - 0.025, 0.02),
            ],
        );
        let side = side_of_x(p.x);
        let ax = p.x.abs();
        // The shoulder's top and the armpit's rim follow the clavicle; the buttocks and
        // groin partly follow the thighs (never most, so the pelvis keeps them).
        let w_clavicle =
            smoothstep(0.09, 0.15, ax) * smoothstep(SHOULDER_Y - 0.09, SHOULDER_Y - 0.01, p.y);
        let w_thigh = 0.45 * smoothstep(HIP_Y, HIP_Y - 0.08, p.y) * smoothstep(0.02, 0.07, ax);
        let rest = 1.0 - w_clavicle - w_thigh;
        let mut w: Vec<(usize, f64)> = chain.into_iter().map(|(b, x)| (b, x * rest)).collect();
        w.push((side.clavicle, w_clavicle));
        w.push((side.thigh, w_thigh));
        w
    });

    for side in [LEFT, RIGHT] {
        // Arm: clavicle, upper arm, forearm and hand in one tube along +-X; the hand is the
        // same tube flattened into a rounded box (palm down), closed by a dome at the
        // fingertips. Rows: s (distance from the midline), half width (z), half thickness
        // (y), superellipse exponent.
        let arm_rows: [[f64; 4]; 16] = [
            [0.09, 0.055, 0.050, 2.0],
            [0.14, 0.058, 0.058, 2.0],
            [SHOULDER_X, 0.056, 0.056, 2.0],
            [0.22, 0.050, 0.050, 2.0],
            [0.30, 0.048, 0.045, 2.0],
            [0.40, 0.044, 0.041, 2.0],
            [0.47, 0.039, 0.036, 2.0],
            [ELBOW_S, 0.040, 0.036, 2.0],
            [0.56, 0.047, 0.041, 2.0],
            [0.64, 0.041, 0.034, 2.0],
            [0.72, 0.031, 0.024, 2.0],
            [WRIST_S, 0.030, 0.021, 2.0],
            [WRIST_S + 0.03, 0.040, 0.018, 3.0],
            [WRIST_S + 0.065, 0.045, 0.016, 4.0],
            [WRIST_S + 0.105, 0.045, 0.014, 4.0],
            [WRIST_S + 0.145, 0.040, 0.011, 4.0],
        ];
        let arm = Loft {
            origin: DVec3::new(0.0, SHOULDER_Y, TORSO_Z),
            axis: DVec3::new(side.sign, 0.0, 0.0),
            u: DVec3::Z,
            v: DVec3::Y,
            stations: arm_rows
                .iter()
                .map(|&[s, w, t, n]| [s, 0.0, 0.0, w, w, t, t, n, n])
                .collect(),
            s0: 0.05,
            s1: FINGERTIP_S,
            dome0: 0.04,
            dome1: FINGERTIP_S - (WRIST_S + 0.16),
            sides: 20,
        };
        add_loft(&mut body, &arm, SPACING, &|_, s| {
            chain_weights(
                s,
                &[side.clavicle, side.upper_arm, side.forearm, side.hand],
                &[(SHOULDER_X, 0.035), (ELBOW_S, 0.03), (WRIST_S, 0.02)],
            )
        });

        // Leg: thigh, shank and ankle in one tube down from inside the pelvis. Rows: height,
        // lateral and medial half widths, front and back depths.
        let leg_rows: [[f64; 5]; 12] = [
            [0.94, 0.086, 0.080, 0.092, 0.095],
            [0.86, 0.087, 0.079, 0.090, 0.094],
            [0.75, 0.083, 0.075, 0.083, 0.081],
            [0.62, 0.071, 0.066, 0.070, 0.066],
            [0.54, 0.059, 0.056, 0.060, 0.056],
            [KNEE_Y, 0.056, 0.053, 0.058, 0.052],
            [0.45, 0.055, 0.052, 0.054, 0.063],
            [0.37, 0.058, 0.054, 0.050, 0.074],
            [0.28, 0.050, 0.047, 0.045, 0.060],
            [0.18, 0.039, 0.037, 0.037, 0.043],
            [0.11, 0.033, 0.031, 0.032, 0.034],
            [ANKLE_Y, 0.037, 0.035, 0.033, 0.035],
        ];
        let leg_top = 1.0;
        let leg = Loft {
            origin: DVec3::new(side.sign * HIP_X, leg_top, 0.0),
            axis: DVec3::NEG_Y,
            u: DVec3::new(side.sign, 0.0, 0.0),
            v: DVec3::Z,
            stations: leg_rows
                .iter()
                .map(|&[y, lat, med, f, b]| [leg_top - y, 0.0, leg_z(y), lat, med, f, b, 2.0, 2.0])
                .collect(),
            s0: 0.0,
            s1: leg_top - 0.03,
            dome0: 0.06,
            dome1: 0.035,
            sides: 24,
        };
        add_loft(&mut body, &leg, SPACING, &|_, s| {
            chain_weights(
                s,
                &[PELVIS, side.thigh, side.shin, side.foot],
                &[
                    (leg_top - HIP_Y, 0.04),
                    (leg_top - KNEE_Y, 0.035),
                    (leg_top - ANKLE_Y, 0.02),
                ],
            )
        });

        // Foot: a tube along +Z from the heel (5 cm behind the ankle) to the toes, flat-soled
        // (boxy lower half resting on y = 0), narrow at the heel and widest at the ball
        // (0.055 H), its instep highest at the ankle. Rows: z, lateral shift of the centre,
        // lateral and medial half widths, height of the top.
        let foot_rows: [[f64; 5]; 6] = [
            [-0.015, 0.0, 0.030, 0.030, 0.075],
            [0.0, 0.0, 0.035, 0.035, 0.090],
            [0.04, 0.001, 0.039, 0.037, 0.080],
            [0.09, 0.002, 0.044, 0.041, 0.064],
            [0.14, 0.0, 0.049, 0.047, 0.048],
            [0.176, -0.008, 0.044, 0.048, 0.038],
        ];
        // Height of the section's centre along the foot: also its lower half-axis, so the
        // sole lies on y = 0.
        let centre_y = |z: f64| {
            monotone_cubic(
                &[-0.015, 0.0, 0.09, 0.176],
                &[0.035, 0.040, 0.028, 0.018],
                z,
            )
        };
        let foot = Loft {
            origin: DVec3::new(side.sign * HIP_X, 0.0, -HEEL_BACK),
            axis: DVec3::Z,
            u: DVec3::new(side.sign, 0.0, 0.0),
            v: DVec3::Y,
            stations: foot_rows
                .iter()
                .map(|&[z, cu, lat, med, top]| {
                    let cy = centre_y(z);
                    [z + HEEL_BACK, cu, cy, lat, med, top - cy, cy, 2.2, 4.0]
                })
                .collect(),
            s0: 0.0,
            s1: FOOT_LEN,
            dome0: 0.035,
            dome1: FOOT_LEN - (0.176 + HEEL_BACK),
            sides: 20,
        };
        add_loft(&mut body, &foot, SPACING * 0.7, &|p, _| {
            // The instep just in front of the ankle follows the shank a little.
            let w_shin = 0.5 * smoothstep(0.075, 0.11, p.y) * (1.0 - smoothstep(0.02, 0.07, p.z));
            vec![(side.foot, 1.0 - w_shin), (side.shin, w_shin)]
        });
    }
    body
}

// ---------------------------------------------------------------------------------------------
// Range-of-motion clip. Angles are kept inside the normal active ranges of the AAOS
// (American Academy of Orthopaedic Surgeons, "Joint Motion: Method of Measuring and
// Recording", 1965; as tabulated in Norkin & White, "Measurement of Joint Motion", 5th ed.),
// split between the joints of a chain where one anatomical motion spans several bones.
// Axes (identity bind rotations, so the bones' local axes are the world's): +X rotation flexes
// the neck and trunk forward, +Y turns to the left, -Z bends to the left. Left-side rotations
// are written here; the right side mirrors them in the sagittal plane.
// ---------------------------------------------------------------------------------------------

fn rot_x(deg: f64) -> DQuat {
    DQuat::from_rotation_x(deg.to_radians())
}
fn rot_y(deg: f64) -> DQuat {
    DQuat::from_rotation_y(deg.to_radians())
}
fn rot_z(deg: f64) -> DQuat {
    DQuat::from_rotation_z(deg.to_radians())
}

/// The rotation `q` of a left bone, as its right counterpart: mirrored in the x = 0 plane.
fn mirror(q: DQuat) -> DQuat {
    DQuat::from_xyzw(q.x, -q.y, -q.z, q.w)
}

type Pose = [DQuat; 19];

fn rest() -> Pose {
    [DQuat::IDENTITY; 19]
}

/// Picks one bone of a side.
type SideBone = fn(Side) -> usize;

/// A pose with the given left-side rotations, mirrored to the right.
fn symmetric(left: &[(SideBone, DQuat)]) -> Pose {
    let mut pose = rest();
    for &(bone, q) in left {
        pose[bone(LEFT)] = q;
        pose[bone(RIGHT)] = mirror(q);
    }
    pose
}

fn axial(spine: DQuat, chest: DQuat, neck: DQuat, head: DQuat) -> Pose {
    let mut pose = rest();
    pose[SPINE] = spine;
    pose[CHEST] = chest;
    pose[NECK] = neck;
    pose[HEAD] = head;
    pose
}

/// The key poses of the clip, in order; the rest (T-) pose comes between every two motions.
fn clip_poses() -> Vec<Pose> {
    let clavicle: SideBone = |s| s.clavicle;
    let upper_arm: SideBone = |s| s.upper_arm;
    let forearm: SideBone = |s| s.forearm;
    let hand: SideBone = |s| s.hand;
    let thigh: SideBone = |s| s.thigh;
    let shin: SideBone = |s| s.shin;
    let foot: SideBone = |s| s.foot;
    let both_legs = |q_left: DQuat, q_right: DQuat| {
        let mut pose = rest();
        pose[LEFT.thigh] = q_left;
        pose[RIGHT.thigh] = q_right;
        pose
    };
    let motions: Vec<Vec<Pose>> = vec![
        // Trunk and neck: flexion 90 of 125 (spine, chest, neck, head), extension 45 + 55.
        vec![
            axial(rot_x(30.0), rot_x(25.0), rot_x(25.0), rot_x(20.0)),
            axial(rot_x(-15.0), rot_x(-10.0), rot_x(-30.0), rot_x(-25.0)),
        ],
        // Lateral bending: thoracolumbar 35 of 35, cervical 40 of 45, each way.
        vec![
            axial(rot_z(-15.0), rot_z(-20.0), rot_z(-25.0), rot_z(-15.0)),
            axial(rot_z(15.0), rot_z(20.0), rot_z(25.0), rot_z(15.0)),
        ],
        // Axial rotation: thoracolumbar 40 of 45, cervical 70 of 80, each way.
        vec![
            axial(rot_y(15.0), rot_y(25.0), rot_y(35.0), rot_y(35.0)),
            axial(rot_y(-15.0), rot_y(-25.0), rot_y(-35.0), rot_y(-35.0)),
        ],
        // Shoulders: elevation to 170 of abduction (clavicle 20), lowering to 15.
        vec![
            symmetric(&[(clavicle, rot_z(20.0)), (upper_arm, rot_z(80.0))]),
            symmetric(&[(clavicle, rot_z(-5.0)), (upper_arm, rot_z(-75.0))]),
        ],
        // Horizontal flexion to straight ahead (with 15 of protraction), extension 35.
        vec![
            symmetric(&[(clavicle, rot_y(-15.0)), (upper_arm, rot_y(-90.0))]),
            symmetric(&[(clavicle, rot_y(15.0)), (upper_arm, rot_y(35.0))]),
        ],
        // Humeral internal rotation 70, external 85.
        vec![
            symmetric(&[(upper_arm, rot_x(70.0))]),
            symmetric(&[(upper_arm, rot_x(-85.0))]),
        ],
        // Elbow flexion 140 of 150 (the forearm swings forward about the vertical axis).
        vec![symmetric(&[(forearm, rot_y(-140.0))])],
        // Forearm: from the palm-down (pronated) T-pose, supination 150, pronation 10 more.
        vec![
            symmetric(&[(forearm, rot_x(-150.0))]),
            symmetric(&[(forearm, rot_x(10.0))]),
        ],
        // Wrist flexion 70 of 80 (fingers down), extension 60 of 70.
        vec![
            symmetric(&[(hand, rot_z(-70.0))]),
            symmetric(&[(hand, rot_z(60.0))]),
        ],
        // Wrist radial deviation 20 (towards the thumb, forward), ulnar 30.
        vec![
            symmetric(&[(hand, rot_y(-20.0))]),
            symmetric(&[(hand, rot_y(30.0))]),
        ],
        // Hip flexion 110 of 120 with the knee bent 110, extension 25 of 30.
        vec![
            symmetric(&[(thigh, rot_x(-110.0)), (shin, rot_x(110.0))]),
            symmetric(&[(thigh, rot_x(25.0))]),
        ],
        // Hip abduction 40 of 45 both sides; adduction 20 of 30 as both legs swing one way
        // (one adducts while the other abducts), then the other.
        vec![
            symmetric(&[(thigh, rot_z(40.0))]),
            both_legs(rot_z(-20.0), rot_z(-20.0)),
            both_legs(rot_z(20.0), rot_z(20.0)),
        ],
        // Hip external rotation 40 of 45, internal 35 of 45.
        vec![
            symmetric(&[(thigh, rot_y(40.0))]),
            symmetric(&[(thigh, rot_y(-35.0))]),
        ],
        // Knee flexion 130 of 135.
        vec![symmetric(&[(shin, rot_x(130.0))])],
        // Ankle plantarflexion 45 of 50, dorsiflexion 20 of 20.
        vec![
            symmetric(&[(foot, rot_x(45.0))]),
            symmetric(&[(foot, rot_x(-20.0))]),
        ],
        // Subtalar inversion 30 of 35, eversion 15 of 15.
        vec![
            symmetric(&[(foot, rot_z(-30.0))]),
            symmetric(&[(foot, rot_z(15.0))]),
        ],
    ];
    let mut poses = vec![rest()];
    for motion in motions {
        for pose in motion {
            poses.push(pose);
            poses.push(rest());
        }
    }
    poses
}

/// Key times of the clip: each step lasts long enough for its largest rotation at a brisk
/// but human pace, on a 0.02 s grid.
fn clip_times(poses: &[Pose]) -> Vec<f64> {
    let mut times = vec![0.0];
    let mut ticks = 0u32;
    for w in poses.windows(2) {
        let largest = (0..19)
            .map(|b| w[0][b].angle_between(w[1][b]).to_degrees())
            .fold(0.0f64, f64::max);
        let step = 0.08 + largest / 500.0;
        ticks += ((step / 0.02).round() as u32).max(1);
        times.push(ticks as f64 * 0.02);
    }
    times
}

/// Generates the humanoid and returns the bytes of its binary glTF (GLB) file. Deterministic:
/// the same bytes on every run.
pub fn generate() -> Vec<u8> {
    let body = build_body();
    let joints = joint_positions();
    let mut glb = GlbBuilder::new();

    let positions: Vec<f32> = body
        .positions
        .iter()
        .flat_map(|p| p.to_array())
        .map(|x| x as f32)
        .collect();
    glb.f32_accessor(&positions, AccessorType::Vec3, Some(ARRAY_BUFFER), true);
    let count = body.positions.len();

    let normals: Vec<f32> = body
        .normals
        .iter()
        .flat_map(|n| n.to_array())
        .map(|x| x as f32)
        .collect();
    glb.f32_accessor(&normals, AccessorType::Vec3, Some(ARRAY_BUFFER), false);

    let joint_bytes: Vec<u8> = body
        .influences
        .iter()
        .flatten()
        .flat_map(|(b, _)| b.to_le_bytes())
        .collect();
    let view = glb.view(&joint_bytes, Some(ARRAY_BUFFER));
    glb.accessor(json!({"bufferView": view, "componentType": UNSIGNED_SHORT, "count": count, "type": "VEC4"}));

    let weights: Vec<f32> = body.influences.iter().flatten().map(|(_, w)| *w).collect();
    glb.f32_accessor(&weights, AccessorType::Vec4, Some(ARRAY_BUFFER), false);

    let indices = body.triangles.iter().flatten().copied();
    let (index_bytes, index_type): (Vec<u8>, u32) = if count <= u16::MAX as usize {
        (
            indices.flat_map(|i| (i as u16).to_le_bytes()).collect(),
            UNSIGNED_SHORT,
        )
    } else {
        (indices.flat_map(u32::to_le_bytes).collect(), UNSIGNED_INT)
    };
    let view = glb.view(&index_bytes, Some(ELEMENT_ARRAY_BUFFER));
    glb.accessor(json!({"bufferView": view, "componentType": index_type, "count": body.triangles.len() * 3, "type": "SCALAR"}));

    // Bind pose = rest pose: identity rotations, so each inverse bind matrix is the
    // translation by minus the joint's world position (column-major).
    let ibm: Vec<f32> = joints
        .iter()
        .flat_map(|p| {
            let mut m = [0.0f32; 16];
            m[0] = 1.0;
            m[5] = 1.0;
            m[10] = 1.0;
            m[15] = 1.0;
            m[12] = -p.x as f32;
            m[13] = -p.y as f32;
            m[14] = -p.z as f32;
            m
        })
        .collect();
    let ibm_accessor = glb.f32_accessor(&ibm, AccessorType::Mat4, None, false);

    // The clip: every bone but the root gets a rotation channel over the shared key times.
    let poses = clip_poses();
    let times: Vec<f32> = clip_times(&poses).into_iter().map(|t| t as f32).collect();
    let time_accessor = glb.f32_accessor(&times, AccessorType::Scalar, None, true);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for bone in 1..19 {
        let quats: Vec<f32> = poses
            .iter()
            .flat_map(|pose| {
                let q = pose[bone].normalize();
                [q.x, q.y, q.z, q.w].map(|c| c as f32)
            })
            .collect();
        let output = glb.f32_accessor(&quats, AccessorType::Vec4, None, false);
        channels
            .push(json!({"sampler": samplers.len(), "target": {"node": bone, "path": "rotation"}}));
        samplers.push(json!({"input": time_accessor, "output": output, "interpolation": "LINEAR"}));
    }

    let mut nodes: Vec<Value> = (0..19)
        .map(|b| {
            let local = match BONE_PARENTS[b] {
                Some(p) => joints[b] - joints[p],
                None => joints[b],
            };
            let local = (local * 1e6).round() / 1e6;
            let mut node =
                json!({"name": BONE_NAMES[b], "translation": [local.x, local.y, local.z]});
            let children: Vec<usize> = (0..19).filter(|&c| BONE_PARENTS[c] == Some(b)).collect();
            if !children.is_empty() {
                node["children"] = json!(children);
            }
            node
        })
        .collect();
    nodes.push(json!({"name": "humanoid_body", "mesh": 0, "skin": 0}));

    let document = json!({
        "asset": {
            "version": "2.0",
            "generator": "marionette-rig make_humanoid (procedural)",
        },
        "scene": 0,
        "scenes": [{"name": "humanoid", "nodes": [0, 19]}],
        "nodes": nodes,
        "skins": [{"name": "humanoid", "inverseBindMatrices": ibm_accessor, "joints": (0..19).collect::<Vec<_>>(), "skeleton": 0}],
        "meshes": [{
            "name": "humanoid_body",
            "primitives": [{
                "attributes": {"POSITION": 0, "NORMAL": 1, "JOINTS_0": 2, "WEIGHTS_0": 3},
                "indices": 4,
                "material": 0,
                "mode": 4,
            }],
        }],
        "materials": [{
            "name": "skin",
            "pbrMetallicRoughness": {
                "baseColorFactor": [0.8, 0.6, 0.49, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 0.7,
            },
        }],
        "animations": [{"name": CLIP_NAME, "samplers": samplers, "channels": channels}],
    });
    glb.finish(document)
        .expect("the humanoid is a JSON object of well under 4 GiB")
}

// ---------------------------------------------------------------------------------------------
// Measuring: the volume and centre of the union of the closed shells.
// ---------------------------------------------------------------------------------------------

/// Volume (m^3) and centroid of the region enclosed by a mesh made of closed, outward-facing
/// shells that may overlap (the union counts once). Lines parallel to X on a 4 mm grid in
/// (y, z) cross the triangles; along each line the crossings are summed as a winding number
/// (+1 entering, -1 leaving) and the stretches where it is positive are inside.
pub fn union_volume_and_centroid(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
) -> (f64, [f64; 3]) {
    const STEP: f64 = 0.004;
    let p: Vec<DVec3> = positions
        .iter()
        .map(|q| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64))
        .collect();
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for q in &p {
        lo = lo.min(*q);
        hi = hi.max(*q);
    }
    if p.is_empty() {
        return (0.0, [0.0; 3]);
    }
    let ny = ((hi.y - lo.y) / STEP).ceil() as usize + 1;
    let nz = ((hi.z - lo.z) / STEP).ceil() as usize + 1;
    // Slightly off the grid so no line runs exactly through a vertex or along an edge.
    let line_y = |j: usize| lo.y + (j as f64 + 0.5) * STEP + 1.37e-7;
    let line_z = |k: usize| lo.z + (k as f64 + 0.5) * STEP + 2.91e-7;
    let mut hits: Vec<Vec<(f64, i32)>> = vec![Vec::new(); ny * nz];
    for t in triangles {
        let [a, b, c] = t.map(|i| p[i as usize]);
        let normal = (b - a).cross(c - a);
        if normal.x == 0.0 {
            continue;
        }
        let winding = if normal.x < 0.0 { 1 } else { -1 };
        let index = |v: f64, o: f64| ((v - o) / STEP - 0.5).max(0.0);
        let j0 = index(a.y.min(b.y).min(c.y), lo.y).floor() as usize;
        let j1 = (index(a.y.max(b.y).max(c.y), lo.y).ceil() as usize).min(ny - 1);
        let k0 = index(a.z.min(b.z).min(c.z), lo.z).floor() as usize;
        let k1 = (index(a.z.max(b.z).max(c.z), lo.z).ceil() as usize).min(nz - 1);
        for j in j0..=j1 {
            for k in k0..=k1 {
                let (y, z) = (line_y(j), line_z(k));
                // Barycentric coordinates of (y, z) in the triangle's projection.
                let det = (b.y - a.y) * (c.z - a.z) - (c.y - a.y) * (b.z - a.z);
                let l1 = ((y - a.y) * (c.z - a.z) - (c.y - a.y) * (z - a.z)) / det;
                let l2 = ((b.y - a.y) * (z - a.z) - (y - a.y) * (b.z - a.z)) / det;
                let l0 = 1.0 - l1 - l2;
                if l0 >= 0.0 && l1 >= 0.0 && l2 >= 0.0 {
                    let x = l0 * a.x + l1 * b.x + l2 * c.x;
                    hits[j * nz + k].push((x, winding));
                }
            }
        }
    }
    let mut volume = 0.0;
    let mut moment = DVec3::ZERO;
    for j in 0..ny {
        for k in 0..nz {
            let line = &mut hits[j * nz + k];
            line.sort_by(|u, v| u.0.total_cmp(&v.0));
            let mut depth = 0;
            let mut start = 0.0;
            for &(x, w) in line.iter() {
                let was_inside = depth > 0;
                depth += w;
                if !was_inside && depth > 0 {
                    start = x;
                } else if was_inside && depth <= 0 {
                    let dv = (x - start) * STEP * STEP;
                    volume += dv;
                    moment += DVec3::new(0.5 * (x + start), line_y(j), line_z(k)) * dv;
                }
            }
        }
    }
    let centroid = if volume > 0.0 {
        moment / volume
    } else {
        DVec3::ZERO
    };
    (volume, centroid.to_array())
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut out = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/humanoid.glb");
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => out = PathBuf::from(args.next().ok_or("--out needs a path")?),
            "-h" | "--help" => {
                println!("usage: make_humanoid [--out PATH]   (default: assets/humanoid.glb)");
                return Ok(());
            }
            other => return Err(format!("unknown argument {other:?} (try --help)").into()),
        }
    }
    let bytes = generate();
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&out, &bytes)?;
    // The limits and properties files beside it (only when writing the shipped model).
    if out.file_name().is_some_and(|n| n == "humanoid.glb") {
        let dir = out.parent().map(PathBuf::from).unwrap_or_default();
        marionette_rig::limits::humanoid_limits().save(dir.join("humanoid.limits.toml"))?;
        marionette_rig::humanoid::humanoid_properties()
            .save(dir.join("humanoid.properties.toml"))?;
        println!(
            "wrote {} and {}",
            dir.join("humanoid.limits.toml").display(),
            dir.join("humanoid.properties.toml").display()
        );
    }
    let out = std::fs::canonicalize(&out).unwrap_or(out);

    // Load it back through the gltf crate, as the rig will.
    let (document, buffers, _) = gltf::import(&out)?;
    let mesh = document.meshes().next().ok_or("no mesh")?;
    let primitive = mesh.primitives().next().ok_or("no primitive")?;
    let reader = primitive.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
    let positions: Vec<[f32; 3]> = reader.read_positions().ok_or("no positions")?.collect();
    let indices: Vec<u32> = reader
        .read_indices()
        .ok_or("no indices")?
        .into_u32()
        .collect();
    let triangles: Vec<[u32; 3]> = indices.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let (y_min, y_max) = positions.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
        (lo.min(p[1]), hi.max(p[1]))
    });
    let (volume, com) = union_volume_and_centroid(&positions, &triangles);
    let skin = document.skins().next().ok_or("no skin")?;
    let clip = document
        .animations()
        .find(|a| a.name() == Some(CLIP_NAME))
        .ok_or("no clip")?;
    let duration = clip
        .channels()
        .filter_map(|c| {
            c.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]))
                .read_inputs()
        })
        .flat_map(|i| i.last())
        .fold(0.0f32, f32::max);
    println!("wrote {} ({} bytes)", out.display(), bytes.len());
    println!(
        "  {} vertices, {} triangles, {} joints, clip {CLIP_NAME:?} {duration:.2} s",
        positions.len(),
        triangles.len(),
        skin.joints().count()
    );
    println!(
        "  height {:.4} m, volume {volume:.5} m^3 (70 kg at 1000 kg/m^3 = 0.070)",
        y_max - y_min
    );
    println!(
        "  foot {:.3} m long, heel {:.3} m behind the ankle; centre of volume ({:.3}, {:.3}, {:.3}) m",
        FOOT_LEN, HEEL_BACK, com[0], com[1], com[2]
    );
    Ok(())
}
