//! A person at the controls: the key input behind one trait (a scripted key
//! stream here; the terminal UI is another implementation), a session that
//! plays episodes from keys and appends each finished one to a recording,
//! and recorded episodes read back as demonstrations (`[demos] file`).
//!
//! A recording is JSON lines in the trace schema `hypodagger episode`
//! writes — a header (board, shape, rotations, pose, start), one line per
//! action, the outcome — one episode after another. Each finished episode is
//! appended atomically (the file is rewritten through a temporary file and a
//! rename), so an interrupted session loses at most the episode in progress.

use super::board::TraceStep;
use super::config::RunConfig;
use hypodagger::grid::{Cell, DIRECTIONS};
use hypodagger::seed::derive;
use hypodagger::task::{Protocols, Task};
use hypodagger::EnvError;
use hypodagger::{Decision, Env, Expert};
use hypodagger_envs::minesweeper::MineActions;
use hypodagger_envs::minesweeper::{MineState, MineTruth, Minesweeper};
use std::collections::VecDeque;
use std::path::Path;

/// What a key asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    /// Open the neighbour in direction `DIRECTIONS[k]` (N, NE, E, SE, S, SW, W, NW).
    Move(usize),
    /// Show or hide the help.
    Help,
    /// Show or hide the belief panels (coverage, inverse distance).
    Panels,
    /// End the session (the episode in progress is not recorded).
    Quit,
    /// Draw again (the window changed size).
    Redraw,
    /// Let the learner make the move shown (HG-DAgger: space or `.`).
    Accept,
    /// Take control, or give it back (HG-DAgger: `t`).
    Control,
}

/// The key a character stands for: `h j k l` and `y u b n` (vi), the
/// numpad digits 1–9 (5 does nothing), `?` help, `p` panels, `q` quit;
/// in the DAgger loop space or `.` lets the learner move, `t` takes control.
pub fn key_of_char(c: char) -> Option<Key> {
    let dir = |name: &str| hypodagger::grid::DIRECTION_NAMES.iter().position(|n| *n == name).map(Key::Move);
    match c {
        'k' | '8' => dir("N"),
        'u' | '9' => dir("NE"),
        'l' | '6' => dir("E"),
        'n' | '3' => dir("SE"),
        'j' | '2' => dir("S"),
        'b' | '1' => dir("SW"),
        'h' | '4' => dir("W"),
        'y' | '7' => dir("NW"),
        ' ' | '.' => Some(Key::Accept),
        't' => Some(Key::Control),
        '?' => Some(Key::Help),
        'p' => Some(Key::Panels),
        'q' => Some(Key::Quit),
        _ => None,
    }
}

/// Where keys come from: a terminal, or a script.
pub trait Input {
    /// The next key; `None` when the input has ended (treated as quitting).
    fn next_key(&mut self) -> Option<Key>;
}

/// A scripted key stream: the keys of a string, in order (whitespace is
/// skipped, a character that is no key refused; `up`, `down`, `left`,
/// `right` and `space` may be written out as words).
#[derive(Debug)]
pub struct Scripted(VecDeque<Key>);

impl Scripted {
    pub fn new(script: &str) -> Result<Scripted, String> {
        let mut keys = VecDeque::new();
        for word in script.split_whitespace() {
            let named = match word {
                "up" => Some('k'),
                "down" => Some('j'),
                "left" => Some('h'),
                "right" => Some('l'),
                "space" => Some('.'),
                _ => None,
            };
            if let Some(c) = named {
                keys.push_back(key_of_char(c).expect("a key"));
                continue;
            }
            for c in word.chars() {
                keys.push_back(key_of_char(c).ok_or_else(|| format!("script: {c:?} is not a key"))?);
            }
        }
        Ok(Scripted(keys))
    }

    /// Keys that play `moves` (cells, each a neighbour of the one before).
    pub fn from_moves(start: Cell, moves: &[Cell]) -> Scripted {
        let mut keys = VecDeque::new();
        let mut at = start;
        for &m in moves {
            let d = (m.row as isize - at.row as isize, m.col as isize - at.col as isize);
            if let Some(k) = DIRECTIONS.iter().position(|&x| x == d) {
                keys.push_back(Key::Move(k));
            }
            at = m;
        }
        Scripted(keys)
    }

