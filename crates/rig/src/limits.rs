//! The two human-editable TOML files of a rig: the **limits file** ([`LimitsFile`]: per joint,
//! the ranges of twist, swing and translation and the drive gains) and the **properties file**
//! ([`PropertiesFile`]: per bone, density, friction, restitution and whether it collides,
//! plus a target mass and the minimum hull thickness). Both are keyed by part names (the
//! canonical bone names of [`crate::names`], or a bone's own name when it has none); both
//! keep the comment lines at their top and write themselves back the same way. This module
//! also owns the shipped humanoid's limits from the biomechanics literature
//! ([`humanoid_limits`], [`HUMANOID_JOINTS`]).
//!
//! # The limits file
//!
//! ```toml
//! # Comment lines at the top are kept as the file's header.
//! [joints.upper_arm_l]           # the CHILD bone of the joint
//! twist_deg = [-80.0, 80.0]      # [min, max] in degrees, or "free", or "locked"
//! swing_y_deg = [-130.0, 45.0]
//! swing_z_deg = "free"
//! translation_m = "locked"       # or "free", or [[min, max], [min, max], [min, max]]
//! frequency_hz = 4.0
//! damping_ratio = 1.0
//! ```
//!
//! Degrees in the file only (the fields end in `_deg`), radians in the API
//! ([`JointLimits`]). The angles are the physics core's: twist about the joint frame's X axis
//! (along the child bone, from its head to its tail), swing_y and swing_z the Y and Z
//! components of the swing's rotation vector. A field left out takes the value of
//! [`JointLimits::default`] (rotation free, translation locked, 4 Hz, damping ratio 1); each
//! item of a `translation_m` array may also be `"free"` or `"locked"`. Errors name the file,
//! the bone, the field and its line: an unknown field, a value that is not a number, min
//! above max, an angle outside [-180, 180] degrees, a negative gain; and, when the file is
//! applied to a ragdoll, a bone the ragdoll does not have.
//!
//! # The properties file
//!
//! ```toml
//! # Comment lines at the top are kept as the file's header.
//! target_mass_kg = 70.0          # optional: scale every mass so that the total is this
//! min_thickness_m = 0.01         # no hull thinner than this (m)
//!
//! [defaults]                     # optional: what bones not listed below get
//! density_kg_m3 = 1000.0
//! friction = 0.8
//! restitution = 0.0
//!
//! [bones.hand_l]                 # any subset of the four fields
//! density_kg_m3 = 1100.0
//! collides = false
//! ```
//!
//! It is a file of its own (not a section of the limits file) because it feeds a different
//! step: the properties are used when the bodies are built ([`PropertiesFile::apply_to`]
//! fills [`BuildOptions`]), the limits after ([`LimitsFile::apply`]).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use crate::build::{BoneProperties as BoneOverrides, BuildOptions};
use crate::error::RigError;
use crate::names::toml_key;
use crate::settings::{AngleRange, JointLimits, LinearRange, RagdollSettings};

/// Fields of a joint table, in the order they are written.
const JOINT_FIELDS: [&str; 6] = [
    "twist_deg",
    "swing_y_deg",
    "swing_z_deg",
    "translation_m",
    "frequency_hz",
    "damping_ratio",
];

/// Largest magnitude of an angle in the file (degrees).
const MAX_ANGLE_DEG: f64 = 180.0;

/// The range of one angular axis as the file says it (degrees).
#[derive(Clone, Copy, Debug, PartialEq)]
enum DegRange {
    Free,
    Locked,
    Limited(f64, f64),
}

/// The range of one linear axis as the file says it (m).
#[derive(Clone, Copy, Debug, PartialEq)]
enum MetreRange {
    Free,
    Locked,
    Limited(f64, f64),
}

/// One joint's table, in the file's units. Kept in degrees so that a file read and written
/// back says exactly what it said.
#[derive(Clone, Copy, Debug, PartialEq)]
struct JointEntry {
    twist: DegRange,
    swing_y: DegRange,
    swing_z: DegRange,
    translation: [MetreRange; 3],
    frequency_hz: f64,
    damping_ratio: f64,
}

impl Default for JointEntry {
    fn default() -> Self {
        let d = JointLimits::default();
        JointEntry {
            twist: DegRange::Free,
            swing_y: DegRange::Free,
            swing_z: DegRange::Free,
            translation: [MetreRange::Locked; 3],
            frequency_hz: d.frequency_hz as f64,
            damping_ratio: d.damping_ratio as f64,
        }
    }
}

/// Rounds to a multiple of `1 / per_unit` (what `set` keeps of an f32 converted to the
/// file's unit, so that -80 degrees given in radians reads -80.0, not -80.0000025). Dividing
/// by the exact `per_unit` gives the double nearest the decimal, so it prints short.
fn round_to(x: f64, per_unit: f64) -> f64 {
    (x * per_unit).round() / per_unit
}

impl DegRange {
    fn to_radians(self) -> AngleRange {
        match self {
            DegRange::Free => AngleRange::Free,
            DegRange::Locked => AngleRange::Locked,
            DegRange::Limited(min, max) => AngleRange::Limited {
                min: min.to_radians() as f32,
                max: max.to_radians() as f32,
            },
        }
    }

    fn from_radians(r: AngleRange) -> Result<DegRange, String> {
        Ok(match r {
            AngleRange::Free => DegRange::Free,
            AngleRange::Locked => DegRange::Locked,
            AngleRange::Limited { min, max } => {
                let min = round_to((min as f64).to_degrees(), 1e4);
                let max = round_to((max as f64).to_degrees(), 1e4);
                check_angle_pair(min, max)?;
                DegRange::Limited(min, max)
            }
        })
    }
}

impl MetreRange {
    fn to_range(self) -> LinearRange {
        match self {
            MetreRange::Free => LinearRange::Free,
            MetreRange::Locked => LinearRange::Locked,
            MetreRange::Limited(min, max) => LinearRange::Limited {
                min: min as f32,
                max: max as f32,
            },
        }
    }

    fn from_range(r: LinearRange) -> Result<MetreRange, String> {
        Ok(match r {
            LinearRange::Free => MetreRange::Free,
            LinearRange::Locked => MetreRange::Locked,
            LinearRange::Limited { min, max } => {
                let min = round_to(min as f64, 1e7);
                let max = round_to(max as f64, 1e7);
                check_pair(min, max)?;
                MetreRange::Limited(min, max)
            }
        })
    }
}

fn check_pair(min: f64, max: f64) -> Result<(), String> {
    if !min.is_finite() || !max.is_finite() {
        return Err(format!(
            "the bounds must be finite numbers, got [{min}, {max}]"
        ));
    }
    if min > max {
        return Err(format!("min {min} is above max {max}"));
    }
    Ok(())
}

fn check_angle_pair(min: f64, max: f64) -> Result<(), String> {
    check_pair(min, max)?;
    for v in [min, max] {
        if v.abs() > MAX_ANGLE_DEG {
            return Err(format!(
                "{v} degrees is outside [-{MAX_ANGLE_DEG}, {MAX_ANGLE_DEG}]"
            ));
        }
    }
    Ok(())
}

fn check_gain(v: f64) -> Result<(), String> {
    if !v.is_finite() || v < 0.0 {
        return Err(format!("must be a finite number >= 0, got {v}"));
    }
    Ok(())
}

impl JointEntry {
    fn to_limits(self) -> JointLimits {
        JointLimits {
            twist: self.twist.to_radians(),
            swing_y: self.swing_y.to_radians(),
            swing_z: self.swing_z.to_radians(),
            linear: self.translation.map(MetreRange::to_range),
            frequency_hz: self.frequency_hz as f32,
            damping_ratio: self.damping_ratio as f32,
        }
    }

    /// From API values; the error names the field.
    fn from_limits(l: &JointLimits) -> Result<JointEntry, String> {
        let field = |name: &str, e: String| format!("{name}: {e}");
        let mut translation = [MetreRange::Locked; 3];
        for (k, r) in l.linear.iter().enumerate() {
            translation[k] =
                MetreRange::from_range(*r).map_err(|e| field(&format!("translation_m[{k}]"), e))?;
        }
        let frequency_hz = round_to(l.frequency_hz as f64, 1e6);
        let damping_ratio = round_to(l.damping_ratio as f64, 1e6);
        check_gain(frequency_hz).map_err(|e| field("frequency_hz", e))?;
        check_gain(damping_ratio).map_err(|e| field("damping_ratio", e))?;
        Ok(JointEntry {
            twist: DegRange::from_radians(l.twist).map_err(|e| field("twist_deg", e))?,
            swing_y: DegRange::from_radians(l.swing_y).map_err(|e| field("swing_y_deg", e))?,
            swing_z: DegRange::from_radians(l.swing_z).map_err(|e| field("swing_z_deg", e))?,
            translation,
            frequency_hz,
            damping_ratio,
        })
    }
}

// ---------------------------------------------------------------------------------------
// Reading TOML values with messages that name the bone, the field and the line.

/// Line (1-based) of byte offset `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    text.as_bytes()[..at.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// Where a value is, for messages: "joints.upper_arm_l.twist_deg (line 4)".
struct At<'a> {
    key: String,
    text: &'a str,
    span: std::ops::Range<usize>,
}

