#!/usr/bin/env python3
"""Writes testdata/python_writer.mcap with the official `mcap-ros2-support` writer.

uwsld's reader must agree with an independent ROS 2 CDR implementation, not only with its own
writer; tests/log_python.rs decodes this file and checks every field against the values below.

    pip install mcap-ros2-support
    python3 testdata/make_python_log.py                 # (re)writes testdata/python_writer.mcap
    python3 testdata/make_python_log.py --check X.mcap  # decodes a uwsld-written log with mcap_ros2

Besides the little-endian messages the library writes, three messages are encoded big-endian
(CDR_BE) with the library's own CdrWriter, on topics under /be/.
"""
import struct
import sys
import zlib
from io import BytesIO
from pathlib import Path

from mcap_ros2 import _dynamic
from mcap_ros2._cdr import CdrWriter, EncapsulationKind
from mcap_ros2.writer import Writer

SEP = "=" * 80 + "\n"

TIME = "# Time indicates a specific point in time, relative to a clock's 0 point.\nint32 sec\nuint32 nanosec\n"
HEADER = (
    "# Standard metadata for higher-level stamped data types.\n"
    "builtin_interfaces/Time stamp\n"
    "# Transform frame with which this data is associated.\n"
    "string frame_id\n"
)
VECTOR3 = "# This represents a vector in free space.\nfloat64 x\nfloat64 y\nfloat64 z\n"
POINT = "# This contains the position of a point in free space\nfloat64 x\nfloat64 y\nfloat64 z\n"
QUATERNION = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"

DEPS = {
    "std_msgs/Header": HEADER,
    "builtin_interfaces/Time": TIME,
    "geometry_msgs/Vector3": VECTOR3,
    "geometry_msgs/Point": POINT,
    "geometry_msgs/Quaternion": QUATERNION,
    "geometry_msgs/Twist": "Vector3  linear\nVector3  angular\n",
    "geometry_msgs/TwistWithCovariance": "Twist twist\n\n# Row-major 6x6\nfloat64[36] covariance\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "sensor_msgs/RegionOfInterest": (
        "uint32 x_offset  # Leftmost pixel of the ROI\nuint32 y_offset\n"
        "uint32 height\nuint32 width\nbool do_rectify\n"
    ),
}

TYPES = {
    "sensor_msgs/msg/Image": (
        "std_msgs/Header header # Header timestamp should be acquisition time of image\n"
        "uint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\n"
        "uint8[] data\n",
        ["std_msgs/Header", "builtin_interfaces/Time"],
    ),
    "sensor_msgs/msg/CompressedImage": (
        "std_msgs/Header header\nstring format\nuint8[] data\n",
        ["std_msgs/Header", "builtin_interfaces/Time"],
    ),
    "sensor_msgs/msg/Imu": (
        "std_msgs/Header header\n\ngeometry_msgs/Quaternion orientation\n"
        "float64[9] orientation_covariance # Row major about x, y, z axes\n\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
        ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Quaternion",
         "geometry_msgs/Vector3"],
    ),
    "marine_acoustic_msgs/msg/Dvl": (
        "# Message for single ground-track ping from a DVL.\n"
        "uint8 DVL_MODE_BOTTOM=1\nuint8 DVL_MODE_WATER=2\n"
        "uint8 DVL_TYPE_PISTON=0\nuint8 DVL_TYPE_PHASED_ARRAY=1\n"
        "std_msgs/Header header\nuint8 velocity_mode\nuint8 dvl_type\n"
        "geometry_msgs/Vector3 velocity\nfloat64[9] velocity_covar\n"
        "float64 altitude\nfloat64 course_gnd\nfloat64 speed_gnd\nuint8 num_good_beams\n"
        "float32 sound_speed\nbool beam_ranges_valid\nbool beam_velocities_valid\n"
        "geometry_msgs/Vector3[4] beam_unit_vec\nfloat64[4] range\nfloat32[4] range_covar\n"
        "float32[4] beam_quality\nfloat32[4] beam_velocity\nfloat32[4] beam_velocity_covar\n",
        ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Vector3"],
    ),
    "geometry_msgs/msg/TwistWithCovarianceStamped": (
        "std_msgs/Header header\nTwistWithCovariance twist\n",
        ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/TwistWithCovariance",
         "geometry_msgs/Twist", "geometry_msgs/Vector3"],
    ),
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\n\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n",
        ["std_msgs/Header", "builtin_interfaces/Time"],
    ),
    "geometry_msgs/msg/PoseStamped": (
        "std_msgs/Header header\nPose pose\n",
        ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Pose",
         "geometry_msgs/Point", "geometry_msgs/Quaternion"],
    ),
    "sensor_msgs/msg/CameraInfo": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9]  k # 3x3 row-major matrix\nfloat64[9]  r\nfloat64[12] p\n"
        "uint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
        ["std_msgs/Header", "builtin_interfaces/Time", "sensor_msgs/RegionOfInterest"],
    ),
}


