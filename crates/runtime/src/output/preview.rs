use std::path::Path;

use super::animation::{AnimatedSurface, invalid};
use crate::RuntimeError;
use crate::error::io_err;

/// Samples per pixel along each axis; 2 smooths edges and grid lines at 4× the fill cost.
const SUPERSAMPLE: usize = 2;
/// Largest image side accepted, so a typo cannot allocate gigabytes.
const MAX_SIDE: u32 = 8192;
const BACKGROUND: [f32; 3] = [0.96, 0.96, 0.97];
const FLOOR: [f32; 3] = [0.85, 0.85, 0.83];
const GRID: [f32; 3] = [0.68, 0.68, 0.68];
const PALETTE: [[f32; 3]; 8] = [
    [0.90, 0.45, 0.20],
    [0.25, 0.55, 0.85],
    [0.35, 0.70, 0.35],
    [0.80, 0.30, 0.55],
    [0.60, 0.45, 0.80],
    [0.85, 0.72, 0.20],
    [0.30, 0.70, 0.70],
    [0.55, 0.40, 0.30],
];
/// Gap between contact-sheet tiles and around them, in pixels.
const SHEET_GAP: u32 = 2;

/// An orthographic view of the scene, Y up, so previews of every frame share one framing and
/// motion is visible as motion rather than as a moving camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Scene point at the image centre, in output units.
    pub target: [f32; 3],
    /// Unit vector from the target towards the viewer (not parallel to Y).
    pub toward_eye: [f32; 3],
    /// Half the extent shown along the image's shorter side, in output units.
    pub half_extent: f32,
}

impl Camera {
    /// Azimuth of [`Camera::framing`]'s view about +Y, from +Z towards +X, in degrees.
    pub const AZIMUTH_DEG: f32 = 35.0;
    /// Elevation of [`Camera::framing`]'s view above the horizon, in degrees.
    pub const ELEVATION_DEG: f32 = 25.0;
    /// Fraction of empty border kept around the framed box on the shorter side.
    pub const MARGIN: f32 = 0.08;

    /// A 3/4 view from [`Self::AZIMUTH_DEG`], [`Self::ELEVATION_DEG`] that shows the whole
    /// box `min..max` (output units) with a [`Self::MARGIN`] border, whatever the aspect.
    pub fn framing(min: [f32; 3], max: [f32; 3]) -> Camera {
        let (az, el) = (Self::AZIMUTH_DEG.to_radians(), Self::ELEVATION_DEG.to_radians());
        let toward_eye = [el.cos() * az.sin(), el.sin(), el.cos() * az.cos()];
        let target = [0, 1, 2].map(|k| 0.5 * (min[k] + max[k]));
        let mut camera = Camera { target, toward_eye, half_extent: 1.0 };
        let (right, up) = camera.basis();
        let mut half = 0.0f32;
        for corner in 0..8 {
            let c = [0, 1, 2].map(|k| if corner >> k & 1 == 1 { max[k] } else { min[k] });
            let d = sub(c, target);
            half = half.max(dot(d, right).abs()).max(dot(d, up).abs());
        }
        camera.half_extent = if half > 0.0 && half.is_finite() { half } else { 1.0 };
        camera.half_extent /= 1.0 - Self::MARGIN;
        camera
    }

    /// [`Camera::framing`] of the bounds of every frame of every surface, so a whole
    /// simulation stays in view; the unit cube's framing when there is no vertex.
    pub fn framing_surfaces(surfaces: &[AnimatedSurface]) -> Camera {
        let (lo, hi) = AnimatedSurface::bounds_of_all(surfaces).unwrap_or(([-1.0; 3], [1.0; 3]));
        Camera::framing(lo, hi)
    }

    /// Screen-right and screen-up unit vectors in world space.
    fn basis(&self) -> ([f32; 3], [f32; 3]) {
        let e = normalise(self.toward_eye).unwrap_or([0.0, 0.0, 1.0]);
        let right = normalise(cross([0.0, 1.0, 0.0], e)).unwrap_or([1.0, 0.0, 0.0]);
        (right, cross(e, right))
    }
}