    /// Append keys.
    pub fn extend(&mut self, more: Scripted) {
        self.0.extend(more.0);
    }
}

impl Input for Scripted {
    fn next_key(&mut self) -> Option<Key> {
        self.0.pop_front()
    }
}

/// What the person is asked, in a state of the DAgger loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ask {
    /// Relabelling: the learner visited this state; which move would you make?
    Label,
    /// HG-DAgger: the learner is about to make `proposed` (`None`: it has
    /// no move); let it (space) or take over (a move key, or `t` to keep control).
    Watch { proposed: Option<Cell> },
    /// Nothing to answer: the roll-in episode ended so (shown, no key read).
    Ended(hypodagger::Outcome),
}

/// What a person is shown: the state as the agent sees it, the question,
/// and where they are in the run.
pub struct Prompt<'a> {
    pub state: &'a MineState,
    pub ask: Ask,
    /// The seed the episode was started with (the board's status line shows it).
    pub episode_seed: u64,
    /// Labels this person has given so far in the run.
    pub labels: usize,
    /// The person holds control (HG-DAgger): every state asks for a move.
    pub in_control: bool,
}

/// A person in the loop: keys in ([`Input`]), prompts out. The terminal is
/// one implementation ([`super::tui::TerminalPerson`]); a [`Scripted`]
/// stream (which ignores what it is shown) is another, and a test may
/// write its own that decides from the prompt.
pub trait Person: Input {
    /// Show `prompt`; `key` is the key that caused the redraw (help, panels).
    fn show(&mut self, prompt: &Prompt, key: Option<Key>) {
        let _ = (prompt, key);
    }
}

impl Person for Scripted {}

/// One person, shared by the jobs of a run (which then run one at a time),
/// and whether they quit (then every later job stops at once, unasked).
#[derive(Clone)]
pub struct SharedPerson {
    person: std::sync::Arc<std::sync::Mutex<Box<dyn Person + Send>>>,
    quit: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// Share `person` between the jobs of a run.
pub fn share(person: impl Person + Send + 'static) -> SharedPerson {
    SharedPerson {
        person: std::sync::Arc::new(std::sync::Mutex::new(Box::new(person))),
        quit: Default::default(),
    }
}

impl SharedPerson {
    /// Whether the person has quit the run.
    pub fn quit(&self) -> bool {
        self.quit.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// A person as the DAgger loop's expert (`expert = "human"`): asked for a
/// move in every state the loop labels ([`Ask::Label`]), or watching the
/// learner and taking over ([`Ask::Watch`], `query = { kind = "takeover" }`).
/// It reads nothing but the state it is shown. The seconds from each
/// prompt to its answer add up in [`Expert::seconds_spent`]; quitting (`q`,
/// or the end of a script) ends the run after its last finished round, and
/// the jobs after it stop before asking anything.
pub struct HumanExpert {
    person: SharedPerson,
    episode_seed: u64,
    in_control: bool,
    labels: usize,
    seconds: f64,
}

impl HumanExpert {
    pub fn new(person: SharedPerson) -> HumanExpert {
        HumanExpert { person, episode_seed: 0, in_control: false, labels: 0, seconds: 0.0 }
    }

    /// What the person is shown about `s`.
    fn prompt<'a>(&self, s: &'a MineState, ask: Ask) -> Prompt<'a> {
        Prompt {
            state: s,
            ask,
            episode_seed: self.episode_seed,
            labels: self.labels,
            in_control: self.in_control,
        }
    }

