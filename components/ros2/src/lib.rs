//! merlin seen from ROS 2: its map, plan, odometry, transforms, scans, estimate and health as
//! ROS 2 Jazzy's messages over DDS, RViz's goal, initial pose and (when allowed) teleop taken
//! in, and merlin's recordings converted to ROS 2 MCAP that `ros2 bag`, Foxglove and `rosbags`
//! read. The process `merlin-ros2` is a thin loop over [`dds`] and [`convert`]; [`msg`] and
//! [`convert`] do no I/O.

pub mod bag;
pub mod convert;
pub mod dds;
pub mod msg;
pub mod translate;
