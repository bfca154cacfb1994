//! The ganglion binaries a process starts: the actor beside the learner that runs.

use std::path::PathBuf;

/// The actor binary: `GANGLION_ACTOR_BIN` when set, else `ganglion-actor` beside this
/// executable.
pub fn actor_bin() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("GANGLION_ACTOR_BIN") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe()
        .map_err(|e| format!("cannot locate the learner executable: {e}"))?;
    let bin = exe.with_file_name("ganglion-actor");
    if !bin.exists() {
        return Err(format!(
            "no actor binary at {} (build the workspace, or set GANGLION_ACTOR_BIN)",
            bin.display()
        ));
    }
    Ok(bin)
}