def definition(name):
    main, deps = TYPES[name]
    return main + "".join(SEP + "MSG: " + d + "\n" + DEPS[d] for d in deps)


def hdr(sec, nanosec, frame):
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame}


def tiny_png():
    """A 3x2 8-bit gray PNG, built by hand so no imaging library is needed."""
    w, h = 3, 2
    rows = [bytes([0, 10, 20, 30]), bytes([0, 200, 250, 255])]  # filter byte 0 + pixels
    raw = b"".join(rows)

    def chunk(tag, data):
        c = struct.pack(">I", len(data)) + tag + data
        return c + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 9))
            + chunk(b"IEND", b""))


MESSAGES = [
    # (topic, type, log_time, message)
    ("/camera/image_mono", "sensor_msgs/msg/Image", 1_000_000_000, {
        "header": hdr(1700000000, 123456789, "camera_optical"),
        "height": 2, "width": 3, "encoding": "mono8", "is_bigendian": 0, "step": 4,
        "data": bytes([1, 2, 3, 0, 250, 251, 252, 0]),
    }),
    ("/camera/image_rgb", "sensor_msgs/msg/Image", 1_000_000_100, {
        "header": hdr(1700000000, 223456789, "camera_optical"),
        "height": 1, "width": 2, "encoding": "rgb8", "is_bigendian": 0, "step": 6,
        "data": bytes([255, 0, 0, 0, 0, 255]),
    }),
    ("/camera/compressed", "sensor_msgs/msg/CompressedImage", 1_000_000_200, {
        "header": hdr(1700000000, 323456789, "camera_optical"),
        "format": "mono8; png compressed", "data": tiny_png(),
    }),
    ("/imu/data", "sensor_msgs/msg/Imu", 1_000_000_300, {
        "header": hdr(1700000001, 5, "imu_link"),
        "orientation": {"x": 0.01, "y": -0.02, "z": 0.7, "w": 0.71},
        "orientation_covariance": [0.1 * i for i in range(9)],
        "angular_velocity": {"x": 1.25e-3, "y": -3.5e-4, "z": 0.0123},
        "angular_velocity_covariance": [-1.0] + [0.0] * 8,
        "linear_acceleration": {"x": 0.05, "y": -0.15, "z": 9.80665},
        "linear_acceleration_covariance": [1e-4 * (i + 1) for i in range(9)],
    }),
    ("/imu/data", "sensor_msgs/msg/Imu", 1_000_000_400, {
        "header": hdr(1700000001, 5_000_005, "imu_link"),
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        "orientation_covariance": [0.0] * 9,
        "angular_velocity": {"x": -1e-6, "y": 2e-6, "z": -3e-6},
        "angular_velocity_covariance": [0.0] * 9,
        "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 9.81},
        "linear_acceleration_covariance": [0.0] * 9,
    }),
    ("/dvl/data", "marine_acoustic_msgs/msg/Dvl", 1_000_000_500, {
        "header": hdr(1700000002, 999999999, "dvl_link"),
        "velocity_mode": 1, "dvl_type": 0,
        "velocity": {"x": 0.0031, "y": -0.0007, "z": 0.00012},
        "velocity_covar": [1e-6, 0, 0, 0, 2e-6, 0, 0, 0, 3e-6],
        "altitude": 0.4375, "course_gnd": -0.2213, "speed_gnd": 0.00318,
        "num_good_beams": 3, "sound_speed": 1487.25,
        "beam_ranges_valid": True, "beam_velocities_valid": False,
        "beam_unit_vec": [
            {"x": 0.5, "y": 0.0, "z": 0.8660254},
            {"x": -0.5, "y": 0.0, "z": 0.8660254},
            {"x": 0.0, "y": 0.5, "z": 0.8660254},
            {"x": 0.0, "y": -0.5, "z": 0.8660254},
        ],
        "range": [0.505, 0.51, 0.515, 0.52],
        "range_covar": [0.5, 0.25, 0.125, -1.0],
        "beam_quality": [1.0, 2.0, 3.0, 4.0],
        "beam_velocity": [0.0015, -0.0015, 0.25, -0.75],
        "beam_velocity_covar": [-1.0, -1.0, 0.0625, 0.03125],
    }),
    ("/dvl/twist", "geometry_msgs/msg/TwistWithCovarianceStamped", 1_000_000_600, {
        "header": hdr(1700000003, 1, "dvl_link"),
        "twist": {
            "twist": {"linear": {"x": 0.0029, "y": 0.0001, "z": -0.0002},
                      "angular": {"x": 0.0, "y": 0.0, "z": 0.015}},
            "covariance": [float(i) * 0.001 for i in range(36)],
        },
    }),
    ("/laser/joint_states", "sensor_msgs/msg/JointState", 1_000_000_700, {
        "header": hdr(1700000004, 250000000, ""),
        "name": ["laser_servo", "pan"], "position": [0.4125, -0.1],
        "velocity": [], "effort": [0.5],
    }),
    ("/ground_truth/pose", "geometry_msgs/msg/PoseStamped", 1_000_000_800, {
        "header": hdr(1700000005, 0, "world"),
        "pose": {"position": {"x": 1.5, "y": -0.25, "z": -0.375},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.3826834324, "w": 0.9238795325}},
    }),
    ("/camera/camera_info", "sensor_msgs/msg/CameraInfo", 1_000_000_900, {
        "header": hdr(1700000006, 42, "camera_optical"),
        "height": 1024, "width": 1280, "distortion_model": "plumb_bob",
        "d": [-0.2841, 0.0712, 0.00031, -0.00017, 0.0],
        "k": [1105.5, 0.0, 640.25, 0.0, 1106.75, 511.5, 0.0, 0.0, 1.0],
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "p": [1105.5, 0.0, 640.25, 0.0, 0.0, 1106.75, 511.5, 0.0, 0.0, 0.0, 1.0, 0.0],
        "binning_x": 2, "binning_y": 3,
        "roi": {"x_offset": 4, "y_offset": 5, "height": 6, "width": 7, "do_rectify": True},
    }),
    # Header stamp zero: readers fall back to the log time.
    ("/imu/data", "sensor_msgs/msg/Imu", 1_000_001_000, {
        "header": hdr(0, 0, "imu_link"),
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        "orientation_covariance": [0.0] * 9,
        "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.0},
        "angular_velocity_covariance": [0.0] * 9,
        "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 0.0},
        "linear_acceleration_covariance": [0.0] * 9,
    }),
]