    /// Show `ask` and read keys until one answers it: `Some(move)`, or
    /// `None` for "let the learner move" (watching only). Quitting (or the
    /// end of the keys) sets the shared quit flag and answers `NoAction`.
    fn answer(&mut self, s: &MineState, ask: Ask) -> Option<Decision<Cell>> {
        let t = std::time::Instant::now();
        let shared = self.person.clone();
        let mut person = shared.person.lock().unwrap_or_else(|p| p.into_inner());
        let mut ask = ask;
        let mut key = None;
        let out = loop {
            person.show(&self.prompt(s, ask), key);
            key = person.next_key();
            match key {
                None | Some(Key::Quit) => {
                    shared.quit.store(true, std::sync::atomic::Ordering::SeqCst);
                    break Some(Decision::NoAction);
                }
                Some(Key::Move(k)) => {
                    let (dr, dc) = DIRECTIONS[k];
                    if let Some(to) = s.opened().offset(s.current(), dr, dc) {
                        break Some(Decision::Act(to));
                    }
                }
                Some(Key::Accept) if matches!(ask, Ask::Watch { .. }) && !self.in_control => break None,
                Some(Key::Control) if matches!(ask, Ask::Watch { .. }) || self.in_control => {
                    self.in_control = !self.in_control;
                    if !self.in_control {
                        break None;
                    }
                }
                Some(_) => {}
            }
            if self.in_control {
                ask = Ask::Label;
            }
        };
        self.seconds += t.elapsed().as_secs_f64();
        if matches!(out, Some(Decision::Act(_))) {
            self.labels += 1;
        }
        out
    }
}

impl Expert<Minesweeper> for HumanExpert {
    fn name(&self) -> String {
        "human".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn reset(&mut self, episode_seed: u64) {
        self.episode_seed = episode_seed;
        self.in_control = false;
    }
    fn label(&mut self, s: &MineState, _truth: Option<&MineTruth>) -> Decision<Cell> {
        if self.person.quit() {
            return Decision::NoAction;
        }
        self.answer(s, Ask::Label).unwrap_or(Decision::NoAction)
    }
    fn intervene(
        &mut self,
        s: &MineState,
        _truth: Option<&MineTruth>,
        proposed: &Decision<Cell>,
    ) -> Option<Decision<Cell>> {
        if self.person.quit() {
            return Some(Decision::NoAction);
        }
        let proposed = match proposed {
            Decision::Act(c) => Some(*c),
            Decision::NoAction => None,
        };
        let ask = if self.in_control { Ask::Label } else { Ask::Watch { proposed } };
        self.answer(s, ask)
    }
    fn episode_end(&mut self, s: &MineState, outcome: hypodagger::Outcome) {
        if self.person.quit() {
            return;
        }
        let shared = self.person.clone();
        let mut person = shared.person.lock().unwrap_or_else(|p| p.into_inner());
        person.show(&self.prompt(s, Ask::Ended(outcome)), None);
    }
    fn seconds_spent(&self) -> Option<f64> {
        Some(self.seconds)
    }
    fn stopped(&self) -> bool {
        self.person.quit()
    }
}

/// What a session did.
#[derive(Debug, Default)]
pub struct SessionResult {
    /// Episodes played to their end (and recorded, with a recording file).
    pub finished: usize,
    pub successes: usize,
    /// Keys that asked for a move off the board (ignored).
    pub ignored: usize,
}

/// The episode of a session: `index` draws its pose and start from the
/// `human` stream of the config's seed, never on a test trial (the env
/// reserves them).
pub fn episode_seed(cfg: &RunConfig, index: usize) -> u64 {
    derive(cfg.seed, "human", index as u64)
}

/// Play up to `episodes` episodes from `input`, calling `show` after every
/// change (a UI draws there; the last call of an episode comes after it is
/// recorded), and append each finished episode to `record`.
pub fn session(
    cfg: &RunConfig,
    input: &mut dyn Input,
    episodes: usize,
    record: Option<&Path>,
    mut show: impl FnMut(&Minesweeper, Option<Key>),
) -> anyhow::Result<SessionResult> {
    let mut env = super::board::env(cfg)?;
    let mut out = SessionResult::default();
    'episodes: for i in 0..episodes {
        let seed = episode_seed(cfg, i);
        env.reset(seed);
        let header = super::trace::header(cfg, &env, "human", "local", seed);
        let mut steps: Vec<TraceStep> = Vec::new();
        show(&env, None);
        while env.outcome().is_none() {
            let Some(key) = input.next_key() else { break 'episodes };
            match key {
                Key::Quit => break 'episodes,
                Key::Move(k) => {
                    let (dr, dc) = DIRECTIONS[k];
                    let Some(to) = env.state().opened().offset(env.state().current(), dr, dc) else {
                        out.ignored += 1;
                        continue;
                    };
                    env.step(to)?;
                    steps.push(super::board::trace_step(&env, steps.len() + 1, to));
                }
                Key::Help | Key::Panels | Key::Redraw | Key::Accept | Key::Control => {}
            }
            if env.outcome().is_none() {
                show(&env, Some(key));
            }
        }
        let outcome = env.outcome().expect("the episode ended");
        out.finished += 1;
        out.successes += usize::from(outcome.is_success());
        if let Some(path) = record {
            let text = super::trace::render(&header, &steps, outcome, env.actions_taken(), &env);
            append_atomic(path, &text)?;
        }
        // The ended episode, once it is on disk (a UI may pause on it).
        show(&env, None);
    }
    Ok(out)
}

/// Append `text` to `path` atomically: the whole file is rewritten through a
/// temporary file and a rename, so a reader (or a crash) sees it with or
/// without the new episode, never half of it.
pub fn append_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    let mut all = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e),
    };
    all.extend_from_slice(text.as_bytes());
    hypodagger::io::write_atomic(path, &all)
}

