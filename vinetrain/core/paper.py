"""Constants and figures of Aghi et al. (2021) as restated in docs/paper.md, kept in one place.

Every default that comes from the paper refers to a name here, so a reader can see where a number is from.
"""

from typing import TypedDict

INPUT_SIZE = 224  # network input, pixels (square)
SEG_THRESHOLD = 0.9  # threshold on the sigmoid output used for evaluation

# Camera: Intel RealSense D435i colour stream, on a Clearpath Jackal, 10 cm above its plate.
CAMERA_HFOV_DEG = 69.0
CAMERA_VFOV_DEG = 42.0
CAMERA_HEIGHT_M = 0.35
CAMERA_TILT_DEG = 0.0
CAMERA_FPS = 30
DEPTH_MAX_RANGE_M = 10.0  # beyond this the RealSense reports 0 (no data)

# Vineyard geometry of the paper's Gazebo worlds.
ROW_SPACING_M = (1.70, 2.00)
PLANT_SPACING_M = (0.70, 1.00)

# Data collection: one frame in 25 of the 30 FPS videos; three camera orientations.
FRAME_STRIDE = 25
ORIENTATIONS = ("centre", "left", "right")
# Table II: per camera orientation, (mean, std) of the corridor abscissa (of 224 pixels), v_x and w_z, and the
# fault rate in percent. The corridor is left of centre in `left` frames, right in `right` frames.
class Table2Row(TypedDict):
    abscissa: tuple[float, float]
    v_x: tuple[float, float]
    w_z: tuple[float, float]
    fault_rate: float


TABLE2: dict[str, Table2Row] = {
    "centre": {"abscissa": (111.15, 5.05), "v_x": (0.9926, 0.0005), "w_z": (0.0052, 0.0005), "fault_rate": 0.0},
    "left": {"abscissa": (44.42, 7.67), "v_x": (0.6434, 0.0084), "w_z": (0.3566, 0.0083), "fault_rate": 0.04},
    "right": {"abscissa": (184.93, 12.98), "v_x": (0.5971, 0.0114), "w_z": (-0.4026, 0.0129), "fault_rate": 0.26},
}
TABLE2_ABSCISSA = {name: row["abscissa"][0] for name, row in TABLE2.items()}

# Closed loop in Gazebo: mean absolute error of the path to the row midline, metres.
CLOSED_LOOP_MAE_M = {"straight": 0.0767, "curved": 0.1947}

# SPC controller.
FUSION_WINDOW = 3
DEPTH_FACTOR = 0.5
NOISE_FACTOR = 0.03
EMA_ALPHA = 0.1
V_MAX = 1.0
W_MAX = 1.0

# Network (MobileNetV3-Large + Lite R-ASPP variant).
DROPOUT = 0.2
POOL_KERNEL = (12, 12)  # branch 2 average pooling at 224x224 (a 14x14 map at 1/16)
POOL_STRIDE = (4, 5)
PARAMETERS = 1_042_010  # with the taps features[7].block[0] and features[13].block[0]
MACS_224 = 184e6

# Training (authors' code): soft-IoU loss, RMSprop, early stopping on a 10% validation split.
EPOCHS = 10
BATCH_SIZE = 32
LEARNING_RATE = 1e-3
PATIENCE = 3
VAL_FRACTION = 0.1
PRECISION_IOU_LEVELS = (0.4, 0.5, 0.6, 0.7)  # precision at IoU > level: share of test images

# torchvision's ImageNet weights expect inputs normalised with these statistics; the models take RGB in [0, 1]
# (the paper's input) and normalise inside, as the authors' Keras MobileNetV3 rescales inside its graph.
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

# Table I (device table): latency mean and std in ms, E_net in mJ per inference, file size in MB.
# GO: graph optimisation; WP: weight precision.
class Table1Row(TypedDict):
    device: str
    go: str
    wp: str
    latency_ms: float
    latency_std_ms: float
    energy_mj: float
    size_mb: float


TABLE1: tuple[Table1Row, ...] = (
    {"device": "RTX 2080", "go": "N", "wp": "FP32", "latency_ms": 28.0, "latency_std_ms": 109.0, "energy_mj": 819.0,
     "size_mb": 9.3},
    {"device": "RTX 2080", "go": "Y", "wp": "FP32", "latency_ms": 0.1, "latency_std_ms": 0.3, "energy_mj": 52.0,
     "size_mb": 7.4},
    {"device": "RTX 2080", "go": "Y", "wp": "FP16", "latency_ms": 0.1, "latency_std_ms": 0.2, "energy_mj": 39.0,
     "size_mb": 4.9},
    {"device": "Cortex-A57", "go": "Y", "wp": "FP32", "latency_ms": 111.0, "latency_std_ms": 0.9, "energy_mj": 166.0,
     "size_mb": 4.2},
    {"device": "Cortex-A57", "go": "Y", "wp": "FP16", "latency_ms": 111.0, "latency_std_ms": 2.3, "energy_mj": 165.0,
     "size_mb": 2.2},
    {"device": "Cortex-A76", "go": "Y", "wp": "FP32", "latency_ms": 55.4, "latency_std_ms": 10.6, "energy_mj": 210.0,
     "size_mb": 4.2},
    {"device": "Cortex-A76", "go": "Y", "wp": "FP16", "latency_ms": 65.3, "latency_std_ms": 9.5, "energy_mj": 248.0,
     "size_mb": 2.2},
)


def table1_latency(device: str, precision: str = "FP32") -> float:
    """Table I's GO=Y latency of `device` at weight precision `precision`, ms."""
    return next(row["latency_ms"] for row in TABLE1 if row["device"] == device and row["go"] == "Y"
                and row["wp"] == precision)
