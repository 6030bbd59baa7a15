//! Reference missions (in progress).
use crate::dataset::Field;
use crate::mission::{MissionConfig, MissionError, MissionResult};
use qipp_core::geometry::Workspace;

/// Runs a mission with the exact reference models.
pub fn run_reference_mission(
    _f: &Field,
    _ws: &Workspace,
    _c: &MissionConfig,
) -> Result<MissionResult, MissionError> {
    Err(MissionError::Config(
        "the exact reference is not built yet".into(),
    ))
}
