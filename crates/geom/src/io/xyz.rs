//! Plain point clouds: one point per line, `x y z` or `x y z nx ny nz`, separated by
//! spaces, tabs or commas; `#` starts a comment.

use std::fmt::Write as _;
use std::path::Path;

use crate::{GeomError, PointCloud, Vec3};

/// Parses `.xyz` text.
pub fn parse_xyz(text: &str, path: &Path) -> Result<PointCloud, GeomError> {
    let mut points = Vec::new();
    let mut normals = Vec::new();
    let mut columns = None;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let vals: Vec<f64> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|t| !t.is_empty())
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| GeomError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!("{line:?} is not a list of numbers"),
            })?;
        let n = *columns.get_or_insert(vals.len());
        if vals.len() != n || !(n == 3 || n == 6) {
            return Err(GeomError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!(
                    "{} values; every line needs 3 (x y z) or 6 (with normals), like the first",
                    vals.len()
                ),
            });
        }
        points.push(Vec3::new(vals[0], vals[1], vals[2]));
        if n == 6 {
            normals.push(Vec3::new(vals[3], vals[4], vals[5]));
        }
    }
    Ok(PointCloud { points, normals: (!normals.is_empty()).then_some(normals) })
}

/// Writes a point cloud as `.xyz` (with normals when present).
pub fn write_xyz(path: &Path, cloud: &PointCloud) -> Result<(), GeomError> {
    let mut out = String::with_capacity(cloud.points.len() * 40);
    for (i, p) in cloud.points.iter().enumerate() {
        let _ = write!(out, "{} {} {}", p.x, p.y, p.z);
        if let Some(n) = &cloud.normals {
            let _ = write!(out, " {} {} {}", n[i].x, n[i].y, n[i].z);
        }
        out.push('\n');
    }
    std::fs::write(path, out)
        .map_err(|source| GeomError::Io { path: path.to_path_buf(), error: source })
}
