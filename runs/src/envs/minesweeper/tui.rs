//! `hypodagger play`: the board in a terminal (ratatui over crossterm), keys
//! read as [`super::human::Key`]s, each finished episode recorded.
//!
//! The terminal is restored on every way out: quitting, Ctrl-C (read as a
//! key in raw mode), an error, a panic (a hook restores it before the panic
//! message) and SIGTERM / SIGHUP / SIGINT (a handler puts the saved modes
//! back). A window smaller than the board says so instead of drawing.

use super::config::RunConfig;
use super::human::{self, key_of_char, Input, Key, SessionResult, Waited};
use hypodagger::features::FeatureMaps;
use hypodagger::grid::{Cell, DIRECTIONS, DIRECTION_NAMES};
use hypodagger::{Env, FailureReason, HypothesisSet, Outcome};
use hypodagger_envs::minesweeper::{MineState, MINE_OUTCOME};
use ratatui::backend::CrosstermBackend;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::crossterm::execute;
use ratatui::crossterm::terminal::{
    disable_raw_mode, enable_raw_mode, EnterAlternateScreen, LeaveAlternateScreen,
};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Terminal;
use std::path::Path;
use std::time::{Duration, Instant};

/// Keys from the terminal: arrows, vi keys, numpad digits, `?`, `p`, `q`,
/// Ctrl-C (quit), Esc (asks first), space / `.` / Enter (let the learner
/// move), `t`, `w`; any other key is [`Key::Unbound`] (the screen says so).
pub struct TerminalInput;

fn key_of_event(k: ratatui::crossterm::event::KeyEvent) -> Key {
    if k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char('c') {
        return Key::Quit;
    }
    match k.code {
        KeyCode::Up => key_of_char('k'),
        KeyCode::Down => key_of_char('j'),
        KeyCode::Left => key_of_char('h'),
        KeyCode::Right => key_of_char('l'),
        KeyCode::Enter => Key::Accept,
        KeyCode::Esc => Key::Escape,
        KeyCode::Char(c)
            if k.modifiers.intersection(KeyModifiers::CONTROL | KeyModifiers::ALT).is_empty() =>
        {
            key_of_char(c)
        }
        _ => Key::Unbound,
    }
}

impl Input for TerminalInput {
    fn next_key(&mut self) -> Option<Key> {
        loop {
            match event::read() {
                Ok(Event::Key(k)) if k.kind == KeyEventKind::Press => return Some(key_of_event(k)),
                Ok(Event::Resize(..)) => return Some(Key::Redraw),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
    }

    fn key_within(&mut self, wait: Duration) -> Waited {
        let until = Instant::now() + wait;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            match event::poll(left) {
                Ok(false) => return Waited::Nothing,
                Ok(true) => match event::read() {
                    Ok(Event::Key(k)) if k.kind == KeyEventKind::Press => {
                        return Waited::Key(key_of_event(k))
                    }
                    Ok(Event::Resize(..)) => return Waited::Key(Key::Redraw),
                    Ok(_) => {}
                    Err(_) => return Waited::Ended,
                },
                Err(_) => return Waited::Ended,
            }
        }
    }

    fn flush(&mut self) {
        // Bytes the terminal holds that were not read yet, then the events
        // crossterm has already parsed.
        #[cfg(target_os = "linux")]
        // SAFETY: tcflush on stdin, which play checked is a terminal.
        unsafe {
            libc::tcflush(0, libc::TCIFLUSH);
        }
        while event::poll(Duration::ZERO).unwrap_or(false) {
            if event::read().is_err() {
                break;
            }
        }
    }
}

/// After an episode's end is drawn: keys typed in the first moments (the
/// person was still playing) are dropped, then any key goes on; `false`
/// for q, Esc or Ctrl-C (nothing is lost: the episode is over).
fn wait_to_go_on(redraw: &mut dyn FnMut()) -> bool {
    std::thread::sleep(Duration::from_millis(END_GRACE_MS));
    TerminalInput.flush();
    loop {
        match TerminalInput.next_key() {
            None | Some(Key::Quit) | Some(Key::Escape) => return false,
            Some(Key::Redraw) => redraw(),
            Some(_) => return true,
        }
    }
}

/// How long an episode's end ignores keys before "any key goes on".
pub const END_GRACE_MS: u64 = 400;

/// Raw mode and the alternate screen, left when dropped.
struct Restore;

/// The terminal modes before `play` changed them, for the signal handler.
#[cfg(target_os = "linux")]
static SAVED: std::sync::OnceLock<libc::termios> = std::sync::OnceLock::new();

/// On SIGTERM, SIGHUP or SIGINT: put the saved modes back, leave the
/// alternate screen and exit (only async-signal-safe calls). A finished
/// episode is already on disk; the one in progress is lost, and a recording
/// being rewritten at that moment keeps its old contents (temp + rename).
#[cfg(target_os = "linux")]
extern "C" fn on_signal(sig: libc::c_int) {
    const LEAVE: &[u8] = b"\x1b[?1049l\x1b[?25h";
    // SAFETY: tcsetattr, write and _exit are async-signal-safe; SAVED was set
    // before the handler was installed and is never written again.
    unsafe {
        if let Some(t) = SAVED.get() {
            libc::tcsetattr(0, libc::TCSANOW, t);
        }
        libc::write(1, LEAVE.as_ptr().cast(), LEAVE.len());
        libc::_exit(128 + sig);
    }
}

#[cfg(target_os = "linux")]
fn install_signal_restore() {
    // SAFETY: tcgetattr fills a plain struct; the handler only makes
    // async-signal-safe calls.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(0, &mut t) == 0 {
            let _ = SAVED.set(t);
        }
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        for sig in [libc::SIGTERM, libc::SIGHUP, libc::SIGINT] {
            libc::signal(sig, handler);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn install_signal_restore() {}

impl Restore {
    fn enter() -> std::io::Result<Restore> {
        install_signal_restore();
        enable_raw_mode()?;
        if let Err(e) = execute!(std::io::stdout(), EnterAlternateScreen) {
            let _ = disable_raw_mode();
            return Err(e);
        }
        // A panic restores the terminal before its message is printed.
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            restore();
            previous(info);
        }));
        Ok(Restore)
    }
}

