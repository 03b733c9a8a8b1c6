//! What /proc says: the files under /dev/shm a process maps, those left behind by processes that
//! died (mapped by no living process), whether a process still runs, and the CPU time it used.
//! Fault injection checks a killed node's files with these, and so do the integration tests;
//! `merlin bench-fleet` reads the router's CPU time.

use std::path::PathBuf;

/// The files under /dev/shm that process `pid` has mapped (from /proc/PID/maps).
pub fn mapped_shm(pid: u32) -> Vec<PathBuf> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/maps")).unwrap_or_default();
    let mut files: Vec<PathBuf> =
        text.lines().filter_map(|l| l.split_whitespace().nth(5)).filter(|p| p.starts_with("/dev/shm/")).map(PathBuf::from).collect();
    files.sort();
    files.dedup();
    files
}

/// Of `files`, those that still exist but no living process maps: stale shared memory.
pub fn stale_shm(files: &[PathBuf]) -> Vec<PathBuf> {
    let existing: Vec<&PathBuf> = files.iter().filter(|p| p.exists()).collect();
    if existing.is_empty() {
        return Vec::new();
    }
    let mut mapped = std::collections::BTreeSet::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        if let Some(pid) = entry.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) {
            mapped.extend(mapped_shm(pid));
        }
    }
    existing.into_iter().filter(|p| !mapped.contains(*p)).cloned().collect()
}

/// Whether process `pid` runs: it exists and is no zombie (an exited orphan waits for a reaper
/// that a container's init may never be).
pub fn running(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // the state follows the command's closing parenthesis
        Ok(stat) => stat.rsplit_once(')').is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => false,
    }
}

/// The CPU time process `pid` has used, user and system [s] (from /proc/PID/stat), if it runs.
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // after the command's closing parenthesis: state (field 3), ..., utime (14), stime (15)
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf(3) reads a constant of the system
    let per_second = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (per_second > 0).then(|| ticks / per_second as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_process_has_used_cpu_time() {
        let t = std::time::Instant::now();
        let mut x = 0u64;
        while t.elapsed().as_millis() < 50 {
            x = x.wrapping_add(std::hint::black_box(1));
        }
        assert!(x > 0 && cpu_seconds(std::process::id()).unwrap() > 0.0);
        assert_eq!(cpu_seconds(u32::MAX), None);
    }

    #[test]
    fn shared_memory_of_this_process_is_seen_and_a_mapped_file_is_not_stale() {
        let path = PathBuf::from(format!("/dev/shm/merlin-faults-test-{}", std::process::id()));
        let file = std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(true).open(&path).unwrap();
        file.set_len(4096).unwrap();
        use std::os::fd::AsRawFd;
        // SAFETY: a fresh shared mapping of a 4 KiB file this test owns, unmapped below.
        let p = unsafe { libc::mmap(std::ptr::null_mut(), 4096, libc::PROT_READ, libc::MAP_SHARED, file.as_raw_fd(), 0) };
        assert_ne!(p, libc::MAP_FAILED);
        assert!(mapped_shm(std::process::id()).contains(&path), "this process maps it");
        assert!(stale_shm(std::slice::from_ref(&path)).is_empty(), "mapped by a living process: not stale");
        // SAFETY: the mapping made above, of 4096 bytes.
        unsafe { libc::munmap(p, 4096) };
        assert_eq!(stale_shm(std::slice::from_ref(&path)), std::slice::from_ref(&path), "there, and mapped by nobody: stale");
        std::fs::remove_file(&path).unwrap();
        assert!(stale_shm(&[path]).is_empty(), "gone: not stale");
    }
}
