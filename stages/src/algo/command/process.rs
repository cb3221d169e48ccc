//! Running the command: its own process group, output to files, a deadline, cancellation,
//! and a process-wide list of running groups that a second Ctrl-C can kill.
//!
//! Each command is the leader of a new process group, so everything it starts (a Python
//! interpreter, a backgrounded helper) can be signalled at once and the terminal's Ctrl-C
//! reaches flow only, which then decides. flow waits for the direct child only; whatever
//! of its group is left when it ends (normally or not) gets SIGTERM, then SIGKILL after
//! [`GRACE`].

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use nix::errno::Errno;
use nix::sys::signal::{Signal, killpg};
use nix::unistd::Pid;

/// Time a process group gets between SIGTERM and SIGKILL.
pub const GRACE: Duration = Duration::from_secs(2);
/// How often the child, the deadline and the cancel hook are checked.
const POLL: Duration = Duration::from_millis(50);
/// Time [`kill_running_commands`] gives groups between SIGTERM and SIGKILL: the user
/// asked to stop now.
const EXIT_GRACE: Duration = Duration::from_millis(300);
/// How long SIGKILLed processes get to disappear before flow moves on (signals are
/// delivered asynchronously).
const KILL_WAIT: Duration = Duration::from_secs(1);

/// How a command ended.
#[derive(Debug)]
pub(crate) enum Ended {
    /// The direct child exited (the rest of its group has been killed).
    Exited(ExitStatus),
    /// The deadline passed; the group was killed.
    TimedOut,
    /// The cancel hook fired or flow is exiting; the group was killed.
    Cancelled,
}

/// Running process groups and their work directories.
pub(crate) struct Registry {
    state: Mutex<State>,
}

#[derive(Default)]
struct State {
    /// Process group id to the work directory of its task.
    groups: BTreeMap<i32, PathBuf>,
    /// Set by [`Registry::kill_all`]: flow is exiting, start nothing more.
    closed: bool,
}

/// The registry of this process's commands.
pub(crate) static REGISTRY: Registry = Registry::new();

impl Registry {
    pub(super) const fn new() -> Registry {
        Registry {
            state: Mutex::new(State {
                groups: BTreeMap::new(),
                closed: false,
            }),
        }
    }

    /// The state, even after a panic elsewhere: it holds only ids and paths.
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn closed(&self) -> bool {
        self.lock().closed
    }

    fn remove(&self, pgid: i32) {
        self.lock().groups.remove(&pgid);
    }