fn restore() {
    let _ = disable_raw_mode();
    let _ = execute!(std::io::stdout(), LeaveAlternateScreen, ratatui::crossterm::cursor::Show);
}

impl Drop for Restore {
    fn drop(&mut self) {
        restore();
    }
}

/// What the screen shows besides the board.
#[derive(Default)]
struct View {
    help: bool,
    panels: bool,
}

impl View {
    fn toggle(&mut self, key: Option<Key>) {
        match key {
            Some(Key::Help) => self.help = !self.help,
            Some(Key::Panels) => self.panels = !self.panels,
            _ => {}
        }
    }
}

/// Play `episodes` episodes in the terminal, recording to `record` (see
/// [`human::session`] for where the boards start).
pub fn play(
    cfg: &RunConfig,
    episodes: usize,
    record: Option<&Path>,
    start: Option<usize>,
) -> anyhow::Result<SessionResult> {
    let _restore = Restore::enter()?;
    let mut terminal = Terminal::new(CrosstermBackend::new(std::io::stdout()))?;
    let mut view = View::default();
    let mut maps = FeatureMaps::new(cfg.board.rows, cfg.board.cols);
    let mut failed: Option<std::io::Error> = None;
    let r = human::session(cfg, &mut TerminalInput, episodes, record, start, |f| {
        view.toggle(f.key);
        let env = f.env;
        maps.update(env.state().hypotheses(), true);
        let header = format!(
            "play · episode {}/{} (board #{}) · solved {} · poses left {} · actions {}/{}",
            f.episode,
            f.episodes,
            f.index,
            f.solved,
            env.state().hypotheses().len(),
            env.actions_taken(),
            env.config().max_actions
        );
        let question = match env.outcome() {
            None => "your move: find where the structure lies (? rules and keys)".to_string(),
            Some(o) => {
                let next = if f.episode < f.episodes { "any key: the next board" } else { "any key: finish" };
                format!(
                    "{} The structure is drawn in green. {next} (q quits; this episode is recorded).",
                    ended(o)
                )
            }
        };
        let screen = Screen {
            state: env.state(),
            header: &header,
            question: &question,
            feedback: f.feedback.as_deref(),
            proposed: None,
            answer: f.answer.as_deref(),
            help: PLAY_HELP,
            max_actions: Some(env.config().max_actions),
        };
        let mut redraw = || {
            if let Err(e) = terminal.draw(|fr| draw(fr, &screen, &view, &maps)) {
                failed.get_or_insert(e);
            }
        };
        redraw();
        if f.answer.is_some() {
            return wait_to_go_on(&mut redraw);
        }
        if f.fresh {
            TerminalInput.flush();
        }
        true
    })?;
    if let Some(e) = failed {
        return Err(e.into());
    }
    Ok(r)
}

