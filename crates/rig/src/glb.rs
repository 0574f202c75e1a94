//! The binary glTF (GLB) writer shared by the exporter ([`crate::export`]) and the shipped
//! humanoid's generator (`examples/make_humanoid.rs`).
//!
//! This module owns the container: the binary chunk (each buffer view starts 4-byte aligned,
//! as accessors of 4-byte components require), the lists of buffer views and accessors, the
//! JSON text (compact, object keys sorted, so the bytes never depend on the order a JSON map
//! keeps) and the 12-byte header and the two chunks. What the document holds (nodes, meshes,
//! skins, animations) is the caller's; [`GlbBuilder::finish`] adds `accessors`,
//! `bufferViews` and `buffers` to it.

use serde_json::{Value, json};

use crate::error::ExportProblem;

/// glTF `componentType` of 32-bit floats.
pub const FLOAT: u32 = 5126;
/// glTF `componentType` of unsigned 16-bit integers.
pub const UNSIGNED_SHORT: u32 = 5123;
/// glTF `componentType` of unsigned 32-bit integers.
pub const UNSIGNED_INT: u32 = 5125;
/// Buffer view `target` of vertex attributes.
pub const ARRAY_BUFFER: u32 = 34962;
/// Buffer view `target` of vertex indices.
pub const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// The element type of an accessor (glTF `type`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AccessorType {
    /// One component.
    Scalar,
    /// Three components.
    Vec3,
    /// Four components.
    Vec4,
    /// A 4x4 matrix, column-major (16 components).
    Mat4,
}

impl AccessorType {
    /// The glTF name (`"SCALAR"`, `"VEC3"`, ...).
    pub fn name(self) -> &'static str {
        match self {
            AccessorType::Scalar => "SCALAR",
            AccessorType::Vec3 => "VEC3",
            AccessorType::Vec4 => "VEC4",
            AccessorType::Mat4 => "MAT4",
        }
    }

    /// Components per element.
    pub fn components(self) -> usize {
        match self {
            AccessorType::Scalar => 1,
            AccessorType::Vec3 => 3,
            AccessorType::Vec4 => 4,
            AccessorType::Mat4 => 16,
        }
    }
}

/// A GLB under construction: one binary buffer, its views and the accessors on them.
///
/// ```
/// use marionette_rig::glb::{AccessorType, GlbBuilder};
/// use serde_json::json;
///
/// let mut glb = GlbBuilder::new();
/// let times = glb.f32_accessor(&[0.0, 0.5, 1.0], AccessorType::Scalar, None, true);
/// assert_eq!(times, 0);
/// let bytes = glb.finish(json!({"asset": {"version": "2.0"}})).unwrap();
/// assert_eq!(&bytes[0..4], b"glTF");
/// assert_eq!(bytes.len() % 4, 0);
/// let document = gltf::Gltf::from_slice(&bytes).unwrap();
/// assert_eq!(document.accessors().next().unwrap().count(), 3);
/// ```
#[derive(Clone, Debug, Default)]
pub struct GlbBuilder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl GlbBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends `data` to the binary chunk as a new buffer view (with `target`, when given)
    /// and returns the view's index.
    pub fn view(&mut self, data: &[u8], target: Option<u32>) -> usize {
        pad_to_4(&mut self.bin, 0);
        let mut view = json!({
            "buffer": 0,
            "byteOffset": self.bin.len(),
            "byteLength": data.len(),
        });
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.bin.extend_from_slice(data);
        self.views.push(view);
        self.views.len() - 1
    }

    /// Adds an accessor (its JSON object, as glTF spells it) and returns its index.
    pub fn accessor(&mut self, accessor: Value) -> usize {
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    /// Writes `values` (little-endian f32, `kind.components()` per element) as a new view and
    /// an accessor over it, with the component-wise `min` and `max` when `bounds` (glTF
    /// requires them on positions and animation times). Returns the accessor's index.
    pub fn f32_accessor(
        &mut self,
        values: &[f32],
        kind: AccessorType,
        target: Option<u32>,
        bounds: bool,
    ) -> usize {
        let view = self.view(&f32_bytes(values.iter().copied()), target);
        let mut accessor = json!({
            "bufferView": view,
            "componentType": FLOAT,
            "count": values.len() / kind.components(),
            "type": kind.name(),
        });
        if bounds {
            let (lo, hi) = min_max(values, kind.components());
            accessor["min"] = lo;
            accessor["max"] = hi;
        }
        self.accessor(accessor)
    }

    /// The GLB file: `document` (a JSON object) with this builder's `accessors`,
    /// `bufferViews` and `buffers` added, then the binary chunk.
    ///
    /// Errors: `document` is not an object ([`ExportProblem::NotAnObject`]), or the file
    /// would pass the container's 32-bit length ([`ExportProblem::TooLarge`]).
    pub fn finish(mut self, document: Value) -> Result<Vec<u8>, ExportProblem> {
        let Value::Object(mut document) = document else {
            return Err(ExportProblem::NotAnObject);
        };
        pad_to_4(&mut self.bin, 0);
        document.insert("accessors".into(), Value::Array(self.accessors));
        document.insert("bufferViews".into(), Value::Array(self.views));
        document.insert("buffers".into(), json!([{"byteLength": self.bin.len()}]));
        let mut json_bytes = canonical_json(&Value::Object(document)).into_bytes();
        pad_to_4(&mut json_bytes, b' ');
        let total = 12 + 8 + json_bytes.len() + 8 + self.bin.len();
        let Ok(total_u32) = u32::try_from(total) else {
            return Err(ExportProblem::TooLarge {
                bytes: total as u64,
            });
        };
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total_u32.to_le_bytes());
        // Both chunk lengths are below `total`, so they fit too.
        out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json_bytes);
        out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&self.bin);
        Ok(out)
    }
}