/// Renders the given surfaces, each at its own frame, into one PNG so a reader can see shape
/// and contact at a glance: z-buffered flat-shaded triangles (both sides lit, meshes may be
/// open), a headlight plus a fixed key light, one palette colour per entry in `surfaces`, a
/// light background and, with `floor_y`, a gridded floor at that height with the objects'
/// shadows cast straight down (fainter with height), hiding anything below it.
pub fn render_png(
    path: &Path,
    surfaces: &[(&AnimatedSurface, usize)],
    camera: &Camera,
    width: u32,
    height: u32,
    floor_y: Option<f32>,
) -> Result<(), RuntimeError> {
    check_size(path, width, height)?;
    for (s, frame) in surfaces {
        check_frames(path, s, &[*frame])?;
    }
    let items: Vec<Item> =
        surfaces.iter().enumerate().map(|(i, (s, f))| (*s, *f, PALETTE[i % 8])).collect();
    let rgb = render(&items, camera, width as usize, height as usize, floor_y);
    write_rgb_png(path, &rgb, width, height)
}

/// Renders `frames` of all `surfaces` as tiles of `tile`×`tile` pixels, at most 4 per row,
/// each labelled with its frame number in the top-left corner, into one PNG of
/// `cols·tile + (cols+1)·2` by `rows·tile + (rows+1)·2` pixels, so a whole simulation can be
/// judged from one image. Colours match [`render_png`] with `surfaces` in the same order.
pub fn write_contact_sheet(
    path: &Path,
    surfaces: &[AnimatedSurface],
    frames: &[usize],
    camera: &Camera,
    tile: u32,
    floor_y: Option<f32>,
) -> Result<(), RuntimeError> {
    if frames.is_empty() {
        return Err(invalid(path, "no frame chosen for the contact sheet".into()));
    }
    check_size(path, tile, tile)?;
    for s in surfaces {
        check_frames(path, s, frames)?;
    }
    let side = |n: usize| {
        let n = u32::try_from(n).unwrap_or(u32::MAX);
        n.saturating_mul(tile + SHEET_GAP).saturating_add(SHEET_GAP)
    };
    let (w, h) = (side(frames.len().min(4)), side(frames.len().div_ceil(4)));
    check_size(path, w, h)?;
    let mut sheet = vec![255u8; w as usize * h as usize * 3];
    let t = tile as usize;
    for (i, &frame) in frames.iter().enumerate() {
        let items: Vec<Item> =
            surfaces.iter().enumerate().map(|(k, s)| (s, frame, PALETTE[k % 8])).collect();
        let mut rgb = render(&items, camera, t, t, floor_y);
        draw_label(&mut rgb, t, frame);
        let (c, r) = (i as u32 % 4, i as u32 / 4);
        let (x0, y0) = (SHEET_GAP + c * (tile + SHEET_GAP), SHEET_GAP + r * (tile + SHEET_GAP));
        for y in 0..t {
            let dst = ((y0 as usize + y) * w as usize + x0 as usize) * 3;
            sheet[dst..dst + t * 3].copy_from_slice(&rgb[y * t * 3..(y + 1) * t * 3]);
        }
    }
    write_rgb_png(path, &sheet, w, h)
}

/// One surface to draw: which frame and in which base colour.
type Item<'a> = (&'a AnimatedSurface, usize, [f32; 3]);

fn check_size(path: &Path, width: u32, height: u32) -> Result<(), RuntimeError> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(invalid(path, format!("image size {width}×{height} not in 1..={MAX_SIDE}")));
    }
    Ok(())
}

/// Validates the surface once and that every frame in `frames` exists.
fn check_frames(path: &Path, s: &AnimatedSurface, frames: &[usize]) -> Result<(), RuntimeError> {
    s.validate(path)?;
    if let Some(&frame) = frames.iter().find(|&&f| f >= s.frames.len()) {
        let n = s.frames.len();
        let message = format!("frame {frame} asked of surface '{}', which has {n} frames", s.name);
        return Err(invalid(path, message));
    }
    Ok(())
}

