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
use hypodagger::policy::LoopPosition;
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
    /// Show or hide the help (`?`).
    Help,
    /// Show or hide the belief panels (coverage, inverse distance; `p`).
    Panels,
    /// End the session at once (`q`, Ctrl-C; the episode in progress is not recorded).
    Quit,
    /// Esc: asks before quitting (Esc again quits, any other key goes on).
    Escape,
    /// Draw again (the window changed size).
    Redraw,
    /// Let the learner make the move shown (HG-DAgger: space, `.` or Enter).
    Accept,
    /// Take control, or give it back (HG-DAgger: `t`).
    Control,
    /// Watch: the learner moves on by itself until any key (HG-DAgger: `w`).
    Watch,
    /// A script's pause (`_` or `wait`): no key for one tick of watching.
    Wait,
    /// A key that does nothing (the screen says so).
    Unbound,
}

/// The key a character stands for: `h j k l` and `y u b n` (vi), the
/// numpad digits 1–9, `?` help, `p` panels, `q` quit; in the DAgger loop
/// space or `.` lets the learner move, `t` takes control, `w` watches.
/// Any other character is [`Key::Unbound`].
pub fn key_of_char(c: char) -> Key {
    let dir = |name: &str| {
        Key::Move(hypodagger::grid::DIRECTION_NAMES.iter().position(|n| *n == name).expect("a direction"))
    };
    match c {
        'k' | '8' => dir("N"),
        'u' | '9' => dir("NE"),
        'l' | '6' => dir("E"),
        'n' | '3' => dir("SE"),
        'j' | '2' => dir("S"),
        'b' | '1' => dir("SW"),
        'h' | '4' => dir("W"),
        'y' | '7' => dir("NW"),
        ' ' | '.' => Key::Accept,
        't' => Key::Control,
        'w' => Key::Watch,
        '?' => Key::Help,
        'p' => Key::Panels,
        'q' => Key::Quit,
        _ => Key::Unbound,
    }
}

/// What came of waiting a while for a key ([`Input::key_within`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Waited {
    Key(Key),
    /// No key came in time.
    Nothing,
    /// The input has ended (treated as quitting).
    Ended,
}

/// Where keys come from: a terminal, or a script.
pub trait Input {
    /// The next key; `None` when the input has ended (treated as quitting).
    fn next_key(&mut self) -> Option<Key>;
    /// The next key if one comes within `wait` (watching the learner). The
    /// default (a script) takes the next key; a script's [`Key::Wait`] is
    /// a tick with no key.
    fn key_within(&mut self, wait: std::time::Duration) -> Waited {
        let _ = wait;
        match self.next_key() {
            None => Waited::Ended,
            Some(Key::Wait) => Waited::Nothing,
            Some(k) => Waited::Key(k),
        }
    }
    /// Discard keys typed before now: called once a new board or question
    /// is on the screen, so nothing typed before the person saw it counts.
    /// A script (keys given in order, for what it will be asked) keeps them.
    fn flush(&mut self) {}
}

/// A scripted key stream: the keys of a string, in order (whitespace is
/// skipped, a character that is no key refused; `up`, `down`, `left`,
/// `right`, `space` and `enter` may be written out as words, and `_` or
/// `wait` is one tick of watching with no key).
#[derive(Debug)]
pub struct Scripted(VecDeque<Key>);

