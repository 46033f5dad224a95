/*!
The data model of the mocap toolkit: what a marker take, a skeleton and a motion are,
and the math on them (unit and axis conversion, forward kinematics). It does no I/O:
file formats live in `mocap-formats`, the solver in `mocap-solver`, and both speak
these types.

# Conventions
Every value held by these types follows one convention, whatever file it came from:

- lengths in **metres**,
- a **right-handed** frame with **Z up** (X right, Y forward for a subject facing -Y is
  *not* assumed: only the up axis is fixed),
- times in **seconds**, frame rates in frames per second.

Readers convert from the file's units and axes into this convention ([`units`]), and
writers convert back out, so the rest of the toolkit never asks where data came from.

# Example
```
use mocap_core::{MarkerTake, Vec3};

let mut take = MarkerTake::new(120.0, vec!["Male:LFWT".into(), "Male:RFWT".into()], 2);
take.set_position(0, 1, Vec3::new(0.1, 0.0, 1.0));
assert_eq!(take.position(0, 1), Some(Vec3::new(0.1, 0.0, 1.0)));
assert_eq!(take.position(1, 1), None); // never set: occluded
assert_eq!(mocap_core::split_subject(&take.labels[0]), (Some("Male"), "LFWT"));
```
*/
#![deny(missing_docs)]

pub mod orient;
pub mod params;
pub mod resample;
pub mod rigid;
pub mod skeleton;
pub mod take;
pub mod units;

pub use glam::{Quat, Vec3};
pub use orient::{Declaration, Declared};
pub use params::{ParamData, Parameter, ParameterGroup, Parameters};
pub use skeleton::{Joint, Motion, Skeleton};
pub use take::{Analog, AnalogChannel, Event, MarkerTake, split_subject};
pub use units::{Conventions, LengthUnit, UpAxis};