/// Writes 8-bit RGB pixels (row-major, `width × height`) as a PNG.
pub fn write_rgb_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<(), RuntimeError> {
    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let as_io = |e: png::EncodingError| match e {
        png::EncodingError::IoError(e) => e,
        other => std::io::Error::other(other.to_string()),
    };
    let mut writer = encoder.write_header().map_err(as_io).map_err(io_err(path))?;
    writer.write_image_data(rgb).map_err(as_io).map_err(io_err(path))?;
    writer.finish().map_err(as_io).map_err(io_err(path))
}

/// A colour and depth buffer at the supersampled resolution.
struct Canvas {
    w: usize,
    h: usize,
    colour: Vec<[f32; 3]>,
    depth: Vec<f32>,
}

/// Orthographic projection of world points to supersampled pixels.
struct Projection {
    target: [f32; 3],
    right: [f32; 3],
    up: [f32; 3],
    eye: [f32; 3],
    /// The camera's half extent, or 1 where that is not a positive number.
    half: f32,
    scale: f32,
    cx: f32,
    cy: f32,
}

impl Projection {
    fn new(camera: &Camera, w: usize, h: usize) -> Projection {
        let (right, up) = camera.basis();
        let eye = cross(right, up);
        let half = camera.half_extent;
        let half = if half > 0.0 && half.is_finite() { half } else { 1.0 };
        let scale = 0.5 * w.min(h) as f32 / half;
        Projection {
            target: camera.target,
            right,
            up,
            eye,
            half,
            scale,
            cx: 0.5 * w as f32,
            cy: 0.5 * h as f32,
        }
    }

    /// `(x, y, depth)`: pixel coordinates and depth towards the viewer (larger is nearer).
    fn project(&self, p: [f32; 3]) -> [f32; 3] {
        let d = sub(p, self.target);
        [
            self.cx + dot(d, self.right) * self.scale,
            self.cy - dot(d, self.up) * self.scale,
            dot(d, self.eye),
        ]
    }
}

/// Renders to 8-bit RGB at `width`×`height`, supersampled and box-filtered.
fn render(
    items: &[Item],
    camera: &Camera,
    width: usize,
    height: usize,
    floor_y: Option<f32>,
) -> Vec<u8> {
    let (w, h) = (width * SUPERSAMPLE, height * SUPERSAMPLE);
    let mut canvas =
        Canvas { w, h, colour: vec![BACKGROUND; w * h], depth: vec![f32::NEG_INFINITY; w * h] };
    let proj = Projection::new(camera, w, h);
    if let Some(y) = floor_y {
        draw_floor(&mut canvas, &proj, items, y);
    }
    let key = normalise([-0.45, 0.8, 0.4]).unwrap_or([0.0, 1.0, 0.0]);
    for &(s, frame, base) in items {
        let pos = &s.frames[frame];
        let screen: Vec<[f32; 3]> = pos.iter().map(|&p| proj.project(p)).collect();
        for f in &s.faces {
            let [a, b, c] = f.map(|i| i as usize);
            let Some(mut n) = normalise(cross(sub(pos[b], pos[a]), sub(pos[c], pos[a]))) else {
                continue;
            };
            if dot(n, proj.eye) < 0.0 {
                n = n.map(|x| -x);
            }
            let light = 0.22 + 0.5 * dot(n, proj.eye) + 0.4 * dot(n, key).max(0.0);
            let colour = base.map(|x| (x * light).min(1.0));
            fill_triangle(&mut canvas, [screen[a], screen[b], screen[c]], |z, px, depth| {
                if z > *depth {
                    *depth = z;
                    *px = colour;
                }
            });
        }
    }
    downsample(&canvas, width, height)
}

