//! What this machine offers a run: cores and free memory.

/// The number of cores this process may use (1 if unknown): the default thread count.
pub fn available_cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// Memory the kernel could give a new allocation now (`MemAvailable` of `/proc/meminfo`),
/// in bytes; `None` where that is not known (not Linux, or an unreadable file).
pub fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_machine_has_cores_and_on_linux_free_memory() {
        assert!(available_cores() >= 1);
        if cfg!(target_os = "linux") {
            let bytes = available_memory_bytes().expect("MemAvailable is read on Linux");
            assert!(bytes > 1 << 20, "{bytes} bytes");
        }
    }
}
