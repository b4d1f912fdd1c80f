//! Everything the runtime writes: per-frame files and the CSV ([`FrameWriter`]), one
//! animated glTF binary, one time-sampled USD, and PNG previews with a contact sheet.

mod animation;
mod frames;
mod gltf;
mod gltf_check;
mod preview;
mod usda;

pub use animation::AnimatedSurface;
pub use frames::FrameWriter;
pub use gltf::write_glb;
pub use gltf_check::{GlbSummary, read_glb_summary};
pub use preview::{Camera, render_png, write_contact_sheet, write_rgb_png};
pub use usda::{read_usda_points, write_usda};
