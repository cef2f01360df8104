//! # opg-servo
//!
//! Semantic visual servoing between navigation nodes (paper §III-D.3, design.md §4.5):
//!
//! - [`matching`]: keypoint correspondences by label, then feature cosine, mutual best, between
//!   *distinctive* keypoints only; a node's [`Snapshot`] with its distinctiveness decided once;
//! - [`law`]: the angular-sector servo law ([`servo_step`]): sectors `α_i = θ_{i+1} − θ_i` over
//!   matches ordered by goal bearing, errors `e_i = α_i^c − α_i^g`, sector velocities
//!   `v_i = −(u_i + u_{i+1}) e_i cos(α_i^c / 2)`, `u = K Σ w_i v_i`, saturation, termination at
//!   `‖e‖ < ε`, holonomic and unicycle [`Twist`]s;
//! - [`executor`]: the route-execution state machine ([`RouteExecutor`]): relay nodes passed
//!   without stopping, re-acquisition, re-localisation requests, timeouts;
//! - [`position`]: range-aided position fixes of a node from matched keypoints (beyond the
//!   paper; the executor's optional `range_aid`);
//! - [`navigator`]: the [`Navigator`], localiser (opg-retrieve's verified `GraphLocalizer`),
//!   router and executor behind one pure `step(observation, odometry delta, dt)` → command +
//!   events, with the re-localise / re-plan policy and goals by node, object or text;
//! - [`approach`]: the final approach to a queried object once its goal node is reached (beyond
//!   the paper; E2): one step ([`approach_step`]) and the state machine around it
//!   ([`FinalApproach`]: not seen, blocked, no progress, timeout);
//! - `bench` (hidden): a self-timed servo step for `opg bench` (the only code here that reads a clock).
//!
//! Everything outside `bench` (hidden) is pure: a function of (observation, snapshot, configuration,
//! dt) — no clock, no I/O, no global state.
//!
//! ## Frames
//! An [`Observation`](opg_core::observation::Observation) is in the robot's base frame (REP-103:
//! x forward, y left, bearings counter-clockwise). A snapshot's bearings may be in **any** fixed
//! frame (the path graph stores world bearings): the law uses only *differences* of bearings
//! within one view (the sectors of eq. `e_i`), which do not change when a view is rotated, and
//! it expresses the command through the unit vectors `u_i` toward the *currently* seen
//! keypoints, i.e. in the base frame. So the servo needs no heading — neither odometry yaw nor
//! the relative orientation the paper's panoramic alignment assumes — and a drifting compass
//! cannot bias it. The field of view's hidden part is known in the base frame, too
//! (`|bearing| > fov/2`), which is all the limited-FOV rule needs.
#![deny(missing_docs)]

pub mod approach;
// A self-timed servo step for `opg bench`: not part of the public API.
#[doc(hidden)]
pub mod bench;
pub mod executor;
pub mod law;
pub mod matching;
pub mod navigator;
pub mod position;
pub mod tracking;

pub use approach::{
    ApproachAction, ApproachConfig, ApproachEnd, ApproachStep, ApproachTarget, FinalApproach,
    approach_step,
};
pub use executor::{
    Drive, ExecutorConfig, ExecutorEvent, ExecutorState, ExecutorStep, RelayMode, RouteExecutor,
    RouteTarget, StopReason, TargetKind,
};
pub use law::{
    BearingPair, MIN_MATCHES, ServoConfig, ServoOutcome, ServoStep, Twist, servo_from_bearings,
    servo_step, usable_keypoints,
};
pub use matching::{Match, MatchConfig, Snapshot, distinctive, match_keypoints};
pub use navigator::{
    GiveUpReason, LOCALISE_MIN_FIT, NavEvent, NavState, NavStep, Navigator, NavigatorConfig,
    NavigatorError, PreparedGraph, RELOCALISE_AGREE_M, ServoMode,
};
pub use position::{RangeAid, RangeFix, range_fix};
pub use tracking::StructureTracking;

/// What is wrong with a snapshot, a configuration or a route.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServoError {
    /// The snapshot holds no keypoints.
    #[error(
        "snapshot has no keypoints; a navigation node needs at least {MIN_MATCHES} to servo to"
    )]
    EmptySnapshot,
    /// A snapshot keypoint is malformed.
    #[error("snapshot: {0}")]
    Snapshot(#[from] opg_core::observation::ObservationError),
    /// A configuration value is out of its range.
    #[error("servo config: `{field}` = {value}: {message}")]
    Config {
        /// The field, as `matching.match_cosine`.
        field: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        message: &'static str,
    },
    /// A route with no targets.
    #[error("route has no targets; give at least one (the last one final)")]
    EmptyRoute,
    /// A route whose last target is a relay, or with a final target before its end.
    #[error(
        "route target {index} is {kind}; every target but the last must be a relay and the last \
         must be final"
    )]
    RouteKinds {
        /// The offending target's position in the route.
        index: usize,
        /// What it is ("a relay" or "final").
        kind: &'static str,
    },
}

/// Checks that `value` is finite and in `[lo, hi]`.
pub(crate) fn check_range(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    message: &'static str,
) -> Result<(), ServoError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ServoError::Config {
            field,
            value,
            message,
        })
    }
}