/// How an episode ended, in words.
fn ended(o: Outcome) -> String {
    match o {
        Outcome::Success => "Solved: one pose left.".into(),
        Outcome::Failure(FailureReason::Mine) => "Failed: that cell was a mine (red X).".into(),
        Outcome::Failure(FailureReason::Budget) => "Failed: the actions ran out.".into(),
        Outcome::Failure(why) => format!("Failed ({}).", why.as_str()),
    }
}

/// The rules, then the keys (`?`).
const RULES: &str = "THE GAME. One structure (an H of mines, or the config's shape, in one of its rotations) hides on the board. \
You stand on an opened cell and open one of its 8 neighbours per action. An opened cell shows how many of its 8 neighbours are mines. \
The episode is solved when only one pose of the structure fits everything opened (the count of poses left is in the header). \
Opening a mine fails it, and so does running out of actions (the budget in the header). Fewer actions is better.";

const PLAY_HELP: &str = "KEYS. Move: arrows, h j k l (W S N E), y u b n (NW NE SW SE), numpad 1-9. \
? this help · p belief panels · q or Ctrl-C quit now (the episode in progress is not recorded) · Esc asks before quitting. \
Each finished episode is appended to --record; the next session continues with new boards.";

const DAGGER_HELP: &str = "KEYS. A move (arrows, h j k l, y u b n, numpad 1-9) answers: the move you would make here. \
Watching the learner (HG-DAgger): space, . or Enter lets it make the marked move; a move key takes over for this state; \
t takes control until t again (t only switches who holds control); w lets the learner move on by itself until any key, which takes over. \
? this help · p belief panels · q or Ctrl-C quit · Esc asks before quitting. Finished rounds are kept: dagger --resume continues.";

/// What one frame shows.
struct Screen<'a> {
    state: &'a MineState,
    /// Where the person is (episode, round, labels).
    header: &'a str,
    /// What is asked, or how the episode ended.
    question: &'a str,
    /// About the last key.
    feedback: Option<&'a str>,
    /// The learner's next move (marked).
    proposed: Option<Cell>,
    /// The structure's cells, once the episode is over.
    answer: Option<&'a [Cell]>,
    help: &'a str,
    max_actions: Option<usize>,
}

/// Columns a row label takes (the widest row number and a space).
fn label_width(rows: usize) -> usize {
    (rows.saturating_sub(1)).to_string().len() + 1
}

