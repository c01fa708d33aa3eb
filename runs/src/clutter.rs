//! The clutter jobs: `table --env clutter`, `episode --env clutter` and
//! `render --env clutter`.

use crate::config::{from_toml, ConfigError};
use crate::progress::Progress;
use crate::table::{self, FitInfo, Header, TableResult, Trial};
use crate::UsageError;
use hypodagger::policy::query;
use hypodagger::rollout::run_episode;
use hypodagger::seed::derive;
use hypodagger::{Dataset, Decision, Env, Expert, HypothesisSet, Outcome};
use hypodagger_envs::clutter::actions::{ClutterActions, ClutterFeatures};
use hypodagger_envs::clutter::{Clutter, ClutterAction, ClutterConfig};
use hypodagger_experts::clutter as experts;
use hypodagger_policies::{Decoder, DecoderKind, Decoding, SvmConfig, SvmLearner, SvmModel};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use serde_json::json;

pub const DEFAULT_TOML: &str = include_str!("../configs/clutter.toml");

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemosConfig {
    pub expert: String,
    pub episodes: usize,
    pub be_negatives: usize,
}

impl Default for DemosConfig {
    fn default() -> Self {
        DemosConfig { expert: "oracle".into(), episodes: 40, be_negatives: 0 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolConfig {
    pub placements: usize,
    pub layouts: usize,
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        ProtocolConfig { placements: 10, layouts: 10 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableConfig {
    pub agents: Vec<String>,
    pub experts: Vec<String>,
}

impl Default for TableConfig {
    fn default() -> Self {
        TableConfig {
            agents: vec!["BE".into(), "B8".into(), "HP".into()],
            experts: vec!["oracle".into(), "info-gain".into()],
        }
    }
}

/// A clutter run config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterRunConfig {
    pub name: String,
    pub seed: u64,
    /// An object database replacing the embedded one (TOML, as
    /// `envs/assets/objects.toml`), relative to the config file.
    pub objects_file: Option<String>,
    pub clutter: ClutterConfig,
    pub features: ClutterFeatures,
    pub demos: DemosConfig,
    pub svm: SvmConfig,
    pub protocol: ProtocolConfig,
    pub table: TableConfig,
}

impl Default for ClutterRunConfig {
    fn default() -> Self {
        ClutterRunConfig {
            name: "clutter".into(),
            seed: 2015,
            objects_file: None,
            clutter: ClutterConfig::default(),
            features: ClutterFeatures::default(),
            demos: DemosConfig::default(),
            svm: SvmConfig { c: 1.0, gamma: 0.5, ..Default::default() },
            protocol: ProtocolConfig::default(),
            table: TableConfig::default(),
        }
    }
}

/// Agent names of the clutter table.
pub const AGENTS: [&str; 4] = ["BE", "B8", "MC", "HP"];

impl ClutterRunConfig {
    pub fn default_config() -> ClutterRunConfig {
        ClutterRunConfig::parse(DEFAULT_TOML, "the embedded clutter config")
            .expect("the embedded clutter config is valid")
    }

    pub fn parse(text: &str, origin: &str) -> Result<ClutterRunConfig, ConfigError> {
        Self::parse_in(text, origin, std::path::Path::new("."))
    }

    /// Parse, reading `objects_file` relative to `dir`.
    pub fn parse_in(
        text: &str,
        origin: &str,
        dir: &std::path::Path,
    ) -> Result<ClutterRunConfig, ConfigError> {
        let mut cfg: ClutterRunConfig = from_toml(text, origin)?;
        if let Some(f) = &cfg.objects_file {
            let p = dir.join(f);
            let db = std::fs::read_to_string(&p)
                .map_err(|e| ConfigError(format!("{origin}: objects_file {}: {e}", p.display())))?;
            cfg.clutter.objects = Some(db);
        }
        cfg.validate().map_err(|m| ConfigError(format!("{origin}: {m}")))?;
        Ok(cfg)
    }

    pub fn load(path: &std::path::Path) -> Result<ClutterRunConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("cannot read config {}: {e}", path.display())))?;
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
        ClutterRunConfig::parse_in(&text, &format!("config {}", path.display()), dir)
    }

    pub fn validate(&self) -> Result<(), String> {
        use hypodagger::check::{self, limits};
        check::file_name("name", &self.name)?;
        self.features.validate_as("features")?;
        self.svm.validate().map_err(|e| e.to_string())?;
        check::count("demos.episodes", self.demos.episodes, 1, limits::EPISODES)?;
        check::count("demos.be_negatives", self.demos.be_negatives, 0, 10_000)?;
        check::product(
            "protocol.placements x protocol.layouts",
            &[self.protocol.placements, self.protocol.layouts],
            limits::EPISODES,
        )?;
        if !experts::EXPERT_NAMES.contains(&self.demos.expert.as_str()) {
            return Err(format!(
                "demos.expert = {:?}: known: {}",
                self.demos.expert,
                experts::EXPERT_NAMES.join(", ")
            ));
        }
        if self.demos.episodes == 0 {
            return Err("demos.episodes = 0: the agents need at least one demonstration".into());
        }
        if self.protocol.placements == 0 || self.protocol.layouts == 0 {
            return Err(format!(
                "protocol.placements x protocol.layouts = {} x {}: needs at least one trial",
                self.protocol.placements, self.protocol.layouts
            ));
        }
        for a in &self.table.agents {
            if !AGENTS.contains(&a.as_str()) {
                return Err(format!("table.agents contains {a:?}: known: {}", AGENTS.join(", ")));
            }
        }
        for e in &self.table.experts {
            if !experts::EXPERT_NAMES.contains(&e.as_str()) {
                return Err(format!(
                    "table.experts contains {e:?}: known: {}",
                    experts::EXPERT_NAMES.join(", ")
                ));
            }
        }
        if self.table.agents.is_empty() && self.table.experts.is_empty() {
            return Err("table.agents and table.experts are both empty: nothing to evaluate".into());
        }
        // Last: builds the env and draws its first scene.
        Clutter::new(self.clutter.clone()).map_err(|e| e.to_string())?;
        Ok(())
    }

    pub fn env(&self) -> Clutter {
        Clutter::new(self.clutter.clone()).expect("validated config")
    }

    fn decoding(&self, kind: DecoderKind) -> Decoding<ClutterActions> {
        Decoding {
            space: ClutterActions::new(self.features.clone()),
            decoder: Decoder {
                kind,
                extra_negatives: if kind == DecoderKind::Be { self.demos.be_negatives } else { 0 },
            },
        }
    }
}

/// A clutter agent.
pub enum Agent {
    Learned { name: String, decoding: Decoding<ClutterActions>, model: SvmModel },
    Expert { name: String, expert: Box<dyn Expert<Clutter> + Send> },
}

impl Agent {
    pub fn name(&self) -> String {
        match self {
            Agent::Learned { name, .. } | Agent::Expert { name, .. } => name.clone(),
        }
    }
    pub fn action_set(&self) -> &'static str {
        match self {
            Agent::Learned { decoding, .. } if decoding.decoder.kind == DecoderKind::B8 => "local",
            _ => "global",
        }
    }
    pub fn act(&mut self, env: &Clutter) -> Decision<ClutterAction> {
        match self {
            Agent::Learned { decoding, model, .. } => {
                hypodagger::dagger::Decode::decide(decoding, model, env.state())
            }
            Agent::Expert { expert, .. } => query(expert.as_mut(), env),
        }
    }
}

