//! robomem-core: the pure-Rust kernels of robomem, with no Python in sight.
//!
//! - [`se3`]: rigid transforms with quaternions;
//! - [`records`]: transforms as read, validated, in stream order;
//! - [`tf`]: the time-indexed transform tree and lookups through it;
//! - [`tfjson`]: the reader of mongoexport `tf.json` logs;
//! - [`dtw`]: exact dynamic time warping of multivariate series;
//! - [`dba`]: DTW barycenter averaging of a set of series;
//! - [`kinematics`]: serial chains: forward kinematics, Jacobian, damped least-squares IK;
//! - [`recall`]: ranking the stored motions for a new move, and blending one onto it;
//! - [`rosmsg`]: ROS 1 message bytes written at once (a recalled path as `nav_msgs/Path`).

pub mod bounds;
pub mod cdist;
pub mod curve;
pub mod dba;
pub mod dtw;
pub mod dtw_lanes;
pub mod error;
pub mod kinematics;
pub mod neighbors;
pub mod recall;
pub mod records;
pub mod rosmsg;
pub mod se3;
pub mod tf;
pub mod tfjson;

pub use error::{Error, OnError, Origin, Result, SkipReport};
pub use records::TfRecords;
pub use se3::Transform;
pub use tf::{Chain, TransformBuffer};
