//! ROS 2 message definitions, as rosbag2 stores them in an MCAP schema record (`ros2msg`): the
//! type's own `.msg` text, then each dependency after a line of 80 `=` and `MSG: pkg/Type`.
//! Tools such as Foxglove and `mcap-ros2-support` decode messages from this text alone, so it must
//! match the wire layout exactly.
use super::msg::MessageKind;

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";

const IMAGE: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
uint8 is_bigendian\nuint32 step\nuint8[] data\n";
const COMPRESSED_IMAGE: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const IMU: &str = "std_msgs/Header header\n\
geometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n\
geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n\
geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n";
const DVL: &str = "uint8 DVL_MODE_BOTTOM=1\nuint8 DVL_MODE_WATER=2\n\
uint8 DVL_TYPE_PISTON=0\nuint8 DVL_TYPE_PHASED_ARRAY=1\n\
std_msgs/Header header\nuint8 velocity_mode\nuint8 dvl_type\n\
geometry_msgs/Vector3 velocity\nfloat64[9] velocity_covar\n\
float64 altitude\nfloat64 course_gnd\nfloat64 speed_gnd\nuint8 num_good_beams\n\
float32 sound_speed\nbool beam_ranges_valid\nbool beam_velocities_valid\n\
geometry_msgs/Vector3[4] beam_unit_vec\nfloat64[4] range\nfloat32[4] range_covar\n\
float32[4] beam_quality\nfloat32[4] beam_velocity\nfloat32[4] beam_velocity_covar\n";
const TWIST_COV_STAMPED: &str = "std_msgs/Header header\nTwistWithCovariance twist\n";
const TWIST_COV: &str = "Twist twist\nfloat64[36] covariance\n";
const TWIST: &str = "Vector3 linear\nVector3 angular\n";
const JOINT_STATE: &str = "std_msgs/Header header\nstring[] name\nfloat64[] position\n\
float64[] velocity\nfloat64[] effort\n";
const POSE_STAMPED: &str = "std_msgs/Header header\nPose pose\n";
const POSE: &str = "Point position\nQuaternion orientation\n";
const CAMERA_INFO: &str = "std_msgs/Header header\nuint32 height\nuint32 width\n\
string distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\n\
uint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n";
const ROI: &str =
    "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n";

fn parts(kind: MessageKind) -> (&'static str, &'static [(&'static str, &'static str)]) {
    const H: (&str, &str) = ("std_msgs/Header", HEADER);
    const T: (&str, &str) = ("builtin_interfaces/Time", TIME);
    const V: (&str, &str) = ("geometry_msgs/Vector3", VECTOR3);
    const Q: (&str, &str) = ("geometry_msgs/Quaternion", QUATERNION);
    match kind {
        MessageKind::Image => (IMAGE, &[H, T]),
        MessageKind::CompressedImage => (COMPRESSED_IMAGE, &[H, T]),
        MessageKind::Imu => (IMU, &[H, T, Q, V]),
        MessageKind::Dvl => (DVL, &[H, T, V]),
        MessageKind::TwistWithCovarianceStamped => (
            TWIST_COV_STAMPED,
            &[
                H,
                T,
                ("geometry_msgs/TwistWithCovariance", TWIST_COV),
                ("geometry_msgs/Twist", TWIST),
                V,
            ],
        ),
        MessageKind::JointState => (JOINT_STATE, &[H, T]),
        MessageKind::PoseStamped => (
            POSE_STAMPED,
            &[
                H,
                T,
                ("geometry_msgs/Pose", POSE),
                ("geometry_msgs/Point", POINT),
                Q,
            ],
        ),
        MessageKind::CameraInfo => (CAMERA_INFO, &[H, T, ("sensor_msgs/RegionOfInterest", ROI)]),
    }
}

/// The full `ros2msg` schema text for `kind`, dependencies included.
pub fn definition(kind: MessageKind) -> String {
    let (main, deps) = parts(kind);
    let mut text = main.to_string();
    for (name, body) in deps {
        text.push_str(&"=".repeat(80));
        text.push_str("\nMSG: ");
        text.push_str(name);
        text.push('\n');
        text.push_str(body);
    }
    text
}