/// Demonstration datasets per decoder kind.
pub fn demonstrations(
    cfg: &ClutterRunConfig,
    env: &mut Clutter,
) -> anyhow::Result<Vec<(DecoderKind, Dataset)>> {
    let kinds = [DecoderKind::Be, DecoderKind::B8, DecoderKind::Mc];
    let decs: Vec<Decoding<ClutterActions>> = kinds.iter().map(|&k| cfg.decoding(k)).collect();
    let mut sets: Vec<Dataset> = decs.iter().map(hypodagger::dagger::Decode::empty_dataset).collect();
    let mut expert = experts::by_name(&cfg.demos.expert, env).expect("validated");
    for i in 0..cfg.demos.episodes {
        let seed = derive(cfg.seed, "train", i as u64);
        env.try_reset_with(seed, seed)?;
        let mut rng = StdRng::seed_from_u64(derive(cfg.seed, "be-negatives", i as u64));
        run_episode(
            env,
            |e| {
                let d = query(expert.as_mut(), e);
                if let Decision::Act(a) = d {
                    for (dec, set) in decs.iter().zip(sets.iter_mut()) {
                        hypodagger::dagger::Decode::add_samples(dec, e.state(), a, &mut rng, set);
                    }
                }
                d
            },
            |_, _, _| {},
        )?;
    }
    Ok(kinds.into_iter().zip(sets).collect())
}

