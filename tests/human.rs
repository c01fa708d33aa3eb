//! End to end: a scripted "person" plays through the session's input path,
//! the finished episodes are recorded in the trace schema, and the table's
//! agents train on the recording (`[demos] file`).

use hypodagger::grid::DIRECTIONS;
use hypodagger_experts::minesweeper::InfoGain;
use hypodagger_runs::config::RunConfig;
use hypodagger_runs::human::{self, Input, Key};
use serde_json::Value;
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

/// Keys pushed by the test as it watches the board.
struct Watched(Rc<RefCell<VecDeque<Key>>>);

impl Input for Watched {
    fn next_key(&mut self) -> Option<Key> {
        self.0.borrow_mut().pop_front()
    }
}

const BOARD: &str = "name = \"human\"\nseed = 5\n[board]\nrows = 8\ncols = 8\nmax_actions = 64\n[protocol]\nposes = 3\nstarts = 3\n";

#[test]
fn a_scripted_person_records_and_the_table_trains_on_it() {
    let d = std::env::temp_dir().join(format!("hd-human-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let cfg = RunConfig::parse(BOARD, "test").unwrap();
    let file = d.join("me.jsonl");
    // The "person" presses the key of info-gain's move after every change,
    // and a key off the board once (ignored).
    let keys = Rc::new(RefCell::new(VecDeque::from([Key::Help])));
    let mut expert = InfoGain::default();
    let mut input = Watched(keys.clone());
    let r = human::session(&cfg, &mut input, 4, Some(&file), |env, _| {
        if hypodagger::Env::outcome(env).is_none() {
            let s = hypodagger::Env::state(env);
            let to = expert.choose(s);
            let d = (to.row as isize - s.current().row as isize, to.col as isize - s.current().col as isize);
            keys.borrow_mut().push_back(Key::Move(DIRECTIONS.iter().position(|&x| x == d).unwrap()));
        }
    })
    .unwrap();
    assert_eq!(r.finished, 4);
    let text = std::fs::read_to_string(&file).unwrap();
    let lines: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.iter().filter(|l| l["type"] == "header").count(), 4);
    assert_eq!(lines.iter().filter(|l| l["type"] == "outcome").count(), 4);
    let actions = lines.iter().filter(|l| l["type"] == "action").count();

    // The table trains on the recording: 4 episodes, one MC sample per
    // recorded action, B8's 8-neighbourhood samples (fewer at the edges).
    let cfg_path = d.join("c.toml");
    std::fs::write(&cfg_path, format!("{BOARD}[demos]\nfile = \"me.jsonl\"\n")).unwrap();
    let out = d.join("out");
    let code = hypodagger_runs::run([
        "hypodagger",
        "table",
        "--quiet",
        "--config",
        cfg_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let demos = &v["demonstrations"];
    assert!(demos["expert"].as_str().unwrap().starts_with("recorded (4 episodes from me.jsonl"), "{demos}");
    assert_eq!(demos["episodes"], 4);
    assert_eq!(demos["states"], actions);
    assert_eq!(demos["samples"]["MC"], actions);
    let b8 = demos["samples"]["B8"].as_u64().unwrap() as usize;
    assert!(b8 >= 3 * actions && b8 <= 8 * actions, "B8 samples {b8} for {actions} states");
    let fits: Vec<&str> =
        v["fits"].as_array().unwrap().iter().map(|f| f["agent"].as_str().unwrap()).collect();
    assert_eq!(fits, ["MC", "BE", "B8"]);

    // A recording from another board is refused, naming both boards.
    let other = format!(
        "{}[demos]\nfile = \"me.jsonl\"\n",
        BOARD.replace("rows = 8\ncols = 8", "rows = 9\ncols = 9")
    );
    std::fs::write(&cfg_path, other).unwrap();
    let never = d.join("never");
    let code = hypodagger_runs::run([
        "hypodagger",
        "table",
        "--quiet",
        "--config",
        cfg_path.to_str().unwrap(),
        "--out",
        never.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(!never.exists());
    let e = RunConfig::load(&cfg_path).unwrap_err().0;
    assert!(e.contains("recorded on a 8 x 8 board") && e.contains("9 x 9"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}
