//! One graph per prefix and host role: a supervisor holds an exclusive `flock(2)` on
//! `<temp dir>/merlin/<prefix>.<host>.lock` for as long as it runs. A second `merlin launch` or
//! `merlin run` on the same prefix would start a second tracker driving the same bridge; it is
//! refused instead, naming the pid that holds the lock. The kernel drops the lock with the
//! holder's last descriptor, so a SIGKILLed supervisor leaves nothing to clean up (the file stays,
//! unlocked), and nodes never inherit it (Rust opens files close-on-exec).

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};

/// The lock of a running graph; released when dropped.
#[derive(Debug)]
pub struct GraphLock {
    // held open: the lock lives as long as this descriptor
    _file: File,
    path: PathBuf,
}

impl GraphLock {
    /// Takes the lock of `prefix` on host role `host`, or says which process holds it.
    pub fn take(prefix: &str, host: &str) -> Result<Self> {
        let dir = std::env::temp_dir().join("merlin");
        std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create the lock directory", dir.display()))?;
        let safe = |s: &str| s.chars().map(|c| if c.is_ascii_alphanumeric() || "-_".contains(c) { c } else { '_' }).collect::<String>();
        let path = dir.join(format!("{}.{}.lock", safe(prefix), safe(host)));
        let mut file = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("{}: cannot open the graph lock", path.display()))?;
        // SAFETY: flock(2) on a descriptor this function owns.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                bail!(
                    "prefix {prefix:?}: a graph already runs on it on host role {host:?} (pid {}, lock {}); stop it or choose another --prefix",
                    holder.trim(),
                    path.display()
                );
            }
            return Err(err).with_context(|| format!("{}: cannot lock", path.display()));
        }
        file.set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| writeln!(file, "{}", std::process::id()))
            .with_context(|| format!("{}: cannot write the holder's pid", path.display()))?;
        Ok(Self { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_graph_on_a_prefix_is_refused_until_the_first_ends() {
        let prefix = format!("lock-test-{}", std::process::id());
        let first = GraphLock::take(&prefix, "robot").unwrap();
        let e = GraphLock::take(&prefix, "robot").unwrap_err().to_string();
        assert!(e.contains("already runs") && e.contains(&format!("pid {}", std::process::id())), "{e}");
        // another host role of the same graph (a laptop's share) is not a second graph
        let remote = GraphLock::take(&prefix, "remote").unwrap();
        let path = first.path().to_path_buf();
        drop(first);
        let again = GraphLock::take(&prefix, "robot").expect("free again once the first ended");
        drop((again, remote));
        let _ = std::fs::remove_file(path);
    }
}
