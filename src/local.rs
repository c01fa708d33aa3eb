//! Local action selection: how an environment offers its actions, and the
//! features of each, to the paper's decoders.
//!
//! The decoders (MC, BE, B8 in `hypodagger-policies`) are written once against
//! this trait; an environment implements it to get all three.
//!
//! * **MC** reads [`LocalActionSpace::state_features`] (the template at the
//!   agent's location) and picks one of [`LocalActionSpace::n_classes`]
//!   classes, each mapped to an action by [`LocalActionSpace::class_action`].
//! * **BE** and **B8** score candidate actions by their own features
//!   ([`LocalActionSpace::candidates`]) over the whole world
//!   ([`Scope::Global`]) or near the agent ([`Scope::Local`]).

/// Which candidates a binary decoder considers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// Near the agent (minesweeper: the 8 neighbours).
    Local,
    /// Anywhere (minesweeper: every unopened cell).
    Global,
}

/// An environment's actions and their local features, for a state `S`.
pub trait LocalActionSpace<S> {
    type Action: Copy + Eq + std::fmt::Debug;

    /// Number of classes of the multiclass decoder.
    fn n_classes(&self) -> usize;
    /// Length of [`Self::state_features`].
    fn state_dim(&self) -> usize;
    /// Length of one candidate's features.
    fn candidate_dim(&self) -> usize;

    /// The action of class `k` in `s`, or `None` where it is illegal.
    fn class_action(&self, s: &S, k: usize) -> Option<Self::Action>;
    /// The class of action `a` in `s`, if it is one of the class actions.
    fn action_class(&self, s: &S, a: Self::Action) -> Option<usize>;
    /// Features of `s` at the agent's location, appended to `out`.
    fn state_features(&self, s: &S, out: &mut Vec<f64>);
    /// The legal candidate actions in `scope`, with their features appended
    /// row-major to `feats` (`candidate_dim` values per action).
    fn candidates(&self, s: &S, scope: Scope, actions: &mut Vec<Self::Action>, feats: &mut Vec<f64>);
}
