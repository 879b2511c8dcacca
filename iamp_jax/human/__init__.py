"""Human data model: skeletons, demonstrations, features, loaders, synthetic data.

``synthetic.table_task(...)`` generates the embedded default database.
"""

from . import synthetic as synthetic
from ._data import FORMAT_VERSION as FORMAT_VERSION
from ._data import Demonstration as Demonstration
from ._data import MotionDatabase as MotionDatabase
from ._features import FeatureConfig as FeatureConfig
from ._features import Windows as Windows
from ._features import feature_groups as feature_groups
from ._features import features as features
from ._features import fill_demonstration as fill_demonstration
from ._features import fill_invalid as fill_invalid
from ._features import frame_features as frame_features
from ._features import window_features as window_features
from ._features import windows as windows
from ._files import load_database as load_database
from ._files import skeleton_named as skeleton_named
from ._io import load_csv as load_csv
from ._io import load_kinect_text as load_kinect_text
from ._io import load_npz as load_npz
from ._io import load_ts as load_ts
from ._io import save_csv as save_csv
from ._io import save_npz as save_npz
from ._points import from_points as from_points
from ._points import points_database as points_database
from ._points import to_points as to_points
from ._skeleton import FULL_BODY_21 as FULL_BODY_21
from ._skeleton import KINECT_UPPER_10 as KINECT_UPPER_10
from ._skeleton import POINT_1 as POINT_1
from ._skeleton import Skeleton as Skeleton

__all__ = [
    "Skeleton",
    "KINECT_UPPER_10",
    "FULL_BODY_21",
    "POINT_1",
    "Demonstration",
    "MotionDatabase",
    "FORMAT_VERSION",
    "FeatureConfig",
    "Windows",
    "features",
    "frame_features",
    "fill_invalid",
    "fill_demonstration",
    "feature_groups",
    "window_features",
    "windows",
    "load_npz",
    "save_npz",
    "load_csv",
    "save_csv",
    "load_kinect_text",
    "load_ts",
    "load_database",
    "skeleton_named",
    "from_points",
    "points_database",
    "to_points",
    "synthetic",
]
