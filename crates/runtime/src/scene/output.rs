//! `[output]`: what a run writes. Read as [`OutputFile`], resolved into [`OutputScene`]
//! with the formats as [`OutputFormat`]s.

use std::path::{Path, PathBuf};

use physskin_geom::io::paths::{is_plain_file_name, resolve_input, resolve_output};
use serde::Deserialize;

use super::path::NamedPath;

/// The output formats a scene may ask for.
pub const OUTPUT_FORMATS: [&str; 6] = ["obj", "ply", "glb", "usda", "splats", "png"];

/// One output format of `output.formats` (its file string in [`OutputFormat::name`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OutputFormat {
    /// `"obj"`: one OBJ mesh per frame (a point cloud gets PLY instead).
    Obj,
    /// `"ply"`: one PLY per frame.
    Ply,
    /// `"glb"`: one animated glTF binary.
    Glb,
    /// `"usda"`: one time-sampled USD.
    Usda,
    /// `"splats"`: a 3DGS PLY per frame, for splat objects.
    Splats,
    /// `"png"`: preview frames and a contact sheet.
    Png,
}

impl OutputFormat {
    /// Every format, in the order of [`OUTPUT_FORMATS`].
    pub const ALL: [OutputFormat; 6] = [
        OutputFormat::Obj,
        OutputFormat::Ply,
        OutputFormat::Glb,
        OutputFormat::Usda,
        OutputFormat::Splats,
        OutputFormat::Png,
    ];

    /// The string a scene file writes for it.
    pub fn name(self) -> &'static str {
        match self {
            OutputFormat::Obj => "obj",
            OutputFormat::Ply => "ply",
            OutputFormat::Glb => "glb",
            OutputFormat::Usda => "usda",
            OutputFormat::Splats => "splats",
            OutputFormat::Png => "png",
        }
    }

    /// The format a scene file's string names, if any.
    pub fn from_name(name: &str) -> Option<OutputFormat> {
        OutputFormat::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// Lets [`OutputScene::wants`] take a format's file string too (`wants("glb")`).
impl PartialEq<&str> for OutputFormat {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

/// `[output]`, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputScene {
    /// Output directory: relative to the scene file's folder and inside it; when absent,
    /// `runs/<scene file name>` in the working directory. `--out` overrides it.
    pub dir: PathBuf,
    /// Frames to simulate (one solver step each).
    pub frames: usize,
    /// What to write (`frames.csv` is always written).
    pub formats: Vec<OutputFormat>,
    /// Frames of the contact sheet, each also written as `preview_NNNN.png` (default:
    /// 8 evenly spaced frames, first and last included, on the sheet only).
    pub preview_frames: Vec<usize>,
    /// Side of one preview image, pixels.
    pub preview_size: u32,
}

impl OutputScene {
    /// Whether `format` was asked for: an [`OutputFormat`] or its file string.
    pub fn wants<F>(&self, format: F) -> bool
    where
        OutputFormat: PartialEq<F>,
    {
        self.formats.iter().any(|f| *f == format)
    }
}

/// `[output]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct OutputFile {
    pub dir: NamedPath,
    pub frames: usize,
    pub formats: Vec<String>,
    pub preview_frames: Vec<usize>,
    pub preview_size: u32,
    /// Whether `frames` came from an override (named in its messages).
    #[serde(skip)]
    pub frames_given: bool,
}

impl Default for OutputFile {
    fn default() -> Self {
        OutputFile {
            dir: NamedPath::default(),
            frames: 120,
            formats: vec!["obj".into(), "glb".into(), "png".into()],
            preview_frames: Vec::new(),
            preview_size: 320,
            frames_given: false,
        }
    }
}

impl OutputFile {
    /// Checks the table; returns its formats.
    pub(crate) fn check(&self) -> Result<Vec<OutputFormat>, String> {
        let formats = self.formats()?;
        if self.frames == 0 {
            let by = if self.frames_given { " (given by --frames)" } else { "" };
            return Err(format!("output.frames = 0{by} must be at least 1"));
        }
        if let Some(bad) = self.preview_frames.iter().find(|&&p| p > self.frames) {
            return Err(format!(
                "output.preview_frames has frame {bad}, beyond output.frames = {}",
                self.frames
            ));
        }
        if !(16..=4096).contains(&self.preview_size) {
            return Err(format!(
                "output.preview_size = {} must lie in 16..=4096 pixels",
                self.preview_size
            ));
        }
        Ok(formats)
    }

    /// The checked table (`formats` from [`OutputFile::check`]) resolved for the scene
    /// file `scene`; `untrusted` files must keep `output.dir` below their folder.
    pub(crate) fn resolve(
        self,
        formats: Vec<OutputFormat>,
        scene: &Path,
        untrusted: bool,
    ) -> Result<OutputScene, String> {
        Ok(OutputScene {
            dir: self.dir(scene, untrusted)?,
            frames: self.frames,
            formats,
            preview_frames: self.preview_frames,
            preview_size: self.preview_size,
        })
    }

    /// The formats, each a known one.
    fn formats(&self) -> Result<Vec<OutputFormat>, String> {
        let known = |f: &String| {
            OutputFormat::from_name(f)
                .ok_or_else(|| format!("output.formats: {f:?} is not one of {OUTPUT_FORMATS:?}"))
        };
        self.formats.iter().map(known).collect()
    }

    /// The output directory (see [`OutputScene::dir`]).
    fn dir(&self, scene: &Path, untrusted: bool) -> Result<PathBuf, String> {
        Ok(match &self.dir {
            NamedPath::Given(p) => p.clone(),
            NamedPath::InFile(d) if d.as_os_str().is_empty() => {
                let stem = scene.file_stem().map(|s| s.to_string_lossy().into_owned());
                let name = stem.filter(|s| is_plain_file_name(s)).unwrap_or("scene".into());
                Path::new("runs").join(name)
            }
            NamedPath::InFile(d) if untrusted => resolve_output(scene, "output.dir", d)?,
            NamedPath::InFile(d) => resolve_input(scene, d),
        })
    }
}