fn draw(f: &mut ratatui::Frame, screen: &Screen, view: &View, maps: &FeatureMaps) {
    let s = screen.state;
    let (rows, cols) = (s.rows(), s.cols());
    let area = f.area();
    let wrap = ratatui::widgets::Wrap { trim: true };
    if view.help {
        let text = format!("{RULES}\n\n{}\n\n? returns to the board.", screen.help);
        f.render_widget(Paragraph::new(text).wrap(wrap), area);
        return;
    }
    let boards = if view.panels { 3 } else { 1 };
    let lw = label_width(rows);
    let tens = cols > 10;
    let board_w = 2 * cols + 2;
    let need_w = (lw + boards * board_w).max(40) as u16;
    // Header, column labels, the boards, legend and question lines.
    let need_h = (1 + 1 + usize::from(tens) + rows + 2 + 2 + 3) as u16;
    if area.width < need_w || area.height < need_h {
        let msg = format!(
            "The window is too small: the board needs {need_w} x {need_h} characters (columns x rows), this one is {} x {}. Enlarge it, or press q to quit.",
            area.width, area.height
        );
        f.render_widget(Paragraph::new(msg).wrap(wrap), area);
        return;
    }
    let mut y = area.y;
    let line = |f: &mut ratatui::Frame, y: u16, h: u16, text: Line| {
        f.render_widget(
            Paragraph::new(text).wrap(wrap),
            ratatui::layout::Rect::new(area.x, y, area.width, h),
        );
    };
    line(
        f,
        y,
        1,
        Line::from(Span::styled(screen.header.to_string(), Style::default().add_modifier(Modifier::BOLD))),
    );
    y += 1;
    // Column labels over every board: the tens above the units.
    let col_line = |digit: &dyn Fn(usize) -> String| -> Line<'static> {
        let mut t = " ".repeat(lw);
        for _ in 0..boards {
            t.push(' ');
            for c in 0..cols {
                t.push_str(&format!("{:<2}", digit(c)));
            }
            t.push(' ');
        }
        Line::from(Span::styled(t, Style::default().fg(Color::DarkGray)))
    };
    // (Not wrapped: wrapping trims the leading spaces that align them.)
    let unwrapped = |f: &mut ratatui::Frame, y: u16, text: Line| {
        f.render_widget(Paragraph::new(text), ratatui::layout::Rect::new(area.x, y, area.width, 1));
    };
    if tens {
        unwrapped(f, y, col_line(&|c| if c % 10 == 0 { (c / 10).to_string() } else { " ".into() }));
        y += 1;
    }
    unwrapped(f, y, col_line(&|c| (c % 10).to_string()));
    y += 1;
    // Row labels.
    for r in 0..rows {
        let t = format!("{r:>w$}", w = lw - 1);
        f.render_widget(
            Paragraph::new(Span::styled(t, Style::default().fg(Color::DarkGray))),
            ratatui::layout::Rect::new(area.x, y + 1 + r as u16, lw as u16, 1),
        );
    }
    let answer: std::collections::HashSet<Cell> = screen.answer.unwrap_or(&[]).iter().copied().collect();
    let cell_span = |c: Cell| -> Span<'static> {
        let (text, mut style) = match s.opened()[c] {
            Some(n) if n as usize == MINE_OUTCOME => {
                ("X ".to_string(), Style::default().fg(Color::White).bg(Color::Red))
            }
            Some(0) => ("0 ".to_string(), Style::default().fg(Color::DarkGray)),
            Some(n) => (format!("{n} "), Style::default().fg(Color::Cyan)),
            None if answer.contains(&c) => ("# ".to_string(), Style::default().fg(Color::Green)),
            None => ("· ".to_string(), Style::default()),
        };
        if c == s.current() {
            style = style.add_modifier(Modifier::REVERSED);
        }
        if Some(c) == screen.proposed {
            style = style.bg(Color::Magenta).fg(Color::White);
        }
        Span::styled(text, style)
    };
    let shade = |v: f64| {
        let g = (40.0 + 215.0 * v.clamp(0.0, 1.0)) as u8;
        Style::default().bg(Color::Rgb(g, g, 0))
    };
    let board = |pick: usize| -> Vec<Line<'static>> {
        (0..rows)
            .map(|r| {
                Line::from(
                    (0..cols)
                        .map(|c| {
                            let cell = Cell::new(r, c);
                            match pick {
                                0 => cell_span(cell),
                                1 => Span::styled("  ", shade(maps.probability[cell])),
                                _ => Span::styled("  ", shade(maps.idt[cell])),
                            }
                        })
                        .collect::<Vec<_>>(),
                )
            })
            .collect()
    };
    let titles = ["board", "coverage", "inverse distance"];
    for (i, title) in titles.iter().enumerate().take(boards) {
        let rect = ratatui::layout::Rect::new(
            area.x + (lw + i * board_w) as u16,
            y,
            board_w as u16,
            rows as u16 + 2,
        );
        f.render_widget(
            Paragraph::new(board(i)).block(Block::default().borders(Borders::ALL).title(*title)),
            rect,
        );
    }
    y += rows as u16 + 2;
    let mut legend = String::from(
        "· unopened · digit: mines among its 8 neighbours · reversed: you · magenta: the learner's next move · X: a mine opened · #: the structure (at the end)",
    );
    if view.panels {
        legend.push_str(" | coverage: bright where many consistent poses cover the cell, dark where none does · inverse distance: bright near cells a pose covers");
    }
    if let Some(m) = screen.max_actions {
        legend.push_str(&format!(" | budget {m} actions"));
    }
    let legend_h = 2;
    line(f, y, legend_h, Line::from(Span::styled(legend, Style::default().fg(Color::DarkGray))));
    y += legend_h;
    let mut q = screen.question.to_string();
    if let Some(fb) = screen.feedback {
        q = format!("{fb}. {q}");
    }
    let h = area.height.saturating_sub(y - area.y);
    line(f, y, h, Line::from(Span::styled(q, Style::default().add_modifier(Modifier::BOLD))));
}

