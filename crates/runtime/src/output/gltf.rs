use std::io::Write;
use std::path::Path;

use serde_json::{Value, json};

use super::animation::{AnimatedSurface, invalid, validate_fps, validate_scene};
use crate::RuntimeError;
use crate::error::io_err;

const GLB_MAGIC: u32 = 0x4654_6C67; // "glTF"
const CHUNK_JSON: u32 = 0x4E4F_534A; // "JSON"
const CHUNK_BIN: u32 = 0x004E_4942; // "BIN\0"
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const TRIANGLES: u32 = 4;

/// Writes the surfaces as one glTF 2.0 binary (`.glb`) that Blender, three.js and other
/// viewers import with its animation, so a simulation can be looked at without our tools.
///
/// One mesh and node per surface: base positions are frame 0, morph target `k` holds the
/// position deltas of frame `k` (`extras.targetNames` = `frame_0001`, …), and one animation
/// drives each node's `weights` with one-hot keyframes at `frame / fps` seconds under
/// `LINEAR` interpolation, which replays the frames exactly and blends linearly between
/// them. Blender imports the targets as shape keys. No normals are written: morph targets
/// move positions only, so base normals would shade a rotated object wrongly, while viewers
/// compute flat normals from the animated positions. Positions stay in the caller's units
/// (glTF reads them as metres).
///
/// # Checking with the Khronos validator
///
/// ```text
/// mkdir -p /tmp/gltfval && cd /tmp/gltfval && npm init -y && npm install gltf-validator
/// node /tmp/gltfval/check.js out.glb
/// ```
///
/// with `/tmp/gltfval/check.js`:
///
/// ```js
/// const fs = require('fs'), v = require('gltf-validator');
/// const data = new Uint8Array(fs.readFileSync(process.argv[2]));
/// v.validateBytes(data).then(r => {
///   console.log(JSON.stringify(r.issues, null, 1));
///   process.exit(r.issues.numErrors + r.issues.numWarnings > 0 ? 1 : 0);
/// });
/// ```
pub fn write_glb(path: &Path, surfaces: &[AnimatedSurface], fps: f64) -> Result<(), RuntimeError> {
    validate_fps(path, fps)?;
    let frames = validate_scene(path, surfaces)?;
    let (document, blocks, bin_len) = plan(path, surfaces, frames, fps)?;
    let mut json = serde_json::to_vec(&document)
        .map_err(|e| invalid(path, format!("cannot encode glTF JSON: {e}")))?;
    json.resize(json.len().next_multiple_of(4), b' ');
    let total = 12 + 8 + json.len() + 8 + bin_len;
    let total = u32::try_from(total)
        .map_err(|_| invalid(path, format!("{total} bytes exceed the 4 GiB GLB limit")))?;

    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    let mut head = Vec::with_capacity(28);
    for word in [GLB_MAGIC, 2, total, json.len() as u32, CHUNK_JSON] {
        head.extend_from_slice(&word.to_le_bytes());
    }
    w.write_all(&head).map_err(io_err(path))?;
    w.write_all(&json).map_err(io_err(path))?;
    w.write_all(&(bin_len as u32).to_le_bytes()).map_err(io_err(path))?;
    w.write_all(&CHUNK_BIN.to_le_bytes()).map_err(io_err(path))?;
    let mut scratch = Vec::with_capacity(1 << 16);
    for block in &blocks {
        scratch.clear();
        block.encode(&mut scratch);
        w.write_all(&scratch).map_err(io_err(path))?;
    }
    w.flush().map_err(io_err(path))
}

/// One piece of the BIN chunk, encoded only while writing so the file is streamed.
enum Block<'a> {
    Indices(&'a [[u32; 3]]),
    /// `frame - minus` per vertex: base positions (`minus` = None) or a morph target's deltas.
    Vec3 {
        frame: &'a [[f32; 3]],
        minus: Option<&'a [[f32; 3]]>,
    },
    Floats(Vec<f32>),
}