fn pad_to_4(bytes: &mut Vec<u8>, with: u8) {
    while !bytes.len().is_multiple_of(4) {
        bytes.push(with);
    }
}

/// `values` as little-endian bytes.
pub fn f32_bytes(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

/// Component-wise min and max of `values` read as `n`-component elements, as JSON arrays.
pub fn min_max(values: &[f32], n: usize) -> (Value, Value) {
    let mut lo = vec![f32::INFINITY; n];
    let mut hi = vec![f32::NEG_INFINITY; n];
    for chunk in values.chunks(n) {
        for (k, &v) in chunk.iter().enumerate() {
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    let to_json = |v: Vec<f32>| json!(v.into_iter().map(f64::from).collect::<Vec<_>>());
    (to_json(lo), to_json(hi))
}

/// `value` as compact JSON with object keys sorted, so the text does not depend on whether
/// serde_json's map keeps insertion order (a feature another crate may turn on).
pub fn canonical_json(value: &Value) -> String {
    let mut out = String::new();
    write_canonical(value, &mut out);
    out
}

fn write_canonical(value: &Value, out: &mut String) {
    match value {
        Value::Array(items) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(item, out);
            }
            out.push(']');
        }
        Value::Object(map) => {
            let mut entries: Vec<(&String, &Value)> = map.iter().collect();
            entries.sort_by(|a, b| a.0.cmp(b.0));
            out.push('{');
            for (i, (key, item)) in entries.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&Value::String(key.clone()).to_string());
                out.push(':');
                write_canonical(item, out);
            }
            out.push('}');
        }
        scalar => out.push_str(&scalar.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_sorted_and_views_aligned() {
        assert_eq!(
            canonical_json(&json!({"b": 1, "a": [true, {"d": null, "c": "x"}]})),
            r#"{"a":[true,{"c":"x","d":null}],"b":1}"#
        );
        let mut glb = GlbBuilder::new();
        glb.view(&[1, 2, 3], None);
        glb.view(&[4], Some(ARRAY_BUFFER));
        assert_eq!(glb.views[1]["byteOffset"], 4);
        assert_eq!(glb.views[1]["target"], ARRAY_BUFFER);
        assert_eq!(
            glb.clone().finish(json!([1])),
            Err(ExportProblem::NotAnObject)
        );
        let bytes = glb.finish(json!({"asset": {"version": "2.0"}})).unwrap();
        let total = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize;
        assert_eq!(total, bytes.len());
        let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        assert_eq!(json_len % 4, 0);
        let bin_at = 20 + json_len;
        let bin_len = u32::from_le_bytes(bytes[bin_at..bin_at + 4].try_into().unwrap());
        assert_eq!(bin_len, 8);
        assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
    }

    #[test]
    fn bounds_are_per_component() {
        let (lo, hi) = min_max(&[1.0, -2.0, 3.0, 0.5], 2);
        assert_eq!(lo, json!([1.0, -2.0]));
        assert_eq!(hi, json!([3.0, 0.5]));
    }
}