/// Paints the floor plane `y = floor_y` (gridded, fading out far from the target) and the
/// objects' vertical shadows on it, writing its depth so objects below it are hidden.
fn draw_floor(canvas: &mut Canvas, proj: &Projection, items: &[Item], floor_y: f32) {
    let e = proj.eye;
    if !(e[1] > 1e-3) {
        return; // looking level or from below: the floor is an edge or behind
    }
    let px = 1.0 / proj.scale;
    let spacing = nice_spacing(proj.half / 3.0);
    // Floor footprint of one pixel along world x and z, for one-pixel-wide grid lines.
    let down = [0, 1, 2].map(|k| (proj.up[k] - e[k] * proj.up[1] / e[1]) * px);
    let foot = |k: usize| (proj.right[k] * px).abs() + down[k].abs();
    let (fx, fz) = (foot(0), foot(2));
    let reach = 4.0 * proj.half;
    // The floor point under a pixel and its depth are affine in the pixel coordinates.
    let floor_at = |x: f32, y: f32| {
        let (sx, sy) = ((x - proj.cx) * px, (proj.cy - y) * px);
        let o = [0, 1, 2].map(|k| proj.target[k] + proj.right[k] * sx + proj.up[k] * sy);
        let t = (o[1] - floor_y) / e[1];
        [o[0] - t * e[0], o[2] - t * e[2], -t]
    };
    let p00 = floor_at(0.5, 0.5);
    let (px1, p1y) = (floor_at(1.5, 0.5), floor_at(0.5, 1.5));
    let (dx, dy) = ([0, 1, 2].map(|k| px1[k] - p00[k]), [0, 1, 2].map(|k| p1y[k] - p00[k]));
    let line = |v: f32, fw: f32| (v - (v / spacing).round() * spacing).abs() < 0.5 * fw;
    let mut floor_mask = vec![false; canvas.w * canvas.h];
    for y in 0..canvas.h {
        for x in 0..canvas.w {
            let (xf, yf) = (x as f32, y as f32);
            let [fx0, fz0, depth] = [0, 1, 2].map(|k| p00[k] + dx[k] * xf + dy[k] * yf);
            let dist = (fx0 - proj.target[0]).hypot(fz0 - proj.target[2]);
            let fade = ((reach - dist) / (0.5 * reach)).clamp(0.0, 1.0);
            if !(fade > 0.0) {
                continue;
            }
            let base = if line(fx0, fx) || line(fz0, fz) { GRID } else { FLOOR };
            let i = y * canvas.w + x;
            canvas.colour[i] = mix(BACKGROUND, base, fade);
            canvas.depth[i] = depth;
            floor_mask[i] = true;
        }
    }
    let mut shadow = vec![0.0f32; canvas.w * canvas.h];
    let fall = 0.6 * proj.half;
    for &(s, frame, _) in items {
        let pos = &s.frames[frame];
        let ground: Vec<[f32; 3]> =
            pos.iter().map(|p| proj.project([p[0], floor_y, p[2]])).collect();
        for f in &s.faces {
            let [a, b, c] = f.map(|i| i as usize);
            let height = (pos[a][1] + pos[b][1] + pos[c][1]) / 3.0 - floor_y;
            if height < 0.0 {
                continue;
            }
            let strength = 0.4 * (-height / fall).exp();
            let (w, sh) = (canvas.w, &mut shadow);
            fill_triangle_raw(w, canvas.h, [ground[a], ground[b], ground[c]], |i, _| {
                sh[i] = sh[i].max(strength);
            });
        }
    }
    for (i, s) in shadow.iter().enumerate() {
        if floor_mask[i] && *s > 0.0 {
            canvas.colour[i] = canvas.colour[i].map(|c| c * (1.0 - s));
        }
    }
}

/// 1, 2 or 5 times a power of ten, nearest above `x`, for grid spacing a reader can read.
fn nice_spacing(x: f32) -> f32 {
    let x = if x > 0.0 && x.is_finite() { x } else { 1.0 };
    let p = 10f32.powf(x.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * p).find(|&s| s >= x).unwrap_or(10.0 * p)
}

/// Calls `shade(depth, pixel, depth_slot)` for each pixel centre inside the triangle.
fn fill_triangle(
    canvas: &mut Canvas,
    v: [[f32; 3]; 3],
    mut shade: impl FnMut(f32, &mut [f32; 3], &mut f32),
) {
    let (w, h) = (canvas.w, canvas.h);
    let (colour, depth) = (&mut canvas.colour, &mut canvas.depth);
    fill_triangle_raw(w, h, v, |i, z| shade(z, &mut colour[i], &mut depth[i]));
}