impl Block<'_> {
    fn byte_len(&self) -> usize {
        match self {
            Block::Indices(f) => f.len() * 12,
            Block::Vec3 { frame, .. } => frame.len() * 12,
            Block::Floats(v) => v.len() * 4,
        }
    }

    /// The VEC3 values, computed the same way for bounds and bytes so min/max are exact.
    fn vec3(&self) -> impl Iterator<Item = [f32; 3]> + '_ {
        let (frame, minus) = match self {
            Block::Vec3 { frame, minus } => (*frame, *minus),
            _ => (&[][..], None),
        };
        frame.iter().enumerate().map(move |(i, p)| match minus {
            Some(base) => [p[0] - base[i][0], p[1] - base[i][1], p[2] - base[i][2]],
            None => *p,
        })
    }

    /// Appends the little-endian bytes; done per block so memory stays one block's size.
    fn encode(&self, out: &mut Vec<u8>) {
        out.reserve(self.byte_len());
        match self {
            Block::Indices(faces) => {
                faces.iter().flatten().for_each(|i| out.extend_from_slice(&i.to_le_bytes()))
            }
            Block::Vec3 { .. } => {
                self.vec3().flatten().for_each(|c| out.extend_from_slice(&c.to_le_bytes()))
            }
            Block::Floats(v) => v.iter().for_each(|c| out.extend_from_slice(&c.to_le_bytes())),
        }
    }
}

/// JSON numbers from f32 through f64, so the validator's exact min/max comparison holds.
fn nums(v: &[f32]) -> Value {
    Value::from(v.iter().map(|&c| f64::from(c)).collect::<Vec<_>>())
}

