//! PLY (ascii, binary little- and big-endian): triangle meshes (polygons fan-triangulated),
//! point clouds with optional normals, and 3D Gaussian Splatting files, whose vertex
//! properties are all kept with their declared types so a file read and written back is
//! equal property for property.

use std::path::Path;

use crate::{GeomError, Vec3};

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyScalar {
    /// int8
    I8,
    /// uint8
    U8,
    /// int16
    I16,
    /// uint16
    U16,
    /// int32
    I32,
    /// uint32
    U32,
    /// float32
    F32,
    /// float64
    F64,
}

impl PlyScalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    /// The name written in headers.
    pub fn name(self) -> &'static str {
        match self {
            Self::I8 => "char",
            Self::U8 => "uchar",
            Self::I16 => "short",
            Self::U16 => "ushort",
            Self::I32 => "int",
            Self::U32 => "uint",
            Self::F32 => "float",
            Self::F64 => "double",
        }
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn read(self, b: &[u8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = std::array::from_fn(|i| b[i]);
                (if big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as f64
            }};
        }
        match self {
            Self::I8 => b[0] as i8 as f64,
            Self::U8 => b[0] as f64,
            Self::I16 => get!(i16, 2),
            Self::U16 => get!(u16, 2),
            Self::I32 => get!(i32, 4),
            Self::U32 => get!(u32, 4),
            Self::F32 => get!(f32, 4),
            Self::F64 => get!(f64, 8),
        }
    }

    fn write(self, v: f64, out: &mut Vec<u8>) {
        match self {
            Self::I8 => out.push(v as i8 as u8),
            Self::U8 => out.push(v as u8),
            Self::I16 => out.extend((v as i16).to_le_bytes()),
            Self::U16 => out.extend((v as u16).to_le_bytes()),
            Self::I32 => out.extend((v as i32).to_le_bytes()),
            Self::U32 => out.extend((v as u32).to_le_bytes()),
            Self::F32 => out.extend((v as f32).to_le_bytes()),
            Self::F64 => out.extend(v.to_le_bytes()),
        }
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar(String, PlyScalar),
    List(String, PlyScalar, PlyScalar),
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    Little,
    Big,
}

/// The contents of a PLY file that physskin uses.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyData {
    /// Vertex property names, in file order.
    pub vertex_properties: Vec<(String, PlyScalar)>,
    /// Vertex property values, row-major (vertex × property); exact for every PLY type.
    pub vertex_values: Vec<f64>,
    /// Faces (polygons, not yet triangulated).
    pub faces: Vec<Vec<u32>>,
}

impl PlyData {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_values.len() / self.vertex_properties.len().max(1)
    }

    /// Column index of a vertex property.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.vertex_properties.iter().position(|(n, _)| n == name)
    }

    /// Vectors from three named columns, if all exist.
    pub fn vectors(&self, names: [&str; 3]) -> Option<Vec<Vec3>> {
        let cols = [self.column(names[0])?, self.column(names[1])?, self.column(names[2])?];
        let p = self.vertex_properties.len();
        Some(
            (0..self.vertex_count())
                .map(|i| {
                    Vec3::new(
                        self.vertex_values[i * p + cols[0]],
                        self.vertex_values[i * p + cols[1]],
                        self.vertex_values[i * p + cols[2]],
                    )
                })
                .collect(),
        )
    }
}

/// Parses a PLY file's bytes; `path` names it in errors.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<PlyData, GeomError> {
    let header = parse_header(bytes, path)?;
    let mut data = PlyData::default();
    let mut reader = BodyReader {
        bytes,
        at: header.at,
        format: header.format,
        path,
        line: header.line_no,
        tokens: Vec::new(),
        token_at: 0,
    };
    for e in &header.elements {
        read_element(&mut reader, e, &mut data)?;
    }
    Ok(data)
}

/// A PLY header: the body's format, its elements in order, the byte offset where the body
/// starts and the number of the header's last line.
struct Header {
    format: Format,
    elements: Vec<Element>,
    at: usize,
    line_no: usize,
}

