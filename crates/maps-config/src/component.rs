//! The components of an agent that a fine-tuning run can take from a source run (spec §6), as
//! configs, flags, `transfer.json` and reports name them, and which of them read the task's
//! observations or actions. `[finetune]`'s `components` and `freeze` hold them typed: a list
//! is parsed once, where it is read ([`Component::parse_list`]), and written back as the
//! components' labels. Which parameters make up each component is the agent's business
//! (maps-agent's component table); loading and freezing them is maps-experiment's
//! `Transferable`.

use std::fmt;

use maps_error::{Diagnostic, ExitClass};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The components of spec §6. The world model (`world-model`, the thesis code's "load wm") is
/// no component of its own: a list that names it holds its five parts
/// ([`Component::WORLD_MODEL`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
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
}

impl Component {
    /// Every component once, the world model's parts first: the order of every list.
    pub const ALL: [Component; 7] = [
        Component::Representation,
        Component::Transition,
        Component::Reward,
        Component::Decoder,
        Component::Discount,
        Component::Actor,
        Component::Critic,
    ];

    /// The world model's five parts (Ŝ + P̂ + R̂ + decoder + discount), what `world-model`
    /// names.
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
        }
    }

    /// Whether the component's parameters depend on the observation's shape (the encoder's
    /// input layer, the decoder's output layer).
    pub fn reads_observations(self) -> bool {
        matches!(self, Component::Representation | Component::Decoder)
    }

    /// Whether the component's parameters depend on the number of actions (the transition's
    /// input takes the previous action, the actor's output is one logit per action).
    pub fn reads_actions(self) -> bool {
        matches!(self, Component::Transition | Component::Actor)
    }

    /// Parses a list of components as the command line and configs write them: items
    /// separated by `,` or `+`, each a component's name or label (`representation` or `S`, …),
    /// `world-model` (its five parts), `all` (every component) or `none`, in any case.
    /// Duplicates are dropped, so that lists compare by what they load; the list comes back
    /// in the order of [`Component::ALL`].
    pub fn parse_list<S: AsRef<str>>(items: &[S]) -> Result<Vec<Component>, UnknownComponent> {
        let mut out: Vec<Component> = Vec::new();
        for name in items
            .iter()
            .flat_map(|i| i.as_ref().split([',', '+']))
            .map(str::trim)
            .filter(|n| !n.is_empty())
        {
            let named = Component::named(name).ok_or_else(|| UnknownComponent {
                name: name.to_string(),
            })?;
            out.extend(named);
        }
        out.sort();
        out.dedup();
        Ok(out)
    }

    /// The components one name of a list stands for.
    fn named(name: &str) -> Option<&'static [Component]> {
        Some(match name.to_ascii_lowercase().as_str() {
            "representation" | "s" => &[Component::Representation],
            "transition" | "p" => &[Component::Transition],
            "reward" | "r" => &[Component::Reward],
            "decoder" => &[Component::Decoder],
            "discount" => &[Component::Discount],
            "actor" => &[Component::Actor],
            "critic" => &[Component::Critic],
            "world_model" | "world-model" | "wm" => &Component::WORLD_MODEL,
            "all" => &Component::ALL,
            "none" => &[],
            _ => return None,
        })
    }

    /// The labels of `components`, in order (`["S", "P"]`).
    pub fn labels(components: &[Component]) -> Vec<&'static str> {
        components.iter().map(|c| c.label()).collect()
    }

    /// `components` as one word for messages and run names: `S+P`, or `none`.
    pub fn describe(components: &[Component]) -> String {
        if components.is_empty() {
            "none".into()
        } else {
            Component::labels(components).join("+")
        }
    }
}

impl fmt::Display for Component {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.label())
    }
}

/// A component is written as its label.
impl Serialize for Component {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.label())
    }
}

/// `[finetune]`'s lists as a config writes them (strings, each any item of
/// [`Component::parse_list`]), parsed once as they are read.
pub(crate) fn deserialize_list<'de, D: Deserializer<'de>>(
    d: D,
) -> Result<Vec<Component>, D::Error> {
    let items = Vec::<String>::deserialize(d)?;
    Component::parse_list(&items).map_err(serde::de::Error::custom)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_parse_in_table_order_with_world_model_expanded() {
        let parsed = Component::parse_list(&["P+S", "r,S"]).unwrap();
        assert_eq!(Component::labels(&parsed), ["S", "P", "R"]);
        let wm = Component::parse_list(&["world-model", "actor"]).unwrap();
        assert_eq!(
            Component::labels(&wm),
            ["S", "P", "R", "decoder", "discount", "actor"]
        );
        assert_eq!(Component::parse_list(&["all"]).unwrap(), Component::ALL);
        assert_eq!(
            Component::parse_list(&["WM", "Representation"]).unwrap(),
            Component::WORLD_MODEL
        );
        assert!(Component::parse_list(&["none"]).unwrap().is_empty());
        assert!(Component::parse_list::<&str>(&[]).unwrap().is_empty());
        assert_eq!(Component::describe(&[]), "none");
        assert_eq!(Component::describe(&parsed), "S+P+R");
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

    /// `[finetune]` holds its lists typed: parsed once as the config is read, written back as
    /// labels in table order, and a name that is not a component names its key.
    #[test]
    fn finetune_lists_are_typed_in_the_config() {
        let sets = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let (config, value) = crate::resolve(
            &[],
            &sets(&[
                "finetune.components=[\"wm\", \"actor\"]",
                "finetune.freeze=[\"P+S\"]",
            ]),
        )
        .unwrap();
        assert_eq!(
            config.finetune.components,
            [
                Component::Representation,
                Component::Transition,
                Component::Reward,
                Component::Decoder,
                Component::Discount,
                Component::Actor
            ]
        );
        assert_eq!(
            config.finetune.freeze,
            [Component::Representation, Component::Transition]
        );
        let text = crate::to_toml_string(&config);
        assert!(
            text.contains(
                "components = [\"S\", \"P\", \"R\", \"decoder\", \"discount\", \"actor\"]"
            ),
            "{text}"
        );
        assert!(text.contains("freeze = [\"S\", \"P\"]"), "{text}");
        assert_eq!(
            value["finetune"]["freeze"],
            toml::Value::from(vec!["S", "P"])
        );
        let (back, _) = crate::parse_config_toml(&text, "test").unwrap();
        assert_eq!(back, config);
        let e = crate::resolve(&[], &sets(&["finetune.freeze=[\"Q\"]"])).unwrap_err();
        let message = e.to_string();
        assert!(
            message.starts_with("`finetune.freeze`") && message.contains("unknown component `Q`"),
            "{message}"
        );
        assert_eq!(e.exit_class(), ExitClass::Usage);
    }

    /// Only the encoder's and decoder's layers see observations, only the transition's input
    /// and the actor's output see actions.
    #[test]
    fn what_each_component_reads() {
        let reads = |f: fn(Component) -> bool| -> Vec<&str> {
            Component::ALL
                .into_iter()
                .filter(|c| f(*c))
                .map(Component::label)
                .collect()
        };
        assert_eq!(reads(Component::reads_observations), ["S", "decoder"]);
        assert_eq!(reads(Component::reads_actions), ["P", "actor"]);
    }
}
