//! `qipp fly`: one drone's mission flown on a companion computer that talks MAVLink to
//! the autopilot (PX4 offboard, ArduPilot GUIDED).
//!
//! One concept a module:
//! * [`mission_file`]: the mission file (TOML) and its checks;
//! * [`placement`]: where the workspace lies in the autopilot's local NED frame;
//! * [`pilot`]: the flight's state machine (waiting, going to a cell, imaging, planning,
//!   holding, done or gave up), free of MAVLink and clocks, tested alone;
//! * [`camera`]: where images come from (the dataset, or files an external process drops);
//! * [`radio`]: teammates' signed frames over UDP;
//! * [`transport`]: UDP, TCP and serial links, a dropped stream reopened;
//! * [`link`]: the thin MAVLink 1/2 adapter (HEARTBEAT, LOCAL_POSITION_NED in;
//!   HEARTBEAT, SET_POSITION_TARGET_LOCAL_NED out; garbage counted);
//! * [`journal`]: every frame held, synced to disk as it comes (nothing measured lost);
//! * [`flight`]: the loop that ties them to the core drone.

pub mod camera;
pub mod flight;
pub mod journal;
pub mod link;
pub mod mission_file;
pub mod pilot;
pub mod placement;
pub mod radio;
pub mod transport;
