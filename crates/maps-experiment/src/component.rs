//! The agent's side of component transfer (spec §6): the [`Transferable`] part of an agent
//! that loads and freezes [`Component`]s, and what a load did ([`LoadReport`]). The
//! components themselves — their names, parsing, what each reads — are config values
//! (`maps_config::Component`); which parameters make up each is the agent's business
//! (maps-agent's component table).

use std::path::Path;

use maps_config::Component;
use maps_error::DynError;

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

/// An agent held by a box (the binary's `Box<Dreamer>`) transfers as the agent.
impl<T: Transferable + ?Sized> Transferable for Box<T> {
    fn take_components(
        &mut self,
        dir: &Path,
        components: &[Component],
    ) -> Result<LoadReport, DynError> {
        (**self).take_components(dir, components)
    }

    fn freeze_components(&mut self, components: &[Component]) {
        (**self).freeze_components(components)
    }
}

/// An agent lent for the preparation (a test that looks at it afterwards) transfers as the
/// agent.
impl<T: Transferable + ?Sized> Transferable for &mut T {
    fn take_components(
        &mut self,
        dir: &Path,
        components: &[Component],
    ) -> Result<LoadReport, DynError> {
        (**self).take_components(dir, components)
    }

    fn freeze_components(&mut self, components: &[Component]) {
        (**self).freeze_components(components)
    }
}
