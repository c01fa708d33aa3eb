//! `hypodagger play`: the board in a terminal (ratatui over crossterm), keys
//! read as [`super::human::Key`]s, each finished episode recorded.
//!
//! The terminal is restored on every way out: quitting, Ctrl-C (read as a
//! key in raw mode), an error, a panic (a hook restores it before the panic
//! message) and SIGTERM / SIGHUP / SIGINT (a handler puts the saved modes
//! back). A window smaller than the board says so instead of drawing.

use super::config::RunConfig;
use super::human::{self, key_of_char, Input, Key, SessionResult};
use hypodagger::features::FeatureMaps;
use hypodagger::grid::Cell;
use hypodagger::{Env, HypothesisSet, Outcome};
use hypodagger_envs::minesweeper::MineState;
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

/// Keys from the terminal: arrows, vi keys, numpad digits, `?`, `p`, `q`,
/// Ctrl-C (quit).
pub struct TerminalInput;

impl Input for TerminalInput {
    fn next_key(&mut self) -> Option<Key> {
        loop {
            match event::read() {
                Ok(Event::Key(k)) if k.kind == KeyEventKind::Press => {
                    if k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char('c') {
                        return Some(Key::Quit);
                    }
                    let key = match k.code {
                        KeyCode::Up => key_of_char('k'),
                        KeyCode::Down => key_of_char('j'),
                        KeyCode::Left => key_of_char('h'),
                        KeyCode::Right => key_of_char('l'),
                        KeyCode::Esc => Some(Key::Quit),
                        KeyCode::Char(c) => key_of_char(c),
                        _ => None,
                    };
                    if key.is_some() {
                        return key;
                    }
                }
                Ok(Event::Resize(..)) => return Some(Key::Redraw),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
    }
}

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

/// Play `episodes` episodes in the terminal, recording to `record`.
pub fn play(cfg: &RunConfig, episodes: usize, record: Option<&Path>) -> anyhow::Result<SessionResult> {
    let _restore = Restore::enter()?;
    let mut terminal = Terminal::new(CrosstermBackend::new(std::io::stdout()))?;
    let mut view = View::default();
    let mut maps = FeatureMaps::new(cfg.board.rows, cfg.board.cols);
    let mut failed: Option<std::io::Error> = None;
    let r = human::session(cfg, &mut TerminalInput, episodes, record, |env, key| {
        match key {
            Some(Key::Help) => view.help = !view.help,
            Some(Key::Panels) => view.panels = !view.panels,
            _ => {}
        }
        maps.update(env.state().hypotheses(), true);
        let outcome = match env.outcome() {
            None => "playing".to_string(),
            Some(Outcome::Success) => "solved: one pose left".to_string(),
            Some(Outcome::Failure(why)) => format!("failed: {}", why.as_str()),
        };
        let status = format!(
            "poses left {} · actions {}/{} · {outcome} · ? help, p panels, q quit",
            env.state().hypotheses().len(),
            env.actions_taken(),
            env.config().max_actions
        );
        let screen = Screen { state: env.state(), status: &status, proposed: None, help: PLAY_HELP };
        if let Err(e) = terminal.draw(|f| draw(f, &screen, &view, &maps)) {
            failed.get_or_insert(e);
        }
        if env.outcome().is_some() {
            // Let the person see how it ended before the next board (keys
            // typed meanwhile wait in the terminal's buffer).
            std::thread::sleep(std::time::Duration::from_millis(1500));
        }
    })?;
    if let Some(e) = failed {
        return Err(e.into());
    }
    Ok(r)
}

const PLAY_HELP: &str = "move: arrows, h j k l (W S N E), y u b n (NW NE SW SE), numpad 1-9 · ? help · p panels · q or Ctrl-C quit (the episode in progress is not recorded)";

const DAGGER_HELP: &str = "label: the move you would make here (arrows, h j k l, y u b n, numpad 1-9) · watching: space or . lets the learner make the marked move, a move key takes over for this state, t takes control until t again · ? help · p panels · q quits (finished rounds are kept; --resume continues)";

/// What one frame shows: the state, a status line, the learner's proposed
/// move (marked), and the help text of `?`.
struct Screen<'a> {
    state: &'a MineState,
    status: &'a str,
    proposed: Option<Cell>,
    help: &'a str,
}

fn draw(f: &mut ratatui::Frame, screen: &Screen, view: &View, maps: &FeatureMaps) {
    let s = screen.state;
    let (rows, cols) = (s.rows(), s.cols());
    let boards = if view.panels { 3 } else { 1 };
    let need_w = (boards * (2 * cols + 3)) as u16;
    let need_h = (rows + 2 + 4) as u16;
    let area = f.area();
    if area.width < need_w || area.height < need_h {
        let msg = format!(
            "window too small: the board needs {need_w} x {need_h} characters, this one is {} x {} (q quits)",
            area.width, area.height
        );
        f.render_widget(Paragraph::new(msg), area);
        return;
    }
    let cell_span = |c: Cell| -> Span<'static> {
        let text = match s.opened()[c] {
            Some(n) => format!("{n} "),
            None => "· ".to_string(),
        };
        let mut style = match s.opened()[c] {
            Some(0) => Style::default().fg(Color::DarkGray),
            Some(_) => Style::default().fg(Color::Cyan),
            None => Style::default(),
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
    let titles = ["board", "hypothesis coverage", "inverse distance"];
    for (i, title) in titles.iter().enumerate().take(boards) {
        let w = (2 * cols + 3) as u16;
        let rect = ratatui::layout::Rect::new(area.x + i as u16 * w, area.y, w, rows as u16 + 2);
        f.render_widget(
            Paragraph::new(board(i)).block(Block::default().borders(Borders::ALL).title(*title)),
            rect,
        );
    }
    let y = area.y + rows as u16 + 2;
    f.render_widget(
        Paragraph::new(screen.status).wrap(ratatui::widgets::Wrap { trim: true }),
        ratatui::layout::Rect::new(area.x, y, area.width, 2),
    );
    if view.help {
        f.render_widget(
            Paragraph::new(screen.help).wrap(ratatui::widgets::Wrap { trim: true }),
            ratatui::layout::Rect::new(area.x, y + 2, area.width, area.height.saturating_sub(y + 2 - area.y)),
        );
    }
}

/// The person of a DAgger run with `expert = "human"`, at the terminal:
/// each prompt draws the state (the learner's proposed move marked in
/// magenta when watching) with what is asked; keys as in `play`, plus
/// space / `.` (let the learner move) and `t` (take or give back control).
/// The terminal is restored when it is dropped (and on signals and panics).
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
}

impl human::Person for TerminalPerson {
    fn show(&mut self, p: &human::Prompt, key: Option<Key>) {
        match key {
            Some(Key::Help) => self.view.help = !self.view.help,
            Some(Key::Panels) => self.view.panels = !self.view.panels,
            _ => {}
        }
        self.maps.update(p.state.hypotheses(), true);
        let (question, proposed) = match p.ask {
            human::Ask::Label if p.in_control => {
                ("you have control: your move (t gives it back)".to_string(), None)
            }
            human::Ask::Label => {
                ("the learner visited this state: which move would you make here?".to_string(), None)
            }
            human::Ask::Watch { proposed: Some(c) } => (
                format!(
                    "the learner moves to ({}, {}), marked: space lets it, a move key takes over",
                    c.row, c.col
                ),
                Some(c),
            ),
            human::Ask::Watch { proposed: None } => {
                ("the learner has no move: a move key takes over, space lets it fail".to_string(), None)
            }
            human::Ask::Ended(o) => (
                match o {
                    Outcome::Success => "the episode ended: solved, one pose left".to_string(),
                    Outcome::Failure(why) => format!("the episode ended: failed ({})", why.as_str()),
                },
                None,
            ),
        };
        let status = format!(
            "{question} · poses left {} · labels given {} · episode {:016x} · ? help, p panels, q quit",
            p.state.hypotheses().len(),
            p.labels,
            p.episode_seed
        );
        let screen = Screen { state: p.state, status: &status, proposed, help: DAGGER_HELP };
        let (view, maps) = (&self.view, &self.maps);
        // A failed draw shows on the next one; the keys still answer.
        let _ = self.terminal.draw(|f| draw(f, &screen, view, maps));
        if matches!(p.ask, human::Ask::Ended(_)) {
            // Let the person see how it ended (keys typed meanwhile wait).
            std::thread::sleep(std::time::Duration::from_millis(1500));
        }
    }
}
