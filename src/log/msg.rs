//! Decoded ROS 2 messages: the plain data every later stage reads. Field meanings follow the ROS
//! message definitions; stamps are header stamps in integer nanoseconds.

/// Nanoseconds since the epoch (header stamp or, as a fallback, MCAP log time).
pub type StampNs = i64;

/// The message types uwsld understands, keyed by their ROS 2 type name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    Image,
    CompressedImage,
    Imu,
    Dvl,
    TwistWithCovarianceStamped,
    JointState,
    PoseStamped,
    CameraInfo,
}

impl MessageKind {
    pub const ALL: [MessageKind; 8] = [
        MessageKind::Image,
        MessageKind::CompressedImage,
        MessageKind::Imu,
        MessageKind::Dvl,
        MessageKind::TwistWithCovarianceStamped,
        MessageKind::JointState,
        MessageKind::PoseStamped,
        MessageKind::CameraInfo,
    ];

    pub fn ros_type(self) -> &'static str {
        match self {
            MessageKind::Image => "sensor_msgs/msg/Image",
            MessageKind::CompressedImage => "sensor_msgs/msg/CompressedImage",
            MessageKind::Imu => "sensor_msgs/msg/Imu",
            MessageKind::Dvl => "marine_acoustic_msgs/msg/Dvl",
            MessageKind::TwistWithCovarianceStamped => {
                "geometry_msgs/msg/TwistWithCovarianceStamped"
            }
            MessageKind::JointState => "sensor_msgs/msg/JointState",
            MessageKind::PoseStamped => "geometry_msgs/msg/PoseStamped",
            MessageKind::CameraInfo => "sensor_msgs/msg/CameraInfo",
        }
    }

    /// Accepts both `pkg/msg/Type` and the ROS 1 style `pkg/Type`.
    pub fn from_ros_type(name: &str) -> Option<MessageKind> {
        let norm = name.replace("/msg/", "/");
        MessageKind::ALL
            .into_iter()
            .find(|k| k.ros_type().replace("/msg/", "/") == norm)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    pub stamp_ns: StampNs,
    pub frame_id: String,
}

/// sensor_msgs/msg/Image
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMsg {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: bool,
    pub step: u32,
    pub data: Vec<u8>,
}

/// sensor_msgs/msg/CompressedImage
#[derive(Debug, Clone, PartialEq)]
pub struct CompressedImageMsg {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// sensor_msgs/msg/Imu. Quaternions are [x, y, z, w] as in ROS.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuMsg {
    pub header: Header,
    pub orientation: [f64; 4],
    pub orientation_covariance: [f64; 9],
    pub angular_velocity: [f64; 3],
    pub angular_velocity_covariance: [f64; 9],
    pub linear_acceleration: [f64; 3],
    pub linear_acceleration_covariance: [f64; 9],
}

/// marine_acoustic_msgs/msg/Dvl
#[derive(Debug, Clone, PartialEq)]
pub struct DvlMsg {
    pub header: Header,
    pub velocity_mode: u8,
    pub dvl_type: u8,
    pub velocity: [f64; 3],
    pub velocity_covariance: [f64; 9],
    pub altitude: f64,
    pub course_gnd: f64,
    pub speed_gnd: f64,
    pub num_good_beams: u8,
    pub sound_speed: f32,
    pub beam_ranges_valid: bool,
    pub beam_velocities_valid: bool,
    pub beam_unit_vec: Vec<[f64; 3]>,
    pub range: Vec<f64>,
    pub range_covariance: Vec<f64>,
    pub beam_velocity: Vec<f64>,
    pub beam_velocity_covariance: Vec<f64>,
}

/// geometry_msgs/msg/TwistWithCovarianceStamped
#[derive(Debug, Clone, PartialEq)]
pub struct TwistCovMsg {
    pub header: Header,
    pub linear: [f64; 3],
    pub angular: [f64; 3],
    pub covariance: [f64; 36],
}

/// sensor_msgs/msg/JointState
#[derive(Debug, Clone, PartialEq)]
pub struct JointStateMsg {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// geometry_msgs/msg/PoseStamped. Orientation [x, y, z, w].
#[derive(Debug, Clone, PartialEq)]
pub struct PoseStampedMsg {
    pub header: Header,
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

/// sensor_msgs/msg/CameraInfo (roi and binning kept so a message round-trips).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfoMsg {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: [f64; 9],
    pub r: [f64; 9],
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    /// x_offset, y_offset, height, width, do_rectify
    pub roi: (u32, u32, u32, u32, bool),
}

#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    Image(ImageMsg),
    CompressedImage(CompressedImageMsg),
    Imu(ImuMsg),
    Dvl(DvlMsg),
    TwistCov(TwistCovMsg),
    JointState(JointStateMsg),
    Pose(PoseStampedMsg),
    CameraInfo(CameraInfoMsg),
}

impl Message {
    pub fn kind(&self) -> MessageKind {
        match self {
            Message::Image(_) => MessageKind::Image,
            Message::CompressedImage(_) => MessageKind::CompressedImage,
            Message::Imu(_) => MessageKind::Imu,
            Message::Dvl(_) => MessageKind::Dvl,
            Message::TwistCov(_) => MessageKind::TwistWithCovarianceStamped,
            Message::JointState(_) => MessageKind::JointState,
            Message::Pose(_) => MessageKind::PoseStamped,
            Message::CameraInfo(_) => MessageKind::CameraInfo,
        }
    }
    pub fn header(&self) -> &Header {
        match self {
            Message::Image(m) => &m.header,
            Message::CompressedImage(m) => &m.header,
            Message::Imu(m) => &m.header,
            Message::Dvl(m) => &m.header,
            Message::TwistCov(m) => &m.header,
            Message::JointState(m) => &m.header,
            Message::Pose(m) => &m.header,
            Message::CameraInfo(m) => &m.header,
        }
    }
}

/// A camera frame decoded to one gray channel, whatever the wire encoding.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayFrame {
    pub stamp_ns: StampNs,
    pub width: u32,
    pub height: u32,
    /// Row-major intensities scaled to 0..=255 (mono16 is divided by 257), so thresholds
    /// mean the same thing for every encoding.
    pub pixels: Vec<f32>,
    /// The value a saturated pixel has in `pixels` (255 for 8-bit sources, 65535/257 for 16-bit).
    pub saturation: f32,
}
