//! How paths named inside a file are resolved, one rule for every file physskin reads
//! (scenes, training and pre-training configs): a file from someone else must not be able
//! to make physskin write outside the output folder the user chose.
//!
//! - An input path (a mesh, a model, a data directory) that is relative is taken from the
//!   directory of the file that names it, wherever physskin was started.
//! - An output path named in a file must be relative and must stay inside that file's
//!   directory: absolute paths and `..` are refused. An output given on the command line is
//!   the user's own choice and is taken as given.

use std::path::{Component, Path, PathBuf};

/// `named` (from inside `file`) resolved against `file`'s directory, with `dir/..` pairs
/// folded lexically so messages stay short.
pub fn resolve_input(file: &Path, named: &Path) -> PathBuf {
    let base = file.parent().unwrap_or(Path::new(""));
    fold_parents(&base.join(named))
}

/// `named` (an output location inside `file`, under `key`) resolved against `file`'s
/// directory, or a message saying why it is refused.
pub fn resolve_output(file: &Path, key: &str, named: &Path) -> Result<PathBuf, String> {
    for c in named.components() {
        match c {
            Component::Normal(_) | Component::CurDir => {}
            Component::ParentDir => {
                return Err(format!(
                    "{key} = {:?} leaves the folder of the file that names it (`..`); a file may only write below its own folder, pass the output on the command line (--out) instead",
                    named.display().to_string()
                ));
            }
            Component::RootDir | Component::Prefix(_) => {
                return Err(format!(
                    "{key} = {:?} is absolute; a file may only name outputs relative to its own folder, pass an absolute output on the command line (--out) instead",
                    named.display().to_string()
                ));
            }
        }
    }
    if named.as_os_str().is_empty() {
        return Err(format!("{key} is empty"));
    }
    Ok(resolve_input(file, named))
}

/// Whether `name` can be used as one file-name component (no separators, not `.`/`..`),
/// for names that become parts of output file names.
pub fn is_plain_file_name(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && !name.contains(['/', '\\', '\0'])
        && Path::new(name).components().count() == 1
}

fn fold_parents(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => match out.components().next_back() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                // `/..` is `/`.
                Some(Component::RootDir | Component::Prefix(_)) => {}
                _ => out.push(".."),
            },
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_follow_the_file_and_outputs_stay_below_it() {
        let scene = Path::new("configs/scenes/drop.toml");
        assert_eq!(
            resolve_input(scene, Path::new("../../runs/demo/model.psk")),
            PathBuf::from("runs/demo/model.psk")
        );
        assert_eq!(resolve_input(scene, Path::new("/abs/m.psk")), PathBuf::from("/abs/m.psk"));
        assert_eq!(resolve_input(Path::new("s.toml"), Path::new("a.obj")), PathBuf::from("a.obj"));
        assert_eq!(
            resolve_input(Path::new("/x/y/s.toml"), Path::new("../../../a")),
            PathBuf::from("/a")
        );
        assert_eq!(
            resolve_output(scene, "output.dir", Path::new("out/frames")).unwrap(),
            PathBuf::from("configs/scenes/out/frames")
        );
        for bad in ["../x", "a/../../x", "/tmp/x", ""] {
            let e = resolve_output(scene, "output.dir", Path::new(bad)).unwrap_err();
            assert!(e.contains("output.dir"), "{e}");
        }
        // `a/..` stays inside but is refused too: no `..` at all is the simple rule.
        assert!(resolve_output(scene, "output.dir", Path::new("a/../b")).is_err());
        for (name, ok) in
            [("torus", true), ("a b", true), ("..", false), ("a/b", false), ("", false)]
        {
            assert_eq!(is_plain_file_name(name), ok, "{name}");
        }
    }
}