# Encoded big-endian; same values as the little-endian message of the same type above.
BIG_ENDIAN = [
    ("/be/imu", "sensor_msgs/msg/Imu", 1_000_002_000, 3),
    ("/be/dvl", "marine_acoustic_msgs/msg/Dvl", 1_000_002_100, 5),
    ("/be/joint_states", "sensor_msgs/msg/JointState", 1_000_002_200, 7),
    ("/be/camera_info", "sensor_msgs/msg/CameraInfo", 1_000_002_300, 9),
]


def encode_be(type_name, msg):
    msgdefs = {"builtin_interfaces/Time": _dynamic.TimeDefinition,
               "builtin_interfaces/Duration": _dynamic.TimeDefinition}

    def handle(name, short, msgdef):
        msgdefs[name] = msgdef
        msgdefs[short] = msgdef

    _dynamic._for_each_msgdef(type_name, definition(type_name), handle)
    msgdef = msgdefs[type_name]
    out = BytesIO()
    w = CdrWriter(out, kind=EncapsulationKind.CDR_BE)
    _dynamic._write_complex_type(msgdef.msg_name, msgdef.fields, msgdefs, msg, w)
    return out.getvalue()


def write(path):
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=4096)
        schemas = {}
        for topic, type_name, log_time, msg in MESSAGES:
            if type_name not in schemas:
                schemas[type_name] = w.register_msgdef(type_name, definition(type_name))
            w.write_message(topic, schemas[type_name], msg, log_time=log_time,
                            publish_time=log_time)
        raw = w._writer
        for topic, type_name, log_time, index in BIG_ENDIAN:
            data = encode_be(type_name, MESSAGES[index][3])
            assert data[:2] == b"\x00\x00"
            ch = raw.register_channel(topic=topic, message_encoding="cdr",
                                      schema_id=schemas[type_name].id)
            raw.add_message(channel_id=ch, log_time=log_time, publish_time=log_time,
                            sequence=0, data=data)
        w.finish()


def check(path):
    """Decodes every message of a log (e.g. one uwsld wrote) with mcap_ros2 and prints it."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        n = 0
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            n += 1
            print(channel.topic, schema.name, message.log_time, decoded)
        print(f"{n} messages decoded")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--check":
        check(sys.argv[2])
    else:
        out = Path(__file__).with_name("python_writer.mcap")
        write(out)
        print(f"wrote {out} ({out.stat().st_size} bytes)")
