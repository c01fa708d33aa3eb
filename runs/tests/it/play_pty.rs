//! `hypodagger play` in a real pseudo-terminal (libc's openpty): a scripted
//! game typed key by key is recorded and replays to the same outcome; a
//! session killed mid-episode leaves only whole episodes and the terminal's
//! modes as they were; `dagger` with a person as the expert asks in the
//! terminal and gives it back when they quit.
#![cfg(target_os = "linux")]

use crate::util;
use hypodagger::grid::DIRECTIONS;
use hypodagger::Env;
use hypodagger_experts::minesweeper::InfoGain;
use hypodagger_runs::envs::minesweeper::config::RunConfig;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CONFIG: &str = "name = \"pty\"\nseed = 11\n[board]\nrows = 8\ncols = 8\nmax_actions = 64\n";

/// A child on a fresh pty: the master to type into and read from, and the
/// slave kept open to read its modes after the child exits.
struct Pty {
    master: std::fs::File,
    slave: OwnedFd,
    child: std::process::Child,
}

fn spawn(args: &[&str]) -> Pty {
    let (mut m, mut s) = (0, 0);
    let size = libc::winsize { ws_row: 40, ws_col: 120, ws_xpixel: 0, ws_ypixel: 0 };
    // SAFETY: openpty writes two fds; the pointers are valid for the call.
    let rc = unsafe { libc::openpty(&mut m, &mut s, std::ptr::null_mut(), std::ptr::null(), &size) };
    assert_eq!(rc, 0, "openpty");
    // SAFETY: both fds were just opened by openpty and are owned here.
    let (master, slave) = unsafe { (std::fs::File::from_raw_fd(m), OwnedFd::from_raw_fd(s)) };
    let io = |fd: &OwnedFd| Stdio::from(fd.try_clone().unwrap());
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_hypodagger"));
    cmd.args(args).stdin(io(&slave)).stdout(io(&slave)).stderr(io(&slave));
    // SAFETY: setsid and the controlling-terminal ioctl are async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            libc::setsid();
            libc::ioctl(0, libc::TIOCSCTTY as _, 0);
            Ok(())
        });
    }
    let child = cmd.spawn().unwrap();
    // Reading the master must not block the test forever.
    // SAFETY: fcntl on an fd we own.
    unsafe {
        let fl = libc::fcntl(master.as_raw_fd(), libc::F_GETFL);
        libc::fcntl(master.as_raw_fd(), libc::F_SETFL, fl | libc::O_NONBLOCK);
    }
    Pty { master, slave, child }
}

impl Pty {
    fn drain(&mut self, out: &mut Vec<u8>) {
        let mut buf = [0u8; 65536];
        while let Ok(n) = self.master.read(&mut buf) {
            if n == 0 {
                break;
            }
            out.extend_from_slice(&buf[..n]);
        }
    }

    fn type_keys(&mut self, keys: &[u8], out: &mut Vec<u8>) {
        for k in keys {
            self.master.write_all(&[*k]).unwrap();
            std::thread::sleep(Duration::from_millis(30));
            self.drain(out);
        }
    }

