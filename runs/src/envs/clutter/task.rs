//! The clutter tasks: the DAgger loop's ([`ClutterTask`]) and the table's
//! ([`ClutterTable`]).

use super::config::{ClutterRunConfig, AGENTS};
use super::dagger::ClutterSection;
use crate::engine::dagger::{DaggerConfig, LearnerEntry, Plugged};
use hypodagger::dagger::Protocol;
use hypodagger::seed::derive;
use hypodagger::task::{DynDecode, Player, TableLayout, TableProtocol, TableTask, TrialKey};
use hypodagger::task::{Protocols, Task};
use hypodagger::{EnvError, Expert};
use hypodagger_envs::clutter::actions::ClutterActions;
use hypodagger_envs::clutter::lookahead::HeapModel;
use hypodagger_envs::clutter::Clutter;
use hypodagger_experts::clutter as experts;
use hypodagger_policies::{DecoderKind, Decoding};

/// A clutter scene: (placement seed, layout seed).
pub type Scene = (u64, u64);

/// Clutter scenes as a protocol.
pub struct ClutterProtocol(pub Vec<Scene>);

impl Protocol<Clutter> for ClutterProtocol {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn start(&self, env: &mut Clutter, i: usize) {
        let (p, l) = self.0[i];
        env.try_reset_with(p, l).expect("protocol scenes are checked when the protocol is made");
    }
}

/// The clutter task of a DAgger config: its generic part and its `[clutter]`.
pub struct ClutterTask<'a> {
    pub cfg: &'a DaggerConfig,
    pub sec: ClutterSection,
}

impl<'a> ClutterTask<'a> {
    /// The task of a config the registry loaded (its section checked then).
    pub fn new(cfg: &'a DaggerConfig) -> ClutterTask<'a> {
        ClutterTask { cfg, sec: ClutterSection::of(cfg) }
    }
}

impl Task for ClutterTask<'_> {
    type E = Clutter;
    type Space = ClutterActions;
    fn make_env(&self) -> Result<Clutter, EnvError> {
        Clutter::new(self.sec.env.clone())
    }
    fn make_expert(&self, env: &Clutter, _seed: u64) -> Box<dyn Expert<Clutter> + Send> {
        hypodagger_experts::clutter::by_name(&self.cfg.expert, env).expect("validated expert")
    }
    fn protocols(&self, env: &mut Clutter) -> Result<Protocols<Clutter>, EnvError> {
        let (test, validation) = self.pairs();
        for &(p, l) in test.iter().chain(&validation) {
            env.try_reset_with(p, l)?;
        }
        Ok((Box::new(ClutterProtocol(test)), Box::new(ClutterProtocol(validation))))
    }
}

impl ClutterTask<'_> {
    /// The (placement, layout) seed pairs of the test and validation
    /// protocols. Training and roll-in scenes are `reset(s)`, the pair
    /// (s, s); protocol pairs have distinct seeds from their own streams, so
    /// the splits are disjoint scenes (`runs/tests/it/splits.rs` checks the pairs).
    pub fn pairs(&self) -> (Vec<Scene>, Vec<Scene>) {
        let c = self.cfg;
        (
            scenes(c.seed, "eval", c.protocol.poses, c.protocol.starts),
            scenes(c.seed, "validation", c.validation.poses, c.validation.starts),
        )
    }
}

/// `placements` x `layouts` scenes from the streams `<stream>-placement`
/// and `<stream>-layout` of `seed`, placement-major.
pub fn scenes(seed: u64, stream: &str, placements: usize, layouts: usize) -> Vec<Scene> {
    let mut v = Vec::with_capacity(placements * layouts);
    for i in 0..placements {
        for j in 0..layouts {
            v.push((
                derive(seed, &format!("{stream}-placement"), i as u64),
                derive(seed, &format!("{stream}-layout"), j as u64),
            ));
        }
    }
    v
}

/// The clutter task of a table config.
pub struct ClutterTable<'a>(pub &'a ClutterRunConfig);