impl At<'_> {
    fn err(&self, path: &Path, message: impl std::fmt::Display) -> RigError {
        RigError::settings(
            path,
            format!(
                "{} (line {}): {message}",
                self.key,
                line_of(self.text, self.span.start)
            ),
        )
    }
}

fn describe(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("the string \"{s}\""),
        other => format!("{} `{other}`", other.type_str()),
    }
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// `[min, max]` of numbers.
fn number_pair(v: &toml::Value) -> Option<(f64, f64)> {
    match v {
        toml::Value::Array(a) if a.len() == 2 => Some((number(&a[0])?, number(&a[1])?)),
        _ => None,
    }
}

/// `"free"` or `"locked"` (any case): `Some(true)` for free.
fn free_or_locked(v: &toml::Value) -> Option<bool> {
    match v {
        toml::Value::String(s) if s.eq_ignore_ascii_case("free") => Some(true),
        toml::Value::String(s) if s.eq_ignore_ascii_case("locked") => Some(false),
        _ => None,
    }
}

fn parse_angle(v: &toml::Value, at: &At, path: &Path) -> Result<DegRange, RigError> {
    if let Some(free) = free_or_locked(v) {
        return Ok(if free {
            DegRange::Free
        } else {
            DegRange::Locked
        });
    }
    let Some((min, max)) = number_pair(v) else {
        return Err(at.err(
            path,
            format!(
                "expected [min, max] in degrees (two numbers), \"free\" or \"locked\", found {}",
                describe(v)
            ),
        ));
    };
    check_angle_pair(min, max).map_err(|e| at.err(path, e))?;
    Ok(DegRange::Limited(min, max))
}

fn parse_translation(v: &toml::Value, at: &At, path: &Path) -> Result<[MetreRange; 3], RigError> {
    if let Some(free) = free_or_locked(v) {
        return Ok([if free {
            MetreRange::Free
        } else {
            MetreRange::Locked
        }; 3]);
    }
    let expected = "expected \"locked\", \"free\" or [[min, max], [min, max], [min, max]] in \
                    metres (each item may also be \"free\" or \"locked\")";
    let toml::Value::Array(items) = v else {
        return Err(at.err(path, format!("{expected}, found {}", describe(v))));
    };
    if items.len() != 3 {
        return Err(at.err(
            path,
            format!("{expected}, found an array of {} items", items.len()),
        ));
    }
    let mut out = [MetreRange::Locked; 3];
    for (k, item) in items.iter().enumerate() {
        out[k] = if let Some(free) = free_or_locked(item) {
            if free {
                MetreRange::Free
            } else {
                MetreRange::Locked
            }
        } else if let Some((min, max)) = number_pair(item) {
            check_pair(min, max).map_err(|e| at.err(path, format!("axis {k}: {e}")))?;
            MetreRange::Limited(min, max)
        } else {
            return Err(at.err(
                path,
                format!("axis {k}: {expected}, found {}", describe(item)),
            ));
        };
    }
    Ok(out)
}

fn parse_gain(v: &toml::Value, at: &At, path: &Path) -> Result<f64, RigError> {
    let Some(x) = number(v) else {
        return Err(at.err(path, format!("expected a number, found {}", describe(v))));
    };
    check_gain(x).map_err(|e| at.err(path, e))?;
    Ok(x)
}

/// The comment lines at the top of `text`, without their `#` and one following space.
fn read_header(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| l.trim_end_matches('\r'))
        .take_while(|l| l.trim_start().starts_with('#'))
        .map(|l| {
            let l = l.trim_start().trim_start_matches('#');
            l.strip_prefix(' ').unwrap_or(l).trim_end().to_owned()
        })
        .collect()
}

fn write_header(out: &mut String, header: &[String]) {
    for line in header {
        if line.is_empty() {
            out.push_str("#\n");
        } else {
            let _ = writeln!(out, "# {line}");
        }
    }
    if !header.is_empty() {
        out.push('\n');
    }
}

/// A float as TOML: the shortest text that reads back as the same number, always with a
/// decimal point or exponent so that it stays a float.
fn toml_float(x: f64) -> String {
    format!("{x:?}")
}

fn toml_f32(x: f32) -> String {
    // The shortest text of the f32, so that 0.8f32 writes 0.8.
    format!("{x:?}")
}

fn read_file(path: &Path) -> Result<String, RigError> {
    std::fs::read_to_string(path).map_err(|source| RigError::Io {
        path: path.to_owned(),
        source,
    })
}

fn write_file(path: &Path, text: &str) -> Result<(), RigError> {
    std::fs::write(path, text).map_err(|source| RigError::Io {
        path: path.to_owned(),
        source,
    })
}

/// A TOML table whose values know where they are in the text.
type SpannedTable = BTreeMap<String, Spanned<toml::Value>>;

/// The limits file as toml reads it, before validation.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLimits {
    #[serde(default)]
    joints: BTreeMap<String, Spanned<SpannedTable>>,
}

/// Entries of a table of tables, in the order the file gives them (toml sorts them by key;
/// the spans say where each one starts).
fn in_file_order<T>(map: BTreeMap<String, Spanned<T>>) -> Vec<(String, Spanned<T>)> {
    let mut entries: Vec<(String, Spanned<T>)> = map.into_iter().collect();
    entries.sort_by_key(|(_, v)| v.span().start);
    entries
}

// ---------------------------------------------------------------------------------------
// The limits file.

/// The limits file: per joint (keyed by its child part's name), the ranges of twist, swing
/// and translation and the drive gains, plus the comment lines at the top of the file. See
/// the module documentation for the format.
///
/// Two files are equal when their header and their joints (in order) are; where a file was
/// read from is not compared.
///
/// ```
/// use marionette_rig::limits::LimitsFile;
/// use marionette_rig::{AngleRange, JointLimits};
///
/// let text = "[joints.forearm_l]\nswing_y_deg = [-150.0, 5.0]\nswing_z_deg = \"locked\"\n";
/// let file = LimitsFile::from_toml_str(text, "arm.limits.toml").unwrap();
/// let limits = file.get("forearm_l").unwrap();
/// assert_eq!(limits.swing_z, AngleRange::Locked);
/// assert_eq!(limits.twist, AngleRange::Free); // left out: the default
/// let AngleRange::Limited { min, max } = limits.swing_y else { panic!() };
/// assert!((min - (-150f32).to_radians()).abs() < 1e-6 && (max - 5f32.to_radians()).abs() < 1e-6);
/// // Written back and read again: the same file.
/// let again = LimitsFile::from_toml_str(&file.to_toml_string(), "copy.toml").unwrap();
/// assert_eq!(again, file);
/// ```
#[derive(Clone, Debug)]
pub struct LimitsFile {
    /// The comment lines at the top of the file, without their `# `.
    pub header: Vec<String>,
    joints: Vec<(String, JointEntry)>,
    origin: PathBuf,
}

impl PartialEq for LimitsFile {
    fn eq(&self, other: &Self) -> bool {
        self.header == other.header && self.joints == other.joints
    }
}