    fn wait(&mut self, out: &mut Vec<u8>) -> std::process::ExitStatus {
        let t = Instant::now();
        loop {
            self.drain(out);
            if let Some(s) = self.child.try_wait().unwrap() {
                self.drain(out);
                return s;
            }
            assert!(t.elapsed() < Duration::from_secs(60), "play did not exit");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Canonical input and echo are on: the terminal is usable again.
    fn restored(&self) -> bool {
        // SAFETY: tcgetattr fills a plain struct from an fd we own.
        let mut t: libc::termios = unsafe { std::mem::zeroed() };
        let rc = unsafe { libc::tcgetattr(self.slave.as_raw_fd(), &mut t) };
        rc == 0 && t.c_lflag & libc::ICANON != 0 && t.c_lflag & libc::ECHO != 0
    }
}

fn tmp(name: &str) -> PathBuf {
    util::tmp(&format!("pty-{name}"))
}

/// The keys of info-gain's game on session episode `i`, and its outcome.
fn game(cfg: &RunConfig, i: usize) -> (Vec<u8>, String, usize) {
    let mut env = hypodagger_runs::envs::minesweeper::board::env(cfg).unwrap();
    env.reset(hypodagger_runs::envs::minesweeper::human::episode_seed(cfg, i));
    let mut ex = InfoGain::default();
    let mut keys = Vec::new();
    while env.outcome().is_none() {
        let s = env.state();
        let to = ex.choose(s);
        let d = (to.row as isize - s.current().row as isize, to.col as isize - s.current().col as isize);
        keys.push(b"kulnjbhy"[DIRECTIONS.iter().position(|&x| x == d).unwrap()]);
        env.step(to).unwrap();
    }
    let result = if env.outcome().unwrap().is_success() { "success" } else { "failure" };
    (keys, result.to_string(), env.actions_taken())
}

/// `hypodagger play` of `episodes` episodes on a pty, recording into a
/// fresh folder: the config, the recording's path and the pty.
fn play(name: &str, episodes: usize) -> (RunConfig, PathBuf, Pty) {
    let d = tmp(name);
    let cfg_path = d.join("c.toml");
    std::fs::write(&cfg_path, CONFIG).unwrap();
    let cfg = RunConfig::load(&cfg_path).unwrap();
    let rec = d.join("me.jsonl");
    let n = episodes.to_string();
    let args =
        ["play", "--config", cfg_path.to_str().unwrap(), "--episodes", &n, "--record", rec.to_str().unwrap()];
    (cfg, rec.clone(), spawn(&args))
}

#[test]
fn a_typed_game_is_recorded_and_replays_to_the_same_outcome() {
    let (cfg, rec, mut pty) = play("game", 1);
    let mut out = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    pty.type_keys(b"?p", &mut out);
    let (keys, result, actions) = game(&cfg, 0);
    pty.type_keys(&keys, &mut out);
    let status = pty.wait(&mut out);
    assert!(status.success(), "{status:?}: {}", String::from_utf8_lossy(&out));
    let text = String::from_utf8_lossy(&out);
    assert!(
        text.contains("\x1b[?1049h") && text.contains("\x1b[?1049l"),
        "alternate screen entered and left"
    );
    assert!(pty.restored(), "terminal modes restored");
    // One episode, its outcome the offline game's, and it replays against the board.
    let lines: Vec<serde_json::Value> =
        std::fs::read_to_string(&rec).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let last = lines.last().unwrap();
    assert_eq!((last["type"].as_str(), last["result"].as_str()), (Some("outcome"), Some(result.as_str())));
    assert_eq!(last["actions"].as_u64(), Some(actions as u64));
    let replayed = hypodagger_runs::envs::minesweeper::recording::load(&cfg, &[rec]).unwrap();
    assert_eq!((replayed.len(), replayed[0].actions.len()), (1, actions));
}

#[test]
fn a_session_killed_mid_episode_keeps_whole_episodes_and_restores_the_terminal() {
    let (cfg, rec, mut pty) = play("kill", 3);
    let mut out = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    let (first, _, _) = game(&cfg, 0);
    pty.type_keys(&first, &mut out);
    let (second, _, _) = game(&cfg, 1);
    // The first episode's end is shown for 1.5 s; then part of the second
    // episode, then SIGTERM.
    std::thread::sleep(Duration::from_millis(2000));
    pty.type_keys(&second[..second.len() / 2], &mut out);
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(pty.child.id() as i32, libc::SIGTERM) };
    let status = pty.wait(&mut out);
    assert!(!status.success());
    assert!(pty.restored(), "terminal modes restored after SIGTERM");
    assert!(String::from_utf8_lossy(&out).contains("\x1b[?1049l"), "alternate screen left");
    let replayed = hypodagger_runs::envs::minesweeper::recording::load(&cfg, &[rec]).unwrap();
    assert_eq!(replayed.len(), 1, "only the finished episode is recorded");
}

#[test]
fn a_person_in_the_dagger_loop_answers_in_the_terminal_and_quits() {
    let d = tmp("dagger");
    let cfg_path = d.join("h.toml");
    std::fs::write(
        &cfg_path,
        "name = \"h\"\nseeds = [1]\nexpert = \"human\"\nheldout_episodes = 0\n\
         [board]\nmax_actions = 5\n\
         [dagger]\nrounds = 3\nepisodes_per_round = 2\nbaseline = false\nquery = { kind = \"takeover\" }\n\
         [protocol]\nposes = 2\nstarts = 2\n[validation]\nposes = 2\nstarts = 2\n\
         [[learners]]\nname = \"MC-SVM\"\ndecoder = \"MC\"\n\
         model = { type = \"svm\", c = 1.0, gamma = 2.0, class_weight = \"balanced\" }\n",
    )
    .unwrap();
    let out_dir = d.join("out");
    let mut pty =
        spawn(&["dagger", "--config", cfg_path.to_str().unwrap(), "--out", out_dir.to_str().unwrap()]);
    let mut out = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    // Help and panels, then moves (each answers a label prompt of round 0)
    // until the learner's first move is shown to watch, then quit there.
    pty.type_keys(b"?p", &mut out);
    for k in b"kulnjbhy".iter().cycle().take(400) {
        if String::from_utf8_lossy(&out).contains("marked") {
            break;
        }
        // One key per redraw (an episode's end is shown for 1.5 s), so no
        // key is left waiting to answer a later question.
        let before = out.len();
        pty.type_keys(&[*k], &mut out);
        let t = Instant::now();
        while out.len() == before && t.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(20));
            pty.drain(&mut out);
        }
    }
    pty.type_keys(b"q", &mut out);
    let status = pty.wait(&mut out);
    let text = String::from_utf8_lossy(&out);
    assert!(status.success(), "{status:?}: {text}");
    // (ratatui moves the cursor over spaces: look for single words.)
    assert!(text.contains("visited"), "a state was shown to label: {text}");
    assert!(text.contains("marked"), "a learner's move was shown to watch: {text}");
    assert!(
        text.contains("\x1b[?1049h") && text.contains("\x1b[?1049l"),
        "alternate screen entered and left"
    );
    assert!(pty.restored(), "terminal modes restored");
    assert!(text.contains("the person quit"), "{text}");
    assert!(!out_dir.exists(), "the unfinished run is left in DIR.partial");
}