impl TableTask for ClutterTable<'_> {
    type E = Clutter;
    fn seed(&self) -> u64 {
        self.0.seed
    }
    /// Training scenes are `(s, s)`; test scenes have distinct seeds from
    /// their own streams, so the two never meet.
    fn make_env(&self) -> Result<Clutter, EnvError> {
        Clutter::new(self.0.clutter.clone())
    }
    fn demonstrator(&self, env: &Clutter) -> (String, Box<dyn Expert<Clutter> + Send>) {
        let name = &self.0.demos.expert;
        (name.clone(), experts::by_name(name, env).expect("validated expert"))
    }
    fn demo_episodes(&self) -> usize {
        self.0.demos.episodes
    }
    fn start_demo(&self, env: &mut Clutter, i: usize) -> Result<u64, EnvError> {
        let seed = derive(self.0.seed, "train", i as u64);
        env.try_reset_with(seed, seed)?;
        Ok(seed)
    }
    fn decoders(&self) -> Vec<(String, DynDecode<Clutter>)> {
        [DecoderKind::Be, DecoderKind::B8, DecoderKind::Mc]
            .into_iter()
            .map(|k| {
                let d: DynDecode<Clutter> = Box::new(self.decoding(k));
                (k.as_str().to_string(), d)
            })
            .collect()
    }
    fn rows(&self) -> (Vec<String>, Vec<String>) {
        (self.0.table.agents.clone(), self.0.table.experts.clone())
    }
    fn player(&self, env: &Clutter, name: &str) -> Option<Player<Clutter>> {
        let c = self.0;
        if let Some(p) = crate::engine::entry::svm_player(name, &c.svm, c.seed) {
            return Some(p);
        }
        let expert = if name == "HP" { "heuristic" } else { name };
        experts::by_name(expert, env).map(Player::Expert)
    }
    fn agent_names(&self) -> Vec<String> {
        AGENTS.iter().chain(&experts::EXPERT_NAMES).map(|s| s.to_string()).collect()
    }
    fn action_set(&self, name: &str) -> &'static str {
        if name == "B8" {
            "local"
        } else {
            "global"
        }
    }
    fn test_protocol(&self, env: &mut Clutter) -> Result<TableProtocol<Clutter>, EnvError> {
        let p = &self.0.protocol;
        let scenes = scenes(self.0.seed, "eval", p.placements, p.layouts);
        let mut keys = Vec::with_capacity(scenes.len());
        for (i, &(ps, ls)) in scenes.iter().enumerate() {
            // Every scene is drawn once here, so a setting no layout can be
            // drawn for fails before any agent plays.
            env.try_reset_with(ps, ls)?;
            keys.push(TrialKey {
                column: i / p.layouts,
                row: i % p.layouts,
                detail: serde_json::json!({ "placement_seed": ps, "layout_seed": ls })
                    .as_object()
                    .expect("an object")
                    .clone(),
            });
        }
        let layout = TableLayout {
            env: "object search in clutter".into(),
            column_name: "placement".into(),
            row_name: "layout".into(),
            columns: (1..=p.placements).map(|i| format!("Placement {i}")).collect(),
        };
        Ok(TableProtocol { protocol: Box::new(ClutterProtocol(scenes)), trials: keys, layout })
    }
}

impl ClutterTable<'_> {
    /// The decoding of a learned agent of kind `kind`.
    pub fn decoding(&self, kind: DecoderKind) -> Decoding<ClutterActions> {
        let mut d = crate::engine::entry::paper_decoding(
            ClutterActions::new(
                self.0.features.clone(),
                HeapModel::new(&self.0.clutter).expect("the config was validated"),
            ),
            kind,
            self.0.demos.be_negatives,
            true,
        );
        if kind != DecoderKind::Mc {
            d.decoder.graded = self.0.demos.graded;
        }
        d
    }
}

impl Plugged<ClutterActions> {
    /// The clutter learner of config entry `l`.
    pub fn from_clutter_entry(
        cfg: &DaggerConfig,
        l: &LearnerEntry,
    ) -> anyhow::Result<Plugged<ClutterActions>> {
        let section = ClutterSection::of(cfg);
        let model = HeapModel::new(&section.env).map_err(|e| anyhow::anyhow!(e))?;
        Ok(Plugged {
            name: l.name.clone(),
            decoder: l.decoder_kind()?,
            model_type: l.model.type_name().into(),
            learner: l.model.build(&hypodagger::features::TemplateFeaturizer::default())?,
            space: ClutterActions::new(section.features, model),
            query: l.query.clone(),
        })
    }
}

impl crate::engine::entry::TableRun for ClutterRunConfig {
    fn name(&self) -> &str {
        &self.name
    }
    fn size(&self) -> (usize, usize) {
        (self.table.agents.len() + self.table.experts.len(), self.protocol.placements * self.protocol.layouts)
    }
    fn to_toml(&self) -> String {
        toml::to_string(self).expect("configs serialise")
    }
    fn run(
        &self,
        progress: &crate::engine::progress::Progress,
    ) -> anyhow::Result<crate::engine::table::TableResult> {
        crate::engine::table::run(&ClutterTable(self), &self.name, progress)
    }
}
