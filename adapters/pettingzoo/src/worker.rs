//! The worker subprocess: spawn, framed request/reply with a deadline, and reaping.
//!
//! Replies are read with `poll` + `read` against a deadline, so a silent, dead or babbling
//! worker becomes an error instead of a hang. After any fatal fault the child is killed and
//! waited for before the error is returned.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rustix::event::{poll, PollFd, PollFlags, Timespec};
use serde::Deserialize;

use crate::colocate::Colocation;
use crate::error::PettingZooError;
use crate::protocol::{self, tag};

/// Bytes of the worker's stderr kept for error messages.
const STDERR_TAIL: usize = 16 * 1024;

/// A running worker.
#[derive(Debug)]
pub struct Worker {
    child: Child,
    stdin: ChildStdin,
    stdout: ChildStdout,
    stderr_tail: Arc<Mutex<VecDeque<u8>>>,
    stderr_thread: Option<JoinHandle<()>>,
    timeout: Duration,
    /// Set when requests run on one CPU (`colocate`).
    colocation: Option<Colocation>,
    /// How long to poll for a reply before sleeping in the kernel (`spin_us`).
    spin: Duration,
    /// Set once a fatal fault stopped the worker.
    stopped: Option<String>,
    /// The outgoing frame, reused.
    pub(crate) tx: Vec<u8>,
    /// Incoming bytes: `inbuf[in_lo..in_hi]` unread, `inbuf[frame]` the last reply.
    inbuf: Vec<u8>,
    in_lo: usize,
    in_hi: usize,
    frame: std::ops::Range<usize>,
}

#[derive(Deserialize)]
struct PythonError {
    #[serde(rename = "type")]
    kind: String,
    message: String,
    traceback: String,
}