/// The header of a file written by [`LimitsFile::default_for`]: how to edit it.
fn format_help() -> Vec<String> {
    [
        "One [joints.<bone>] table per joint, named by the joint's child bone.",
        "Angles in degrees, in the physics core's convention: twist about the joint frame's X",
        "axis (along the child bone, from its head to its tail), swing_y and swing_z about its",
        "Y and Z axes. Each angle: [min, max] (within -180..180), \"free\" or \"locked\".",
        "translation_m: \"locked\", \"free\" or [[min, max], [min, max], [min, max]] (metres,",
        "X Y Z; each item may also be \"free\" or \"locked\").",
        "frequency_hz, damping_ratio: gains of the drives that controllers put on the joint.",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect()
}

impl LimitsFile {
    /// Where the file came from (a path, or a description for files made in memory); errors
    /// name it.
    pub fn origin(&self) -> &Path {
        &self.origin
    }

    /// Names the file's origin (for files made in memory: errors name it).
    pub fn set_origin(&mut self, origin: impl Into<PathBuf>) {
        self.origin = origin.into();
    }

    /// A file for `bone_names` (the joints' child parts, see
    /// [`LimitsFile::default_for_settings`]) with every rotation free, every translation
    /// locked and the [`JointLimits::default`] gains: what a user edits when a model has no
    /// limits file. A name given twice gets one table.
    pub fn default_for(bone_names: &[String]) -> LimitsFile {
        let mut header = vec![
            "Marionette joint limits: every rotation free, every translation locked. Edit to taste."
                .to_owned(),
            String::new(),
        ];
        header.extend(format_help());
        let mut file = LimitsFile {
            header,
            joints: Vec::new(),
            origin: PathBuf::from("default limits"),
        };
        for name in bone_names {
            if file.index(name).is_none() {
                file.joints.push((name.clone(), JointEntry::default()));
            }
        }
        file
    }

    /// [`LimitsFile::default_for`] the child parts of `settings`' joints, in joint order.
    pub fn default_for_settings(settings: &RagdollSettings) -> LimitsFile {
        LimitsFile::default_for(&joint_child_names(settings))
    }

    /// A file that says what `settings`' joints have now (for example after
    /// [`LimitsFile::apply`], or to save limits set in code). Errors when a limit is not
    /// finite, has min above max or an angle beyond 180 degrees.
    pub fn from_settings(settings: &RagdollSettings) -> Result<LimitsFile, RigError> {
        let mut file = LimitsFile::default_for(&[]);
        file.header = vec![
            format!("Marionette joint limits of {}.", settings.source),
            String::new(),
        ];
        file.header.extend(format_help());
        file.origin = PathBuf::from(format!("limits of {}", settings.source));
        for j in &settings.joints {
            let name = settings
                .parts
                .get(j.child)
                .map(|p| p.name.clone())
                .unwrap_or_else(|| format!("part_{}", j.child));
            file.set(&name, j.limits)?;
        }
        Ok(file)
    }

    /// Parses a limits file; `path` names it in errors (see the module documentation for
    /// what is checked).
    pub fn from_toml_str(text: &str, path: impl AsRef<Path>) -> Result<LimitsFile, RigError> {
        let path = path.as_ref();
        let raw: RawLimits = toml::from_str(text)
            .map_err(|e| RigError::settings(path, format!("not a valid TOML file: {e}")))?;
        let mut joints = Vec::new();
        for (bone, table) in in_file_order(raw.joints) {
            let mut entry = JointEntry::default();
            for (field, value) in table.into_inner() {
                let at = At {
                    key: format!("joints.{bone}.{field}"),
                    text,
                    span: value.span(),
                };
                let v = value.get_ref();
                match field.as_str() {
                    "twist_deg" => entry.twist = parse_angle(v, &at, path)?,
                    "swing_y_deg" => entry.swing_y = parse_angle(v, &at, path)?,
                    "swing_z_deg" => entry.swing_z = parse_angle(v, &at, path)?,
                    "translation_m" => entry.translation = parse_translation(v, &at, path)?,
                    "frequency_hz" => entry.frequency_hz = parse_gain(v, &at, path)?,
                    "damping_ratio" => entry.damping_ratio = parse_gain(v, &at, path)?,
                    _ => {
                        return Err(at.err(
                            path,
                            format!(
                                "unknown field `{field}` for bone `{bone}` (the fields are {})",
                                JOINT_FIELDS.join(", ")
                            ),
                        ));
                    }
                }
            }
            joints.push((bone, entry));
        }
        Ok(LimitsFile {
            header: read_header(text),
            joints,
            origin: path.to_owned(),
        })
    }

    /// Reads a limits file.
    pub fn load(path: impl AsRef<Path>) -> Result<LimitsFile, RigError> {
        let path = path.as_ref();
        LimitsFile::from_toml_str(&read_file(path)?, path)
    }

    /// The file's text: the header as comment lines, then one table per joint with every
    /// field written out.
    pub fn to_toml_string(&self) -> String {
        let mut out = String::new();
        write_header(&mut out, &self.header);
        for (i, (name, e)) in self.joints.iter().enumerate() {
            if i > 0 {
                out.push('\n');
            }
            let _ = writeln!(out, "[joints.{}]", toml_key(name));
            let _ = writeln!(out, "twist_deg = {}", angle_text(e.twist));
            let _ = writeln!(out, "swing_y_deg = {}", angle_text(e.swing_y));
            let _ = writeln!(out, "swing_z_deg = {}", angle_text(e.swing_z));
            let _ = writeln!(out, "translation_m = {}", translation_text(&e.translation));
            let _ = writeln!(out, "frequency_hz = {}", toml_float(e.frequency_hz));
            let _ = writeln!(out, "damping_ratio = {}", toml_float(e.damping_ratio));
        }
        out
    }

    /// Writes the file to `path` (exactly there: the caller chooses where, nothing is
    /// written beside a model unasked). The folder must exist.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), RigError> {
        write_file(path.as_ref(), &self.to_toml_string())
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|(n, _)| n == name)
    }

    /// The limits of the joint whose child is `name` (radians), or `None` when the file
    /// has no table for it.
    pub fn get(&self, name: &str) -> Option<JointLimits> {
        self.index(name).map(|i| self.joints[i].1.to_limits())
    }

    /// Sets (or adds, at the end) the limits of the joint whose child is `name`. Angles are
    /// kept to 1e-4 degree, lengths to 1e-7 m, gains to 1e-6. Errors
    /// ([`RigError::InvalidSettings`]) when a value is not finite, min is above max, an
    /// angle is beyond 180 degrees or a gain is negative; the file is then unchanged.
    pub fn set(&mut self, name: &str, limits: JointLimits) -> Result<(), RigError> {
        let entry = JointEntry::from_limits(&limits)
            .map_err(|e| RigError::settings(&self.origin, format!("joints.{name}.{e}")))?;
        match self.index(name) {
            Some(i) => self.joints[i].1 = entry,
            None => self.joints.push((name.to_owned(), entry)),
        }
        Ok(())
    }

    /// Removes the table of `name`; whether there was one.
    pub fn remove(&mut self, name: &str) -> bool {
        match self.index(name) {
            Some(i) => {
                self.joints.remove(i);
                true
            }
            None => false,
        }
    }

    /// The bones the file has a table for, in file order.
    pub fn names(&self) -> impl Iterator<Item = &str> + '_ {
        self.joints.iter().map(|(n, _)| n.as_str())
    }

    /// Number of joint tables.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether the file has no joint table.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// Sets the limits of every joint of `settings` that the file names, by the name of the
    /// joint's child part; joints the file does not name keep theirs. All or nothing: errors
    /// ([`RigError::InvalidSettings`] naming this file and the bone) leave `settings`
    /// unchanged: a bone with no part of that name, or a part that is the child of no joint
    /// (a root).
    pub fn apply(&self, settings: &mut RagdollSettings) -> Result<(), RigError> {
        let mut plan = Vec::with_capacity(self.joints.len());
        for (name, entry) in &self.joints {
            let Some(part) = settings.part(name) else {
                let known = joint_child_names(settings).join(", ");
                return Err(RigError::settings(
                    &self.origin,
                    format!(
                        "joints.{name}: unknown bone `{name}`: the ragdoll of {} has no part of \
                         that name (its joints' child parts: {known})",
                        settings.source
                    ),
                ));
            };
            let Some(joint) = settings.joints.iter().position(|j| j.child == part) else {
                return Err(RigError::settings(
                    &self.origin,
                    format!(
                        "joints.{name}: part `{name}` is the child of no joint (a root of the \
                         ragdoll): its limits would go nowhere"
                    ),
                ));
            };
            plan.push((joint, entry.to_limits()));
        }
        for (joint, limits) in plan {
            settings.joints[joint].limits = limits;
        }
        Ok(())
    }
}

/// The names of the child parts of `settings`' joints, in joint order.
fn joint_child_names(settings: &RagdollSettings) -> Vec<String> {
    settings
        .joints
        .iter()
        .filter_map(|j| settings.parts.get(j.child).map(|p| p.name.clone()))
        .collect()
}

fn angle_text(r: DegRange) -> String {
    match r {
        DegRange::Free => "\"free\"".to_owned(),
        DegRange::Locked => "\"locked\"".to_owned(),
        DegRange::Limited(min, max) => format!("[{}, {}]", toml_float(min), toml_float(max)),
    }
}

fn metre_text(r: MetreRange) -> String {
    match r {
        MetreRange::Free => "\"free\"".to_owned(),
        MetreRange::Locked => "\"locked\"".to_owned(),
        MetreRange::Limited(min, max) => format!("[{}, {}]", toml_float(min), toml_float(max)),
    }
}

fn translation_text(t: &[MetreRange; 3]) -> String {
    if t.iter().all(|r| *r == MetreRange::Locked) {
        return "\"locked\"".to_owned();
    }
    if t.iter().all(|r| *r == MetreRange::Free) {
        return "\"free\"".to_owned();
    }
    format!(
        "[{}, {}, {}]",
        metre_text(t[0]),
        metre_text(t[1]),
        metre_text(t[2])
    )
}

// ---------------------------------------------------------------------------------------
// The shipped humanoid's limits.

/// The range of one axis of a humanoid joint, from the bind pose, in the joint frame's sign
/// convention (see [`HUMANOID_JOINTS`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ClinicalRange {
    /// Held at zero (the axes a hinge does not turn about).
    Locked,
    /// From `min_deg` (the `negative` clinical motion) to `max_deg` (the `positive` one),
    /// degrees from the bind pose.
    Range {
        /// The clinical motion towards negative angles.
        negative: &'static str,
        /// Lower bound (degrees, <= 0).
        min_deg: f64,
        /// The clinical motion towards positive angles.
        positive: &'static str,
        /// Upper bound (degrees, >= 0).
        max_deg: f64,
    },
}

impl ClinicalRange {
    const fn new(
        negative: &'static str,
        min_deg: f64,
        positive: &'static str,
        max_deg: f64,
    ) -> Self {
        ClinicalRange::Range {
            negative,
            min_deg,
            positive,
            max_deg,
        }
    }

