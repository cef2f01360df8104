//! How the simulator's and the evaluation's errors classify (feature `cli`: the crates they
//! come from are the command line's, not the bindings').

use super::{Classify, Error, ErrorKind};
use crate::core::hooks::HookError;
use crate::eval::EvalError;
use crate::eval::bench::BenchError;
use crate::sim::nav::{NavError, SimNavError};
use crate::sim::record::RecordError;
use crate::sim::record_rgbd::RgbdRecordError;
use crate::sim::robot::RobotError;
use crate::sim::sensors::SensorError;
use crate::sim::sensors::rgbd::RgbdError;
use crate::sim::trajectory::TrajectoryError;
use crate::sim::world::SceneError;
use crate::sim::world::generate::GenerateError;
use crate::sim::world::procthor::ImportError;

one_kind!(ErrorKind::Input => BenchError);
one_kind!(ErrorKind::Config => GenerateError);

classify!(SceneError {
    SceneError::Io { .. } => ErrorKind::Io,
    _ => ErrorKind::FileFormat,
});

impl Classify for ImportError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::FileFormat
    }
}

classify!(SensorError {
    SensorError::InvalidConfig { .. } => ErrorKind::Config,
    _ => ErrorKind::Input,
});

classify!(RobotError {
    RobotError::InvalidConfig { .. } => ErrorKind::Config,
    _ => ErrorKind::Input,
});

classify!(TrajectoryError {
    TrajectoryError::Config(_) => ErrorKind::Config,
    _ => ErrorKind::Input,
});

classify!(RecordError {
    RecordError::Sensor(e) => e.kind(),
    RecordError::Trajectory(e) => e.kind(),
    RecordError::Recording(e) => e.kind(),
});

classify!(RgbdError {
    RgbdError::Config(e) => e.kind(),
    RgbdError::Scene(e) => e.kind(),
    _ => ErrorKind::Input,
});

classify!(RgbdRecordError {
    RgbdRecordError::Render(e) => e.kind(),
    RgbdRecordError::Trajectory(e) => e.kind(),
    RgbdRecordError::DepthRange { .. } | RgbdRecordError::FramePeriod { .. } => ErrorKind::Config,
    RgbdRecordError::Io { .. } => ErrorKind::Io,
    _ => ErrorKind::Input,
});

classify!(NavError {
    NavError::Sensors(e) => e.kind(),
    NavError::Robot(e) => e.kind(),
    NavError::Servo(e) => e.kind(),
    NavError::Navigator(e) => e.kind(),
} hooks {
    NavError::Navigator(e) => e.hook_error(),
});

classify!(SimNavError {
    SimNavError::Scene(e) => e.kind(),
    SimNavError::Graph(_) | SimNavError::Recording { .. } => ErrorKind::FileFormat,
    _ => ErrorKind::Input,
});

classify!(EvalError {
    EvalError::Io { .. } => ErrorKind::Io,
    EvalError::Scene { .. } => ErrorKind::FileFormat,
    _ => ErrorKind::Input,
});

into_error!(
    BenchError,
    GenerateError,
    SceneError,
    ImportError,
    SensorError,
    RobotError,
    TrajectoryError,
    RecordError,
    RgbdError,
    RgbdRecordError,
    NavError,
    SimNavError,
    EvalError,
);
