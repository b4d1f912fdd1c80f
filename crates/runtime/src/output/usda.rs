use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use super::animation::{AnimatedSurface, bounds_of, invalid, validate_fps, validate_scene};
use crate::RuntimeError;
use crate::error::io_err;

/// Writes the surfaces as one USD ascii layer (`.usda`) with time-sampled points, the form
/// Houdini, Omniverse, usdview and Blender read for animated caches.
///
/// Time code `f` is frame `f` (`timeCodesPerSecond = fps`); `metersPerUnit` records the
/// output units (e.g. 0.01 for centimetres), `upAxis = "Y"`. One `def Mesh` per surface under
/// `def Xform "World"`, named after the surface with characters USD rejects replaced by `_`
/// (made unique). Floats are written shortest-round-trip, so reading gives the same f32s.
pub fn write_usda(
    path: &Path,
    surfaces: &[AnimatedSurface],
    fps: f64,
    meters_per_unit: f64,
) -> Result<(), RuntimeError> {
    validate_fps(path, fps)?;
    if !(meters_per_unit > 0.0) || !meters_per_unit.is_finite() {
        let message = format!("metersPerUnit must be finite and > 0, got {meters_per_unit}");
        return Err(invalid(path, message));
    }
    let frames = validate_scene(path, surfaces)?;
    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    let mut text = String::with_capacity(1 << 16);
    let _ = write!(
        text,
        "#usda 1.0\n(\n    defaultPrim = \"World\"\n    startTimeCode = 0\n    \
         endTimeCode = {}\n    timeCodesPerSecond = {fps}\n    framesPerSecond = {fps}\n    \
         metersPerUnit = {meters_per_unit}\n    upAxis = \"Y\"\n    \
         doc = \"physskin simulation\"\n)\n\ndef Xform \"World\"\n{{\n",
        frames - 1
    );
    let names = unique_identifiers(surfaces.iter().map(|s| s.name.as_str()));
    for (s, name) in surfaces.iter().zip(&names) {
        let _ = write!(text, "    def Mesh \"{name}\"\n    {{\n");
        text.push_str("        uniform bool doubleSided = 1\n");
        text.push_str("        uniform token orientation = \"rightHanded\"\n");
        text.push_str("        uniform token subdivisionScheme = \"none\"\n");
        text.push_str("        int[] faceVertexCounts = [");
        for i in 0..s.faces.len() {
            text.push_str(if i == 0 { "3" } else { ", 3" });
        }
        text.push_str("]\n        int[] faceVertexIndices = [");
        for (i, f) in s.faces.iter().enumerate() {
            let sep = if i == 0 { "" } else { ", " };
            let _ = write!(text, "{sep}{}, {}, {}", f[0], f[1], f[2]);
        }
        text.push_str("]\n        float3[] extent.timeSamples = {\n");
        for (f, frame) in s.frames.iter().enumerate() {
            let (lo, hi) = bounds_of(frame.iter()).unwrap_or_default();
            let _ = write!(text, "            {f}: [");
            push_tuple(&mut text, lo);
            text.push_str(", ");
            push_tuple(&mut text, hi);
            text.push_str("],\n");
        }
        text.push_str("        }\n        point3f[] points.timeSamples = {\n");
        for (f, frame) in s.frames.iter().enumerate() {
            let _ = write!(text, "            {f}: [");
            for (i, p) in frame.iter().enumerate() {
                if i > 0 {
                    text.push_str(", ");
                }
                push_tuple(&mut text, *p);
                if text.len() > (1 << 16) {
                    w.write_all(text.as_bytes()).map_err(io_err(path))?;
                    text.clear();
                }
            }
            text.push_str("],\n");
        }
        text.push_str("        }\n    }\n");
    }
    text.push_str("}\n");
    w.write_all(text.as_bytes()).map_err(io_err(path))?;
    w.flush().map_err(io_err(path))
}

/// Appends `(x, y, z)` with shortest round-trip floats.
fn push_tuple(text: &mut String, p: [f32; 3]) {
    let _ = write!(text, "({}, {}, {})", p[0], p[1], p[2]);
}

/// USD prim names: ASCII letters, digits and `_`, not starting with a digit, unique.
fn unique_identifiers<'a>(names: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for name in names {
        let mut id: String =
            name.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
        if id.is_empty() || id.starts_with(|c: char| c.is_ascii_digit()) {
            id.insert(0, '_');
        }
        let mut candidate = id.clone();
        let mut k = 1;
        while out.contains(&candidate) {
            candidate = format!("{id}_{k}");
            k += 1;
        }
        out.push(candidate);
    }
    out
}

