use std::time::{SystemTime, UNIX_EPOCH};

/// Who holds a claim: host, process id and the process's start time, so a recycled pid is
/// not mistaken for the original owner.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Owner {
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: u32,
    /// Process start time in clock ticks since boot (Linux `/proc/<pid>/stat` field 22), 0 if unknown.
    pub start: u64,
}

impl Owner {
    /// The current process.
    pub fn current() -> Owner {
        let pid = std::process::id();
        Owner {
            host: hostname(),
            pid,
            start: process_start(pid).unwrap_or(0),
        }
    }

    /// Whether the owner is known to be dead. Owners on other hosts are judged by their
    /// heartbeat instead (see [`crate::Index::claim`]), so this answers `false` for them.
    pub fn is_dead_locally(&self) -> bool {
        if self.host != hostname() {
            return false;
        }
        match process_start(self.pid) {
            None => true,
            Some(start) => self.start != 0 && start != self.start,
        }
    }
}

/// The machine's host name, from `/proc/sys/kernel/hostname` or `HOSTNAME`.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "localhost".to_string())
}

fn process_start(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) may contain spaces; fields after its closing paren are plain.
    let rest = &stat[stat.rfind(')')? + 2..];
    let state = rest.split(' ').next()?;
    if state == "Z" || state == "X" {
        return None; // a zombie has finished its work
    }
    rest.split(' ').nth(19)?.parse().ok()
}

/// Seconds since the Unix epoch (0 if the clock is before it).
pub fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn current_process_is_alive_and_a_gone_one_is_dead() {
        let me = Owner::current();
        assert!(!me.is_dead_locally());
        assert!(me.start > 0);
        let ghost = Owner {
            pid: u32::MAX - 1,
            ..me.clone()
        };
        assert!(ghost.is_dead_locally());
        let elsewhere = Owner {
            host: "elsewhere".into(),
            pid: u32::MAX - 1,
            start: 1,
        };
        assert!(!elsewhere.is_dead_locally());
    }
}
