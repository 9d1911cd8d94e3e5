//! File helpers shared by every command: atomic writes, reads with the path in the error, and
//! the checks that keep an output from destroying an input.
//!
//! An output path is refused when it already exists and is not a regular file (a symbolic
//! link, a directory, a device, a FIFO or a socket): the atomic rename would replace it with a
//! regular file. It is also refused when it is the same file as one of the command's inputs,
//! compared by file identity (device and inode on unix), so neither another spelling of the
//! path nor a hard link gets past. Commands call [`check_outputs`] before they do any work;
//! [`write_atomic`] repeats the file-type check at the moment of writing.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

/// Reads a UTF-8 file; the error names the path.
pub fn read_text(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))
}

/// The temporary sibling used by [`write_atomic`]: same directory, so `rename` is atomic.
fn temp_sibling(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}", std::process::id()))
}

/// What kind of existing file `meta` describes, when it is not a regular file.
fn special_kind(meta: &std::fs::Metadata) -> Option<&'static str> {
    let ft = meta.file_type();
    if ft.is_file() {
        return None;
    }
    if ft.is_symlink() {
        return Some("a symbolic link");
    }
    if ft.is_dir() {
        return Some("a directory");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_block_device() || ft.is_char_device() {
            return Some("a device");
        }
        if ft.is_fifo() {
            return Some("a FIFO");
        }
        if ft.is_socket() {
            return Some("a socket");
        }
    }
    Some("not a regular file")
}

/// Refuses an output path that exists and is not a regular file.
fn check_file_type(out: &Path) -> anyhow::Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(out)
        && let Some(kind) = special_kind(&meta)
    {
        bail!(
            "{}: the output is {kind}; refusing to replace it with a regular file",
            out.display()
        );
    }
    Ok(())
}

/// The identity of an existing file (device and inode on unix; the canonical path elsewhere).
#[cfg(unix)]
fn identity(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

/// The identity of an existing file (device and inode on unix; the canonical path elsewhere).
#[cfg(not(unix))]
fn identity(path: &Path) -> Option<PathBuf> {
    std::fs::canonicalize(path).ok()
}

/// Refuses any of `outputs` that exists and is not a regular file, or that is the same file as
/// one of `inputs` (by identity; inputs that are directories are compared with every file
/// directly inside them). Call before any work is done.
pub fn check_outputs(outputs: &[PathBuf], inputs: &[&Path]) -> anyhow::Result<()> {
    let mut ids = Vec::new();
    for input in inputs {
        if input.is_dir() {
            if let Ok(entries) = std::fs::read_dir(input) {
                for entry in entries.flatten() {
                    if let Some(id) = identity(&entry.path()) {
                        ids.push((id, entry.path()));
                    }
                }
            }
        } else if let Some(id) = identity(input) {
            ids.push((id, input.to_path_buf()));
        }
    }
    for out in outputs {
        check_file_type(out)?;
        if let Some(id) = identity(out)
            && let Some((_, input)) = ids.iter().find(|(i, _)| *i == id)
        {
            bail!(
                "{}: the output is the same file as the input {}; refusing to overwrite an input",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

/// Refuses a result that holds a value that is not finite: `what` names the result (file and
/// column), `values` are its values in order.
pub(crate) fn check_finite<'a>(
    what: impl Fn(usize) -> String,
    values: impl IntoIterator<Item = &'a f64>,
) -> anyhow::Result<()> {
    if let Some((k, v)) = values.into_iter().enumerate().find(|(_, v)| !v.is_finite()) {
        bail!("{}: the result is {v}, not finite; nothing written", what(k));
    }
    Ok(())
}

/// An error as the one line `cli_main` prints: the causes joined by `: `, outermost first,
/// each cause once (a cause whose text the previous one already contains is left out, as
/// errors that print their source would repeat it), line breaks folded.
pub fn error_line(err: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in err.chain() {
        let text = cause.to_string().split_whitespace().collect::<Vec<_>>().join(" ");
        if text.is_empty() || parts.last().is_some_and(|prev| prev.contains(&text)) {
            continue;
        }
        parts.push(text);
    }
    parts.join(": ")
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory, then rename.
/// Parent directories are created. A reader never sees a half-written file. An existing `path`
/// that is not a regular file (a symbolic link, a device, a FIFO) is refused.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    check_file_type(path)?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("{}: cannot create directory", parent.display()))?;
    }
    let tmp = temp_sibling(path);
    std::fs::write(&tmp, bytes).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("{}: cannot rename into place", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An output equal to an input by identity (another spelling, a hard link) is refused; a
    /// symlink, a FIFO and a device are refused; a fresh path and an existing regular file
    /// that is no input pass.
    #[test]
    fn outputs_that_would_destroy_an_input_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let input = tmp.path().join("in.csv");
        std::fs::write(&input, "x\n").unwrap();
        let other = tmp.path().join("other.csv");
        std::fs::write(&other, "y\n").unwrap();
        let respelled = tmp.path().join(".").join("in.csv");
        let err = check_outputs(&[respelled], &[&input]).unwrap_err().to_string();
        assert!(err.contains("same file as the input"), "{err}");
        let link = tmp.path().join("hard.csv");
        std::fs::hard_link(&input, &link).unwrap();
        assert!(check_outputs(&[link], &[&input]).is_err());
        // An input directory: its files are inputs too.
        assert!(check_outputs(std::slice::from_ref(&input), &[tmp.path()]).is_err());
        assert!(check_outputs(&[tmp.path().join("new.csv"), other.clone()], &[&input]).is_ok());
        #[cfg(unix)]
        {
            let sym = tmp.path().join("sym.csv");
            std::os::unix::fs::symlink(&other, &sym).unwrap();
            let err = check_outputs(std::slice::from_ref(&sym), &[&input]).unwrap_err().to_string();
            assert!(err.contains("symbolic link"), "{err}");
            assert!(write_atomic(&sym, b"z").is_err());
            assert_eq!(std::fs::read_to_string(&other).unwrap(), "y\n");
            let err = check_outputs(&[PathBuf::from("/dev/null")], &[]).unwrap_err().to_string();
            assert!(err.contains("a device"), "{err}");
        }
        assert!(check_outputs(&[tmp.path().to_path_buf()], &[]).is_err());
    }

    #[test]
    fn non_finite_results_are_refused() {
        assert!(check_finite(|k| format!("value {k}"), &[1.0, 2.0]).is_ok());
        let err = check_finite(|k| format!("value {k}"), &[1.0, f64::NAN]).unwrap_err();
        assert!(err.to_string().starts_with("value 1: the result is NaN"), "{err}");
    }
}