/// Reads back what [`write_usda`] writes: each `def Mesh` name with its time-sampled points,
/// frames in time order, so tests and tools can check a written file. Not a general USD
/// parser; anything else in the file is skipped, and a malformed sample names the file.
#[allow(clippy::type_complexity, reason = "(mesh name, points per frame) is the whole shape")]
pub fn read_usda_points(path: &Path) -> Result<Vec<(String, Vec<Vec<[f32; 3]>>)>, RuntimeError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, message: String| invalid(path, format!("line {line}: {message}"));
    let mut meshes: Vec<(String, Vec<Vec<[f32; 3]>>)> = Vec::new();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    while let Some((no, line)) = lines.next() {
        if let Some(rest) = line.strip_prefix("def Mesh ") {
            let name = rest.trim().trim_matches('"').to_string();
            meshes.push((name, Vec::new()));
        } else if line.contains("points.timeSamples") && line.ends_with('{') {
            let Some((_, frames)) = meshes.last_mut() else {
                return Err(bad(no, "points.timeSamples outside a def Mesh".into()));
            };
            let mut samples: Vec<(f64, Vec<[f32; 3]>)> = Vec::new();
            let mut body = String::new();
            let mut closed = false;
            for (no, line) in lines.by_ref() {
                if line == "}" {
                    closed = true;
                    break;
                }
                body.push_str(line);
                if !body.trim_end().ends_with(',') && !body.trim_end().ends_with(']') {
                    continue;
                }
                let sample = body.trim().trim_end_matches(',');
                let (time, values) = sample.split_once(':').ok_or(bad(no, "no `time:`".into()))?;
                let time: f64 = time
                    .trim()
                    .parse()
                    .map_err(|e| bad(no, format!("time code {:?}: {e}", time.trim())))?;
                let values = values.trim();
                let inner = values.strip_prefix('[').and_then(|v| v.strip_suffix(']'));
                let inner = inner.ok_or(bad(no, "points sample is not a [...] array".into()))?;
                samples.push((time, parse_points(inner).map_err(|m| bad(no, m))?));
                body.clear();
            }
            if !closed || !body.trim().is_empty() {
                return Err(bad(no, "points.timeSamples not closed by `}`".into()));
            }
            samples.sort_by(|a, b| a.0.total_cmp(&b.0));
            frames.extend(samples.into_iter().map(|(_, p)| p));
        }
    }
    Ok(meshes)
}

/// Parses `(x, y, z), (x, y, z), ...` into points.
fn parse_points(inner: &str) -> Result<Vec<[f32; 3]>, String> {
    let numbers: Vec<f32> = inner
        .split(|c: char| c == '(' || c == ')' || c == ',' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f32>().map_err(|e| format!("number {t:?}: {e}")))
        .collect::<Result<_, _>>()?;
    if !numbers.len().is_multiple_of(3) {
        return Err(format!("{} numbers is not whole (x, y, z) points", numbers.len()));
    }
    Ok(numbers.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

#[cfg(test)]
mod tests {
    use super::super::animation::tests::moving_tetrahedron;
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("physskin-usda-{}-{name}", std::process::id()))
    }

    #[test]
    fn points_round_trip_exactly() {
        let path = temp("tet.usda");
        let mut odd = moving_tetrahedron("9 lives/cat", 4);
        odd.frames[2][1] = [1.0e-30, -123456.78, std::f32::consts::PI];
        let surfaces = [moving_tetrahedron("tet", 4), odd, moving_tetrahedron("tet", 4)];
        write_usda(&path, &surfaces, 30.0, 0.01).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("#usda 1.0\n"));
        for needle in ["timeCodesPerSecond = 30", "metersPerUnit = 0.01", "endTimeCode = 3"] {
            assert!(text.contains(needle), "{needle}");
        }
        let back = read_usda_points(&path).unwrap();
        let names: Vec<&str> = back.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["tet", "_9_lives_cat", "tet_1"]);
        for ((_, frames), s) in back.iter().zip(&surfaces) {
            assert_eq!(frames, &s.frames);
        }
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn rejects_bad_units_and_malformed_samples() {
        let path = temp("bad.usda");
        let tet = [moving_tetrahedron("t", 2)];
        assert!(write_usda(&path, &tet, 30.0, 0.0).is_err());
        assert!(write_usda(&path, &tet, f64::INFINITY, 1.0).is_err());
        write_usda(&path, &tet, 30.0, 1.0).unwrap();
        let text = std::fs::read_to_string(&path).unwrap().replace("(0.5, 0.25, 0)", "(0.5, x, 0)");
        std::fs::write(&path, text).unwrap();
        let e = read_usda_points(&path).unwrap_err().to_string();
        assert!(e.contains("line") && e.contains("\"x\""), "{e}");
        std::fs::remove_file(&path).ok();
    }
}
