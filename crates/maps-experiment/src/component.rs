//! The components of an agent that a fine-tuning run can take from a source run (spec §6):
//! their names as configs, flags, `transfer.json` and reports write them, which of them read
//! the task's observations or actions, and the [`Transferable`] side of an agent that loads
//! and freezes them. Which parameters make up each component is the agent's business
//! (maps-agent's component table).

use std::path::Path;

use maps_error::{Diagnostic, DynError, ExitClass};

/// The components of spec §6.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Component {
    /// Ŝ: the encoder and the posterior layers.
    Representation,
    /// P̂: the transition (the prior's input layer, GRU and output layers).
    Transition,
    /// R̂: the reward head.
    Reward,
    Decoder,
    Discount,
    Actor,
    /// The critic and its slow copy.
    Critic,
    /// Ŝ + P̂ + R̂ + decoder + discount head (the thesis code's "load wm").
    WorldModel,
}

impl Component {
    /// Every component once, the world model's parts first.
    pub const ALL: [Component; 7] = [
        Component::Representation,
        Component::Transition,
        Component::Reward,
        Component::Decoder,
        Component::Discount,
        Component::Actor,
        Component::Critic,
    ];

    /// The world model's five parts, as [`Component::parse_list`] expands `world-model`.
    pub const WORLD_MODEL: [Component; 5] = [
        Component::Representation,
        Component::Transition,
        Component::Reward,
        Component::Decoder,
        Component::Discount,
    ];

    /// The short name used in configs, `transfer.json` and reports (`S`, `P`, `R`, …).
    pub fn label(self) -> &'static str {
        match self {
            Component::Representation => "S",
            Component::Transition => "P",
            Component::Reward => "R",
            Component::Decoder => "decoder",
            Component::Discount => "discount",
            Component::Actor => "actor",
            Component::Critic => "critic",
            Component::WorldModel => "world-model",
        }
    }

    /// Whether the component's parameters depend on the observation's shape (the encoder's
    /// input layer, the decoder's output layer).
    pub fn reads_observations(self) -> bool {
        matches!(
            self,
            Component::Representation | Component::Decoder | Component::WorldModel
        )
    }

    /// Whether the component's parameters depend on the number of actions (the transition's
    /// input takes the previous action, the actor's output is one logit per action).
    pub fn reads_actions(self) -> bool {
        matches!(
            self,
            Component::Transition | Component::Actor | Component::WorldModel
        )
    }

    /// Parses a list of components as the command line and configs write them: items
    /// separated by `,` or `+`, each a component name, `all` (every component) or `none`.
    /// Duplicates are dropped; `world-model` expands to its five parts so that lists compare
    /// by what they load. The list comes back in the order of [`Component::ALL`].
    pub fn parse_list<S: AsRef<str>>(items: &[S]) -> Result<Vec<Component>, UnknownComponent> {
        let mut out: Vec<Component> = Vec::new();
        for name in items
            .iter()
            .flat_map(|i| i.as_ref().split([',', '+']))
            .map(str::trim)
            .filter(|n| !n.is_empty())
        {
            let add: Vec<Component> = match name.to_ascii_lowercase().as_str() {
                "none" => vec![],
                "all" => Component::ALL.to_vec(),
                _ => match Component::parse(name) {
                    Some(Component::WorldModel) => Component::WORLD_MODEL.to_vec(),
                    Some(c) => vec![c],
                    None => {
                        return Err(UnknownComponent {
                            name: name.to_string(),
                        })
                    }
                },
            };
            for c in add {
                if !out.contains(&c) {
                    out.push(c);
                }
            }
        }
        out.sort_by_key(|c| Component::ALL.iter().position(|a| a == c));
        Ok(out)
    }

    /// Parses the names used in configs and on the command line (`representation` or `S`, …).
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name.to_ascii_lowercase().as_str() {
            "representation" | "s" => Component::Representation,
            "transition" | "p" => Component::Transition,
            "reward" | "r" => Component::Reward,
            "decoder" => Component::Decoder,
            "discount" => Component::Discount,
            "actor" => Component::Actor,
            "critic" => Component::Critic,
            "world_model" | "world-model" | "wm" => Component::WorldModel,
            _ => return None,
        })
    }
}

/// The labels of `components`, in order (`["S", "P"]`).
pub fn labels(components: &[Component]) -> Vec<&'static str> {
    components.iter().map(|c| c.label()).collect()
}

/// `components` as one word for messages: `S+P`, or `none`.
pub fn describe(components: &[Component]) -> String {
    if components.is_empty() {
        "none".into()
    } else {
        labels(components).join("+")
    }
}

/// A component name that is not one (in `--components`, `--freeze` or a config's
/// `finetune.components` / `finetune.freeze`): the user's to fix (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("unknown component `{name}`")]
pub struct UnknownComponent {
    pub name: String,
}

impl Diagnostic for UnknownComponent {
    fn hint(&self) -> Option<String> {
        Some(
            "components are S (representation), P (transition), R (reward), decoder, discount, \
             actor, critic, world-model (S+P+R+decoder+discount), all, none; join them with `+` \
             or `,`, e.g. S+P+R"
                .into(),
        )
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Usage
    }
}

/// What [`Transferable::take_components`] did, by parameter name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LoadReport {
    /// Parameters taken from the source checkpoint.
    pub loaded: Vec<String>,
    /// Parameters left at their fresh initialisation.
    pub fresh: Vec<String>,
}

/// An agent whose parameters divide into [`Component`]s, so that a fine-tuning run can start
/// it from some of a source run's and keep some fixed. Like [`crate::Agent`], it fails with
/// the agent's own typed error behind [`DynError`].
pub trait Transferable {
    /// Loads the parameters of `components` from the checkpoint that [`crate::Agent::save`]
    /// wrote into `dir`, into this fresh agent; every other parameter, the optimizers'
    /// moments and the counters stay fresh. With no components nothing is read and every
    /// parameter is fresh. Fails, before anything is changed, when a parameter is missing or
    /// has another shape in the source.
    fn take_components(
        &mut self,
        dir: &Path,
        components: &[Component],
    ) -> Result<LoadReport, DynError>;

    /// Stops training the parameters of `components`: no gradient, no optimizer state. Done
    /// before any checkpoint of the run is loaded, whose optimizers then have no moments for
    /// them.
    fn freeze_components(&mut self, components: &[Component]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_parse_in_table_order_with_world_model_expanded() {
        let parsed = Component::parse_list(&["P+S", "r,S"]).unwrap();
        assert_eq!(labels(&parsed), ["S", "P", "R"]);
        let wm = Component::parse_list(&["world-model", "actor"]).unwrap();
        assert_eq!(labels(&wm), ["S", "P", "R", "decoder", "discount", "actor"]);
        assert_eq!(Component::parse_list(&["all"]).unwrap(), Component::ALL);
        assert!(Component::parse_list(&["none"]).unwrap().is_empty());
        assert_eq!(describe(&[]), "none");
        assert_eq!(describe(&parsed), "S+P+R");
    }

    #[test]
    fn an_unknown_name_is_a_usage_error_listing_the_components() {
        let e = Component::parse_list(&["S+Q"]).unwrap_err();
        assert_eq!(e.to_string(), "unknown component `Q`");
        assert_eq!(e.exit_class(), ExitClass::Usage);
        assert!(e
            .hint()
            .unwrap()
            .starts_with("components are S (representation)"));
    }
}