impl Scripted {
    pub fn new(script: &str) -> Result<Scripted, String> {
        let mut keys = VecDeque::new();
        for word in script.split_whitespace() {
            let named = match word {
                "up" => Some(key_of_char('k')),
                "down" => Some(key_of_char('j')),
                "left" => Some(key_of_char('h')),
                "right" => Some(key_of_char('l')),
                "space" | "enter" => Some(Key::Accept),
                "wait" => Some(Key::Wait),
                "esc" => Some(Key::Escape),
                _ => None,
            };
            if let Some(k) = named {
                keys.push_back(k);
                continue;
            }
            for c in word.chars() {
                let k = match c {
                    '_' => Key::Wait,
                    c => key_of_char(c),
                };
                if k == Key::Unbound {
                    return Err(format!("script: {c:?} is not a key"));
                }
                keys.push_back(k);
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
    /// Which move would you make here? (Round 0: the person plays, and the
    /// move is made; later relabelling rounds: the roll-in may go elsewhere.)
    Label,
    /// HG-DAgger: the learner is about to make `proposed` (`None`: it has
    /// no move); let it (space), take over (a move key), take control (`t`)
    /// or watch it move on (`w`).
    Watch { proposed: Option<Cell> },
    /// HG-DAgger with the person in control (`t`): their move.
    Control,
    /// The roll-in episode ended so; the answer is shown (`answer`), and
    /// any key goes on.
    Ended(hypodagger::Outcome),
}

/// What a person is shown: the state as the agent sees it, the question,
/// and where they are in the run.
pub struct Prompt<'a> {
    pub state: &'a MineState,
    pub ask: Ask,
    /// The seed the episode was started with (a scripted person may replay it).
    pub episode_seed: u64,
    /// Where the loop is: round, episode, labels before this episode.
    pub at: LoopPosition<'a>,
    /// Labels this person has given in the current episode (the header's
    /// total is `at.labels_total` plus these).
    pub labels_here: usize,
    /// Whether the learner moves on by itself (watch mode, `w`).
    pub watching: bool,
    /// A line about the last key (an unbound key, a move off the board, Esc).
    pub feedback: Option<String>,
    /// The episode's answer, once it is over: the structure's cells.
    pub answer: Option<Vec<Cell>>,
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
    /// After an episode's end was shown: wait until the person goes on
    /// (the terminal: typed-ahead keys are ignored, then any key); `false`
    /// if they quit there. A script goes on at once.
    fn wait_to_go_on(&mut self) -> bool {
        true
    }
    /// How long the learner's move stays on the screen in watch mode.
    fn watch_period(&self) -> std::time::Duration {
        std::time::Duration::from_millis(WATCH_MS)
    }
}

/// Watch mode's pace: one learner move per this many milliseconds.
pub const WATCH_MS: u64 = 500;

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

/// One answer of the person, as `person.jsonl` in the run folder keeps it.
#[derive(serde::Serialize)]
struct Answer<'a> {
    stream: &'a str,
    round: usize,
    episode: usize,
    episode_seed: u64,
    /// `label` (a move asked for), `takeover` (a move while watching),
    /// `control` (a move while holding control), `let` (the learner's move
    /// allowed), `watched` (it moved in watch mode), `quit`.
    answer: &'a str,
    cell: Option<[usize; 2]>,
    proposed: Option<[usize; 2]>,
    seconds: f64,
}

/// A person as the DAgger loop's expert (`expert = "human"`): asked for a
/// move in every state the loop labels ([`Ask::Label`]), or watching the
/// learner and taking over ([`Ask::Watch`], `query = { kind = "takeover" }`).
/// It reads nothing but the state it is shown, and is shown the answer
/// only once an episode is over. The seconds from each prompt to its
/// answer add up in [`Expert::seconds_spent`]; every answer is appended to
/// `log` (`person.jsonl`); quitting (`q`, Esc twice, or the end of a
/// script) ends the run after its last finished round, and the jobs after
/// it stop before asking anything.
pub struct HumanExpert {
    person: SharedPerson,
    episode_seed: u64,
    at: LoopPosition<'static>,
    stream: String,
    in_control: bool,
    watching: bool,
    labels_here: usize,
    labels: usize,
    seconds: f64,
    log: Option<std::path::PathBuf>,
}

impl HumanExpert {
    pub fn new(person: SharedPerson) -> HumanExpert {
        HumanExpert {
            person,
            episode_seed: 0,
            at: LoopPosition::default(),
            stream: String::new(),
            in_control: false,
            watching: false,
            labels_here: 0,
            labels: 0,
            seconds: 0.0,
            log: None,
        }
    }

    /// Append every answer to `path` (JSON lines, one write each).
    pub fn logging_to(mut self, path: std::path::PathBuf) -> HumanExpert {
        self.log = Some(path);
        self
    }