/// Build any clutter agent by name (training learned ones on `demos`).
fn agent(
    cfg: &ClutterRunConfig,
    env: &Clutter,
    name: &str,
    demos: &[(DecoderKind, Dataset)],
    fits: &mut Vec<FitInfo>,
    models: &mut Vec<(DecoderKind, SvmModel)>,
) -> anyhow::Result<Agent> {
    if let Some(kind) = DecoderKind::parse(name) {
        let data = &demos.iter().find(|(k, _)| *k == kind).expect("every kind").1;
        let t = std::time::Instant::now();
        let model = SvmLearner::new(cfg.svm.clone()).fit_svm(data, derive(cfg.seed, "fit", kind as u64))?;
        fits.push(FitInfo::new(name, &model, data.len(), t.elapsed().as_secs_f64()));
        models.push((kind, model.clone()));
        return Ok(Agent::Learned { name: name.into(), decoding: cfg.decoding(kind), model });
    }
    let ex = if name == "HP" { "heuristic" } else { name };
    let expert = experts::by_name(ex, env).ok_or_else(|| {
        UsageError(format!(
            "--agent {name:?} is not a clutter agent; known: BE, B8, MC, HP, oracle, info-gain, heuristic"
        ))
    })?;
    Ok(Agent::Expert { name: name.into(), expert })
}

/// Any clutter agent by name, trained on the config's demonstrations if learned.
pub fn agent_by_name(cfg: &ClutterRunConfig, env: &mut Clutter, name: &str) -> anyhow::Result<Agent> {
    let demos = if DecoderKind::parse(name).is_some() { demonstrations(cfg, env)? } else { Vec::new() };
    agent(cfg, env, name, &demos, &mut Vec::new(), &mut Vec::new())
}

/// The protocol's scene seeds: placements x layouts.
pub fn protocol(cfg: &ClutterRunConfig) -> Vec<(usize, usize, u64, u64)> {
    let mut v = Vec::new();
    for p in 0..cfg.protocol.placements {
        for l in 0..cfg.protocol.layouts {
            v.push((
                p,
                l,
                derive(cfg.seed, "eval-placement", p as u64),
                derive(cfg.seed, "eval-layout", l as u64),
            ));
        }
    }
    v
}

