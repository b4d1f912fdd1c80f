//! Reads a GLB back and checks it structurally, so tests and the CLI can confirm a written
//! file without node or a viewer; the writer lives in `gltf.rs`.

use std::path::Path;

use serde_json::Value;

use super::animation::invalid;
use super::gltf::{CHUNK_BIN, CHUNK_JSON, FLOAT, GLB_MAGIC, TRIANGLES};
use crate::RuntimeError;
use crate::error::io_err;

/// What a GLB holds, as read back by [`read_glb_summary`], so tests and the CLI can confirm
/// an output without a viewer.
#[derive(Debug, Clone, PartialEq)]
pub struct GlbSummary {
    /// Number of meshes.
    pub meshes: usize,
    /// Vertex count of each mesh (its first primitive's POSITION).
    pub vertices: Vec<usize>,
    /// Morph target count of each mesh (its first primitive).
    pub morph_targets: Vec<usize>,
    /// Most keyframes of any animation sampler (0 without animation).
    pub animation_keyframes: usize,
    /// Latest keyframe time of any sampler, in seconds (0 without animation).
    pub duration_s: f64,
}

/// Reads a GLB back and checks the rules the Khronos validator treats as errors for the
/// files we write (header and chunks, views inside the buffer, accessors inside their views
/// and aligned, POSITION min/max present and equal to the data, indices in range, morph
/// target counts, animation input strictly increasing and output count = input × targets),
/// so a test catches a broken file without node; every failure names the file.
pub fn read_glb_summary(path: &Path) -> Result<GlbSummary, RuntimeError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    summarise(&bytes).map_err(|message| invalid(path, format!("not a valid GLB: {message}")))
}

fn summarise(bytes: &[u8]) -> Result<GlbSummary, String> {
    let (json, bin) = split_chunks(bytes)?;
    let doc: Value = serde_json::from_slice(json).map_err(|e| format!("JSON chunk: {e}"))?;
    Document::new(&doc, bin)?.summary()
}

/// Splits a GLB into its JSON and (possibly empty) BIN chunk after checking the header.
fn split_chunks(bytes: &[u8]) -> Result<(&[u8], &[u8]), String> {
    let word = |at: usize| -> Result<u32, String> {
        bytes
            .get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| format!("truncated at byte {at}"))
    };
    if word(0)? != GLB_MAGIC {
        return Err("magic is not 'glTF'".into());
    }
    if word(4)? != 2 {
        return Err(format!("container version {} is not 2", word(4)?));
    }
    if word(8)? as usize != bytes.len() {
        return Err(format!("header length {} but file has {} bytes", word(8)?, bytes.len()));
    }
    let mut chunks = Vec::new();
    let mut at = 12;
    while at < bytes.len() {
        let (len, kind) = (word(at)? as usize, word(at + 4)?);
        if !len.is_multiple_of(4) {
            return Err(format!("chunk at byte {at} has length {len}, not a multiple of 4"));
        }
        let data = bytes.get(at + 8..at + 8 + len).ok_or("chunk runs past the file end")?;
        chunks.push((kind, data));
        at += 8 + len;
    }
    match chunks.as_slice() {
        [(CHUNK_JSON, json)] => Ok((json, &[])),
        [(CHUNK_JSON, json), (CHUNK_BIN, bin)] => Ok((json, bin)),
        _ => Err("expected a JSON chunk optionally followed by one BIN chunk".into()),
    }
}

/// Where one accessor's elements lie in the BIN chunk, with its declared min/max.
struct Accessor<'a> {
    start: usize,
    stride: usize,
    size: usize,
    count: usize,
    components: usize,
    component_type: u64,
    kind: &'a str,
    min: Vec<f64>,
    max: Vec<f64>,
}

impl Accessor<'_> {
    /// One component as f64; in bounds because [`Document::new`] checked the extent.
    fn get(&self, bin: &[u8], element: usize, component: usize) -> f64 {
        let at = self.start + element * self.stride + component * self.size;
        let b = &bin[at..at + self.size];
        match self.component_type {
            5120 => f64::from(b[0] as i8),
            5121 => f64::from(b[0]),
            5122 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            5123 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            5125 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        }
    }

    fn is(&self, kind: &str, component_type: u32) -> bool {
        self.kind == kind && self.component_type == u64::from(component_type)
    }
}