    /// The same range seen from the mirrored (right) joint when the axis changes sign.
    fn mirrored(self, negates: bool) -> Self {
        match self {
            ClinicalRange::Range {
                negative,
                min_deg,
                positive,
                max_deg,
            } if negates => ClinicalRange::Range {
                negative: positive,
                min_deg: -max_deg,
                positive: negative,
                max_deg: -min_deg,
            },
            other => other,
        }
    }

    fn to_deg_range(self) -> DegRange {
        match self {
            ClinicalRange::Locked => DegRange::Locked,
            ClinicalRange::Range {
                min_deg, max_deg, ..
            } => DegRange::Limited(min_deg, max_deg),
        }
    }

    fn describe(self) -> String {
        match self {
            ClinicalRange::Locked => "locked".to_owned(),
            ClinicalRange::Range {
                negative, positive, ..
            } => format!("+ {positive}, - {negative}"),
        }
    }
}

/// One joint of the shipped humanoid: the clinical ranges of motion converted to the joint's
/// axes. For the limbs the left side is given; the right one is its mirror image
/// ([`HUMANOID_MIRRORED_AXES`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClinicalJoint {
    /// The joint's child bone (canonical name).
    pub bone: &'static str,
    /// Twist about X (along the child bone).
    pub twist: ClinicalRange,
    /// Swing about Y.
    pub swing_y: ClinicalRange,
    /// Swing about Z.
    pub swing_z: ClinicalRange,
    /// Where the numbers come from, and what was simplified.
    pub note: &'static str,
}

/// Which of (twist, swing_y, swing_z) change sign from a left limb joint to the right one.
/// With frames whose Z is the mirror-symmetric forward direction and `Y = Z x X`, mirroring
/// the body left to right turns a rotation about X or Z into one of the opposite sense and
/// keeps the sense about Y.
pub const HUMANOID_MIRRORED_AXES: [bool; 3] = [true, false, true];

/// The shipped humanoid's ranges of motion, per joint, from the bind pose, in degrees.
///
/// **Sources.** For the limbs and the thoracolumbar spine, the average adult ranges of
/// motion of the American Academy of Orthopaedic Surgeons (*Joint Motion: Method of
/// Measuring and Recording*, AAOS, 1965), as tabulated in C. C. Norkin and D. J. White,
/// *Measurement of Joint Motion: A Guide to Goniometry* (F. A. Davis), appendix A: shoulder
/// flexion 180, extension 60, abduction 180, internal rotation 70 and external rotation 90
/// (arm abducted 90); elbow flexion 150, extension 0; pronation and supination 80 from the
/// thumb-up position; wrist flexion 80, extension 70, radial deviation 20, ulnar 30; hip
/// flexion 120, extension 30, abduction 45, adduction 30, internal and external rotation 45;
/// knee flexion 135; ankle dorsiflexion 20, plantarflexion 50, inversion 35, eversion 15;
/// thoracolumbar flexion 80, extension 25, lateral flexion 35, rotation 45. For the cervical
/// spine, the American Medical Association's values tabulated beside them (flexion 50,
/// extension 60, lateral flexion 45, rotation 80).
///
/// **Simplified for simulation**: the spine's and the neck's motion is split over the two
/// joints that carry it (the split is ours); the elbow and the knee, whose clinical
/// extension stops at straight (the bind pose), get 5 degrees past it so that the rest pose
/// does not sit on the stop; the hinges' other swing axis is locked; the clavicle (which the
/// tables do not list) and the wrist's twist get small ranges. No other range has zero
/// width. The shipped humanoid's range-of-motion clip (`make_humanoid`) stays within these.
///
/// **Convention.** The bind pose: standing, arms horizontal (T-pose) with the palms down,
/// legs straight, feet flat and pointing forward, facing +Z, Y up (the character's left is
/// +X). Each joint frame is the child's body frame ([`crate::build`]): X along the child
/// bone, from its head to its tail; Z the model's forward (+Z) made perpendicular to X (for
/// the foot, which points forward, the model's up made perpendicular to it); Y = Z x X.
/// That is: spine, neck, head: X up, Y the character's right, Z forward; left arm: X out to
/// the left, Y up, Z forward; legs: X down, Y the character's left, Z forward; foot: X
/// forward, Y left, Z up. A positive angle about an axis turns by the right-hand rule, and
/// the swing's sense is the direction the child bone's tip moves: +swing_y moves it towards
/// -Z, +swing_z towards +Y. This roll convention is what build.rs gives a bone whose bind
/// transform has no rotation (its Z axis is the model's +Z), as the shipped humanoid's do; a
/// different convention flips signs, which is why this table is a constant in one place:
/// adjust the signs here (and [`HUMANOID_MIRRORED_AXES`]) if the frames change.
pub const HUMANOID_JOINTS: [ClinicalJoint; 11] = [
    ClinicalJoint {
        bone: "spine",
        twist: ClinicalRange::new("turn to the right", -17.5, "turn to the left", 17.5),
        swing_y: ClinicalRange::new("flexion (forward)", -40.0, "extension (backward)", 15.0),
        swing_z: ClinicalRange::new(
            "lateral flexion to the left",
            -15.0,
            "lateral flexion to the right",
            15.0,
        ),
        note: "lumbar share of the thoracolumbar flexion 80, extension 25, lateral flexion 35, rotation 45",
    },
    ClinicalJoint {
        bone: "chest",
        twist: ClinicalRange::new("turn to the right", -27.5, "turn to the left", 27.5),
        swing_y: ClinicalRange::new("flexion (forward)", -40.0, "extension (backward)", 10.0),
        swing_z: ClinicalRange::new(
            "lateral flexion to the left",
            -20.0,
            "lateral flexion to the right",
            20.0,
        ),
        note: "thoracic share of the thoracolumbar ranges (most of the rotation)",
    },
    ClinicalJoint {
        bone: "neck",
        twist: ClinicalRange::new("turn to the right", -40.0, "turn to the left", 40.0),
        swing_y: ClinicalRange::new("flexion (forward)", -27.5, "extension (backward)", 32.5),
        swing_z: ClinicalRange::new(
            "lateral flexion to the left",
            -27.5,
            "lateral flexion to the right",
            27.5,
        ),
        note: "lower cervical share of the cervical flexion 50, extension 60, lateral flexion 45, rotation 80",
    },
    ClinicalJoint {
        bone: "head",
        twist: ClinicalRange::new("turn to the right", -40.0, "turn to the left", 40.0),
        swing_y: ClinicalRange::new("flexion (nod forward)", -22.5, "extension (backward)", 27.5),
        swing_z: ClinicalRange::new(
            "lateral flexion to the left",
            -17.5,
            "lateral flexion to the right",
            17.5,
        ),
        note: "upper cervical share (the atlanto-axial joint carries half the rotation)",
    },
    ClinicalJoint {
        bone: "clavicle_l",
        twist: ClinicalRange::new("backward roll", -10.0, "forward roll", 10.0),
        swing_y: ClinicalRange::new(
            "protraction (forward)",
            -20.0,
            "retraction (backward)",
            20.0,
        ),
        swing_z: ClinicalRange::new("depression", -10.0, "elevation", 30.0),
        note: "sternoclavicular motion, not in the tables: small ranges, since the scapula is not modelled",
    },
    ClinicalJoint {
        bone: "upper_arm_l",
        twist: ClinicalRange::new("external rotation", -90.0, "internal rotation", 70.0),
        swing_y: ClinicalRange::new(
            "horizontal flexion (forward)",
            -130.0,
            "horizontal extension (backward)",
            45.0,
        ),
        swing_z: ClinicalRange::new(
            "adduction (down to the side)",
            -90.0,
            "abduction (above horizontal)",
            90.0,
        ),
        note: "rotation measured at 90 degrees of abduction, the bind pose; abduction 180 less the bind pose's 90; horizontal flexion 130 and extension 45, as usually tabulated beside flexion 180 and extension 60",
    },
    ClinicalJoint {
        bone: "forearm_l",
        twist: ClinicalRange::new("supination (palm up)", -160.0, "pronation", 15.0),
        swing_y: ClinicalRange::new(
            "flexion (forearm forward)",
            -150.0,
            "extension past straight",
            5.0,
        ),
        swing_z: ClinicalRange::Locked,
        note: "elbow flexion 150, extension 0 (+5 off the stop), a hinge; the palm-down bind pose is about 90 pronated from the thumb-up zero of pronation 80 / supination 80: supination 160 from it, pronation a little (15)",
    },
    ClinicalJoint {
        bone: "hand_l",
        twist: ClinicalRange::new("axial play", -10.0, "axial play", 10.0),
        swing_y: ClinicalRange::new(
            "radial deviation (towards the thumb)",
            -20.0,
            "ulnar deviation",
            30.0,
        ),
        swing_z: ClinicalRange::new(
            "flexion (palm side, down)",
            -80.0,
            "extension (back of the hand, up)",
            70.0,
        ),
        note: "wrist flexion 80, extension 70, radial 20, ulnar 30; the wrist has no twist of its own (pronation is the forearm's): small play",
    },
    ClinicalJoint {
        bone: "thigh_l",
        twist: ClinicalRange::new("external rotation", -45.0, "internal rotation", 45.0),
        swing_y: ClinicalRange::new(
            "flexion (thigh forward)",
            -120.0,
            "extension (thigh backward)",
            30.0,
        ),
        swing_z: ClinicalRange::new("adduction", -30.0, "abduction", 45.0),
        note: "hip flexion 120, extension 30, abduction 45, adduction 30, rotation 45 each way",
    },
    ClinicalJoint {
        bone: "shin_l",
        twist: ClinicalRange::new(
            "external tibial rotation",
            -10.0,
            "internal tibial rotation",
            10.0,
        ),
        swing_y: ClinicalRange::new("hyperextension", -5.0, "flexion (foot backward)", 135.0),
        swing_z: ClinicalRange::Locked,
        note: "knee flexion 135, extension 0 (+5 off the stop); a hinge with a little axial play",
    },
    ClinicalJoint {
        bone: "foot_l",
        twist: ClinicalRange::new(
            "inversion (sole inwards)",
            -35.0,
            "eversion (sole outwards)",
            15.0,
        ),
        swing_y: ClinicalRange::new(
            "dorsiflexion (toes up)",
            -20.0,
            "plantarflexion (toes down)",
            50.0,
        ),
        swing_z: ClinicalRange::new("adduction (toes in)", -20.0, "abduction (toes out)", 10.0),
        note: "ankle dorsiflexion 20, plantarflexion 50, inversion 35, eversion 15 (about the foot's long axis); toe-in 20 and toe-out 10, the forefoot adduction and abduction that come with inversion and eversion about the oblique subtalar axis",
    },
];

