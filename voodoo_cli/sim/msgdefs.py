"""ROS 2 message definitions (`ros2msg` schema data) for the simulator's writer.

rosbag2 stores each schema as the type's own `.msg` text followed by every type it uses, each after
a line of 80 `=` and a `MSG: pkg/Type` line. `mcap_ros2.writer.Writer.register_msgdef` takes exactly
that text. Field lists follow the ROS 2 Humble `.msg` files (constants left out where unused).
"""

from __future__ import annotations

__all__ = ["ROS2_TYPES", "msgdef_text"]

_SEPARATOR = "=" * 80

# Own text of every type used, keyed by the name used in field declarations.
_OWN_TEXT: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "sensor_msgs/RegionOfInterest": "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
    "sensor_msgs/PointField": (
        "uint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\n"
        "uint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n"
        "string name\nuint32 offset\nuint8 datatype\nuint32 count\n"
    ),
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    ),
    "sensor_msgs/msg/Image": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
        "uint32 step\nuint8[] data\n"
    ),
    "sensor_msgs/msg/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n",
    "sensor_msgs/msg/CameraInfo": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\n"
        "float64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\n"
        "sensor_msgs/RegionOfInterest roi\n"
    ),
    "sensor_msgs/msg/PointCloud2": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n"
        "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n"
    ),
    "sensor_msgs/msg/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n"
    ),
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
}

# The types each top-level message depends on, in the order rosbag2 appends them.
_DEPENDENCIES: dict[str, tuple[str, ...]] = {
    "sensor_msgs/msg/Image": ("std_msgs/Header", "builtin_interfaces/Time"),
    "sensor_msgs/msg/CompressedImage": ("std_msgs/Header", "builtin_interfaces/Time"),
    "sensor_msgs/msg/CameraInfo": ("std_msgs/Header", "builtin_interfaces/Time", "sensor_msgs/RegionOfInterest"),
    "sensor_msgs/msg/PointCloud2": ("std_msgs/Header", "builtin_interfaces/Time", "sensor_msgs/PointField"),
    "sensor_msgs/msg/LaserScan": ("std_msgs/Header", "builtin_interfaces/Time"),
    "tf2_msgs/msg/TFMessage": (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3",
        "geometry_msgs/Quaternion",
    ),
}

ROS2_TYPES = tuple(_DEPENDENCIES)


def msgdef_text(datatype: str) -> str:
    """The concatenated definition of `datatype` (e.g. `sensor_msgs/msg/Image`) with its dependencies."""
    parts = [_OWN_TEXT[datatype]]
    for dependency in _DEPENDENCIES[datatype]:
        parts.append(f"{_SEPARATOR}\nMSG: {dependency}\n{_OWN_TEXT[dependency]}")
    return "".join(parts)