fn uint(v: &Value, key: &str) -> Option<usize> {
    v.get(key).and_then(Value::as_u64).map(|x| x as usize)
}

fn array<'v>(v: &'v Value, key: &str) -> &'v [Value] {
    v.get(key).and_then(Value::as_array).map_or(&[], Vec::as_slice)
}

/// A parsed glTF document with its accessors resolved against the BIN chunk.
struct Document<'a> {
    doc: &'a Value,
    bin: &'a [u8],
    accessors: Vec<Accessor<'a>>,
}

impl<'a> Document<'a> {
    fn new(doc: &'a Value, bin: &'a [u8]) -> Result<Document<'a>, String> {
        let version = doc.pointer("/asset/version").and_then(Value::as_str);
        if version != Some("2.0") {
            return Err(format!("asset.version is {version:?}, not \"2.0\""));
        }
        let mut buffer_len = Vec::new();
        for (i, b) in array(doc, "buffers").iter().enumerate() {
            let len = uint(b, "byteLength").ok_or(format!("buffer {i} has no byteLength"))?;
            if b.get("uri").is_some() || i != 0 || len > bin.len() || bin.len() - len > 3 {
                return Err(format!("buffer {i} ({len} bytes) is not the GLB's BIN chunk"));
            }
            buffer_len.push(len);
        }
        let mut views = Vec::new();
        for (i, v) in array(doc, "bufferViews").iter().enumerate() {
            let total = uint(v, "buffer").and_then(|b| buffer_len.get(b));
            let total = *total.ok_or(format!("bufferView {i}: buffer missing"))?;
            let offset = uint(v, "byteOffset").unwrap_or(0);
            let len = uint(v, "byteLength").ok_or(format!("bufferView {i} has no byteLength"))?;
            if offset.checked_add(len).is_none_or(|end| end > total) {
                return Err(format!("bufferView {i} [{offset}, +{len}) past buffer end {total}"));
            }
            let stride = uint(v, "byteStride");
            if stride.is_some_and(|s| !(4..=252).contains(&s) || !s.is_multiple_of(4)) {
                return Err(format!("bufferView {i} byteStride {stride:?} not in 4..=252 by 4"));
            }
            views.push((offset, len, stride));
        }
        let mut accessors = Vec::new();
        for (i, a) in array(doc, "accessors").iter().enumerate() {
            let view = uint(a, "bufferView").and_then(|v| views.get(v));
            let &(view_offset, view_len, stride) =
                view.ok_or(format!("accessor {i}: bufferView missing"))?;
            let component_type = a.get("componentType").and_then(Value::as_u64).unwrap_or(0);
            let size = match component_type {
                5120 | 5121 => 1,
                5122 | 5123 => 2,
                5125 | 5126 => 4,
                _ => return Err(format!("accessor {i}: bad componentType {component_type}")),
            };
            let kind = a.get("type").and_then(Value::as_str).unwrap_or("");
            let components = match kind {
                "SCALAR" => 1,
                "VEC2" => 2,
                "VEC3" => 3,
                "VEC4" | "MAT2" => 4,
                "MAT3" => 9,
                "MAT4" => 16,
                _ => return Err(format!("accessor {i}: bad type {kind:?}")),
            };
            let count = uint(a, "count").filter(|&c| c >= 1);
            let count = count.ok_or(format!("accessor {i}: count missing or 0"))?;
            let offset = uint(a, "byteOffset").unwrap_or(0);
            if !(view_offset + offset).is_multiple_of(size) {
                return Err(format!("accessor {i}: offset not aligned to {size} bytes"));
            }
            let element = size * components;
            let stride = stride.unwrap_or(element);
            let end = stride.checked_mul(count - 1).and_then(|x| x.checked_add(offset + element));
            if end.is_none_or(|end| end > view_len) {
                return Err(format!("accessor {i}: {count} elements overrun its bufferView"));
            }
            let bound = |key| array(a, key).iter().filter_map(Value::as_f64).collect();
            let (min, max) = (bound("min"), bound("max"));
            let start = view_offset + offset;
            accessors.push(Accessor {
                start,
                stride,
                size,
                count,
                components,
                component_type,
                kind,
                min,
                max,
            });
        }
        Ok(Document { doc, bin, accessors })
    }

    fn accessor(&self, index: Option<&Value>, what: &str) -> Result<&Accessor<'a>, String> {
        let i = index.and_then(Value::as_u64).ok_or(format!("{what}: no accessor index"))?;
        self.accessors.get(i as usize).ok_or(format!("{what}: accessor {i} missing"))
    }

    /// A POSITION accessor: VEC3 FLOAT with exact min/max; returns its count.
    fn check_position(&self, index: Option<&Value>, what: &str) -> Result<usize, String> {
        let a = self.accessor(index, what)?;
        if !a.is("VEC3", FLOAT) {
            return Err(format!("{what}: POSITION must be VEC3 FLOAT"));
        }
        self.check_min_max(a, what)?;
        Ok(a.count)
    }

    /// Declared min/max present and equal to the data, compared in f32 like the validator.
    fn check_min_max(&self, a: &Accessor, what: &str) -> Result<(), String> {
        if a.min.len() != a.components || a.max.len() != a.components {
            return Err(format!("{what}: min/max missing or not {} long", a.components));
        }
        for c in 0..a.components {
            let (lo, hi) = (0..a.count)
                .map(|e| a.get(self.bin, e, c))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
            if a.min[c] as f32 != lo as f32 || a.max[c] as f32 != hi as f32 {
                let (min, max) = (a.min[c], a.max[c]);
                return Err(format!("{what}: min/max [{min}, {max}] but data [{lo}, {hi}]"));
            }
        }
        Ok(())
    }

    fn summary(&self) -> Result<GlbSummary, String> {
        let meshes = array(self.doc, "meshes");
        let (mut vertices, mut morph_targets) = (Vec::new(), Vec::new());
        for (m, mesh) in meshes.iter().enumerate() {
            let mut first = None;
            for (p, prim) in array(mesh, "primitives").iter().enumerate() {
                let what = format!("mesh {m} primitive {p}");
                let n = self.check_position(prim.pointer("/attributes/POSITION"), &what)?;
                if let Some(ix) = prim.get("indices") {
                    self.check_indices(ix, n, prim, &what)?;
                }
                let targets = array(prim, "targets");
                for (t, target) in targets.iter().enumerate() {
                    let what = format!("{what} target {t}");
                    if self.check_position(target.get("POSITION"), &what)? != n {
                        return Err(format!("{what}: count differs from the base POSITION"));
                    }
                }
                if first.is_some_and(|(_, t)| t != targets.len()) {
                    return Err(format!("mesh {m}: primitives differ in target count"));
                }
                first = first.or(Some((n, targets.len())));
            }
            let (n, t) = first.ok_or(format!("mesh {m} has no primitive"))?;
            let weights = mesh.get("weights").and_then(Value::as_array);
            if weights.is_some_and(|w| w.len() != t) {
                return Err(format!("mesh {m}: weights length differs from its {t} targets"));
            }
            vertices.push(n);
            morph_targets.push(t);
        }
        let nodes = array(self.doc, "nodes");
        if let Some(i) =
            nodes.iter().position(|n| uint(n, "mesh").is_some_and(|m| m >= meshes.len()))
        {
            return Err(format!("node {i} names a missing mesh"));
        }
        let (mut keyframes, mut duration) = (0, 0.0f64);
        for (a, anim) in array(self.doc, "animations").iter().enumerate() {
            let samplers = array(anim, "samplers");
            for (c, channel) in array(anim, "channels").iter().enumerate() {
                let what = format!("animation {a} channel {c}");
                let sampler = uint(channel, "sampler").and_then(|s| samplers.get(s));
                let sampler = sampler.ok_or(format!("{what}: sampler missing"))?;
                let node = channel.pointer("/target/node").and_then(Value::as_u64);
                let node = node.and_then(|n| nodes.get(n as usize));
                let node = node.ok_or(format!("{what}: target node missing"))?;
                let input = self.accessor(sampler.get("input"), &what)?;
                let output = self.accessor(sampler.get("output"), &what)?;
                if !input.is("SCALAR", FLOAT) {
                    return Err(format!("{what}: input must be SCALAR FLOAT"));
                }
                self.check_min_max(input, &format!("{what} input"))?;
                let times: Vec<f64> = (0..input.count).map(|e| input.get(self.bin, e, 0)).collect();
                if times[0] < 0.0 || times.windows(2).any(|w| !(w[1] > w[0])) {
                    return Err(format!("{what}: input times not ≥ 0 and strictly increasing"));
                }
                let per_key = match channel.pointer("/target/path").and_then(Value::as_str) {
                    Some("weights") => {
                        let mesh = uint(node, "mesh").ok_or(format!("{what}: node has no mesh"))?;
                        morph_targets[mesh]
                    }
                    Some("translation" | "rotation" | "scale") => 1,
                    other => return Err(format!("{what}: unknown target path {other:?}")),
                };
                let cubic = sampler.get("interpolation").and_then(Value::as_str);
                let factor = if cubic == Some("CUBICSPLINE") { 3 } else { 1 };
                if output.count != input.count * per_key * factor {
                    let (o, i) = (output.count, input.count);
                    return Err(format!("{what}: output has {o} values for {i} keys × {per_key}"));
                }
                keyframes = keyframes.max(input.count);
                duration = duration.max(times[input.count - 1]);
            }
        }
        let (animation_keyframes, duration_s) = (keyframes, duration);
        Ok(GlbSummary {
            meshes: meshes.len(),
            vertices,
            morph_targets,
            animation_keyframes,
            duration_s,
        })
    }

    fn check_indices(&self, ix: &Value, n: usize, prim: &Value, what: &str) -> Result<(), String> {
        let a = self.accessor(Some(ix), what)?;
        if a.kind != "SCALAR" || ![5121, 5123, 5125].contains(&a.component_type) {
            return Err(format!("{what}: indices must be SCALAR unsigned integers"));
        }
        let triangles = uint(prim, "mode").is_none_or(|m| m == TRIANGLES as usize);
        if triangles && !a.count.is_multiple_of(3) {
            return Err(format!("{what}: {} indices is not whole triangles", a.count));
        }
        if let Some(e) = (0..a.count).find(|&e| a.get(self.bin, e, 0) as usize >= n) {
            return Err(format!("{what}: index {e} points past the {n} vertices"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::animation::tests::moving_tetrahedron;
    use super::*;
    use crate::output::write_glb;

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("physskin-gltf-check-{}-{name}", std::process::id()))
    }

    #[test]
    fn reader_rejects_corruption() {
        let path = temp("bad.glb");
        write_glb(&path, &[moving_tetrahedron("t", 3)], 30.0).unwrap();
        let good = std::fs::read(&path).unwrap();
        // A wrong total length in the header.
        let mut bytes = good.clone();
        bytes[8] ^= 4;
        std::fs::write(&path, &bytes).unwrap();
        assert!(read_glb_summary(&path).unwrap_err().to_string().contains("header length"));
        // A changed base position no longer matches the accessor's max.
        let mut bytes = good.clone();
        let bin_start = 20 + u32::from_le_bytes(good[12..16].try_into().unwrap()) as usize + 8;
        let base = bin_start + 4 * 3 * 4; // after the 4 faces' indices
        bytes[base..base + 4].copy_from_slice(&9.0f32.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let e = read_glb_summary(&path).unwrap_err().to_string();
        assert!(e.contains("min/max"), "{e}");
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn reader_survives_every_truncation_and_byte_flip() {
        let path = temp("fuzz.glb");
        write_glb(&path, &[moving_tetrahedron("t", 3)], 30.0).unwrap();
        let good = std::fs::read(&path).unwrap();
        for len in 0..good.len() {
            assert!(summarise(&good[..len]).is_err(), "truncated to {len}");
        }
        for at in 0..good.len() {
            for bit in [0x01, 0x10, 0x80] {
                let mut bytes = good.clone();
                bytes[at] ^= bit;
                let _ = summarise(&bytes); // must not panic
            }
        }
        std::fs::remove_file(&path).ok();
    }
}