/// The humanoid joint `j` for one side: `mirror` gives the right side of a `_l` joint.
fn humanoid_joint(j: &ClinicalJoint, mirror: bool) -> (String, [ClinicalRange; 3]) {
    let axes = [j.twist, j.swing_y, j.swing_z];
    if !mirror {
        return (j.bone.to_owned(), axes);
    }
    let name = format!("{}_r", j.bone.trim_end_matches("_l"));
    let mut out = axes;
    for k in 0..3 {
        out[k] = axes[k].mirrored(HUMANOID_MIRRORED_AXES[k]);
    }
    (name, out)
}

/// The limits of the shipped humanoid (`assets/humanoid.limits.toml`): the 18 joints of the
/// 19 canonical bones, from the clinical ranges of motion of the American Academy of
/// Orthopaedic Surgeons (see [`HUMANOID_JOINTS`] for the source, the conversion to the
/// joint axes and what was simplified), translations locked, the default drive gains. The
/// file's header names the source and says, per joint, which clinical motion each axis is.
///
/// ```
/// use marionette_rig::limits::humanoid_limits;
/// use marionette_rig::AngleRange;
///
/// let file = humanoid_limits();
/// assert_eq!(file.len(), 18);
/// // The knee is a hinge: flexion on swing_y, swing_z locked.
/// assert_eq!(file.get("shin_r").unwrap().swing_z, AngleRange::Locked);
/// assert!(file.to_toml_string().contains("American Academy of Orthopaedic Surgeons"));
/// ```
pub fn humanoid_limits() -> LimitsFile {
    let mut header: Vec<String> = [
        "Marionette joint limits of the shipped humanoid (assets/humanoid.glb).",
        "",
        "Source: the American Academy of Orthopaedic Surgeons (AAOS), average adult ranges",
        "of motion from Joint Motion: Method of Measuring and Recording (1965), as tabulated",
        "in C. C. Norkin and D. J. White, Measurement of Joint Motion: A Guide to Goniometry",
        "(F. A. Davis), appendix A; for the cervical spine the American Medical",
        "Association's values tabulated beside them. Simplified for simulation: the spine's",
        "and the neck's motion split over two joints each, elbow and knee 5 degrees past",
        "straight, the hinges' other swing locked, small clavicle and wrist-twist ranges.",
        "",
        "Angles from the bind pose (standing, T-pose with palms down, legs straight, feet",
        "forward, facing +Z). Joint frame: X along the child bone (head to tail), Z the model's",
        "forward made perpendicular to X (up for the foot), Y = Z x X. The right side mirrors",
        "the left: its twist and swing_z change sign. The signs follow these frames: a rig",
        "whose frames differ needs them changed.",
        "",
        "Clinical motion per axis (+ positive, - negative angles), left side:",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    let mut joints = Vec::new();
    for mirror in [false, true] {
        for j in &HUMANOID_JOINTS {
            let sided = j.bone.ends_with("_l");
            if mirror && !sided {
                continue;
            }
            let (name, axes) = humanoid_joint(j, mirror);
            if !mirror {
                header.push(format!("  {name}: {}", j.note));
                for (axis, range) in ["twist:  ", "swing_y:", "swing_z:"].iter().zip(axes) {
                    header.push(format!("    {axis} {}", range.describe()));
                }
            }
            joints.push((
                name,
                JointEntry {
                    twist: axes[0].to_deg_range(),
                    swing_y: axes[1].to_deg_range(),
                    swing_z: axes[2].to_deg_range(),
                    ..JointEntry::default()
                },
            ));
        }
    }
    // Skeleton order: trunk, left arm, right arm, left leg, right leg.
    let order = |n: &str| {
        crate::names::CANONICAL_BONES
            .iter()
            .position(|c| *c == n)
            .unwrap_or(usize::MAX)
    };
    joints.sort_by_key(|(n, _)| order(n));
    header.push(String::new());
    header.extend(format_help());
    LimitsFile {
        header,
        joints,
        origin: PathBuf::from("humanoid limits"),
    }
}

// ---------------------------------------------------------------------------------------
// The properties file.

/// A bone's physical properties, resolved (what [`PropertiesFile::get`] returns).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyProperties {
    /// Density (kg/m^3); 1000 by default, about that of the human body.
    pub density_kg_m3: f32,
    /// Friction coefficient; 0.8 by default.
    pub friction: f32,
    /// Restitution; 0 by default.
    pub restitution: f32,
    /// Whether the body collides; true by default.
    pub collides: bool,
    /// Factor on the moments of inertia (solver conditioning); 1 by default.
    pub inertia_scale: f32,
}

impl Default for BodyProperties {
    fn default() -> Self {
        BodyProperties {
            density_kg_m3: 1000.0,
            friction: 0.8,
            restitution: 0.0,
            collides: true,
            inertia_scale: 1.0,
        }
    }
}

/// Default minimum hull thickness (m).
pub const DEFAULT_MIN_THICKNESS_M: f32 = 0.01;

/// Fields of a `[bones.<bone>]` table.
const BONE_FIELDS: [&str; 5] = [
    "density_kg_m3",
    "friction",
    "restitution",
    "collides",
    "inertia_scale",
];
/// Fields of the `[defaults]` table.
const DEFAULT_FIELDS: [&str; 3] = ["density_kg_m3", "friction", "restitution"];

/// The properties file as toml reads it, before validation.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProperties {
    target_mass_kg: Option<Spanned<toml::Value>>,
    min_thickness_m: Option<Spanned<toml::Value>>,
    defaults: Option<Spanned<SpannedTable>>,
    #[serde(default)]
    bones: BTreeMap<String, Spanned<SpannedTable>>,
}

/// The properties file: global `target_mass_kg` (optional) and `min_thickness_m`, the
/// `[defaults]` every bone gets, and per-bone overrides (any subset of `density_kg_m3`,
/// `friction`, `restitution`, `collides`). See the module documentation for the format.
///
/// ```
/// use marionette_rig::limits::PropertiesFile;
///
/// let text = "target_mass_kg = 70.0\n[bones.hand_l]\ncollides = false\n";
/// let file = PropertiesFile::from_toml_str(text, "humanoid.properties.toml").unwrap();
/// assert_eq!(file.target_mass_kg, Some(70.0));
/// assert!(!file.get("hand_l").collides);
/// assert_eq!(file.get("hand_l").density_kg_m3, 1000.0);
/// assert!(file.get("head").collides);
/// ```
#[derive(Clone, Debug)]
pub struct PropertiesFile {
    /// The comment lines at the top of the file, without their `# `.
    pub header: Vec<String>,
    /// When set, every mass is scaled so that the total is this (kg).
    pub target_mass_kg: Option<f32>,
    /// No hull is thinner than this along any axis (m); 0.01 by default.
    pub min_thickness_m: f32,
    /// What bones the file does not override get (`collides` is always true here; a bone
    /// table can say false).
    pub defaults: BodyProperties,
    bones: Vec<(String, BoneOverrides)>,
    origin: PathBuf,
}

impl PartialEq for PropertiesFile {
    fn eq(&self, other: &Self) -> bool {
        self.header == other.header
            && self.target_mass_kg == other.target_mass_kg
            && self.min_thickness_m == other.min_thickness_m
            && self.defaults == other.defaults
            && self.bones == other.bones
    }
}

impl Default for PropertiesFile {
    /// No target mass, a 1 cm minimum thickness, the [`BodyProperties`] defaults, no
    /// per-bone table.
    fn default() -> Self {
        PropertiesFile {
            header: vec![
                "Marionette body properties: per bone density_kg_m3, friction, restitution,"
                    .to_owned(),
                "collides, inertia_scale ([bones.<bone>] tables); [defaults] for the others;"
                    .to_owned(),
                "target_mass_kg (optional) scales the total mass; min_thickness_m is the thinnest"
                    .to_owned(),
                "hull (m).".to_owned(),
            ],
            target_mass_kg: None,
            min_thickness_m: DEFAULT_MIN_THICKNESS_M,
            defaults: BodyProperties::default(),
            bones: Vec::new(),
            origin: PathBuf::from("default properties"),
        }
    }
}

