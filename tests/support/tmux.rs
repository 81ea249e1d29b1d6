//! tmux as a real terminal: start a session running a shell in a folder, type
//! keys, read the screen. tmux is part of the project's set-up
//! (`scripts/setup.sh`), so a missing tmux fails the test that needs it.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// Panics, naming the set-up step, unless tmux runs.
pub fn require_tmux() {
    let ok = Command::new("tmux")
        .arg("-V")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok,
        "tmux is not installed: the console's end-to-end tests need it (scripts/setup.sh installs it)"
    );
}

pub struct Tmux {
    name: String,
}

impl Tmux {
    pub fn run(args: &[&str]) -> String {
        let out = Command::new("tmux").args(args).output().expect("tmux runs");
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    pub fn start(dir: &Path, w: u16, h: u16) -> Self {
        require_tmux();
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let name = format!("bs-e2e-{}-{n}", std::process::id());
        let status = Command::new("tmux")
            .args([
                "new-session",
                "-d",
                "-s",
                &name,
                "-x",
                &w.to_string(),
                "-y",
                &h.to_string(),
                "-c",
                dir.to_str().unwrap(),
                "env -u NO_COLOR TERM=xterm-256color PS1='e2e$ ' sh",
            ])
            .status()
            .expect("tmux starts");
        assert!(status.success());
        Self { name }
    }

    pub fn keys(&self, keys: &[&str]) {
        let mut args = vec!["send-keys", "-t", &self.name];
        args.extend_from_slice(keys);
        Self::run(&args);
    }

    /// Type literal text (no key-name lookup).
    pub fn text(&self, s: &str) {
        Self::run(&["send-keys", "-t", &self.name, "-l", s]);
    }

    pub fn resize(&self, w: u16, h: u16) {
        Self::run(&[
            "resize-window",
            "-t",
            &self.name,
            "-x",
            &w.to_string(),
            "-y",
            &h.to_string(),
        ]);
    }

    /// Wait until `ok(screen)`; the screen on timeout in the panic.
    pub fn wait_for_screen(&self, ok: impl Fn(&str) -> bool, timeout_s: u64) -> String {
        let deadline = Instant::now() + Duration::from_secs(timeout_s);
        loop {
            let s = self.screen();
            if ok(&s) {
                return s;
            }
            if Instant::now() > deadline {
                panic!("timed out after {timeout_s} s; screen:\n{s}");
            }
            std::thread::sleep(Duration::from_millis(150));
        }
    }

    pub fn screen(&self) -> String {
        Self::run(&["capture-pane", "-p", "-t", &self.name])
    }

    /// Wait until the screen contains `needle`; the screen on timeout in the panic.
    pub fn wait_for(&self, needle: &str, timeout_s: u64) -> String {
        let deadline = Instant::now() + Duration::from_secs(timeout_s);
        loop {
            let s = self.screen();
            if s.contains(needle) {
                return s;
            }
            if Instant::now() > deadline {
                panic!("timed out after {timeout_s} s waiting for {needle:?}; screen:\n{s}");
            }
            std::thread::sleep(Duration::from_millis(150));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["kill-session", "-t", &self.name])
            .status();
    }
}
