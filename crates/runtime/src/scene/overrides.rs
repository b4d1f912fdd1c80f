//! Command-line overrides of a scene file, applied to the file as read so that they are
//! checked like the file's own values and can supply keys the file leaves out.

use std::path::PathBuf;

use super::SceneFile;
use super::path::NamedPath;

/// What `physskin simulate`'s flags replace in a scene file. Every path here is the user's
/// own and is taken as given (relative to the working directory), unlike paths in the
/// file. The default replaces nothing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneOverrides {
    /// `output.frames` (`--frames`). Checked like the file's value (at least 1). Preview
    /// frames of the file past the new last frame are dropped (the file chose them for its
    /// own length); when none is left the contact sheet takes its default frames.
    pub frames: Option<usize>,
    /// `output.dir` (`--out`), taken as given: it may lie outside the scene's folder.
    pub out: Option<PathBuf>,
    /// The first object's shape file (`--object`): replaces its `source` or `procedural`,
    /// and its name becomes the file stem.
    pub object: Option<PathBuf>,
    /// Every object's exported model (`--model`), also where the file names none.
    pub model: Option<PathBuf>,
    /// Every object's `handles` (`--handles`): the learned columns a nested model's bake
    /// keeps. Checked like the file's value, and against each object's model at setup.
    pub handles: Option<usize>,
}

impl SceneOverrides {
    /// Writes the overrides into the file as read, before any check.
    pub(super) fn apply(&self, f: &mut SceneFile) {
        if let Some(frames) = self.frames {
            f.output.frames = frames;
            f.output.frames_given = true;
            f.output.preview_frames.retain(|&p| p <= frames);
        }
        if let Some(out) = &self.out {
            f.output.dir = NamedPath::Given(out.clone());
        }
        if let (Some(obj), Some(first)) = (&self.object, f.objects.first_mut()) {
            if let Some(stem) = obj.file_stem() {
                first.name = Some(stem.to_string_lossy().into_owned());
            }
            first.source = Some(NamedPath::Given(obj.clone()));
            first.procedural = None;
        }
        if let Some(m) = &self.model {
            for o in &mut f.objects {
                o.model = Some(NamedPath::Given(m.clone()));
            }
        }
        if let Some(k) = self.handles {
            for o in &mut f.objects {
                o.handles = Some(k);
                o.handles_given = true;
            }
        }
    }
}