    /// What the person is shown about `s`.
    fn prompt<'a>(&'a self, s: &'a MineState, ask: Ask, feedback: Option<String>) -> Prompt<'a> {
        Prompt {
            state: s,
            ask,
            episode_seed: self.episode_seed,
            at: LoopPosition { stream: &self.stream, ..self.at },
            labels_here: self.labels_here,
            watching: self.watching,
            feedback,
            answer: None,
        }
    }

    fn log(&self, answer: &str, cell: Option<Cell>, proposed: Option<Cell>, seconds: f64) {
        let Some(path) = &self.log else { return };
        let a = Answer {
            stream: &self.stream,
            round: self.at.round,
            episode: self.at.episode,
            episode_seed: self.episode_seed,
            answer,
            cell: cell.map(|c| [c.row, c.col]),
            proposed: proposed.map(|c| [c.row, c.col]),
            seconds,
        };
        let mut line = serde_json::to_string(&a).expect("serialisable");
        line.push('\n');
        // One append per answer: the log survives any later quit or kill.
        use std::io::Write;
        let written = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .and_then(|mut f| f.write_all(line.as_bytes()));
        if let Err(e) = written {
            crate::engine::outdir::note(&format!(
                "{}: cannot append the person's answer: {e}",
                path.display()
            ));
        }
    }