/// The clutter table.
pub fn run_table(cfg: &ClutterRunConfig, progress: &Progress) -> anyhow::Result<TableResult> {
    let mut env = cfg.env();
    let learned = cfg.table.agents.iter().any(|a| DecoderKind::parse(a).is_some());
    let demos = if learned {
        progress.line(&format!("demonstrations: {} {} episodes", cfg.demos.episodes, cfg.demos.expert));
        demonstrations(cfg, &mut env)?
    } else {
        Vec::new()
    };
    let (mut fits, mut models) = (Vec::new(), Vec::new());
    let mut agents: Vec<(Agent, &'static str)> = Vec::new();
    for a in &cfg.table.agents {
        agents.push((agent(cfg, &env, a, &demos, &mut fits, &mut models)?, "agent"));
    }
    for e in &cfg.table.experts {
        agents.push((agent(cfg, &env, e, &demos, &mut fits, &mut models)?, "expert"));
    }
    let specs = protocol(cfg);
    let bar = progress.bar((specs.len() * agents.len()) as u64, "clutter protocol");
    let mut trials = Vec::new();
    for (agent, _) in agents.iter_mut() {
        for &(p, l, ps, ls) in &specs {
            env.try_reset_with(ps, ls)?;
            let r = run_episode(&mut env, |e| agent.act(e), |_, _, _| {})?;
            trials.push(Trial {
                agent: agent.name(),
                pose_index: p,
                start_index: l,
                detail: json!({ "placement_seed": ps, "layout_seed": ls })
                    .as_object()
                    .expect("object")
                    .clone(),
                success: r.outcome.is_success(),
                actions: r.actions,
                failure_reason: match r.outcome {
                    Outcome::Success => None,
                    Outcome::Failure(f) => Some(f.as_str().into()),
                },
            });
            bar.inc();
        }
    }
    bar.finish();
    let roles: Vec<(String, &'static str, &'static str)> =
        agents.iter().map(|(a, r)| (a.name(), *r, a.action_set())).collect();
    let demo_info = json!({
        "expert": cfg.demos.expert,
        "episodes": cfg.demos.episodes,
        "samples": demos.iter().map(|(k, d)| (k.as_str().to_string(), d.len())).collect::<std::collections::BTreeMap<_, _>>(),
    });
    Ok(table::assemble(
        Header {
            name: cfg.name.clone(),
            seed: cfg.seed,
            env: "object search in clutter".into(),
            column_name: "placement".into(),
            row_name: "layout".into(),
            columns: (1..=cfg.protocol.placements).map(|p| format!("Placement {p}")).collect(),
        },
        demo_info,
        fits,
        &roles,
        trials,
        models,
    ))
}

/// One clutter episode as JSON lines.
pub fn trace(cfg: &ClutterRunConfig, name: &str, seed: u64) -> anyhow::Result<String> {
    let mut env = cfg.env();
    let mut a = agent_by_name(cfg, &mut env, name)?;
    env.try_reset_with(seed, seed)?;
    let mut out = String::new();
    let t = env.truth();
    let target = t.snapshot.objects[t.snapshot.target];
    let header = json!({
        "type": "header", "env": "clutter", "agent": a.name(), "seed": seed,
        "table": cfg.clutter.scene.table,
        "objects": t.snapshot.objects.iter().map(|o| env.db.models[o.model].name.clone()).collect::<Vec<_>>(),
        "target": { "x": target.translation[0], "z": target.translation[2], "yaw": target.yaw() },
        "detections": env.state().percept.detections.len(),
        "hypotheses": env.state().hypotheses.len(),
        "target_visible_points": t.target_pixels,
    });
    out.push_str(&header.to_string());
    out.push('\n');
    let mut acts: Vec<serde_json::Value> = Vec::new();
    let mut after: Vec<serde_json::Value> = Vec::new();
    let r = run_episode(
        &mut env,
        |e| {
            let d = a.act(e);
            if let Decision::Act(act) = d {
                let det = &e.state().percept.detections[act.detection];
                acts.push(json!({
                    "type": "action", "step": acts.len() + 1, "primitive": act.primitive.name(),
                    "arm": if act.arm == 0 { "left" } else { "right" },
                    "detection": act.detection, "object_class": det.class_name, "at": [det.x, det.z],
                    "feasible": e.infeasible(&act).is_none(), "feasible_actions": e.state().feasible.len(),
                }));
            }
            d
        },
        |e, _, _| {
            let t = e.truth();
            after.push(json!({ "moved_object": e.last_executed().and_then(|x| x.object), "hypotheses": e.state().hypotheses.len(),
                               "target_visible_points": t.target_pixels, "recognised": e.state().hypotheses.recognised,
                               "fell": t.fallen }));
        },
    )?;
    for (mut x, y) in acts.into_iter().zip(after) {
        let o = x.as_object_mut().expect("object");
        for (k, v) in y.as_object().expect("object") {
            o.insert(k.clone(), v.clone());
        }
        out.push_str(&x.to_string());
        out.push('\n');
    }
    let mut merged = out;
    let (result, reason) = match r.outcome {
        Outcome::Success => ("success", None),
        Outcome::Failure(f) => ("failure", Some(f.as_str())),
    };
    merged.push_str(
        &json!({ "type": "outcome", "result": result, "reason": reason, "actions": r.actions }).to_string(),
    );
    merged.push('\n');
    Ok(merged)
}