/// Reads the header: lines up to and including "end_header".
fn parse_header(bytes: &[u8], path: &Path) -> Result<Header, GeomError> {
    let bad =
        |line: usize, m: String| GeomError::Parse { path: path.to_path_buf(), line, message: m };
    let mut at = 0usize;
    let mut line_no = 0usize;
    let next_line = |at: &mut usize| -> Option<String> {
        if *at >= bytes.len() {
            return None;
        }
        let end = bytes[*at..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| *at + e);
        let s = String::from_utf8_lossy(&bytes[*at..end]).trim_end_matches('\r').to_string();
        *at = (end + 1).min(bytes.len());
        Some(s)
    };
    let first = next_line(&mut at);
    line_no += 1;
    if first.as_deref().map(str::trim) != Some("ply") {
        return Err(bad(1, "not a PLY file (first line is not `ply`)".into()));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(line) = next_line(&mut at) else {
            return Err(bad(line_no, "the header ends without `end_header`".into()));
        };
        line_no += 1;
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["end_header"] => break,
            ["format", f, _] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::Little,
                    "binary_big_endian" => Format::Big,
                    other => return Err(bad(line_no, format!("unknown PLY format {other:?}"))),
                })
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, count] => {
                let count = count.parse().map_err(|_| {
                    bad(line_no, format!("element count {count:?} is not a number"))
                })?;
                elements.push(Element { name: name.to_string(), count, properties: Vec::new() });
            }
            ["property", "list", ct, it, name] => {
                let (Some(c), Some(i)) = (PlyScalar::parse(ct), PlyScalar::parse(it)) else {
                    return Err(bad(line_no, format!("unknown list property types {ct:?} {it:?}")));
                };
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad(line_no, "property before any element".into()))?;
                e.properties.push(Property::List(name.to_string(), c, i));
            }
            ["property", ty, name] => {
                let ty = PlyScalar::parse(ty)
                    .ok_or_else(|| bad(line_no, format!("unknown property type {ty:?}")))?;
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad(line_no, "property before any element".into()))?;
                e.properties.push(Property::Scalar(name.to_string(), ty));
            }
            _ => return Err(bad(line_no, format!("unexpected header line {line:?}"))),
        }
    }
    let format = format.ok_or_else(|| bad(line_no, "the header has no `format` line".into()))?;
    Ok(Header { format, elements, at, line_no })
}

/// Reads element `e`'s records into `data`: a vertex's scalar properties into
/// `vertex_values`, a face's vertex-index list into `faces`; other elements are skipped.
fn read_element(
    reader: &mut BodyReader<'_>,
    e: &Element,
    data: &mut PlyData,
) -> Result<(), GeomError> {
    let is_vertex = e.name == "vertex";
    let is_face = e.name == "face";
    let min_bytes: usize = e
        .properties
        .iter()
        .map(|p| match p {
            Property::Scalar(_, t) | Property::List(_, t, _) => t.size(),
        })
        .sum();
    reader.check_room(e.count, min_bytes)?;
    if is_vertex {
        for p in &e.properties {
            if let Property::Scalar(n, t) = p {
                data.vertex_properties.push((n.clone(), *t));
            }
        }
        data.vertex_values.reserve(e.count * data.vertex_properties.len());
    } else if is_face {
        data.faces.reserve(e.count);
    }
    for _ in 0..e.count {
        reader.start_record()?;
        for p in &e.properties {
            match p {
                Property::Scalar(_, t) => {
                    let v = reader.scalar(*t)?;
                    if is_vertex {
                        data.vertex_values.push(v);
                    }
                }
                Property::List(name, ct, it) => {
                    let items = read_list(reader, e, *ct, *it)?;
                    if is_face && (name == "vertex_indices" || name == "vertex_index") {
                        data.faces.push(items.iter().map(|&v| vertex_index(v)).collect());
                    }
                }
            }
        }
    }
    Ok(())
}

/// One list property of element `e`: its length (type `ct`, at most 10⁶), then its items
/// (type `it`).
fn read_list(
    reader: &mut BodyReader<'_>,
    e: &Element,
    ct: PlyScalar,
    it: PlyScalar,
) -> Result<Vec<f64>, GeomError> {
    let n = reader.scalar(ct)?;
    if !(0.0..=1e6).contains(&n) {
        return Err(
            reader.error(format!("list length {n} in element {:?} is out of range", e.name))
        );
    }
    let mut items = Vec::with_capacity(n as usize);
    for _ in 0..n as usize {
        items.push(reader.scalar(it)?);
    }
    Ok(items)
}

/// A list item as a vertex index; `u32::MAX` (which the mesh check refuses) when it is
/// negative or too large.
fn vertex_index(v: f64) -> u32 {
    if v >= 0.0 && v <= u32::MAX as f64 { v as u32 } else { u32::MAX }
}

/// Walks the body of a PLY file in its format.
struct BodyReader<'a> {
    bytes: &'a [u8],
    at: usize,
    format: Format,
    path: &'a Path,
    line: usize,
    tokens: Vec<String>,
    token_at: usize,
}