/// The minesweeper task with a person as the expert (`expert = "human"`):
/// everything as [`MineTask`], but every job's expert asks `person`.
pub struct HumanTask<'a> {
    pub task: super::task::MineTask<'a>,
    pub person: SharedPerson,
}

impl Task for HumanTask<'_> {
    type E = Minesweeper;
    type Space = MineActions;
    fn make_env(&self) -> Result<Minesweeper, EnvError> {
        self.task.make_env()
    }
    fn make_eval_env(&self) -> Result<Option<Minesweeper>, EnvError> {
        self.task.make_eval_env()
    }
    fn make_expert(&self, _env: &Minesweeper, _seed: u64) -> Box<dyn Expert<Minesweeper> + Send> {
        Box::new(HumanExpert::new(self.person.clone()))
    }
    fn protocols(&self, env: &mut Minesweeper) -> Result<Protocols<Minesweeper>, EnvError> {
        self.task.protocols(env)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_scripts() {
        assert_eq!(key_of_char('l'), Some(Key::Move(2)));
        assert_eq!(key_of_char('7'), Some(Key::Move(7)));
        assert_eq!(key_of_char('5'), None);
        let mut s = Scripted::new("kl up ?q").unwrap();
        let keys: Vec<Key> = std::iter::from_fn(|| s.next_key()).collect();
        assert_eq!(keys, [Key::Move(0), Key::Move(2), Key::Move(0), Key::Help, Key::Quit]);
        assert!(Scripted::new("kx").unwrap_err().contains("'x'"));
        assert_eq!(Scripted::new("space t").unwrap().0, [Key::Accept, Key::Control]);
    }

    #[test]
    fn a_watching_person_lets_through_takes_over_and_holds_control() {
        let board = hypodagger_envs::minesweeper::MinesweeperConfig::default();
        let mut env = Minesweeper::new(board).unwrap();
        // A start with an eastern neighbour.
        let seed = (0..100u64)
            .find(|&k| {
                env.reset(k);
                env.state().current().col + 1 < env.state().cols()
            })
            .unwrap();
        env.reset(seed);
        let s = env.state().clone();
        let east = Decision::Act(s.opened().offset(s.current(), 0, 1).unwrap());
        let proposed = Decision::Act(s.current());
        let keys = Scripted::new(". ? l t l t").unwrap();
        let mut h = HumanExpert::new(share(keys));
        h.reset(seed);
        assert_eq!(h.intervene(&s, None, &proposed), None, "space lets the learner move");
        assert_eq!(h.intervene(&s, None, &proposed), Some(east), "? redraws, l takes over");
        assert!(!h.in_control, "one state only");
        assert_eq!(h.intervene(&s, None, &proposed), Some(east), "t then l: control and a move");
        assert!(h.in_control, "control is held");
        assert_eq!(h.intervene(&s, None, &proposed), None, "t gives it back");
        assert!(!h.in_control);
        assert_eq!(h.labels, 2);
        // The script is over: the person has quit.
        assert_eq!(h.label(&s, None), Decision::NoAction);
        assert!(h.stopped());
        assert!(h.seconds_spent().unwrap() >= 0.0);
    }
}