fn positive(v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(format!("must be a finite number > 0, got {v}"))
    }
}

fn non_negative(v: f64) -> Result<(), String> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(format!("must be a finite number >= 0, got {v}"))
    }
}

fn unit_interval(v: f64) -> Result<(), String> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(format!("must be a number in [0, 1], got {v}"))
    }
}

/// The check of each numeric property field.
fn property_check(field: &str) -> fn(f64) -> Result<(), String> {
    match field {
        "density_kg_m3" | "target_mass_kg" | "inertia_scale" => positive,
        "restitution" => unit_interval,
        _ => non_negative,
    }
}

fn parse_number(
    v: &Spanned<toml::Value>,
    key: String,
    field: &str,
    text: &str,
    path: &Path,
) -> Result<f32, RigError> {
    let at = At {
        key,
        text,
        span: v.span(),
    };
    let Some(x) = number(v.get_ref()) else {
        return Err(at.err(
            path,
            format!("expected a number, found {}", describe(v.get_ref())),
        ));
    };
    property_check(field)(x).map_err(|e| at.err(path, e))?;
    Ok(x as f32)
}

fn check_overrides(name: &str, o: &BoneOverrides) -> Result<(), String> {
    let checks = [
        ("density_kg_m3", o.density),
        ("friction", o.friction),
        ("restitution", o.restitution),
        ("inertia_scale", o.inertia_scale),
    ];
    for (field, v) in checks {
        if let Some(v) = v {
            property_check(field)(v as f64).map_err(|e| format!("bones.{name}.{field}: {e}"))?;
        }
    }
    Ok(())
}

impl PropertiesFile {
    /// Where the file came from (a path, or a description); errors name it.
    pub fn origin(&self) -> &Path {
        &self.origin
    }

    /// Parses a properties file; `path` names it in errors: an unknown field, a value that
    /// is not a number (or not true/false for `collides`), a density, target mass or
    /// thickness that is not positive, a friction below 0, a restitution outside [0, 1].
    pub fn from_toml_str(text: &str, path: impl AsRef<Path>) -> Result<PropertiesFile, RigError> {
        let path = path.as_ref();
        let raw: RawProperties = toml::from_str(text)
            .map_err(|e| RigError::settings(path, format!("not a valid TOML file: {e}")))?;
        let mut file = PropertiesFile {
            header: read_header(text),
            origin: path.to_owned(),
            ..PropertiesFile::default()
        };
        if let Some(v) = &raw.target_mass_kg {
            file.target_mass_kg = Some(parse_number(
                v,
                "target_mass_kg".into(),
                "target_mass_kg",
                text,
                path,
            )?);
        }
        if let Some(v) = &raw.min_thickness_m {
            file.min_thickness_m =
                parse_number(v, "min_thickness_m".into(), "min_thickness_m", text, path)?;
        }
        if let Some(defaults) = raw.defaults {
            for (field, v) in defaults.get_ref() {
                let key = format!("defaults.{field}");
                let x = || parse_number(v, key.clone(), field, text, path);
                match field.as_str() {
                    "density_kg_m3" => file.defaults.density_kg_m3 = x()?,
                    "friction" => file.defaults.friction = x()?,
                    "restitution" => file.defaults.restitution = x()?,
                    _ => {
                        let at = At {
                            key,
                            text,
                            span: v.span(),
                        };
                        return Err(at.err(
                            path,
                            format!(
                                "unknown field `{field}` in [defaults] (the fields are {})",
                                DEFAULT_FIELDS.join(", ")
                            ),
                        ));
                    }
                }
            }
        }
        for (bone, table) in in_file_order(raw.bones) {
            let mut o = BoneOverrides::default();
            for (field, v) in table.get_ref() {
                let key = format!("bones.{bone}.{field}");
                let x = || parse_number(v, key.clone(), field, text, path);
                match field.as_str() {
                    "density_kg_m3" => o.density = Some(x()?),
                    "friction" => o.friction = Some(x()?),
                    "restitution" => o.restitution = Some(x()?),
                    "inertia_scale" => o.inertia_scale = Some(x()?),
                    "collides" => match v.get_ref() {
                        toml::Value::Boolean(b) => o.collides = Some(*b),
                        other => {
                            let at = At {
                                key,
                                text,
                                span: v.span(),
                            };
                            return Err(at.err(
                                path,
                                format!("expected true or false, found {}", describe(other)),
                            ));
                        }
                    },
                    _ => {
                        let at = At {
                            key,
                            text,
                            span: v.span(),
                        };
                        return Err(at.err(
                            path,
                            format!(
                                "unknown field `{field}` for bone `{bone}` (the fields are {})",
                                BONE_FIELDS.join(", ")
                            ),
                        ));
                    }
                }
            }
            file.bones.push((bone, o));
        }
        Ok(file)
    }

    /// Reads a properties file.
    pub fn load(path: impl AsRef<Path>) -> Result<PropertiesFile, RigError> {
        let path = path.as_ref();
        PropertiesFile::from_toml_str(&read_file(path)?, path)
    }

    /// The file's text: the header as comment lines, the globals, `[defaults]`, then one
    /// table per bone with the fields it overrides.
    pub fn to_toml_string(&self) -> String {
        let mut out = String::new();
        write_header(&mut out, &self.header);
        if let Some(m) = self.target_mass_kg {
            let _ = writeln!(out, "target_mass_kg = {}", toml_f32(m));
        }
        let _ = writeln!(out, "min_thickness_m = {}", toml_f32(self.min_thickness_m));
        out.push_str("\n[defaults]\n");
        let d = &self.defaults;
        let _ = writeln!(out, "density_kg_m3 = {}", toml_f32(d.density_kg_m3));
        let _ = writeln!(out, "friction = {}", toml_f32(d.friction));
        let _ = writeln!(out, "restitution = {}", toml_f32(d.restitution));
        for (name, o) in &self.bones {
            let _ = writeln!(out, "\n[bones.{}]", toml_key(name));
            if let Some(v) = o.density {
                let _ = writeln!(out, "density_kg_m3 = {}", toml_f32(v));
            }
            if let Some(v) = o.friction {
                let _ = writeln!(out, "friction = {}", toml_f32(v));
            }
            if let Some(v) = o.restitution {
                let _ = writeln!(out, "restitution = {}", toml_f32(v));
            }
            if let Some(v) = o.collides {
                let _ = writeln!(out, "collides = {v}");
            }
            if let Some(v) = o.inertia_scale {
                let _ = writeln!(out, "inertia_scale = {}", toml_f32(v));
            }
        }
        out
    }