    /// Kills every registered group (SIGTERM, SIGKILL after [`EXIT_GRACE`]), removes their
    /// work directories and refuses to start any more commands.
    pub(super) fn kill_all(&self) {
        let mut st = self.lock();
        st.closed = true;
        for pgid in st.groups.keys() {
            let _ = killpg(Pid::from_raw(*pgid), Signal::SIGTERM);
        }
        let all_gone = |limit: Duration| {
            let deadline = Instant::now() + limit;
            while st.groups.keys().any(|g| group_alive(*g)) {
                if Instant::now() >= deadline {
                    return false;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            true
        };
        if !all_gone(EXIT_GRACE) {
            for pgid in st.groups.keys() {
                let _ = killpg(Pid::from_raw(*pgid), Signal::SIGKILL);
            }
            all_gone(KILL_WAIT);
        }
        for dir in std::mem::take(&mut st.groups).into_values() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

/// Kills the process group of every command this process is running, removes their work
/// directories and makes later commands end as cancelled before they start. For a
/// second Ctrl-C handler to call just before `exit`: without it the groups would outlive
/// flow under pid 1.
pub fn kill_running_commands() {
    REGISTRY.kill_all();
}

/// The direct child and its group, killed when dropped if still registered (on an early
/// return or a panic alike).
struct Group<'r> {
    child: Child,
    pgid: i32,
    registry: &'r Registry,
}

impl Drop for Group<'_> {
    fn drop(&mut self) {
        terminate(&mut self.child, self.pgid);
        self.registry.remove(self.pgid);
    }
}

/// Runs `sh -c cmdline` in `workdir` with stdin closed and stdout/stderr going to the
/// files `stdout` and `stderr` (so output of any size costs no memory), until the direct
/// child exits, `timeout` passes, `cancelled()` says so or the registry is closed.
pub(crate) fn run(
    registry: &Registry,
    cmdline: &str,
    workdir: &Path,
    (stdout, stderr): (&Path, &Path),
    env: &[(&str, String)],
    timeout: Duration,
    cancelled: &dyn Fn() -> bool,
) -> std::io::Result<Ended> {
    let out = File::create(stdout)?;
    let err = File::create(stderr)?;
    let mut group = {
        // Spawning under the lock: a concurrent `kill_all` either sees the new group or
        // has closed the registry before it starts.
        let mut st = registry.lock();
        if st.closed {
            return Ok(Ended::Cancelled);
        }
        let child = Command::new("sh")
            .arg("-c")
            .arg(cmdline)
            .current_dir(workdir)
            .envs(env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0)
            .spawn()?;
        let pgid = i32::try_from(child.id()).map_err(std::io::Error::other)?;
        st.groups.insert(pgid, workdir.to_path_buf());
        Group {
            child,
            pgid,
            registry,
        }
    };
    let start = Instant::now();
    let ended = loop {
        if let Some(status) = group.child.try_wait()? {
            break Ended::Exited(status);
        }
        if cancelled() || registry.closed() {
            break Ended::Cancelled;
        }
        let elapsed = start.elapsed();
        if elapsed >= timeout {
            break Ended::TimedOut;
        }
        std::thread::sleep(POLL.min(timeout - elapsed));
    };
    drop(group); // kills what is left of the group
    Ok(ended)
}

/// SIGTERM to the group, SIGKILL after [`GRACE`] if anything in it still runs, and the
/// direct child reaped.
fn terminate(child: &mut Child, pgid: i32) {
    let pid = Pid::from_raw(pgid);
    // While the leader is not reaped its pid (the group id) cannot be reused, so the
    // first signal cannot reach a stranger; a group with members keeps its id reserved.
    let _ = killpg(pid, Signal::SIGTERM);
    if !wait_gone(child, pgid, GRACE) {
        let _ = killpg(pid, Signal::SIGKILL);
        wait_gone(child, pgid, KILL_WAIT);
    }
    let _ = child.wait();
}

/// Waits up to `limit` for the group to have no live member, reaping the leader as soon
/// as it exits. Whether it is gone.
fn wait_gone(child: &mut Child, pgid: i32, limit: Duration) -> bool {
    let deadline = Instant::now() + limit;
    loop {
        let _ = child.try_wait();
        if !group_alive(pgid) {
            return true;
        }
        if Instant::now() >= deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Whether any process of group `pgid` can still run. Zombies count as members for
/// kill(2) but not here: an orphan that died under a pid 1 that does not reap would
/// otherwise look alive forever.
pub(super) fn group_alive(pgid: i32) -> bool {
    if killpg(Pid::from_raw(pgid), None) == Err(Errno::ESRCH) {
        return false;
    }
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return true;
    };
    procs.flatten().any(|p| {
        std::fs::read_to_string(p.path().join("stat"))
            .ok()
            .and_then(|s| parse_stat(&s))
            .is_some_and(|(state, group)| group == pgid && !matches!(state, 'Z' | 'X'))
    })
}

/// Whether process `pid` exists and is not a zombie.
#[cfg(test)]
pub(super) fn process_alive(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => parse_stat(&s).is_some_and(|(state, _)| !matches!(state, 'Z' | 'X')),
        Err(_) => nix::sys::signal::kill(Pid::from_raw(pid), None).is_ok(),
    }
}

/// The state letter and process group of a `/proc/<pid>/stat` line. The command name
/// in parentheses may hold spaces and parentheses, so fields are counted from the last
/// `)`.
fn parse_stat(s: &str) -> Option<(char, i32)> {
    let rest = &s[s.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace();
    let state = fields.next()?.chars().next()?;
    let _ppid = fields.next()?;
    let pgrp = fields.next()?.parse().ok()?;
    Some((state, pgrp))
}

/// The most bytes flow reads of a file a command wrote (`{policy}`). The largest table a
/// domain has (Sepsis-MDP's 1440 x 8) is under half a MiB as JSON.
pub(crate) const OUTPUT_MAX: u64 = 64 << 20;

/// Reads a file the command left at `path`, at most `max` bytes, refusing anything but a
/// regular file: a FIFO would block the read for good, and a symbolic link (to
/// `/dev/zero`, to a file outside the work directory) or a device could feed it without
/// end. The file is opened without following a link and without blocking, then checked
/// on the open descriptor, so swapping the path after the check changes nothing. A
/// regular file of bounded size is read in bounded time, so this needs no deadline of its
/// own.
/// `what` names the file in messages (`the policy`).
pub(crate) fn read_output(what: &str, path: &Path, max: u64) -> Result<Vec<u8>, String> {
    use std::os::unix::fs::OpenOptionsExt;
    let shown = format!("{what} {}", path.display());
    let meta =
        std::fs::symlink_metadata(path).map_err(|e| format!("could not read {shown}: {e}"))?;
    not_regular(&meta.file_type(), &shown)?;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(nix::libc::O_NOFOLLOW | nix::libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| format!("could not read {shown}: {e}"))?;
    let meta = file
        .metadata()
        .map_err(|e| format!("could not read {shown}: {e}"))?;
    not_regular(&meta.file_type(), &shown)?;
    let too_big = || {
        format!(
            "{shown} is larger than {} MiB, more than any policy table needs; not read",
            max >> 20
        )
    };
    if meta.len() > max {
        return Err(too_big());
    }
    let mut bytes = Vec::new();
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("could not read {shown}: {e}"))?;
    if bytes.len() as u64 > max {
        return Err(too_big()); // it grew while being read
    }
    Ok(bytes)
}

/// Why a file of type `t` (`shown` in messages) is not read, if it is not a regular file.
fn not_regular(t: &std::fs::FileType, shown: &str) -> Result<(), String> {
    use std::os::unix::fs::FileTypeExt;
    let what = if t.is_file() {
        return Ok(());
    } else if t.is_symlink() {
        "a symbolic link"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_dir() {
        "a folder"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    };
    Err(format!(
        "{shown} is {what}; the command must write a regular file there, which flow reads"
    ))
}

/// `text` safe to print to a terminal: control characters (escape sequences that clear
/// the screen, retitle the window or move the cursor, a carriage return that overwrites
/// the line, C1 controls) and bidirectional overrides are shown as `\x1b`-style escapes.
/// Line feeds and tabs stay; a CR before a line feed is dropped.
pub(super) fn neutralise(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\n' | '\t' => out.push(c),
            '\r' if chars.peek() == Some(&'\n') => {}
            c if c.is_control() => out.push_str(&format!("\\x{:02x}", u32::from(c))),
            '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}' => {
                out.push_str(&format!("\\u{{{:04x}}}", u32::from(c)));
            }
            c => out.push(c),
        }
    }
    out
}

/// The last `max` bytes of a file as text, marked when cut, read without loading the
/// rest, and [`neutralise`]d: it is shown on the terminal.
pub(crate) fn tail(path: &Path, max: u64) -> String {
    let Ok(mut f) = File::open(path) else {
        return String::new();
    };
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let start = len.saturating_sub(max);
    let mut buf = Vec::new();
    if f.seek(SeekFrom::Start(start)).is_err() || f.take(max).read_to_end(&mut buf).is_err() {
        return String::new();
    }
    let text = neutralise(&String::from_utf8_lossy(&buf));
    if start > 0 {
        format!("[... {start} bytes cut ...]\n{text}")
    } else {
        text
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, Ordering};

    use super::*;

    /// A work directory with the two output files, in a temporary folder.
    struct Work {
        dir: tempfile::TempDir,
    }

    impl Work {
        fn new() -> Work {
            let dir = tempfile::tempdir().unwrap();
            std::fs::create_dir_all(dir.path().join("work")).unwrap();
            Work { dir }
        }
        fn work(&self) -> PathBuf {
            self.dir.path().join("work")
        }
        fn outside(&self, name: &str) -> PathBuf {
            self.dir.path().join(name)
        }
        fn run(
            &self,
            reg: &Registry,
            cmd: &str,
            timeout: Duration,
            cancel: &dyn Fn() -> bool,
        ) -> Ended {
            let w = self.work();
            run(
                reg,
                cmd,
                &w,
                (&w.join("stdout.log"), &w.join("stderr.log")),
                &[],
                timeout,
                cancel,
            )
            .unwrap()
        }
        /// Waits up to 10 s for the pid a command wrote to `name`.
        fn pid(&self, name: &str) -> i32 {
            let path = self.outside(name);
            for _ in 0..1000 {
                if let Some(pid) = std::fs::read_to_string(&path)
                    .ok()
                    .and_then(|s| s.trim().parse().ok())
                {
                    return pid;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            panic!("{} never appeared", path.display());
        }
    }

    fn never() -> bool {
        false
    }

    #[test]
    fn output_goes_to_files_and_the_status_comes_back() {
        let reg = Registry::new();
        let w = Work::new();
        let cmd =
            "pwd; [ -f /proc/self/fd/1 ] && echo 'stdout is a file' >&2; echo bye >&2; exit 4";
        let Ended::Exited(status) = w.run(&reg, cmd, Duration::from_secs(20), &never) else {
            panic!("should exit");
        };
        assert_eq!(status.code(), Some(4));
        let out = std::fs::read_to_string(w.work().join("stdout.log")).unwrap();
        assert_eq!(
            Path::new(out.trim()).canonicalize().unwrap(),
            w.work().canonicalize().unwrap()
        );
        assert_eq!(
            tail(&w.work().join("stderr.log"), 8192),
            "stdout is a file\nbye\n"
        );
        assert!(reg.lock().groups.is_empty());
    }

    #[test]
    fn tail_keeps_the_last_bytes_only() {
        let w = Work::new();
        let p = w.outside("big");
        let mut text = "x".repeat(100_000);
        text.push_str("THE END");
        std::fs::write(&p, &text).unwrap();
        let t = tail(&p, 8192);
        assert!(t.starts_with("[... 91815 bytes cut ...]\n"), "{}", &t[..40]);
        assert!(t.ends_with("xTHE END"));
        assert_eq!(t.len(), "[... 91815 bytes cut ...]\n".len() + 8192);
        assert_eq!(tail(&w.outside("absent"), 10), "");
    }

    #[test]
    fn timeout_kills_the_whole_group() {
        let reg = Registry::new();
        let w = Work::new();
        let pids = w.outside("pids");
        let cmd = format!(
            "sleep 100 & echo $! > {p}.child; (sleep 100 & echo $! > {p}.grandchild; wait) & echo $$ > {p}; wait",
            p = pids.display()
        );
        let t = Instant::now();
        let ended = w.run(&reg, &cmd, Duration::from_secs(1), &never);
        assert!(matches!(ended, Ended::TimedOut), "{ended:?}");
        assert!(
            t.elapsed() < Duration::from_secs(1) + GRACE + Duration::from_secs(2),
            "{:?}",
            t.elapsed()
        );
        let leader = w.pid("pids");
        for pid in [leader, w.pid("pids.child"), w.pid("pids.grandchild")] {
            assert!(!process_alive(pid), "pid {pid} survived the timeout");
        }
        assert!(!group_alive(leader));
        assert!(reg.lock().groups.is_empty());
    }

    #[test]
    fn a_term_ignoring_group_is_killed_after_the_grace() {
        let reg = Registry::new();
        let w = Work::new();
        let cmd = format!(
            "trap '' TERM; echo $$ > {}; sleep 100",
            w.outside("pid").display()
        );
        let t = Instant::now();
        let ended = w.run(&reg, &cmd, Duration::from_millis(500), &never);
        assert!(matches!(ended, Ended::TimedOut), "{ended:?}");
        assert!(
            t.elapsed() >= GRACE,
            "SIGKILL came before the grace: {:?}",
            t.elapsed()
        );
        assert!(!group_alive(w.pid("pid")));
    }

    #[test]
    fn a_backgrounded_child_does_not_hold_the_task() {
        let reg = Registry::new();
        let w = Work::new();
        let cmd = format!(
            "(sleep 30 & echo $! > {}); echo done",
            w.outside("bg").display()
        );
        let t = Instant::now();
        let ended = w.run(&reg, &cmd, Duration::from_secs(60), &never);
        assert!(
            matches!(ended, Ended::Exited(s) if s.success()),
            "{ended:?}"
        );
        assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
        assert!(
            !process_alive(w.pid("bg")),
            "the backgrounded sleep survived"
        );
    }

    #[test]
    fn cancellation_stops_the_group_promptly() {
        let reg = Registry::new();
        let w = Work::new();
        let stop = AtomicBool::new(false);
        let cmd = format!("echo $$ > {}; sleep 100000", w.outside("pid").display());
        std::thread::scope(|s| {
            let h = s.spawn(|| {
                w.run(&reg, &cmd, Duration::from_secs(600), &|| {
                    stop.load(Ordering::SeqCst)
                })
            });
            let pid = w.pid("pid");
            let t = Instant::now();
            stop.store(true, Ordering::SeqCst);
            let ended = h.join().unwrap();
            assert!(matches!(ended, Ended::Cancelled), "{ended:?}");
            assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
            assert!(!group_alive(pid));
        });
    }

    #[test]
    fn kill_all_stops_running_groups_removes_their_work_and_refuses_new_ones() {
        let reg = Registry::new();
        let w = Work::new();
        let cmd = format!(
            "trap '' TERM; echo $$ > {}; sleep 100000",
            w.outside("pid").display()
        );
        std::thread::scope(|s| {
            let h = s.spawn(|| w.run(&reg, &cmd, Duration::from_secs(600), &never));
            let pid = w.pid("pid");
            let t = Instant::now();
            reg.kill_all();
            assert!(
                t.elapsed() < GRACE,
                "kill_all waits only {EXIT_GRACE:?}: {:?}",
                t.elapsed()
            );
            assert!(!group_alive(pid));
            assert!(!w.work().exists());
            let ended = h.join().unwrap();
            assert!(
                matches!(ended, Ended::Cancelled | Ended::Exited(_)),
                "{ended:?}"
            );
        });
        std::fs::create_dir_all(w.work()).unwrap();
        let marker = w.outside("ran");
        let ended = w.run(
            &reg,
            &format!("touch {}", marker.display()),
            Duration::from_secs(5),
            &never,
        );
        assert!(matches!(ended, Ended::Cancelled), "{ended:?}");
        assert!(!marker.exists());
    }

    #[test]
    fn stat_lines_with_odd_names_parse() {
        assert_eq!(parse_stat("12 (a) b) c) S 1 77 77 0"), Some(('S', 77)));
        assert_eq!(parse_stat("12 (sleep) Z 1 5 5"), Some(('Z', 5)));
        assert_eq!(parse_stat("garbage"), None);
    }
}
