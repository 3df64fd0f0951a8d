//! Outputs that would overwrite inputs: the one check every command and run goes through
//! before any work.
//!
//! What it is: [`check_outputs`] resolves each output path and each input path (a data root,
//! a model directory, an image, a JSONL file) and refuses an output that is an input or lies
//! inside an input folder, naming both; with [`OutputKind::RunFolder`] (a training run's
//! folder, whose `model/`, `base/` and checkpoints the run rewrites) an input inside the output
//! is refused too. Paths are compared after canonicalisation; an output that does not exist
//! yet is resolved through its nearest existing ancestor, so `DATA/x/../navtest/a.png` and a
//! symbolic link into `DATA` are caught as well.
//! What it is not: a check that the output can be written (the CLI's `output` module) or that
//! the inputs exist (their readers').

use crate::error::{Result, TrainError};
use std::path::{Component, Path, PathBuf};

/// What an output path is, which decides what counts as an overlap with an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// A file, or a folder the command only adds its own named files to: refused when it is an
    /// input or lies inside an input folder.
    Plain,
    /// A training run's folder: also refused when an input lies inside it.
    RunFolder,
}

/// A named path: the flag or field that gave it, and the path.
pub type Named<'a> = (&'static str, &'a Path);

/// `path` made absolute and canonical: its nearest existing ancestor canonicalised (symbolic
/// links resolved) and the rest appended with `.` and `..` resolved by name.
pub fn resolve(path: &Path) -> PathBuf {
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(path)
    };
    let mut rest = Vec::new();
    let mut base = absolute.as_path();
    let canonical = loop {
        if let Ok(c) = base.canonicalize() {
            break c;
        }
        match (base.parent(), base.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                base = parent;
            }
            _ => break base.to_path_buf(),
        }
    };
    let mut out = canonical;
    for name in rest.into_iter().rev() {
        match Path::new(&name).components().next() {
            Some(Component::ParentDir) => {
                out.pop();
            }
            Some(Component::CurDir) | None => {}
            _ => out.push(name),
        }
    }
    out
}

/// Refuses, before any work, every output of `outputs` that is one of `inputs` or lies inside
/// one (and for [`OutputKind::RunFolder`] one that holds an input), naming both
/// ([`TrainError::OutputIsInput`]).
pub fn check_outputs(outputs: &[(Named<'_>, OutputKind)], inputs: &[Named<'_>]) -> Result<()> {
    let inputs: Vec<(&'static str, &Path, PathBuf)> = inputs
        .iter()
        .map(|&(flag, path)| (flag, path, resolve(path)))
        .collect();
    for &((out_flag, output), kind) in outputs {
        let out = resolve(output);
        for (in_flag, input, resolved) in &inputs {
            let relation = if &out == resolved {
                "is"
            } else if out.starts_with(resolved) {
                "lies inside"
            } else if kind == OutputKind::RunFolder && resolved.starts_with(&out) {
                "holds"
            } else {
                continue;
            };
            return Err(TrainError::OutputIsInput {
                output_flag: out_flag,
                output: output.to_path_buf(),
                relation,
                input_flag: in_flag,
                input: input.to_path_buf(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(outputs: &[(Named<'_>, OutputKind)], inputs: &[Named<'_>]) -> String {
        check_outputs(outputs, inputs)
            .expect_err("an overlap")
            .to_string()
    }

    #[test]
    fn an_output_equal_to_inside_or_holding_an_input_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("data");
        std::fs::create_dir_all(data.join("navtest/images")).unwrap();
        std::fs::write(data.join("navtest/images/a.png"), b"png").unwrap();
        let image = data.join("navtest/images/a.png");
        let plain = OutputKind::Plain;
        // The same file, reached another way.
        let other_way = data.join("navtest/../navtest/images/./a.png");
        let msg = refused(&[(("--out", &other_way), plain)], &[("--image", &image)]);
        assert!(
            msg.contains("--out") && msg.contains("is the input --image"),
            "{msg}"
        );
        // A file that does not exist yet, inside the data root.
        let new = data.join("navtest/new/o.png");
        let msg = refused(&[(("--overlay", &new), plain)], &[("--data", &data)]);
        assert!(msg.contains("lies inside the input --data"), "{msg}");
        // A run folder holding the model it starts from.
        let model = tmp.path().join("run/model");
        let run = tmp.path().join("run");
        let msg = refused(
            &[(("--out", &run), OutputKind::RunFolder)],
            &[("--model", &model)],
        );
        assert!(msg.contains("holds the input --model"), "{msg}");
        // A plain output folder may hold an input (an evaluation written beside its model).
        check_outputs(&[(("--out", &run), plain)], &[("--model", &model)]).unwrap();
        // Siblings with a common prefix are not nested.
        let sibling = tmp.path().join("data2/o.png");
        check_outputs(&[(("--out", &sibling), plain)], &[("--data", &data)]).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_symbolic_link_into_an_input_is_seen_through() {
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("data");
        std::fs::create_dir_all(&data).unwrap();
        std::os::unix::fs::symlink(&data, tmp.path().join("link")).unwrap();
        let out = tmp.path().join("link/eval");
        let msg = refused(
            &[(("--out", &out), OutputKind::Plain)],
            &[("--data", &data)],
        );
        assert!(msg.contains("lies inside the input --data"), "{msg}");
    }
}