/// Edge-function scan of the triangle's clipped bounding box; calls `hit(index, depth)`.
fn fill_triangle_raw(w: usize, h: usize, v: [[f32; 3]; 3], mut hit: impl FnMut(usize, f32)) {
    let edge = |a: [f32; 3], b: [f32; 3], x: f32, y: f32| {
        (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])
    };
    let [v0, mut v1, mut v2] = v;
    let mut area = edge(v0, v1, v2[0], v2[1]);
    if area < 0.0 {
        std::mem::swap(&mut v1, &mut v2);
        area = -area;
    }
    if !(area > 1e-12) {
        return;
    }
    let lo = |k: usize| v0[k].min(v1[k]).min(v2[k]);
    let hi = |k: usize| v0[k].max(v1[k]).max(v2[k]);
    // Pixel centres x + 0.5 inside [lo, hi]; saturating casts clip far-off triangles.
    let x0 = (lo(0) - 0.5).ceil().max(0.0) as usize;
    let y0 = (lo(1) - 0.5).ceil().max(0.0) as usize;
    let x1 = ((hi(0) - 0.5).floor().max(-1.0) as isize).min(w as isize - 1);
    let y1 = ((hi(1) - 0.5).floor().max(-1.0) as isize).min(h as isize - 1);
    if x1 < 0 || y1 < 0 || x0 > x1 as usize || y0 > y1 as usize {
        return;
    }
    let (x1, y1) = (x1 as usize, y1 as usize);
    let inv = 1.0 / area;
    // Per-pixel steps of the three edge functions along x.
    let (dx0, dx1, dx2) = (-(v2[1] - v1[1]), -(v0[1] - v2[1]), -(v1[1] - v0[1]));
    for y in y0..=y1 {
        let (cx, cy) = (x0 as f32 + 0.5, y as f32 + 0.5);
        let (mut e0, mut e1, mut e2) =
            (edge(v1, v2, cx, cy), edge(v2, v0, cx, cy), edge(v0, v1, cx, cy));
        let row = y * w;
        for x in x0..=x1 {
            if e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0 {
                hit(row + x, (e0 * v0[2] + e1 * v1[2] + e2 * v2[2]) * inv);
            }
            e0 += dx0;
            e1 += dx1;
            e2 += dx2;
        }
    }
}

/// Box-filters the supersampled canvas to 8-bit RGB.
fn downsample(canvas: &Canvas, width: usize, height: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(width * height * 3);
    let norm = 1.0 / (SUPERSAMPLE * SUPERSAMPLE) as f32;
    for y in 0..height {
        for x in 0..width {
            let mut sum = [0.0f32; 3];
            for sy in 0..SUPERSAMPLE {
                let row = (y * SUPERSAMPLE + sy) * canvas.w + x * SUPERSAMPLE;
                for c in &canvas.colour[row..row + SUPERSAMPLE] {
                    (0..3).for_each(|k| sum[k] += c[k]);
                }
            }
            out.extend(sum.map(|s| to_u8(s * norm)));
        }
    }
    out
}

