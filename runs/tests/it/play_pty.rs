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
    spawn_sized(args, 120, 40)
}

fn spawn_sized(args: &[&str], cols: u16, rows: u16) -> Pty {
    let (mut m, mut s) = (0, 0);
    let size = libc::winsize { ws_row: rows, ws_col: cols, ws_xpixel: 0, ws_ypixel: 0 };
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
    // The end screen waits for a key (after ignoring what was typed ahead).
    std::thread::sleep(Duration::from_millis(800));
    pty.type_keys(b" ", &mut out);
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
    // The first episode's end waits for a key; then part of the second
    // episode, then SIGTERM.
    std::thread::sleep(Duration::from_millis(800));
    pty.type_keys(b" ", &mut out);
    std::thread::sleep(Duration::from_millis(300));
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

/// The screen a terminal of `cols x rows` shows after `bytes`: a small VT
/// emulator for what ratatui and crossterm write (cursor moves, clears,
/// text; styles ignored).
fn screen(bytes: &[u8], cols: usize, rows: usize) -> String {
    let mut grid = vec![vec![' '; cols]; rows];
    let (mut r, mut c) = (0usize, 0usize);
    let text = String::from_utf8_lossy(bytes);
    let mut it = text.chars().peekable();
    while let Some(ch) = it.next() {
        match ch {
            '\x1b' => match it.next() {
                Some('[') => {
                    let mut params = String::new();
                    let mut fin = ' ';
                    for x in it.by_ref() {
                        if ('\x40'..='\x7e').contains(&x) {
                            fin = x;
                            break;
                        }
                        params.push(x);
                    }
                    let nums: Vec<usize> =
                        params.trim_start_matches('?').split(';').map(|n| n.parse().unwrap_or(0)).collect();
                    let n = |i: usize| nums.get(i).copied().filter(|&v| v > 0).unwrap_or(1);
                    match fin {
                        'H' | 'f' => (r, c) = (n(0) - 1, n(1) - 1),
                        'A' => r = r.saturating_sub(n(0)),
                        'B' => r += n(0),
                        'C' => c += n(0),
                        'D' => c = c.saturating_sub(n(0)),
                        'G' => c = n(0) - 1,
                        'J' if params == "2" => grid.iter_mut().for_each(|l| l.fill(' ')),
                        'K' if r < rows => grid[r][c.min(cols)..].fill(' '),
                        'h' if params == "?1049" => grid.iter_mut().for_each(|l| l.fill(' ')),
                        _ => {}
                    }
                }
                Some('(') | Some(')') => {
                    it.next();
                }
                _ => {}
            },
            '\r' => c = 0,
            '\n' => r += 1,
            ch if (ch as u32) < 0x20 => {}
            ch => {
                if r < rows && c < cols {
                    grid[r][c] = ch;
                }
                c += 1;
            }
        }
    }
    grid.iter().map(|l| l.iter().collect::<String>().trim_end().to_string()).collect::<Vec<_>>().join("\n")
}

/// The screen's words, whitespace (and line breaks) collapsed.
fn words(screen: &str) -> String {
    screen.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Type `key` once the screen has settled (nothing new for `quiet`).
fn type_when_quiet(pty: &mut Pty, key: &[u8], out: &mut Vec<u8>, quiet: Duration) {
    let mut last = out.len();
    let mut since = Instant::now();
    let t = Instant::now();
    while since.elapsed() < quiet && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
        pty.drain(out);
        if out.len() != last {
            last = out.len();
            since = Instant::now();
        }
    }
    pty.type_keys(key, out);
}

#[test]
fn keys_typed_during_an_episodes_end_are_not_moves_of_the_next() {
    let (cfg, rec, mut pty) = play("typed-ahead", 2);
    let mut out = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    let (first, _, _) = game(&cfg, 0);
    pty.type_keys(&first, &mut out);
    // Typed on through the end screen, as a hurried person would.
    pty.type_keys(b"lll", &mut out);
    std::thread::sleep(Duration::from_millis(900));
    let end = words(&screen(&out, 120, 40));
    assert!(
        end.contains("The structure is drawn in green") && end.contains("any key: the next board"),
        "{end}"
    );
    pty.type_keys(b" ", &mut out);
    std::thread::sleep(Duration::from_millis(300));
    let (second, result, actions) = game(&cfg, 1);
    pty.type_keys(&second, &mut out);
    std::thread::sleep(Duration::from_millis(900));
    pty.type_keys(b" ", &mut out);
    let status = pty.wait(&mut out);
    assert!(status.success(), "{status:?}");
    let replayed =
        hypodagger_runs::envs::minesweeper::recording::load(&cfg, std::slice::from_ref(&rec)).unwrap();
    assert_eq!(replayed.len(), 2);
    // The second episode is exactly the keys typed for it: no l leaked in.
    assert_eq!(replayed[1].actions.len(), actions, "the second board's moves are the person's");
    let lines: Vec<serde_json::Value> =
        std::fs::read_to_string(&rec).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let outcomes: Vec<&serde_json::Value> = lines.iter().filter(|l| l["type"] == "outcome").collect();
    assert_eq!(outcomes[1]["result"].as_str(), Some(result.as_str()));
}

#[test]
fn a_second_play_session_deals_new_boards() {
    let (cfg, rec, mut pty) = play("sessions", 1);
    let mut out = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    pty.type_keys(&game(&cfg, 0).0, &mut out);
    std::thread::sleep(Duration::from_millis(800));
    pty.type_keys(b" ", &mut out);
    assert!(pty.wait(&mut out).success());
    // The same command again: the board after the one recorded.
    let cfg_path = rec.with_file_name("c.toml");
    let args = [
        "play",
        "--config",
        cfg_path.to_str().unwrap(),
        "--episodes",
        "1",
        "--record",
        rec.to_str().unwrap(),
    ];
    let mut pty = spawn(&args);
    let mut out = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    pty.type_keys(&game(&cfg, 1).0, &mut out);
    std::thread::sleep(Duration::from_millis(800));
    pty.type_keys(b" ", &mut out);
    assert!(pty.wait(&mut out).success());
    let text = String::from_utf8_lossy(&out);
    assert!(
        text.contains("played 1 episode to their end") && text.contains("it held 1 episode before"),
        "{text}"
    );
    let seeds = hypodagger_runs::envs::minesweeper::human::recorded_seeds(&rec).unwrap();
    assert_eq!(seeds.len(), 2, "two sessions, two different boards");
    let replayed = hypodagger_runs::envs::minesweeper::recording::load(&cfg, &[rec]).unwrap();
    assert_eq!(replayed.len(), 2);
    assert_ne!((replayed[0].pose_id, replayed[0].start), (replayed[1].pose_id, replayed[1].start));
}

#[test]
fn the_small_window_message_fits_the_window() {
    let d = tmp("small");
    let cfg_path = d.join("c.toml");
    std::fs::write(&cfg_path, CONFIG).unwrap();
    let mut pty = spawn_sized(&["play", "--config", cfg_path.to_str().unwrap(), "--episodes", "1"], 40, 12);
    let mut out = Vec::new();
    std::thread::sleep(Duration::from_millis(800));
    pty.drain(&mut out);
    let shown = screen(&out, 40, 12);
    let said = words(&shown);
    // Every word of the message is on the 40 x 12 screen: it wrapped.
    assert!(
        said.contains("The window is too small: the board needs 40 x 17 characters (columns x rows), this one is 40 x 12."),
        "{shown}"
    );
    pty.type_keys(b"q", &mut out);
    assert!(pty.wait(&mut out).success());
}

/// A human DAgger config (HG-DAgger: watching from round 1) at `d/h.toml`.
fn human_config(d: &std::path::Path) -> PathBuf {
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
    cfg_path
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &std::path::Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_person_in_the_dagger_loop_answers_in_the_terminal_and_quits() {
    let d = tmp("dagger");
    let cfg_path = human_config(&d);
    let out_dir = d.join("out");
    let args = ["dagger", "--config", cfg_path.to_str().unwrap(), "--out", out_dir.to_str().unwrap()];
    let mut pty = spawn(&args);
    let mut out = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    let first = words(&screen(&out_with(&mut pty, &mut out), 120, 40));
    assert!(first.contains("Round 0, no learner yet: you play"), "{first}");
    assert!(first.contains("DAgger · round 1/3 · episode 1/2 · 0 labels in this run"), "{first}");
    assert!(first.contains("digit: mines among its 8 neighbours"), "the legend: {first}");
    // Moves answer round 0's states (and go on at its episodes' ends)
    // until the learner's first move is shown to watch.
    let mut watch = String::new();
    for k in b"kulnjbhy".iter().cycle().take(400) {
        type_when_quiet(&mut pty, &[*k], &mut out, Duration::from_millis(150));
        let now = words(&screen(&out, 120, 40));
        if now.contains("(magenta)") {
            watch = screen(&out, 120, 40);
            break;
        }
    }
    let w = words(&watch);
    assert!(w.contains("The learner moves") && w.contains("round 2/3"), "a learner's move to watch: {watch}");
    println!("the watch prompt:\n{watch}");
    // t twice: control to the person and back; the learner has not moved.
    type_when_quiet(&mut pty, b"t", &mut out, Duration::from_millis(150));
    std::thread::sleep(Duration::from_millis(300));
    let held = words(&screen(&out, 120, 40));
    assert!(held.contains("You hold control"), "{held}");
    type_when_quiet(&mut pty, b"t", &mut out, Duration::from_millis(150));
    std::thread::sleep(Duration::from_millis(300));
    let back = words(&screen(&out, 120, 40));
    assert!(back.contains("the learner holds control: its next move is marked"), "{back}");
    type_when_quiet(&mut pty, b"q", &mut out, Duration::from_millis(150));
    let status = pty.wait(&mut out);
    let text = String::from_utf8_lossy(&out);
    assert_eq!(status.code(), Some(130), "quitting an unfinished run: {text}");
    assert!(
        text.contains("\x1b[?1049h") && text.contains("\x1b[?1049l"),
        "alternate screen entered and left"
    );
    assert!(pty.restored(), "terminal modes restored");
    assert!(text.contains("the person quit before the run finished"), "{text}");
    assert!(text.contains("MC-SVM seed 1 dagger: 1 round") && text.contains("--resume"), "{text}");
    assert!(!out_dir.exists(), "the unfinished run is left in DIR.partial");
    // The learner never moved in round 1: every answer there is the quit.
    let partial = d.join("out.partial");
    let log: Vec<serde_json::Value> = std::fs::read_to_string(partial.join("person.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let later: Vec<&str> =
        log.iter().filter(|a| a["round"] == 1).map(|a| a["answer"].as_str().unwrap()).collect();
    assert_eq!(later, ["quit"], "t twice let nothing through: {log:?}");

    // A second run without --resume is refused before the screen is taken,
    // and leaves the person's rounds byte for byte.
    let before = snapshot(&partial);
    let mut pty = spawn(&args);
    let mut out = Vec::new();
    let status = pty.wait(&mut out);
    let said = String::from_utf8_lossy(&out);
    assert_eq!(status.code(), Some(2), "{said}");
    assert!(
        said.contains("--resume") && said.contains("--restart") && !said.contains("\x1b[?1049h"),
        "{said}"
    );
    assert_eq!(snapshot(&partial), before, "the folder is untouched");
    // --restart moves the rounds aside (the script quits at once).
    let o = util::bin().args(args).args(["--restart", "--script", "q"]).output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("out.partial.restarted-1"));
    assert_eq!(snapshot(&d.join("out.partial.restarted-1")), before, "set aside whole");
}

/// Whatever the child has written by now.
fn out_with(pty: &mut Pty, out: &mut Vec<u8>) -> Vec<u8> {
    std::thread::sleep(Duration::from_millis(300));
    pty.drain(out);
    out.clone()
}