impl BodyReader<'_> {
    fn error(&self, message: String) -> GeomError {
        match self.format {
            Format::Ascii => {
                GeomError::Parse { path: self.path.to_path_buf(), line: self.line, message }
            }
            _ => GeomError::invalid(self.path, format!("at byte {}: {message}", self.at)),
        }
    }

    /// Refuses a declared record count that cannot fit in the bytes left (a truncated
    /// file or a corrupted header), before allocating for it.
    fn check_room(&self, count: usize, min_record_bytes: usize) -> Result<(), GeomError> {
        let left = self.bytes.len().saturating_sub(self.at);
        let per = if self.format == Format::Ascii { 2 } else { min_record_bytes.max(1) };
        if count.saturating_mul(per) > left {
            return Err(self.error(format!(
                "the header declares {count} records but only {left} bytes follow (truncated file?)"
            )));
        }
        Ok(())
    }

    fn start_record(&mut self) -> Result<(), GeomError> {
        if self.format != Format::Ascii {
            return Ok(());
        }
        if self.token_at < self.tokens.len() {
            return Err(self.error("more values on the line than the header declares".into()));
        }
        loop {
            if self.at >= self.bytes.len() {
                return Err(
                    self.error("the file ends before all declared elements (truncated?)".into())
                );
            }
            let end = self.bytes[self.at..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(self.bytes.len(), |e| self.at + e);
            let s = String::from_utf8_lossy(&self.bytes[self.at..end]);
            self.at = (end + 1).min(self.bytes.len());
            self.line += 1;
            self.tokens = s.split_whitespace().map(str::to_string).collect();
            self.token_at = 0;
            if !self.tokens.is_empty() {
                return Ok(());
            }
        }
    }

    fn scalar(&mut self, t: PlyScalar) -> Result<f64, GeomError> {
        match self.format {
            Format::Ascii => {
                let tok = self.tokens.get(self.token_at).ok_or_else(|| {
                    self.error("fewer values on the line than the header declares".into())
                })?;
                self.token_at += 1;
                tok.parse::<f64>().map_err(|_| self.error(format!("{tok:?} is not a number")))
            }
            f => {
                let n = t.size();
                if self.at + n > self.bytes.len() {
                    return Err(self
                        .error("the file ends before all declared elements (truncated?)".into()));
                }
                let v = t.read(&self.bytes[self.at..], f == Format::Big);
                self.at += n;
                Ok(v)
            }
        }
    }
}

/// Writes vertices (all properties, declared types) and faces as binary little-endian PLY.
pub fn write_ply(path: &Path, data: &PlyData) -> Result<(), GeomError> {
    let n = data.vertex_count();
    let mut out = Vec::new();
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by physskin\nelement vertex {n}\n"
    );
    for (name, t) in &data.vertex_properties {
        header.push_str(&format!("property {} {name}\n", t.name()));
    }
    if !data.faces.is_empty() {
        header.push_str(&format!(
            "element face {}\nproperty list uchar int vertex_indices\n",
            data.faces.len()
        ));
    }
    header.push_str("end_header\n");
    out.extend(header.as_bytes());
    let p = data.vertex_properties.len();
    for i in 0..n {
        for (j, (_, t)) in data.vertex_properties.iter().enumerate() {
            t.write(data.vertex_values[i * p + j], &mut out);
        }
    }
    for f in &data.faces {
        out.push(f.len().min(255) as u8);
        for &k in f.iter().take(255) {
            out.extend((k as i32).to_le_bytes());
        }
    }
    std::fs::write(path, out)
        .map_err(|source| GeomError::Io { path: path.to_path_buf(), error: source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_and_binary_agree() {
        let ascii = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        let a = parse_ply(ascii, Path::new("a.ply")).unwrap();
        assert_eq!(a.vertex_count(), 3);
        assert_eq!(a.faces, vec![vec![0, 1, 2]]);
        let p = std::env::temp_dir().join(format!("physskin-ply-{}.ply", std::process::id()));
        write_ply(&p, &a).unwrap();
        let b = parse_ply(&std::fs::read(&p).unwrap(), &p).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn big_endian_doubles() {
        let mut bytes = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec();
        for v in [1.5f64, -2.0, 3.25] {
            bytes.extend(v.to_be_bytes());
        }
        let d = parse_ply(&bytes, Path::new("b.ply")).unwrap();
        assert_eq!(d.vertex_values, vec![1.5, -2.0, 3.25]);
    }

    #[test]
    fn truncation_and_garbage_are_named() {
        let e = parse_ply(
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n",
            Path::new("t.ply"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("t.ply") && e.contains("truncated"), "{e}");
        let e = parse_ply(b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nend_header\n", Path::new("h.ply")).unwrap_err().to_string();
        assert!(e.contains("h.ply") && e.contains("truncated"), "{e}");
        let e = parse_ply(b"plx\n", Path::new("x.ply")).unwrap_err().to_string();
        assert!(e.contains("not a PLY"), "{e}");
    }
}