impl Worker {
    pub fn spawn(python: &Path, script: &Path, timeout: Duration) -> Result<Self, PettingZooError> {
        let mut child = Command::new(python)
            .arg(script)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .spawn()
            .map_err(|source| PettingZooError::Spawn {
                python: python.display().to_string(),
                worker: script.display().to_string(),
                source,
            })?;
        let (Some(stdin), Some(stdout), Some(mut stderr)) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take())
        else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(PettingZooError::Spawn {
                python: python.display().to_string(),
                worker: script.display().to_string(),
                source: std::io::Error::other("the child's pipes were not created"),
            });
        };
        let stderr_tail = Arc::new(Mutex::new(VecDeque::with_capacity(STDERR_TAIL)));
        let tail = Arc::clone(&stderr_tail);
        // Drains stderr so a chatty env never blocks on a full pipe; keeps the tail.
        let stderr_thread = std::thread::spawn(move || {
            let mut chunk = [0u8; 4096];
            while let Ok(n) = stderr.read(&mut chunk) {
                if n == 0 {
                    break;
                }
                if let Ok(mut t) = tail.lock() {
                    t.extend(&chunk[..n]);
                    let excess = t.len().saturating_sub(STDERR_TAIL);
                    t.drain(..excess);
                }
            }
        });
        Ok(Self {
            child,
            stdin,
            stdout,
            stderr_tail,
            stderr_thread: Some(stderr_thread),
            timeout,
            colocation: None,
            spin: Duration::ZERO,
            stopped: None,
            tx: Vec::with_capacity(256),
            inbuf: vec![0; 64 * 1024],
            in_lo: 0,
            in_hi: 0,
            frame: 0..0,
        })
    }

    /// Runs each request with the worker and this thread on one CPU (see [`Colocation`]);
    /// where the kernel refuses, requests run unpinned ([`Self::pinned_cpu`] says which).
    pub fn colocate(&mut self) {
        self.colocation = Colocation::new(self.child.id());
    }

    /// Polls for each reply for up to `spin` before sleeping on it (`spin_us`).
    pub fn spin(&mut self, spin: Duration) {
        self.spin = spin;
    }

    /// The CPU the worker is pinned to while colocated.
    pub fn pinned_cpu(&self) -> Option<usize> {
        self.colocation.as_ref().and_then(Colocation::worker_cpu)
    }

    /// The child's process id (tests use it to check the child was reaped).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn is_stopped(&self) -> bool {
        self.stopped.is_some()
    }

    /// Sends the frame in `self.tx` (built with [`protocol::begin`]) and returns the reply's
    /// tag and body. A Python exception comes back as [`PettingZooError::Python`]; every other
    /// error stops the worker.
    pub fn call(&mut self, op: &'static str) -> Result<(u8, &[u8]), PettingZooError> {
        if let Some(cause) = &self.stopped {
            return Err(PettingZooError::Stopped {
                cause: cause.clone(),
            });
        }
        protocol::finish(&mut self.tx);
        if let Some(c) = &mut self.colocation {
            c.hold();
        }
        let exchanged = self.send_and_receive(op);
        if let Some(c) = &self.colocation {
            c.release();
        }
        if let Err(e) = exchanged {
            return Err(self.stop(e));
        }
        let frame = self.frame.clone();
        let tag = self.inbuf[frame.start];
        let body = frame.start + 1..frame.end;
        if tag == tag::ERROR {
            let e: PythonError = match serde_json::from_slice(&self.inbuf[body.clone()]) {
                Ok(e) => e,
                Err(e) => {
                    let err = PettingZooError::Protocol {
                        op,
                        reason: format!("an error frame that is not JSON ({e})"),
                    };
                    return Err(self.stop(err));
                }
            };
            // The worker ends itself after a malformed request; reap it.
            let fatal = e.kind == "ProtocolError";
            let err = PettingZooError::Python {
                op,
                kind: e.kind,
                message: e.message,
                traceback: e.traceback,
            };
            return Err(if fatal { self.stop(err) } else { err });
        }
        Ok((tag, &self.inbuf[body]))
    }

    /// Writes the request and reads one reply frame into `inbuf[frame]`.
    fn send_and_receive(&mut self, op: &'static str) -> Result<(), PettingZooError> {
        if self.in_hi > self.in_lo {
            return Err(PettingZooError::Protocol {
                op,
                reason: format!(
                    "{} unrequested bytes arrived before the request",
                    self.in_hi - self.in_lo
                ),
            });
        }
        self.in_lo = 0;
        self.in_hi = 0;
        match self
            .stdin
            .write_all(&self.tx)
            .and_then(|()| self.stdin.flush())
        {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                return Err(self.exited(op, false));
            }
            Err(source) => return Err(PettingZooError::Io { op, source }),
        }
        let deadline = Instant::now() + self.timeout;
        while self.in_hi < 4 {
            self.fill(deadline, op, 4)?;
        }
        let header = [self.inbuf[0], self.inbuf[1], self.inbuf[2], self.inbuf[3]];
        let len = protocol::frame_len(header, op)?;
        if self.inbuf.len() < 4 + len {
            self.inbuf.resize(4 + len, 0);
        }
        while self.in_hi < 4 + len {
            self.fill(deadline, op, 4 + len)?;
        }
        self.frame = 4..4 + len;
        self.in_lo = 4 + len;
        Ok(())
    }

    /// One `poll` and one `read` of what the worker wrote, before `deadline`. Reads stop at
    /// `want` once the frame's length is known, so stray extra bytes are caught at the next
    /// request rather than mistaken for its reply.
    fn fill(
        &mut self,
        deadline: Instant,
        op: &'static str,
        want: usize,
    ) -> Result<(), PettingZooError> {
        if !self.spin.is_zero() {
            self.spin_until_readable(deadline);
        }
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let timespec = Timespec {
                tv_sec: left.as_secs() as i64,
                tv_nsec: i64::from(left.subsec_nanos()),
            };
            let mut fds = [PollFd::new(&self.stdout, PollFlags::IN)];
            match poll(&mut fds, Some(&timespec)) {
                Ok(0) => {
                    return Err(PettingZooError::Timeout {
                        op,
                        seconds: self.timeout.as_secs_f64(),
                        stderr: String::new(),
                    })
                }
                Ok(_) => {}
                Err(rustix::io::Errno::INTR) => continue,
                Err(e) => {
                    return Err(PettingZooError::Io {
                        op,
                        source: e.into(),
                    })
                }
            }
            let end = if want > 4 { want } else { self.inbuf.len() };
            match self.stdout.read(&mut self.inbuf[self.in_hi..end]) {
                Ok(0) => return Err(self.exited(op, self.in_hi > 0)),
                Ok(n) => {
                    self.in_hi += n;
                    return Ok(());
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => return Err(PettingZooError::Io { op, source }),
            }
        }
    }

    /// Polls without sleeping until the worker's output is readable (or hung up, or failed:
    /// the sleeping poll that follows reports those), for at most `self.spin` and never past
    /// the request's deadline.
    ///
    /// Why: a reply that arrives while this thread sleeps costs a wake-up, tens of
    /// microseconds across CPUs on virtual machines (see [`Colocation`]); polling on a CPU of
    /// its own, this thread sees it as soon as the write lands.
    fn spin_until_readable(&self, deadline: Instant) {
        let until = (Instant::now() + self.spin).min(deadline);
        let now = Timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        loop {
            let mut fds = [PollFd::new(&self.stdout, PollFlags::IN)];
            if !matches!(poll(&mut fds, Some(&now)), Ok(0)) || Instant::now() >= until {
                return;
            }
            // About a microsecond between polls: the reply is seen almost as soon, and the
            // pipe's lock is left to the writer.
            for _ in 0..32 {
                std::hint::spin_loop();
            }
        }
    }

    /// The worker closed its end: wait (briefly) for its status.
    fn exited(&mut self, op: &'static str, mid_reply: bool) -> PettingZooError {
        let mut status = describe(self.wait_for(Duration::from_secs(2)));
        if mid_reply {
            status.push_str(", in the middle of a reply");
        }
        PettingZooError::Exited {
            op,
            status,
            stderr: String::new(),
        }
    }

    fn wait_for(&mut self, patience: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + patience;
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => return Some(status),
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(5)),
                _ => return None,
            }
        }
    }

    /// Kills and reaps the child, records why, and adds the stderr tail to `err`.
    fn stop(&mut self, mut err: PettingZooError) -> PettingZooError {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // The drain thread ends at EOF, which the kill guarantees (unless a grandchild holds
        // the pipe: then give up waiting after a moment).
        if let Some(handle) = self.stderr_thread.take() {
            let until = Instant::now() + Duration::from_millis(500);
            while !handle.is_finished() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(2));
            }
            if handle.is_finished() {
                let _ = handle.join();
            }
        }
        let tail = self.stderr();
        match &mut err {
            PettingZooError::Exited { stderr, .. } | PettingZooError::Timeout { stderr, .. } => {
                *stderr = tail;
            }
            PettingZooError::Protocol { reason, .. } if !tail.is_empty() => {
                reason.push_str(&format!("; its stderr ends with:\n{tail}"));
            }
            _ => {}
        }
        self.stopped = Some(err.to_string());
        err
    }

    /// The last bytes the worker wrote to stderr.
    pub fn stderr(&self) -> String {
        self.stderr_tail
            .lock()
            .map(|t| String::from_utf8_lossy(&t.iter().copied().collect::<Vec<u8>>()).into_owned())
            .unwrap_or_default()
    }

    /// Stops the worker on a fault found by the caller (a reply that fails validation).
    pub fn fail(&mut self, err: PettingZooError) -> PettingZooError {
        self.stop(err)
    }
}

fn describe(status: Option<ExitStatus>) -> String {
    match status {
        Some(s) => match (s.code(), s.signal()) {
            (Some(code), _) => format!("exit code {code}"),
            (None, Some(sig)) => format!("killed by signal {sig}{}", signal_name(sig)),
            _ => s.to_string(),
        },
        None => "still running after closing its output; killed".into(),
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        6 => " (SIGABRT)",
        9 => " (SIGKILL)",
        11 => " (SIGSEGV)",
        15 => " (SIGTERM)",
        _ => "",
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        if self.stopped.is_none() {
            protocol::begin(&mut self.tx, tag::QUIT);
            protocol::finish(&mut self.tx);
            let _ = self.stdin.write_all(&self.tx);
            let _ = self.stdin.flush();
            if self.wait_for(Duration::from_secs(1)).is_some() {
                return;
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