    /// Show `ask` and read keys until one answers it: `Some(move)`, or
    /// `None` for "let the learner move" (watching only). `t` only
    /// toggles who holds control (the state is asked again, the learner's
    /// move shown); quitting (or the end of the keys) sets the shared quit
    /// flag and answers `NoAction`.
    fn answer(&mut self, s: &MineState, ask: Ask) -> Option<Decision<Cell>> {
        let t = std::time::Instant::now();
        let shared = self.person.clone();
        let mut person = shared.person.lock().unwrap_or_else(|p| p.into_inner());
        let proposed = match ask {
            Ask::Watch { proposed } => proposed,
            _ => None,
        };
        let watchable = matches!(ask, Ask::Watch { .. } | Ask::Control);
        let mut key = None;
        let mut feedback: Option<String> = None;
        let mut first = true;
        let (out, how) = loop {
            let now = match ask {
                _ if watchable && self.in_control => Ask::Control,
                _ if watchable => Ask::Watch { proposed },
                a => a,
            };
            person.show(&self.prompt(s, now, feedback.take()), key);
            if first {
                // Keys typed before this state was on the screen do not answer it.
                person.flush();
                first = false;
            }
            let got = if self.watching && matches!(now, Ask::Watch { .. }) {
                let period = person.watch_period();
                person.key_within(period)
            } else {
                match person.next_key() {
                    Some(k) => Waited::Key(k),
                    None => Waited::Ended,
                }
            };
            let k = match got {
                Waited::Ended => break (Some(Decision::NoAction), "quit"),
                Waited::Nothing => break (None, "watched"),
                Waited::Key(Key::Wait) => {
                    key = None;
                    continue;
                }
                Waited::Key(k) => k,
            };
            key = Some(k);
            // Any key ends watch mode.
            let was_watching = std::mem::take(&mut self.watching);
            match k {
                Key::Quit => break (Some(Decision::NoAction), "quit"),
                Key::Escape => {
                    person.show(
                        &self.prompt(
                            s,
                            now,
                            Some("Esc again quits (finished rounds are kept); any other key goes on".into()),
                        ),
                        None,
                    );
                    match person.next_key() {
                        None | Some(Key::Escape) | Some(Key::Quit) => {
                            break (Some(Decision::NoAction), "quit")
                        }
                        Some(_) => key = None,
                    }
                }
                Key::Move(d) => {
                    let (dr, dc) = DIRECTIONS[d];
                    match s.opened().offset(s.current(), dr, dc) {
                        Some(to) => {
                            let how = match now {
                                Ask::Watch { .. } => "takeover",
                                Ask::Control => "control",
                                _ => "label",
                            };
                            break (Some(Decision::Act(to)), how);
                        }
                        None => feedback = Some("that move leaves the board: choose another".into()),
                    }
                }
                Key::Accept => match now {
                    Ask::Watch { .. } => break (None, "let"),
                    Ask::Control => {
                        feedback = Some("you hold control: give a move, or t to give control back".into())
                    }
                    _ => {
                        feedback = Some(
                            "give a move here (space lets the learner move only while you watch it)".into(),
                        )
                    }
                },
                Key::Control if watchable => {
                    self.in_control = !self.in_control;
                    feedback = Some(if self.in_control {
                        "you hold control: your moves until t".into()
                    } else {
                        "the learner holds control: its next move is marked".into()
                    });
                }
                Key::Watch if matches!(now, Ask::Watch { .. }) => {
                    if !was_watching {
                        self.watching = true;
                        feedback = Some(format!(
                            "watching: the learner moves every {} ms; any key takes over",
                            person.watch_period().as_millis()
                        ));
                    }
                }
                Key::Control | Key::Watch => {
                    feedback = Some(match now {
                        Ask::Control => "w watches the learner once you give control back (t)".into(),
                        _ => {
                            "t and w work while you watch a learner (query = { kind = \"takeover\" })".into()
                        }
                    })
                }
                Key::Unbound => feedback = Some("that key does nothing here: ? lists the keys".into()),
                Key::Help | Key::Panels | Key::Redraw | Key::Wait => {}
            }
        };
        drop(person);
        let seconds = t.elapsed().as_secs_f64();
        self.seconds += seconds;
        if how == "quit" {
            shared.quit.store(true, std::sync::atomic::Ordering::SeqCst);
        }
        let cell = match out {
            Some(Decision::Act(c)) => {
                self.labels_here += 1;
                self.labels += 1;
                Some(c)
            }
            _ => None,
        };
        self.log(how, cell, proposed, seconds);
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
        self.labels_here = 0;
    }
    fn position(&mut self, at: &LoopPosition) {
        self.stream = at.stream.to_string();
        self.at = LoopPosition { stream: "", ..*at };
        self.labels_here = 0;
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
        self.answer(s, Ask::Watch { proposed })
    }
    fn shown_answers(&self) -> bool {
        true
    }
    fn episode_end(&mut self, s: &MineState, outcome: hypodagger::Outcome, answer: Option<&MineTruth>) {
        if self.person.quit() {
            return;
        }
        let shared = self.person.clone();
        let mut person = shared.person.lock().unwrap_or_else(|p| p.into_inner());
        let mut p = self.prompt(s, Ask::Ended(outcome), None);
        p.answer = answer.map(structure_cells);
        person.show(&p, None);
        if !person.wait_to_go_on() {
            shared.quit.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    }
    fn seconds_spent(&self) -> Option<f64> {
        Some(self.seconds)
    }
    fn stopped(&self) -> bool {
        self.person.quit()
    }
}

/// The cells of the structure (the episode's answer).
pub fn structure_cells(t: &MineTruth) -> Vec<Cell> {
    let (rows, cols) = (t.mines.rows(), t.mines.cols());
    (0..rows * cols).map(|i| Cell::new(i / cols, i % cols)).filter(|&c| t.mines[c]).collect()
}

/// What a session did.
#[derive(Debug, Default)]
pub struct SessionResult {
    /// Episodes played to their end (and recorded, with a recording file).
    pub finished: usize,
    pub successes: usize,
    /// Keys that asked for a move off the board (ignored).
    pub ignored: usize,
    /// The session's first episode index (after those already recorded).
    pub first_index: usize,
    /// Episodes the recording already held before the session.
    pub already_recorded: usize,
    /// Whether the person quit before the last episode.
    pub quit: bool,
}

/// One frame of `play`: the env, where the session is, and what the last
/// key did.
pub struct PlayFrame<'a> {
    pub env: &'a Minesweeper,
    /// The key that caused this frame.
    pub key: Option<Key>,
    /// A line about the last key (unbound, off the board, Esc).
    pub feedback: Option<String>,
    /// This episode, 1-based, of the session's `episodes`.
    pub episode: usize,
    pub episodes: usize,
    /// The episode's index in the config's `human` stream (its board).
    pub index: usize,
    pub solved: usize,
    /// Once the episode is over: the structure's cells (the answer).
    pub answer: Option<Vec<Cell>>,
    /// A new board or question: keys typed before it are to be discarded.
    pub fresh: bool,
}

/// The episode of a session: `index` draws its pose and start from the
/// `human` stream of the config's seed, never on a test trial (the env
/// reserves them).
pub fn episode_seed(cfg: &RunConfig, index: usize) -> u64 {
    derive(cfg.seed, "human", index as u64)
}

/// The episode seeds a recording holds (its headers' `seed`); none when
/// the file does not exist.
pub fn recorded_seeds(path: &Path) -> anyhow::Result<std::collections::HashSet<u64>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Default::default()),
        Err(e) => {
            return Err(crate::UsageError(format!("--record {}: cannot read: {e}", path.display())).into())
        }
    };
    let mut seeds = std::collections::HashSet::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: serde_json::Value = serde_json::from_str(line).map_err(|e| {
            crate::UsageError(format!(
                "--record {} line {}: not JSON ({e}); it is not a recording to append to",
                path.display(),
                i + 1
            ))
        })?;
        if v["type"] == "header" {
            if let Some(seed) = v["seed"].as_u64() {
                seeds.insert(seed);
            }
        }
    }
    Ok(seeds)
}

