//! Output files: written atomically (a temporary file and a rename, so a failure or an
//! interrupt never leaves a half-written file), never over the input, pictures by extension.

use crate::Usage;
use anyhow::{anyhow, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The temporary output file being written, removed by the Ctrl-C handler.
pub static PENDING: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);

pub fn refuse_overwriting_input(model: &Path, output: &Path) -> Result<()> {
    if output == Path::new("-") {
        return Ok(());
    }
    if let (Ok(a), Ok(b)) = (model.canonicalize(), output.canonicalize()) {
        if a == b {
            return Err(anyhow!(
                "the output {} is the input model: choose another -o file",
                output.display()
            ));
        }
    }
    Ok(())
}

/// A picture format, chosen by the output's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PictureFormat {
    Png,
    Svg,
}

/// `.png` or `.svg` (any case); `-` (stdout) is PNG; anything else is a usage error rather
/// than a PNG under another name.
pub fn picture_format(path: &Path) -> Result<PictureFormat> {
    if path == Path::new("-") {
        return Ok(PictureFormat::Png);
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => Ok(PictureFormat::Png),
        Some(e) if e.eq_ignore_ascii_case("svg") => Ok(PictureFormat::Svg),
        other => Err(Usage(format!(
            "cannot write the preview {}: {} is not a picture format pipeslice writes; name \
             the file .png or .svg",
            path.display(),
            match other {
                Some(e) => format!(".{e}"),
                None => "a name without an extension".to_string(),
            }
        ))
        .into()),
    }
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so a
/// failure never leaves a half-written file; `-` is stdout.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    if path == Path::new("-") {
        let mut out = std::io::stdout().lock();
        out.write_all(bytes)?;
        out.flush()?;
        return Ok(());
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(anyhow!(
            "the output directory {} does not exist: create it or choose another -o",
            dir.display()
        ));
    }
    let mut tmp = tempfile::Builder::new()
        .prefix(".pipeslice-")
        .suffix(".tmp")
        .tempfile_in(&dir)
        .map_err(|e| {
            anyhow!(
                "cannot create a temporary file in {}: {}{}",
                dir.display(),
                e,
                io_hint(&e)
            )
        })?;
    if let Ok(mut p) = PENDING.lock() {
        *p = Some(tmp.path().to_path_buf());
    }
    tmp.write_all(bytes)
        .and_then(|_| tmp.as_file().sync_all())
        .map_err(|e| anyhow!("cannot write {}: {}{}", path.display(), e, io_hint(&e)))?;
    // tempfile creates 0600; give the result the permissions of the file it replaces, or the
    // usual 0644 (less the umask's effect, which we cannot read portably) for a new file
    let perms = match std::fs::metadata(path) {
        Ok(m) => m.permissions(),
        Err(_) => default_permissions(tmp.as_file())?,
    };
    tmp.as_file()
        .set_permissions(perms)
        .with_context(|| format!("cannot set the permissions of {}", path.display()))?;
    let persisted = tmp.persist(path);
    if let Ok(mut p) = PENDING.lock() {
        *p = None;
    }
    persisted.map_err(|e| {
        anyhow!(
            "cannot write {}: {}{}",
            path.display(),
            e.error,
            io_hint(&e.error)
        )
    })?;
    Ok(())
}

/// What to do about a failed write, by its kind.
fn io_hint(e: &std::io::Error) -> &'static str {
    use std::io::ErrorKind as K;
    match e.kind() {
        K::StorageFull => "; the disk is full: free some space or write elsewhere with -o",
        K::FileTooLarge => "; the file is larger than this system allows (ulimit -f?)",
        K::PermissionDenied | K::ReadOnlyFilesystem => {
            "; you may not write there: choose another -o"
        }
        K::NotFound => "; the directory does not accept new files: choose another -o",
        _ => "",
    }
}

#[cfg(unix)]
fn default_permissions(f: &std::fs::File) -> Result<std::fs::Permissions> {
    use std::os::unix::fs::PermissionsExt;
    let mut p = f.metadata()?.permissions();
    p.set_mode(0o644);
    Ok(p)
}

#[cfg(not(unix))]
fn default_permissions(f: &std::fs::File) -> Result<std::fs::Permissions> {
    Ok(f.metadata()?.permissions())
}
