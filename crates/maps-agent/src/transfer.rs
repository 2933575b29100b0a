//! DreamerV2 as a fine-tuning target: [`Transferable`] for [`Dreamer`], through the component
//! table ([`crate::checkpoint::ComponentPrefixes`]).

use std::path::Path;

use maps_config::Component;
use maps_error::DynError;
use maps_experiment::{LoadReport, Transferable};

use crate::agent::Dreamer;
use crate::checkpoint::prefixes_of;

impl Transferable for Dreamer {
    fn take_components(
        &mut self,
        dir: &Path,
        components: &[Component],
    ) -> Result<LoadReport, DynError> {
        let prefixes = prefixes_of(components);
        if prefixes.is_empty() {
            // `none`: every tensor stays fresh (the scratch arm of an ablation).
            let mut fresh: Vec<String> = self.vs.variables().into_keys().collect();
            fresh.sort();
            return Ok(LoadReport {
                loaded: vec![],
                fresh,
            });
        }
        self.load_components(dir, &prefixes).map_err(DynError::new)
    }

    fn freeze_components(&mut self, components: &[Component]) {
        self.freeze(&prefixes_of(components));
    }
}