/// Play up to `episodes` episodes from `input`, calling `show` after every
/// change (a UI draws there; the last frame of an episode, with its
/// answer, comes after it is recorded, and `show` returning `false` there
/// ends the session), and append each finished episode to `record`. The
/// boards continue the recording: episode indices start at `start`, or
/// else at the first index on, skipping every index whose board `record`
/// already holds, so two sessions never deal the same board.
pub fn session(
    cfg: &RunConfig,
    input: &mut dyn Input,
    episodes: usize,
    record: Option<&Path>,
    start: Option<usize>,
    mut show: impl FnMut(&PlayFrame) -> bool,
) -> anyhow::Result<SessionResult> {
    let mut env = super::board::env(cfg)?;
    let recorded = match record {
        Some(p) => recorded_seeds(p)?,
        None => Default::default(),
    };
    let mut out = SessionResult { already_recorded: recorded.len(), ..Default::default() };
    let mut index = start.unwrap_or(0);
    if start.is_none() {
        while recorded.contains(&episode_seed(cfg, index)) {
            index += 1;
        }
    }
    out.first_index = index;
    'episodes: for e in 0..episodes {
        if e > 0 && start.is_none() {
            while recorded.contains(&episode_seed(cfg, index)) {
                index += 1;
            }
        }
        let seed = episode_seed(cfg, index);
        env.reset(seed);
        let header = super::trace::header(cfg, &env, "human", "local", seed);
        let mut steps: Vec<TraceStep> = Vec::new();
        let at = (e + 1, episodes, index);
        fn frame(
            env: &Minesweeper,
            key: Option<Key>,
            feedback: Option<String>,
            fresh: bool,
            solved: usize,
            (episode, episodes, index): (usize, usize, usize),
        ) -> PlayFrame<'_> {
            PlayFrame { env, key, feedback, episode, episodes, index, solved, answer: None, fresh }
        }
        show(&frame(&env, None, None, true, out.successes, at));
        while env.outcome().is_none() {
            let Some(key) = input.next_key() else {
                out.quit = true;
                break 'episodes;
            };
            let mut feedback = None;
            let mut fresh = false;
            match key {
                Key::Quit => {
                    out.quit = true;
                    break 'episodes;
                }
                Key::Escape => {
                    let ask =
                        Some("Esc again quits (this episode is not recorded); any other key goes on".into());
                    show(&frame(&env, Some(key), ask, false, out.successes, at));
                    if matches!(input.next_key(), None | Some(Key::Escape) | Some(Key::Quit)) {
                        out.quit = true;
                        break 'episodes;
                    }
                }
                Key::Move(k) => {
                    let (dr, dc) = DIRECTIONS[k];
                    let Some(to) = env.state().opened().offset(env.state().current(), dr, dc) else {
                        out.ignored += 1;
                        show(&frame(
                            &env,
                            Some(key),
                            Some("that move leaves the board: choose another".into()),
                            false,
                            out.successes,
                            at,
                        ));
                        continue;
                    };
                    env.step(to)?;
                    steps.push(super::board::trace_step(&env, steps.len() + 1, to));
                    // A new board state: what was typed before it is not an answer to it.
                    fresh = true;
                }
                Key::Accept => feedback = Some("in play you make every move: give a direction".into()),
                Key::Control | Key::Watch => {
                    feedback = Some("t and w are for watching a learner (hypodagger dagger)".into())
                }
                Key::Unbound => feedback = Some("that key does nothing here: ? lists the keys".into()),
                Key::Help | Key::Panels | Key::Redraw | Key::Wait => {}
            }
            if env.outcome().is_none() {
                show(&frame(&env, Some(key), feedback, fresh, out.successes, at));
            }
        }
        let outcome = env.outcome().expect("the episode ended");
        out.finished += 1;
        out.successes += usize::from(outcome.is_success());
        if let Some(path) = record {
            let text = super::trace::render(&header, &steps, outcome, env.actions_taken(), &env);
            append_atomic(path, &text)?;
        }
        // The ended episode, once it is on disk, with its answer (the
        // person has played it: nothing more to hide).
        let mut last = frame(&env, None, None, true, out.successes, at);
        last.answer = Some(structure_cells(env.truth()));
        if !show(&last) {
            out.quit = e + 1 < episodes;
            break;
        }
        index += 1;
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
    /// Where every answer is appended (`person.jsonl` in the run folder).
    pub log: Option<std::path::PathBuf>,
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
        let x = HumanExpert::new(self.person.clone());
        Box::new(match &self.log {
            Some(p) => x.logging_to(p.clone()),
            None => x,
        })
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
        assert_eq!(key_of_char('l'), Key::Move(2));
        assert_eq!(key_of_char('7'), Key::Move(7));
        for c in ['5', '0', 'L', '\t', 'x'] {
            assert_eq!(key_of_char(c), Key::Unbound, "{c:?}");
        }
        let mut s = Scripted::new("kl up ?q").unwrap();
        let keys: Vec<Key> = std::iter::from_fn(|| s.next_key()).collect();
        assert_eq!(keys, [Key::Move(0), Key::Move(2), Key::Move(0), Key::Help, Key::Quit]);
        assert!(Scripted::new("kx").unwrap_err().contains("'x'"));
        assert_eq!(
            Scripted::new("space enter t w _ wait esc").unwrap().0,
            [Key::Accept, Key::Accept, Key::Control, Key::Watch, Key::Wait, Key::Wait, Key::Escape]
        );
    }

    /// A state with an eastern neighbour, that neighbour, and the person.
    fn watching(script: &str) -> (MineState, Decision<Cell>, HumanExpert) {
        let board = hypodagger_envs::minesweeper::MinesweeperConfig::default();
        let mut env = Minesweeper::new(board).unwrap();
        let seed = (0..100u64)
            .find(|&k| {
                env.reset(k);
                env.state().current().col + 1 < env.state().cols()
            })
            .unwrap();
        env.reset(seed);
        let s = env.state().clone();
        let east = Decision::Act(s.opened().offset(s.current(), 0, 1).unwrap());
        let mut h = HumanExpert::new(share(Scripted::new(script).unwrap()));
        h.reset(seed);
        (s, east, h)
    }

    #[test]
    fn a_watching_person_lets_through_takes_over_and_holds_control() {
        let (s, east, mut h) = watching(". ? l t l t .");
        let proposed = Decision::Act(s.current());
        assert_eq!(h.intervene(&s, None, &proposed), None, "space lets the learner move");
        assert_eq!(h.intervene(&s, None, &proposed), Some(east), "? redraws, l takes over");
        assert!(!h.in_control, "one state only");
        assert_eq!(h.intervene(&s, None, &proposed), Some(east), "t then l: control and a move");
        assert!(h.in_control, "control is held");
        assert_eq!(h.intervene(&s, None, &proposed), None, "t gives it back, then space lets the learner");
        assert!(!h.in_control);
        assert_eq!(h.labels, 2);
        // The script is over: the person has quit.
        assert_eq!(h.label(&s, None), Decision::NoAction);
        assert!(h.stopped());
        assert!(h.seconds_spent().unwrap() >= 0.0);
    }

    #[test]
    fn t_only_switches_control_and_never_lets_the_learner_move() {
        // t twice, then the script ends: the state was never answered, so
        // the learner did not move (the person quit).
        let (s, _, mut h) = watching("t t");
        assert_eq!(h.intervene(&s, None, &Decision::Act(s.current())), Some(Decision::NoAction));
        assert!(h.stopped());
        // t twice, then a move: that move is a takeover.
        let (s, east, mut h) = watching("t t l");
        assert_eq!(h.intervene(&s, None, &Decision::Act(s.current())), Some(east));
        assert!(!h.in_control);
    }

    #[test]
    fn watch_mode_lets_the_learner_move_until_any_key() {
        // w, then two ticks with no key: the learner moves twice unasked;
        // then l takes over (and ends watch mode); a tick outside watch
        // mode answers nothing, then space lets the learner move.
        let (s, east, mut h) = watching("w _ _ l _ .");
        let p = Decision::Act(s.current());
        assert_eq!(h.intervene(&s, None, &p), None);
        assert!(h.watching);
        assert_eq!(h.intervene(&s, None, &p), None);
        assert_eq!(h.intervene(&s, None, &p), Some(east), "any key takes over");
        assert!(!h.watching);
        assert_eq!(h.intervene(&s, None, &p), None);
        assert_eq!(h.labels, 1);
    }

    #[test]
    fn esc_asks_before_quitting() {
        let (s, east, mut h) = watching("esc l l esc esc");
        // Esc, then l: goes on (the l answers the question, not the state); l moves.
        assert_eq!(h.label(&s, None), east);
        assert!(!h.stopped());
        assert_eq!(h.label(&s, None), Decision::NoAction);
        assert!(h.stopped(), "Esc twice quits");
    }

    #[test]
    fn every_answer_is_logged() {
        let d = std::env::temp_dir().join(format!("hd-person-log-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let (s, _, h) = watching(". l w _ q");
        let mut h = h.logging_to(d.join("person.jsonl"));
        let p = Decision::Act(s.current());
        for _ in 0..4 {
            h.intervene(&s, None, &p);
        }
        let text = std::fs::read_to_string(d.join("person.jsonl")).unwrap();
        let answers: Vec<String> = text
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["answer"].as_str().unwrap().to_string()
            })
            .collect();
        assert_eq!(answers, ["let", "takeover", "watched", "quit"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_session_goes_on_after_the_boards_a_recording_holds() {
        let cfg =
            RunConfig::parse("name = \"s\"\nseed = 3\n[board]\nrows = 8\ncols = 8\nmax_actions = 3\n", "t")
                .unwrap();
        let d = std::env::temp_dir().join(format!("hd-session-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let rec = d.join("me.jsonl");
        // Keys that end every episode within its 3 actions: back and forth.
        let keys = || Scripted::new(&"lhkjlhkj".repeat(20)).unwrap();
        let first = session(&cfg, &mut keys(), 2, Some(&rec), None, |_| true).unwrap();
        let second = session(&cfg, &mut keys(), 2, Some(&rec), None, |_| true).unwrap();
        assert_eq!((first.first_index, first.finished), (0, 2));
        assert_eq!((second.first_index, second.already_recorded), (2, 2));
        let seeds = recorded_seeds(&rec).unwrap();
        assert_eq!(seeds.len(), 4, "four different boards");
        // --start 0 plays the first board again, by request.
        let again = session(&cfg, &mut keys(), 1, Some(&rec), Some(0), |_| true).unwrap();
        assert_eq!(again.first_index, 0);
        assert_eq!(recorded_seeds(&rec).unwrap().len(), 4);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
