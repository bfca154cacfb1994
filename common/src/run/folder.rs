//! The run folder on disk: its default name, its `checkpoints/`, the exclusive lock of its
//! learner, and the one atomic write every file of a run and a sweep goes through.

use super::RunError;
use crate::env::EnvKind;
use crate::policy::PolicySpec;
use std::path::{Path, PathBuf};

/// `recordings/<env>-<policy>-k<K>-<UTC time>/`.
pub fn default_dir(env: EnvKind, spec: &PolicySpec) -> PathBuf {
    PathBuf::from("recordings").join(format!("{env}-{}-k{}-{}", spec.kind, spec.k, utc_stamp()))
}

/// Creates the run folder and its `checkpoints/`.
pub fn create(dir: &Path) -> Result<(), RunError> {
    std::fs::create_dir_all(dir.join("checkpoints")).map_err(|e| RunError::File {
        path: dir.to_path_buf(),
        message: format!("cannot create the run folder: {e}"),
    })
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a crash never leaves a
/// half-written file under the final name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    replace_atomic(path, |tmp| std::fs::write(tmp, bytes)).map_err(|e| RunError::File {
        path: path.to_path_buf(),
        message: format!("cannot write it: {e}"),
    })
}

/// Copies the file `src` to `dst` as [`write_atomic`] writes (a pinned binary, say), without
/// holding it in memory.
pub fn copy_atomic(src: &Path, dst: &Path) -> Result<(), RunError> {
    replace_atomic(dst, |tmp| std::fs::copy(src, tmp).map(|_| ())).map_err(|e| RunError::File {
        path: dst.to_path_buf(),
        message: format!("cannot copy {} to it: {e}", src.display()),
    })
}

/// The one atomic replacement of a file, under every writer above and the checkpoints: `fill`
/// writes `path.tmp`, which is flushed to disk and then renamed to `path`.
pub fn replace_atomic(
    path: &Path,
    fill: impl FnOnce(&Path) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    fill(&tmp)?;
    std::fs::File::open(&tmp)?.sync_all()?;
    std::fs::rename(&tmp, path)
}

/// Holds an exclusive `flock` on the run folder for as long as it lives, so a second learner
/// on the same folder refuses to start.
pub struct Lock(#[allow(dead_code)] std::fs::File);

pub fn lock(dir: &Path) -> Result<Lock, RunError> {
    use std::os::fd::AsRawFd;
    let path = dir.join(".lock");
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| RunError::File {
            path: path.clone(),
            message: format!("cannot open it: {e}"),
        })?;
    // SAFETY: flock on a file descriptor we own.
    let rc = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc != 0 {
        return Err(RunError::File {
            path: dir.to_path_buf(),
            message: "another learner is already running on this run folder".into(),
        });
    }
    Ok(Lock(f))
}

/// The newest `checkpoints/ckpt-*.safetensors` of a run folder.
pub fn latest_checkpoint(dir: &Path) -> Result<PathBuf, RunError> {
    let ck = dir.join("checkpoints");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&ck)
        .map_err(|e| RunError::File {
            path: ck.clone(),
            message: format!("cannot read it: {e}"),
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("ckpt-") && n.ends_with(".safetensors"))
        })
        .collect();
    found.sort();
    found.pop().ok_or_else(|| RunError::File {
        path: ck,
        message: "no checkpoint to resume from".into(),
    })
}

/// `YYYYmmdd-HHMMSS` in UTC, from the system clock (civil-from-days, no time-zone data).
fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}