    /// Writes the file to `path` (exactly there; the folder must exist).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), RigError> {
        write_file(path.as_ref(), &self.to_toml_string())
    }

    /// What the file says of bone `name` beyond the defaults (`None` fields keep them).
    pub fn overrides(&self, name: &str) -> BoneOverrides {
        self.bones
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, o)| *o)
            .unwrap_or_default()
    }

    /// The resolved properties of bone `name`: its overrides over [`PropertiesFile::defaults`].
    pub fn get(&self, name: &str) -> BodyProperties {
        let o = self.overrides(name);
        let d = self.defaults;
        BodyProperties {
            density_kg_m3: o.density.unwrap_or(d.density_kg_m3),
            friction: o.friction.unwrap_or(d.friction),
            restitution: o.restitution.unwrap_or(d.restitution),
            collides: o.collides.unwrap_or(d.collides),
            inertia_scale: o.inertia_scale.unwrap_or(d.inertia_scale),
        }
    }

    /// Sets (or adds, at the end) the overrides of bone `name`. Errors
    /// ([`RigError::InvalidSettings`]) on a density that is not positive, a friction below
    /// 0 or a restitution outside [0, 1]; the file is then unchanged.
    pub fn set(&mut self, name: &str, overrides: BoneOverrides) -> Result<(), RigError> {
        check_overrides(name, &overrides).map_err(|e| RigError::settings(&self.origin, e))?;
        match self.bones.iter().position(|(n, _)| n == name) {
            Some(i) => self.bones[i].1 = overrides,
            None => self.bones.push((name.to_owned(), overrides)),
        }
        Ok(())
    }

    /// The bones the file has a table for, in file order.
    pub fn names(&self) -> impl Iterator<Item = &str> + '_ {
        self.bones.iter().map(|(n, _)| n.as_str())
    }

    /// Puts the file into build options: the defaults, the target mass, the minimum
    /// thickness, and each bone's overrides into [`BuildOptions::per_bone`] (replacing an
    /// entry of the same name). `collides` left out of a bone's table stays unset, so that
    /// the builder's own default applies (connectors do not collide).
    pub fn apply_to(&self, options: &mut BuildOptions) {
        options.density = self.defaults.density_kg_m3;
        options.friction = self.defaults.friction;
        options.restitution = self.defaults.restitution;
        options.target_mass = self.target_mass_kg;
        options.min_thickness = self.min_thickness_m;
        for (name, o) in &self.bones {
            options.per_bone.insert(name.clone(), *o);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::names::CANONICAL_BONES;
    use crate::settings::{Frame, JointSettings, PartSettings, PartShape};
    use glam::{Mat3, Vec3};

    fn part(bone: usize, name: &str) -> PartSettings {
        PartSettings {
            bone,
            name: name.into(),
            body_frame: Frame::IDENTITY,
            shape: PartShape::Capsule {
                half_height: 0.1,
                radius: 0.05,
                center: Vec3::ZERO,
            },
            mass: 1.0,
            local_com: Vec3::ZERO,
            inertia: Mat3::IDENTITY,
            friction: 0.8,
            restitution: 0.0,
            collides: true,
            vertex_count: 0,
            repairs: vec![],
        }
    }

    /// pelvis -> thigh_l -> shin_l, and pelvis -> "tail" (a bone with no canonical name).
    fn settings() -> RagdollSettings {
        let joint = |parent, child| JointSettings {
            parent,
            child,
            frame_in_parent: Frame::IDENTITY,
            frame_in_child: Frame::IDENTITY,
            limits: JointLimits::default(),
        };
        RagdollSettings {
            source: "legs.glb".into(),
            parts: vec![
                part(0, "pelvis"),
                part(1, "thigh_l"),
                part(2, "shin_l"),
                part(3, "tail"),
            ],
            joints: vec![joint(0, 1), joint(1, 2), joint(0, 3)],
            ..Default::default()
        }
    }

    fn limited_deg(r: AngleRange) -> (f32, f32) {
        match r {
            AngleRange::Limited { min, max } => (min.to_degrees(), max.to_degrees()),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn default_file_round_trips() {
        let s = settings();
        let file = LimitsFile::default_for_settings(&s);
        assert_eq!(
            file.names().collect::<Vec<_>>(),
            ["thigh_l", "shin_l", "tail"]
        );
        for name in file.names() {
            assert_eq!(file.get(name), Some(JointLimits::default()));
        }
        let text = file.to_toml_string();
        let again = LimitsFile::from_toml_str(&text, "legs.limits.toml").unwrap();
        assert_eq!(again, file);
        assert_eq!(again.to_toml_string(), text);
        // Applying it changes nothing.
        let mut applied = s.clone();
        again.apply(&mut applied).unwrap();
        assert_eq!(applied, s);
    }

    #[test]
    fn humanoid_file_round_trips_through_a_saved_file() {
        let file = humanoid_limits();
        let dir = std::env::temp_dir().join(format!("marionette-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("humanoid.limits.toml");
        file.save(&path).unwrap();
        let again = LimitsFile::load(&path).unwrap();
        assert_eq!(again, file);
        assert_eq!(again.origin(), path.as_path());
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("# Marionette joint limits of the shipped humanoid"));
        assert!(text.contains("American Academy of Orthopaedic Surgeons"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn hand_edited_value_is_applied() {
        let mut s = settings();
        let text = LimitsFile::default_for_settings(&s).to_toml_string();
        // The user edits the knee: a hinge from -5 to 135 degrees, stiffer drive.
        let edited = text.replacen(
            "[joints.shin_l]\ntwist_deg = \"free\"\nswing_y_deg = \"free\"\nswing_z_deg = \"free\"",
            "[joints.shin_l]\ntwist_deg = \"locked\"\nswing_y_deg = [-5, 135.0] # knee\nswing_z_deg = \"locked\"",
            1,
        );
        assert_ne!(edited, text);
        let edited = edited.replacen("frequency_hz = 4.0", "frequency_hz = 8.5", 2);
        let file = LimitsFile::from_toml_str(&edited, "legs.limits.toml").unwrap();
        file.apply(&mut s).unwrap();
        let knee = s.joints[1].limits;
        assert_eq!(knee.twist, AngleRange::Locked);
        assert_eq!(knee.swing_z, AngleRange::Locked);
        let (min, max) = limited_deg(knee.swing_y);
        assert!((min + 5.0).abs() < 1e-4 && (max - 135.0).abs() < 1e-4);
        assert_eq!(knee.frequency_hz, 8.5);
        // The first table (thigh_l) got the second replaced frequency too; the tail kept 4.
        assert_eq!(s.joints[0].limits.frequency_hz, 8.5);
        assert_eq!(s.joints[2].limits.frequency_hz, 4.0);
    }

    #[test]
    fn bones_missing_from_the_file_keep_their_limits() {
        let mut s = settings();
        s.joints[2].limits.twist = AngleRange::Locked;
        let file =
            LimitsFile::from_toml_str("[joints.thigh_l]\nswing_z_deg = [-30, 45]\n", "f").unwrap();
        file.apply(&mut s).unwrap();
        assert_eq!(s.joints[2].limits.twist, AngleRange::Locked);
        let (min, max) = limited_deg(s.joints[0].limits.swing_z);
        assert!((min + 30.0).abs() < 1e-4 && (max - 45.0).abs() < 1e-4);
        // Fields left out are the defaults.
        assert_eq!(s.joints[0].limits.twist, AngleRange::Free);
        assert_eq!(s.joints[0].limits.linear, [LinearRange::Locked; 3]);
    }

    #[test]
    fn translations_and_order_round_trip() {
        let text = "# my header\n#\n#   indented\n\n[joints.\"spine.001\"]\ntranslation_m = [[-0.01, 0.02], \"free\", \"locked\"]\n\n[joints.a]\ntranslation_m = \"free\"\ntwist_deg = [-180, 180]\n";
        let file = LimitsFile::from_toml_str(text, "t.toml").unwrap();
        assert_eq!(file.header, ["my header", "", "  indented"]);
        // File order, not key order.
        assert_eq!(file.names().collect::<Vec<_>>(), ["spine.001", "a"]);
        let l = file.get("spine.001").unwrap();
        assert_eq!(
            l.linear,
            [
                LinearRange::Limited {
                    min: -0.01,
                    max: 0.02
                },
                LinearRange::Free,
                LinearRange::Locked
            ]
        );
        assert_eq!(file.get("a").unwrap().linear, [LinearRange::Free; 3]);
        let again = LimitsFile::from_toml_str(&file.to_toml_string(), "t2.toml").unwrap();
        assert_eq!(again, file);
    }

    #[test]
    fn set_rounds_radians_to_clean_degrees() {
        let mut file = LimitsFile::default_for(&["upper_arm_l".to_owned()]);
        let limits = JointLimits {
            twist: AngleRange::Limited {
                min: (-80f32).to_radians(),
                max: 80f32.to_radians(),
            },
            swing_y: AngleRange::Limited {
                min: -std::f32::consts::PI,
                max: std::f32::consts::PI,
            },
            linear: [
                LinearRange::Limited {
                    min: -0.01,
                    max: 0.01,
                },
                LinearRange::Locked,
                LinearRange::Free,
            ],
            frequency_hz: 2.5,
            ..JointLimits::default()
        };
        file.set("upper_arm_l", limits).unwrap();
        let text = file.to_toml_string();
        assert!(text.contains("twist_deg = [-80.0, 80.0]"), "{text}");
        assert!(text.contains("swing_y_deg = [-180.0, 180.0]"), "{text}");
        assert!(
            text.contains("translation_m = [[-0.01, 0.01], \"locked\", \"free\"]"),
            "{text}"
        );
        let got = file.get("upper_arm_l").unwrap();
        let (min, max) = limited_deg(got.twist);
        assert!((min + 80.0).abs() < 1e-4 && (max - 80.0).abs() < 1e-4);
        // Bad values are refused and leave the file as it was.
        let before = file.clone();
        for bad in [
            JointLimits {
                twist: AngleRange::Limited {
                    min: 0.5,
                    max: -0.5,
                },
                ..limits
            },
            JointLimits {
                swing_z: AngleRange::Limited {
                    min: f32::NAN,
                    max: 0.5,
                },
                ..limits
            },
            JointLimits {
                swing_z: AngleRange::Limited {
                    min: -4.0,
                    max: 0.5,
                },
                ..limits
            },
            JointLimits {
                damping_ratio: -1.0,
                ..limits
            },
            JointLimits {
                linear: [LinearRange::Limited { min: 1.0, max: 0.0 }; 3],
                ..limits
            },
        ] {
            let e = file.set("upper_arm_l", bad).unwrap_err();
            assert!(matches!(e, RigError::InvalidSettings { .. }));
            assert!(e.to_string().contains("upper_arm_l"), "{e}");
        }
        assert_eq!(file, before);
        assert!(file.remove("upper_arm_l") && file.is_empty());
    }

    #[test]
    fn bad_files_are_typed_errors_naming_file_bone_and_field() {
        let cases: [(&str, &[&str]); 10] = [
            (
                "[joints.thigh_l]\ntwist_deg = [30.0, -30.0]\n",
                &["min 30 is above max -30", "thigh_l", "twist_deg", "line 2"],
            ),
            (
                "[joints.thigh_l]\n\nswing_y_deg = [\"a\", 3]\n",
                &["thigh_l", "swing_y_deg", "line 3", "two numbers"],
            ),
            (
                "[joints.thigh_l]\nswing_y_deg = \"loose\"\n",
                &["thigh_l", "swing_y_deg", "\"loose\""],
            ),
            (
                "[joints.thigh_l]\nswing_z_deg = [-190, 0]\n",
                &["thigh_l", "swing_z_deg", "-190"],
            ),
            (
                "[joints.thigh_l]\ntwst_deg = [-1, 1]\n",
                &["thigh_l", "unknown field `twst_deg`"],
            ),
            (
                "[joints.thigh_l]\nfrequency_hz = \"fast\"\n",
                &["thigh_l", "frequency_hz", "number"],
            ),
            (
                "[joints.thigh_l]\ndamping_ratio = -1\n",
                &["thigh_l", "damping_ratio"],
            ),
            (
                "[joints.thigh_l]\ntranslation_m = [[0, 1], [0, 1]]\n",
                &["thigh_l", "translation_m", "2 items"],
            ),
            (
                "[joints.thigh_l]\ntranslation_m = [[1, 0], \"free\", \"free\"]\n",
                &["thigh_l", "translation_m", "axis 0"],
            ),
            ("[joint.thigh_l]\n", &["joint"]),
        ];
        for (text, needles) in cases {
            let e = LimitsFile::from_toml_str(text, "bad.limits.toml").unwrap_err();
            assert!(matches!(e, RigError::InvalidSettings { .. }), "{e:?}");
            let msg = e.to_string();
            assert!(msg.starts_with("bad.limits.toml: "), "{msg}");
            for n in needles {
                assert!(msg.contains(n), "{msg} lacks {n}");
            }
        }
        // Not TOML at all, and a missing file.
        assert!(LimitsFile::from_toml_str("[joints.x\n", "t").is_err());
        assert!(matches!(
            LimitsFile::load("/nonexistent/x.limits.toml"),
            Err(RigError::Io { .. })
        ));
        // Unknown bone, and a root, when applied: nothing applied.
        let mut s = settings();
        let before = s.clone();
        let file = LimitsFile::from_toml_str(
            "[joints.thigh_l]\ntwist_deg = \"locked\"\n[joints.wing_l]\n",
            "bad.limits.toml",
        )
        .unwrap();
        let msg = file.apply(&mut s).unwrap_err().to_string();
        assert!(
            msg.starts_with("bad.limits.toml: ") && msg.contains("unknown bone `wing_l`"),
            "{msg}"
        );
        assert_eq!(s, before);
        let file = LimitsFile::from_toml_str("[joints.pelvis]\n", "root.toml").unwrap();
        let msg = file.apply(&mut s).unwrap_err().to_string();
        assert!(msg.contains("pelvis") && msg.contains("root"), "{msg}");
    }

    #[test]
    fn humanoid_limits_are_complete_mirrored_and_sane() {
        let file = humanoid_limits();
        let names: Vec<&str> = file.names().collect();
        let expect: Vec<&str> = CANONICAL_BONES
            .iter()
            .copied()
            .filter(|n| *n != "pelvis")
            .collect();
        assert_eq!(names, expect);
        for name in &names {
            let l = file.get(name).unwrap();
            assert_eq!(l.linear, [LinearRange::Locked; 3]);
            for r in [l.twist, l.swing_y, l.swing_z] {
                match r {
                    AngleRange::Locked => {}
                    AngleRange::Limited { min, max } => {
                        // Every range holds the bind pose and has width.
                        assert!(min < 0.0 && max > 0.0, "{name}: {r:?}");
                        assert!(min >= -std::f32::consts::PI && max <= std::f32::consts::PI);
                    }
                    AngleRange::Free => panic!("{name}: free"),
                }
            }
        }
        // Hinges: the knee and the elbow have one locked swing.
        for hinge in ["shin_l", "shin_r", "forearm_l", "forearm_r"] {
            assert_eq!(
                file.get(hinge).unwrap().swing_z,
                AngleRange::Locked,
                "{hinge}"
            );
        }
        // Hip: flexion 120 / extension 30 on swing_y both sides; abduction 45 / adduction 30
        // on swing_z, mirrored.
        let (min, max) = limited_deg(file.get("thigh_l").unwrap().swing_y);
        assert!((min + 120.0).abs() < 1e-4 && (max - 30.0).abs() < 1e-4);
        let (min, max) = limited_deg(file.get("thigh_r").unwrap().swing_y);
        assert!((min + 120.0).abs() < 1e-4 && (max - 30.0).abs() < 1e-4);
        let (min, max) = limited_deg(file.get("thigh_l").unwrap().swing_z);
        assert!((min + 30.0).abs() < 1e-4 && (max - 45.0).abs() < 1e-4);
        let (min, max) = limited_deg(file.get("thigh_r").unwrap().swing_z);
        assert!((min + 45.0).abs() < 1e-4 && (max - 30.0).abs() < 1e-4);
        // The header names the source and the mapping of the right side's motions.
        let header = file.header.join("\n");
        assert!(header.contains("American Academy of Orthopaedic Surgeons"));
        assert!(header.contains("thigh_l") && header.contains("abduction"));
    }

    #[test]
    fn properties_defaults_round_trip_and_overrides() {
        let file = PropertiesFile::default();
        assert_eq!(file.get("anything"), BodyProperties::default());
        assert_eq!(file.min_thickness_m, 0.01);
        assert_eq!(file.target_mass_kg, None);
        let again = PropertiesFile::from_toml_str(&file.to_toml_string(), "p.toml").unwrap();
        assert_eq!(again, file);

        let text = "# props\ntarget_mass_kg = 70\nmin_thickness_m = 0.02\n[defaults]\nfriction = 0.5\n\n[bones.hand_l]\ndensity_kg_m3 = 1100.0\ncollides = false\n[bones.foot_r]\nrestitution = 0.1\n";
        let file = PropertiesFile::from_toml_str(text, "h.properties.toml").unwrap();
        assert_eq!(file.target_mass_kg, Some(70.0));
        assert_eq!(file.min_thickness_m, 0.02);
        assert_eq!(
            file.get("hand_l"),
            BodyProperties {
                density_kg_m3: 1100.0,
                friction: 0.5,
                restitution: 0.0,
                collides: false,
                inertia_scale: 1.0,
            }
        );
        assert_eq!(file.get("foot_r").restitution, 0.1);
        assert_eq!(file.get("head").friction, 0.5);
        assert_eq!(file.names().collect::<Vec<_>>(), ["hand_l", "foot_r"]);
        let again = PropertiesFile::from_toml_str(&file.to_toml_string(), "p.toml").unwrap();
        assert_eq!(again, file);

        // Into build options.
        let mut options = BuildOptions::default();
        file.apply_to(&mut options);
        assert_eq!(options.target_mass, Some(70.0));
        assert_eq!(options.min_thickness, 0.02);
        assert_eq!(options.friction, 0.5);
        assert_eq!(options.per_bone["hand_l"].collides, Some(false));
        assert_eq!(options.per_bone["hand_l"].friction, None);

        // Saved where asked.
        let dir = std::env::temp_dir().join(format!("marionette-props-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("h.properties.toml");
        file.save(&path).unwrap();
        assert_eq!(PropertiesFile::load(&path).unwrap(), file);
        std::fs::remove_dir_all(&dir).unwrap();

        let mut edit = file.clone();
        assert!(
            edit.set(
                "x",
                BoneOverrides {
                    density: Some(0.0),
                    ..Default::default()
                }
            )
            .is_err()
        );
        assert!(
            edit.set(
                "x",
                BoneOverrides {
                    restitution: Some(1.5),
                    ..Default::default()
                }
            )
            .is_err()
        );
        assert_eq!(edit, file);
        edit.set(
            "x",
            BoneOverrides {
                friction: Some(0.2),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(edit.get("x").friction, 0.2);
    }

    #[test]
    fn bad_properties_are_typed_errors() {
        let cases: [(&str, &[&str]); 7] = [
            (
                "[bones.hand_l]\ndensity_kg_m3 = -3\n",
                &["hand_l", "density_kg_m3", "> 0"],
            ),
            (
                "[bones.hand_l]\nfriction = \"sticky\"\n",
                &["hand_l", "friction", "number"],
            ),
            (
                "[bones.hand_l]\ncollides = 1\n",
                &["hand_l", "collides", "true or false"],
            ),
            (
                "[bones.hand_l]\nmass = 3\n",
                &["hand_l", "unknown field `mass`"],
            ),
            (
                "[defaults]\nrestitution = 2\n",
                &["defaults.restitution", "[0, 1]"],
            ),
            ("target_mass_kg = 0\n", &["target_mass_kg"]),
            ("total_mass = 70\n", &["total_mass"]),
        ];
        for (text, needles) in cases {
            let e = PropertiesFile::from_toml_str(text, "bad.properties.toml").unwrap_err();
            assert!(matches!(e, RigError::InvalidSettings { .. }));
            let msg = e.to_string();
            assert!(msg.starts_with("bad.properties.toml: "), "{msg}");
            for n in needles {
                assert!(msg.contains(n), "{msg} lacks {n}");
            }
        }
    }
}
