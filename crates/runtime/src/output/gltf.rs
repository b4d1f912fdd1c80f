use std::io::Write;
use std::path::Path;

use serde_json::{Value, json};

use super::animation::{AnimatedSurface, invalid, validate_fps, validate_scene};
use crate::RuntimeError;
use crate::error::io_err;

pub(super) const GLB_MAGIC: u32 = 0x4654_6C67; // "glTF"
pub(super) const CHUNK_JSON: u32 = 0x4E4F_534A; // "JSON"
pub(super) const CHUNK_BIN: u32 = 0x004E_4942; // "BIN\0"
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
pub(super) const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
pub(super) const TRIANGLES: u32 = 4;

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
/// # Checking a file outside Rust
///
/// [`read_glb_summary`](super::read_glb_summary) checks structure; the Khronos validator
/// (`npm install gltf-validator` in `/tmp/gltfval`) and Blender check the rest.
/// `node check.js out.glb` prints the issue counts and exits 1 on any error or warning:
///
/// ```js
/// // check.js
/// const fs = require('fs'), v = require('gltf-validator');
/// v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2]))).then(r => {
///   console.log(JSON.stringify(r.issues, null, 1));
///   process.exit(r.issues.numErrors + r.issues.numWarnings > 0 ? 1 : 0);
/// });
/// ```
///
/// Blender import, printing `(object, shape keys, action frame range)`; set the scene fps to
/// the run's fps *before* importing so frame `f` lands on Blender frame `f`. `numpy.bool =
/// bool` works around Debian Blender 3.4's glTF add-on using `np.bool` (gone in numpy 1.24):
///
/// ```text
/// blender -b --factory-startup --python-expr "import numpy; numpy.bool = bool; import bpy; \
///   bpy.ops.wm.read_factory_settings(use_empty=True); bpy.context.scene.render.fps = 60; \
///   bpy.ops.import_scene.gltf(filepath='out.glb'); print([(o.name, len(k.key_blocks) - 1, \
///   tuple(k.animation_data.action.frame_range)) for o in bpy.data.objects \
///   for k in [o.data.shape_keys] if k])"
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

#[cfg(test)]
mod tests {
    use super::super::animation::tests::moving_tetrahedron;
    use super::*;
    use crate::output::read_glb_summary;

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
    fn writer_rejects_bad_input() {
        let path = temp("never.glb");
        assert!(write_glb(&path, &[], 30.0).is_err());
        assert!(write_glb(&path, &[moving_tetrahedron("t", 2)], -1.0).is_err());
        assert!(!path.exists());
    }
}
