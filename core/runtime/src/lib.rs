#![doc = include_str!("../README.md")]

pub mod bus;
pub mod check;
pub mod discovery;
pub mod distributed;
pub mod error;
#[expect(
    unsafe_code,
    reason = "loading plugin libraries and the ABI callbacks; every block has a SAFETY line"
)]
mod ffi;
pub mod graph;
mod instance_config;
pub mod live_view;
pub mod net;
pub mod paths;
pub mod plan_spec;
mod plugin_log;
mod prepare;
pub mod report;
mod run;
pub mod safety;
pub mod security;
mod supervision;
mod supervisor_node;
pub mod workspace;

pub use check::{Checked, GripperGuard, Guard, check, supervisor_key};
pub use discovery::{
    discover, find_plugin, is_plugin_file_name, near_misses, not_found_message, plugin_file_name,
    plugin_search_path, shared_libraries,
};
pub use error::{Error, LoadError, Problem, Problems, Result};
pub use ffi::{PluginInfo, PluginInstance, PluginLibrary, PortInfo};
pub use graph::Graph;
pub use prepare::{Prepared, create_problem_at, prepare, prepare_node};
pub use report::{InstanceFault, Progress, RefusedWrites, RunOptions, RunReport, SafetySummary};
pub use run::Session;
pub use workspace::{ClockMode, Location, Workspace};