/// Lays out accessors, buffer views and blocks; returns the JSON document and the BIN blocks.
fn plan<'a>(
    path: &Path,
    surfaces: &'a [AnimatedSurface],
    frames: usize,
    fps: f64,
) -> Result<(Value, Vec<Block<'a>>, usize), RuntimeError> {
    let mut blocks: Vec<Block<'a>> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut accessors: Vec<Value> = Vec::new();
    let mut offset = 0usize;
    let mut push = |block: Block<'a>, target: Option<u32>, mut accessor: Value| -> usize {
        let len = block.byte_len();
        let mut view = json!({ "buffer": 0, "byteOffset": offset, "byteLength": len });
        if let Some(t) = target {
            view["target"] = t.into();
        }
        accessor["bufferView"] = views.len().into();
        views.push(view);
        offset += len;
        blocks.push(block);
        accessors.push(accessor);
        accessors.len() - 1
    };
    // POSITION accessors must carry min/max (also for morph targets).
    let vec3 = |block: &Block, count: usize| {
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for v in block.vec3() {
            (0..3).for_each(|k| (lo[k], hi[k]) = (lo[k].min(v[k]), hi[k].max(v[k])));
        }
        json!({ "componentType": FLOAT, "count": count, "type": "VEC3",
                "min": nums(&lo), "max": nums(&hi) })
    };

    let targets = frames - 1;
    let mut meshes = Vec::with_capacity(surfaces.len());
    let mut nodes = Vec::with_capacity(surfaces.len());
    for (m, s) in surfaces.iter().enumerate() {
        let n = s.vertex_count();
        let indices = json!({ "componentType": UNSIGNED_INT, "count": s.faces.len() * 3,
                              "type": "SCALAR" });
        let indices = push(Block::Indices(&s.faces), Some(ELEMENT_ARRAY_BUFFER), indices);
        let base = Block::Vec3 { frame: &s.frames[0], minus: None };
        let acc = vec3(&base, n);
        let position = push(base, Some(ARRAY_BUFFER), acc);
        let mut primitive = json!({ "attributes": { "POSITION": position },
                                    "indices": indices, "mode": TRIANGLES });
        let mut mesh = json!({ "name": s.name, "primitives": [] });
        if targets > 0 {
            let target_list: Vec<Value> = s.frames[1..]
                .iter()
                .map(|frame| {
                    let delta = Block::Vec3 { frame, minus: Some(&s.frames[0]) };
                    let acc = vec3(&delta, n);
                    json!({ "POSITION": push(delta, Some(ARRAY_BUFFER), acc) })
                })
                .collect();
            primitive["targets"] = target_list.into();
            mesh["weights"] = vec![0.0; targets].into();
            let names: Vec<String> = (1..frames).map(|f| format!("frame_{f:04}")).collect();
            mesh["extras"] = json!({ "targetNames": names });
        }
        mesh["primitives"] = json!([primitive]);
        meshes.push(mesh);
        nodes.push(json!({ "name": s.name, "mesh": m }));
    }

    let mut document = json!({
        "asset": { "version": "2.0", "generator": "physskin" },
        "scene": 0,
        "scenes": [{ "name": "simulation", "nodes": (0..surfaces.len()).collect::<Vec<_>>() }],
        "nodes": nodes,
        "meshes": meshes,
    });
    if targets > 0 {
        let times: Vec<f32> = (0..frames).map(|f| (f as f64 / fps) as f32).collect();
        if times.windows(2).any(|w| !(w[1] > w[0])) {
            return Err(invalid(path, format!("{frames} frames at {fps} fps collide in f32 time")));
        }
        let (t0, t1) = (times[0], times[frames - 1]);
        let input = json!({ "componentType": FLOAT, "count": frames, "type": "SCALAR",
                            "min": nums(&[t0]), "max": nums(&[t1]) });
        let input = push(Block::Floats(times), None, input);
        // One-hot keys shared by every mesh: key 0 is the base, key f weighs target f - 1.
        let mut weights = vec![0.0f32; frames * targets];
        (1..frames).for_each(|f| weights[f * targets + (f - 1)] = 1.0);
        let output = json!({ "componentType": FLOAT, "count": frames * targets, "type": "SCALAR" });
        let output = push(Block::Floats(weights), None, output);
        let (mut samplers, mut channels) = (Vec::new(), Vec::new());
        for m in 0..surfaces.len() {
            samplers.push(json!({ "input": input, "output": output, "interpolation": "LINEAR" }));
            channels.push(json!({ "sampler": m, "target": { "node": m, "path": "weights" } }));
        }
        document["animations"] =
            json!([{ "name": "simulation", "samplers": samplers, "channels": channels }]);
    }
    document["buffers"] = json!([{ "byteLength": offset }]);
    document["bufferViews"] = views.into();
    document["accessors"] = accessors.into();
    Ok((document, blocks, offset))
}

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

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("physskin-gltf-{}-{name}", std::process::id()))
    }

    #[test]
    fn tetrahedron_animation_round_trips() {
        let path = temp("tet.glb");
        let surfaces = [moving_tetrahedron("tet", 5), moving_tetrahedron("second one", 5)];
        write_glb(&path, &surfaces, 24.0).unwrap();
        let s = read_glb_summary(&path).unwrap();
        assert_eq!(s.meshes, 2);
        assert_eq!(s.vertices, vec![4, 4]);
        assert_eq!(s.morph_targets, vec![4, 4]);
        assert_eq!(s.animation_keyframes, 5);
        assert!((s.duration_s - 4.0 / 24.0).abs() < 1e-6, "{}", s.duration_s);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len() % 4, 0);
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn single_frame_has_no_animation() {
        let path = temp("still.glb");
        write_glb(&path, &[moving_tetrahedron("still", 1)], 30.0).unwrap();
        let s = read_glb_summary(&path).unwrap();
        assert_eq!((s.morph_targets, s.animation_keyframes, s.duration_s), (vec![0], 0, 0.0));
        std::fs::remove_file(&path).ok();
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

    #[test]
    fn writer_rejects_bad_input() {
        let path = temp("never.glb");
        assert!(write_glb(&path, &[], 30.0).is_err());
        assert!(write_glb(&path, &[moving_tetrahedron("t", 2)], -1.0).is_err());
        assert!(!path.exists());
    }
}