/// The person of a DAgger run with `expert = "human"`, at the terminal:
/// each prompt draws the state (the learner's proposed move marked in
/// magenta when watching) with what is asked; keys as in `play`, plus
/// space / `.` / Enter (let the learner move), `t` (take or give back
/// control) and `w` (watch it move on). The terminal is restored when it
/// is dropped (and on signals and panics).
pub struct TerminalPerson {
    terminal: Terminal<CrosstermBackend<std::io::Stdout>>,
    view: View,
    maps: FeatureMaps,
    _restore: Restore,
}

impl TerminalPerson {
    pub fn new(rows: usize, cols: usize) -> anyhow::Result<TerminalPerson> {
        let restore = Restore::enter()?;
        let terminal = Terminal::new(CrosstermBackend::new(std::io::stdout()))?;
        Ok(TerminalPerson {
            terminal,
            view: View::default(),
            maps: FeatureMaps::new(rows, cols),
            _restore: restore,
        })
    }
}

impl Input for TerminalPerson {
    fn next_key(&mut self) -> Option<Key> {
        TerminalInput.next_key()
    }
    fn key_within(&mut self, wait: Duration) -> Waited {
        TerminalInput.key_within(wait)
    }
    fn flush(&mut self) {
        TerminalInput.flush()
    }
}

/// Where the DAgger loop is, for the header.
fn dagger_header(p: &human::Prompt) -> String {
    let a = &p.at;
    let method = if a.stream == "bc" { "BC baseline" } else { "DAgger" };
    let episode = match a.episodes {
        Some(n) => format!("episode {}/{n}", a.episode + 1),
        None => format!("episode {}", a.episode + 1),
    };
    let labels = a.labels_total + p.labels_here;
    format!(
        "{method} · round {}/{} · {episode} · {} in this run · poses left {}{}",
        a.round + 1,
        a.rounds,
        crate::engine::progress::plural(labels, "label"),
        p.state.hypotheses().len(),
        if p.watching { " · WATCHING (any key takes over)" } else { "" }
    )
}

/// A cell in words, with the direction from `from`: "NE to row 3, column 5".
fn move_words(from: Cell, to: Cell) -> String {
    let d = (to.row as isize - from.row as isize, to.col as isize - from.col as isize);
    let dir = DIRECTIONS.iter().position(|&x| x == d).map_or("", |k| DIRECTION_NAMES[k]);
    format!("{dir} to row {}, column {}", to.row, to.col)
}

impl human::Person for TerminalPerson {
    fn show(&mut self, p: &human::Prompt, key: Option<Key>) {
        self.view.toggle(key);
        self.maps.update(p.state.hypotheses(), true);
        let (question, proposed) = match p.ask {
            human::Ask::Label if !p.at.has_learner => {
                ("Round 0, no learner yet: you play. Your move?".to_string(), None)
            }
            human::Ask::Label if p.at.stream == "bc" => {
                ("Behaviour cloning: you play every move. Your move?".to_string(), None)
            }
            human::Ask::Label => (
                "Label this state: which move would you make here? (The roll-in mixes your moves and the learner's.)"
                    .to_string(),
                None,
            ),
            human::Ask::Control => {
                ("You hold control: your move (t gives control back to the learner).".to_string(), None)
            }
            human::Ask::Watch { proposed: Some(c) } => (
                format!(
                    "The learner moves {} (magenta). Space or Enter lets it; a move key takes over; t takes control; w watches.",
                    move_words(p.state.current(), c)
                ),
                Some(c),
            ),
            human::Ask::Watch { proposed: None } => (
                "The learner has no move here: a move key takes over; space lets the episode fail.".to_string(),
                None,
            ),
            human::Ask::Ended(o) => (format!("{} The structure is drawn in green. Any key goes on (q quits).", ended(o)), None),
        };
        let header = dagger_header(p);
        let screen = Screen {
            state: p.state,
            header: &header,
            question: &question,
            feedback: p.feedback.as_deref(),
            proposed,
            answer: p.answer.as_deref(),
            help: DAGGER_HELP,
            max_actions: None,
        };
        let (view, maps) = (&self.view, &self.maps);
        // A failed draw shows on the next one; the keys still answer.
        let _ = self.terminal.draw(|f| draw(f, &screen, view, maps));
    }

    fn wait_to_go_on(&mut self) -> bool {
        let mut redraw = || {};
        wait_to_go_on(&mut redraw)
    }
}