fn to_u8(x: f32) -> u8 {
    (x.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// 3×5 digit glyphs, row-major, most significant bit top-left.
const DIGITS: [u16; 10] = [
    0b111_101_101_101_111,
    0b010_110_010_010_111,
    0b111_001_111_100_111,
    0b111_001_111_001_111,
    0b101_101_111_001_001,
    0b111_100_111_001_111,
    0b111_100_111_101_111,
    0b111_001_001_001_001,
    0b111_101_111_101_111,
    0b111_101_111_001_111,
];

/// Draws `frame` in dark digits on a white box in the tile's top-left corner.
fn draw_label(rgb: &mut [u8], tile: usize, frame: usize) {
    let text = frame.to_string();
    let s = (tile / 96).max(1); // glyph pixel size
    let (pad, advance) = (s, 4 * s);
    let (bw, bh) = ((advance * text.len() + pad).min(tile), (5 * s + 2 * pad).min(tile));
    let mut set = |x: usize, y: usize, v: u8| {
        if x < tile && y < tile {
            rgb[(y * tile + x) * 3..(y * tile + x) * 3 + 3].fill(v);
        }
    };
    for y in 0..bh {
        for x in 0..bw {
            set(x, y, 255);
        }
    }
    for (i, ch) in text.bytes().enumerate() {
        let glyph = DIGITS[(ch - b'0') as usize];
        for gy in 0..5 {
            for gx in 0..3 {
                if glyph >> (14 - (gy * 3 + gx)) & 1 == 1 {
                    for (dy, dx) in (0..s).flat_map(|dy| (0..s).map(move |dx| (dy, dx))) {
                        set(pad + i * advance + gx * s + dx, pad + gy * s + dy, 30);
                    }
                }
            }
        }
    }
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn normalise(a: [f32; 3]) -> Option<[f32; 3]> {
    let n = dot(a, a).sqrt();
    (n > 0.0 && n.is_finite()).then(|| a.map(|x| x / n))
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("physskin-preview-{}-{name}", std::process::id()))
    }

    /// A cube `[-1, 1]³` lifted by `lift` per frame, 12 triangles.
    fn cube(frames: usize, lift: f32) -> AnimatedSurface {
        let corners: Vec<[f32; 3]> =
            (0..8).map(|i| [0, 1, 2].map(|k| if i >> k & 1 == 1 { 1.0 } else { -1.0 })).collect();
        let quads =
            [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let faces = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        let frames = (0..frames)
            .map(|f| corners.iter().map(|p| [p[0], p[1] + lift * f as f32, p[2]]).collect())
            .collect();
        AnimatedSurface { name: "cube".into(), faces, frames }
    }

    fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
        let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
        let mut reader = png::Decoder::new(file).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    #[test]
    fn cube_covers_centre_and_leaves_corners_background() {
        let path = temp("cube.png");
        let c = cube(1, 0.0);
        let camera = Camera::framing_surfaces(std::slice::from_ref(&c));
        render_png(&path, &[(&c, 0)], &camera, 80, 60, None).unwrap();
        let (w, h, rgb) = decode(&path);
        assert_eq!((w, h), (80, 60));
        let px = |x: u32, y: u32| &rgb[((y * w + x) * 3) as usize..((y * w + x) * 3 + 3) as usize];
        let bg = BACKGROUND.map(to_u8);
        for (x, y) in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1), (2, h / 2), (w - 3, h / 2)] {
            assert_eq!(px(x, y), bg, "corner ({x}, {y})");
        }
        assert_ne!(px(w / 2, h / 2), bg);
        // The cube fills most of the shorter side: a column through the centre is mostly cube.
        let covered = (0..h).filter(|&y| px(w / 2, y) != bg).count();
        assert!(covered as f32 > 0.7 * h as f32, "{covered} of {h}");
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn floor_hides_below_and_shows_shadow() {
        let path = temp("floor.png");
        let c = cube(1, 0.0);
        let camera = Camera::framing([-1.0; 3], [1.0; 3]);
        render_png(&path, &[(&c, 0)], &camera, 64, 64, Some(0.0)).unwrap();
        let (w, _, rgb) = decode(&path);
        let bottom = &rgb[((60 * w + 32) * 3) as usize..][..3];
        // Below y = 0 the cube is behind the floor: the bottom centre shows floor or shadow.
        assert!(bottom.iter().all(|&c| c < 230), "{bottom:?}");
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn contact_sheet_has_grid_size_and_labels() {
        let path = temp("sheet.png");
        let c = [cube(6, 0.5)];
        let camera = Camera::framing_surfaces(&c);
        write_contact_sheet(&path, &c, &[0, 1, 2, 3, 5], &camera, 48, Some(-1.0)).unwrap();
        let (w, h, rgb) = decode(&path);
        assert_eq!((w, h), (4 * 50 + 2, 2 * 50 + 2));
        // The "0" label's top-left glyph pixel of the first tile is dark.
        let at = ((2 + 1) * w + 2 + 1) as usize * 3;
        assert!(rgb[at] < 60, "{}", rgb[at]);
        assert!(write_contact_sheet(&path, &c, &[6], &camera, 48, None).is_err());
        assert!(write_contact_sheet(&path, &c, &[], &camera, 48, None).is_err());
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn spacing_is_one_two_five() {
        assert_eq!(nice_spacing(0.3), 0.5);
        assert_eq!(nice_spacing(1.5), 2.0);
        assert_eq!(nice_spacing(7.0), 10.0);
    }
}
