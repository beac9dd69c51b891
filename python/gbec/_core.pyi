# Type stub of the compiled extension gbec._core (python/bindings/*.cpp). Lengths in mm.
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
MAX_SAMPLES_PER_GROOVE: int
# The names each string option accepts, from the C++ tables (kCalibrationMethods, ...), default first.
CALIBRATION_METHODS: tuple[str, ...]
GROOVE_ORIENTATIONS: tuple[str, ...]
CALIBRATION_REPORTS: tuple[str, ...]
ROBUST_LOSSES: tuple[str, ...]
AXXB_METHODS: tuple[str, ...]
AXZB_METHODS: tuple[str, ...]
HANDEYE_METHODS: tuple[str, ...]
HANDEYE_SETUPS: tuple[str, ...]
REFINE_MODELS: tuple[str, ...]
PAIR_SELECTIONS: tuple[str, ...]
PIVOT_METHODS: tuple[str, ...]

class GbecError(RuntimeError): ...
class DegenerateGeometryError(GbecError): ...

class RegistrationResult:
    @property
    def T_target_source(self) -> NDArray[np.float64]: ...
    @property
    def residuals(self) -> NDArray[np.float64]: ...
    @property
    def fre_mm(self) -> float: ...
    @property
    def singular_values(self) -> NDArray[np.float64]: ...
    # Deprecated aliases (kept for one release): transform = T_target_source, fre = fre_mm.
    @property
    def transform(self) -> NDArray[np.float64]: ...
    @property
    def fre(self) -> float: ...

def register_points(source: ArrayLike, target: ArrayLike, weights: ArrayLike | None = None) -> RegistrationResult: ...
def nearest_rotation(M: ArrayLike) -> NDArray[np.float64]:
    """(3, 3) -> (3, 3) or (N, 3, 3) -> (N, 3, 3): the proper rotation(s) nearest in Frobenius norm."""

class LineFit:
    @property
    def centroid(self) -> NDArray[np.float64]: ...
    @property
    def direction(self) -> NDArray[np.float64]: ...
    @property
    def distances(self) -> NDArray[np.float64]: ...
    @property
    def projections(self) -> NDArray[np.float64]: ...
    @property
    def rms_mm(self) -> float: ...
    @property
    def mean_mm(self) -> float: ...
    @property
    def max_mm(self) -> float: ...
    @property
    def extent(self) -> tuple[float, float]: ...
    @property
    def length(self) -> float: ...
    @property
    def singular_values(self) -> NDArray[np.float64]: ...
    @property
    def weights(self) -> NDArray[np.float64]: ...
    @property
    def sigma_mm(self) -> float: ...
    @property
    def outliers(self) -> NDArray[np.int32]: ...
    def point_at(self, t: float) -> NDArray[np.float64]: ...
    # Deprecated aliases (kept for one release) of rms_mm, mean_mm, max_mm, sigma_mm.
    @property
    def rms(self) -> float: ...
    @property
    def mean(self) -> float: ...
    @property
    def max(self) -> float: ...
    @property
    def sigma(self) -> float: ...

def fit_line(points: ArrayLike, weights: ArrayLike | None = None) -> LineFit: ...
def fit_line_robust(
    points: ArrayLike,
    loss: str = "huber",
    loss_scale: float = 2.0,
    sigma_mm: float | None = None,
    outlier_threshold: float = 3.0,
) -> LineFit: ...

class ToolModel:
    def __init__(
        self,
        landmarks: list[tuple[str, ArrayLike]],
        grooves: list[tuple[str, ArrayLike, ArrayLike]],
        name: str = "",
    ) -> None: ...
    @staticmethod
    def circular_flange(
        radius: float,
        thetas_deg: list[float],
        heights: list[float],
        grooves: list[tuple[str, ArrayLike, ArrayLike]],
        name: str = "",
    ) -> ToolModel: ...
    @property
    def name(self) -> str: ...
    @property
    def landmarks(self) -> list[tuple[str, NDArray[np.float64]]]: ...
    @property
    def grooves(self) -> list[tuple[str, NDArray[np.float64], NDArray[np.float64]]]: ...

class GrooveReport:
    name: str
    num_points: int
    line: LineFit
    reversed: bool
    residual_mm: float
    fle_before_mm: float
    fle_after_mm: float
    distances: NDArray[np.float64]
    weights: NDArray[np.float64]
    @property
    def outliers(self) -> NDArray[np.int32]: ...
    # Deprecated aliases (kept for one release) of residual_mm, fle_before_mm, fle_after_mm.
    residual: float
    fle_before: float
    fle_after: float

class LandmarkReport:
    name: str
    residual_mm: float
    cad: NDArray[np.float64]
    weight: float
    outlier: bool
    residual: float  # deprecated alias of residual_mm (kept for one release)

class Observability:
    eigenvalues: NDArray[np.float64]
    eigenvectors: NDArray[np.float64]
    centre: NDArray[np.float64]
    length_scale: float
    tolerance: float
    rank: int
    free_directions: list[str]
    @property
    def free_twists(self) -> NDArray[np.float64]: ...
    @property
    def observable(self) -> bool: ...
    @property
    def summary(self) -> str: ...

class RefinementSummary:
    iterations: int
    converged: bool
    initial_cost: float
    final_cost: float
    loss_scale_mm: float
    sigma_mm: float
    rotation_change_deg: float
    translation_change_mm: float
    @property
    def loss(self) -> str: ...

class CalibrationResult:
    @property
    def T_eff_marker(self) -> NDArray[np.float64]: ...
    @property
    def method(self) -> str: ...
    @property
    def fre_mm(self) -> float: ...
    @property
    def num_pairs(self) -> int: ...
    # "full", or "transform": then every property below raises GbecError.
    @property
    def report(self) -> str: ...
    @property
    def grooves(self) -> list[GrooveReport]: ...
    @property
    def groove_residuals(self) -> dict[str, float]: ...
    @property
    def landmark_residuals(self) -> dict[str, float]: ...
    @property
    def line_errors(self) -> dict[str, float]: ...
    @property
    def lines(self) -> dict[str, LineFit]: ...
    @property
    def fle_before_mm(self) -> float | None: ...
    @property
    def fle_after_mm(self) -> float | None: ...
    @property
    def landmarks(self) -> list[LandmarkReport]: ...
    @property
    def covariance(self) -> NDArray[np.float64] | None: ...
    @property
    def std_rotation_deg(self) -> NDArray[np.float64] | None: ...
    @property
    def std_translation_mm(self) -> NDArray[np.float64] | None: ...
    def predicted_tre(self, point: ArrayLike) -> float: ...
    def target_covariance(self, point: ArrayLike) -> NDArray[np.float64]: ...
    def fitzpatrick1998_tre(self, point: ArrayLike) -> float: ...
    @property
    def outliers(self) -> dict[str, NDArray[np.int32]]: ...
    @property
    def weights(self) -> dict[str, NDArray[np.float64]]: ...
    @property
    def observability(self) -> Observability: ...
    @property
    def sigma_mm(self) -> float: ...
    @property
    def landmark_sigma_mm(self) -> float: ...
    @property
    def refinement(self) -> RefinementSummary | None: ...
    # Deprecated aliases (kept for one release) of fre_mm, fle_before_mm, fle_after_mm, sigma_mm,
    # landmark_sigma_mm.
    @property
    def fre(self) -> float: ...
    @property
    def fle_before(self) -> float | None: ...
    @property
    def fle_after(self) -> float | None: ...
    @property
    def sigma(self) -> float: ...
    @property
    def landmark_sigma(self) -> float: ...

def calibrate(
    tool: ToolModel,
    grooves: dict[str, Any],
    landmarks: dict[str, Any],
    method: str = "grooves",
    samples_per_groove: int = 10,
    orientation: str = "digitization-order",
    robust: bool = False,
    loss: str = "huber",
    loss_scale: float = 2.0,
    sigma_mm: float | None = None,
    outlier_threshold: float = 3.0,
    landmark_sigma_mm: float | None = None,
    endpoint_sigma_mm: float | None = None,
    initial_T_eff_marker: ArrayLike | None = None,
    observability_tolerance: float = 1e-8,
    max_iterations: int = 100,
    report: str = "full",
) -> CalibrationResult: ...
# The parameters of calibrate; None (before any work) when an entry is not a float64 array of the
# fast path under a str name.
def _calibrate_float64(*args: Any, **kwargs: Any) -> CalibrationResult | None: ...
def analyse_observability(
    tool: ToolModel,
    grooves: dict[str, Any],
    landmarks: dict[str, Any],
    T_eff_marker: ArrayLike,
    tolerance: float = 1e-8,
) -> Observability: ...
def fitzpatrick1998_tre(fiducials: ArrayLike, fle_rms: float, target: ArrayLike) -> float: ...
def _calibrate_stage_times(
    tool: ToolModel,
    grooves: dict[str, Any],
    landmarks: dict[str, Any],
    method: str = "grooves",
    samples_per_groove: int = 10,
    report: str = "full",
    repeat: int = 1,
) -> dict[str, float]: ...
def _scan_csv(
    data: bytes,
    start: int,
    first_line: int,
    kinds: str,
    skip_comments: bool = False,
    drop_trailing_empty: bool = False,
    max_field_chars: int = 256,
) -> (
    tuple[
        NDArray[np.int64],
        NDArray[np.float64],
        NDArray[np.uint8],
        NDArray[np.int64],
        NDArray[np.uint8],
        list[tuple[list[str], NDArray[np.int32]]],
    ]
    | str
):
    """The readers' fast path (gbec.io._text.scan_block): the rows of data[start:], or why not."""

class PivotResult:
    @property
    def tip(self) -> NDArray[np.float64]: ...
    @property
    def pivot(self) -> NDArray[np.float64]: ...
    @property
    def residuals(self) -> NDArray[np.float64]: ...
    @property
    def rms_mm(self) -> float: ...
    @property
    def max_mm(self) -> float: ...
    @property
    def rotation_spread_deg(self) -> float: ...
    @property
    def max_rotation_deg(self) -> float: ...
    @property
    def num_poses(self) -> int: ...
    @property
    def method(self) -> str: ...
    # Deprecated aliases (kept for one release) of rms_mm, max_mm.
    @property
    def rms(self) -> float: ...
    @property
    def max(self) -> float: ...

def pivot_calibration(
    T_cam_probe: ArrayLike, method: str = "algebraic", min_rotation_spread_deg: float = 5.0, min_poses: int = 4
) -> PivotResult: ...

# --- AX = XB / AX = ZB baselines (bind_handeye.cpp) -------------------------------------------

class _PairAndRotationReport:  # stub-only base: the properties every result below has
    @property
    def pairs_total(self) -> int: ...
    @property
    def pairs_used(self) -> int: ...
    @property
    def pairs_skipped(self) -> int: ...
    @property
    def pairs_skipped_small_rotation(self) -> int: ...
    @property
    def pairs_skipped_near_180(self) -> int: ...
    @property
    def angle_mismatch_deg(self) -> float: ...
    @property
    def screw_mismatch_mm(self) -> float: ...
    @property
    def rotation_rank(self) -> int: ...
    @property
    def rotation_condition(self) -> float: ...
    @property
    def rotation_singular_values(self) -> NDArray[np.float64]: ...
    @property
    def axis_spread_deg(self) -> float: ...
    @property
    def dominant_axis(self) -> NDArray[np.float64]: ...
    @property
    def rotation_residuals(self) -> NDArray[np.float64]: ...
    @property
    def translation_residuals(self) -> NDArray[np.float64]: ...
    @property
    def refined(self) -> bool: ...

class AxxbResult(_PairAndRotationReport):
    @property
    def transform(self) -> NDArray[np.float64]: ...
    @property
    def method(self) -> str: ...
    @property
    def used_motions(self) -> list[int]: ...

class AxzbResult(_PairAndRotationReport):
    @property
    def transform_x(self) -> NDArray[np.float64]: ...
    @property
    def transform_z(self) -> NDArray[np.float64]: ...
    @property
    def raw_x(self) -> NDArray[np.float64]: ...
    @property
    def raw_z(self) -> NDArray[np.float64]: ...
    @property
    def non_orthogonality_x(self) -> float: ...
    @property
    def non_orthogonality_z(self) -> float: ...
    @property
    def covariance_x(self) -> NDArray[np.float64]: ...
    @property
    def covariance_z(self) -> NDArray[np.float64]: ...
    @property
    def noise(self) -> dict[str, Any]: ...
    @property
    def kept_start(self) -> bool: ...
    @property
    def robot_translation_scale(self) -> float: ...
    @property
    def robot_translation_scale_sigma(self) -> float: ...
    @property
    def method(self) -> str: ...

class HandEyeResult(_PairAndRotationReport):
    @property
    def T_eff_marker(self) -> NDArray[np.float64]: ...
    @property
    def T_eff_camera(self) -> NDArray[np.float64]: ...
    @property
    def T_base_cam(self) -> NDArray[np.float64]: ...
    @property
    def T_base_marker(self) -> NDArray[np.float64]: ...
    @property
    def T_eff_sensor(self) -> NDArray[np.float64]: ...
    @property
    def T_base_world(self) -> NDArray[np.float64]: ...
    @property
    def raw_eff_sensor(self) -> NDArray[np.float64]: ...
    @property
    def raw_base_world(self) -> NDArray[np.float64]: ...
    @property
    def non_orthogonality_eff_sensor(self) -> float: ...
    @property
    def non_orthogonality_base_world(self) -> float: ...
    @property
    def setup(self) -> str: ...
    @property
    def method(self) -> str: ...
    @property
    def refine_model(self) -> str: ...
    @property
    def covariance_eff_sensor(self) -> NDArray[np.float64]: ...
    @property
    def covariance_base_world(self) -> NDArray[np.float64]: ...
    @property
    def cross_covariance(self) -> NDArray[np.float64]: ...
    @property
    def sigma_eff_sensor(self) -> NDArray[np.float64]: ...
    @property
    def sigma_base_world(self) -> NDArray[np.float64]: ...
    @property
    def noise(self) -> dict[str, Any]: ...
    @property
    def outlier_poses(self) -> list[int]: ...
    @property
    def kept_start(self) -> bool: ...
    @property
    def robot_translation_scale(self) -> float: ...
    @property
    def robot_translation_scale_sigma(self) -> float: ...
    @property
    def start_cost(self) -> float: ...
    @property
    def final_cost(self) -> float: ...

# Keyword options; the defaults are those of HandEyeOptions / AxxbOptions / AxzbOptions in C++.
def handeye(
    T_base_eff: ArrayLike,
    T_cam_marker: ArrayLike,
    *,
    setup: str = "marker-in-hand",
    method: str = "park1994",
    pairs: str = "all",
    refine: bool = False,
    loss: str = "none",
    loss_scale_mm: float = 1.0,
    rotation_scale_mm: float = 100.0,
    max_iterations: int = 100,
    min_rotation_deg: float = 1.0,
    max_rotation_deg: float = 179.0,
    min_axis_spread_deg: float = 1.0,
    max_angle_mismatch_deg: float = 5.0,
    max_screw_mismatch_mm: float = 10.0,
    diagnose_residual_mm: float = 5.0,
    rigidity_tolerance: float = 1e-6,
    refine_model: str = "ml",
    outlier_loss: str = "huber",
    outlier_threshold: float = 4.1,
    noise_rounds: int = 5,
    anisotropic_tracker: bool = True,
) -> HandEyeResult: ...
def handeye_covariance(
    T_base_eff: ArrayLike,
    T_cam_marker: ArrayLike,
    T_eff_sensor: ArrayLike,
    T_base_world: ArrayLike,
    noise: dict[str, Any],
    *,
    setup: str = "marker-in-hand",
) -> NDArray[np.float64]: ...
def solve_axxb(
    A: ArrayLike,
    B: ArrayLike,
    *,
    method: str = "park1994",
    refine: bool = False,
    loss: str = "none",
    loss_scale_mm: float = 1.0,
    rotation_scale_mm: float = 100.0,
    max_iterations: int = 100,
    min_rotation_deg: float = 1.0,
    max_rotation_deg: float = 179.0,
    min_axis_spread_deg: float = 1.0,
    max_angle_mismatch_deg: float = 5.0,
    max_screw_mismatch_mm: float = 10.0,
    rigidity_tolerance: float = 1e-6,
    refine_model: str = "fixed-scale",
) -> AxxbResult: ...
def solve_axzb(
    A: ArrayLike,
    B: ArrayLike,
    *,
    method: str = "shah2013",
    refine: bool = False,
    loss: str = "none",
    loss_scale_mm: float = 1.0,
    rotation_scale_mm: float = 100.0,
    max_iterations: int = 100,
    min_axis_spread_deg: float = 1.0,
    max_angle_mismatch_deg: float = 5.0,
    max_screw_mismatch_mm: float = 10.0,
    rigidity_tolerance: float = 1e-6,
    refine_model: str = "ml",
    outlier_loss: str = "huber",
    outlier_threshold: float = 4.1,
    noise_rounds: int = 5,
    anisotropic_tracker: bool = True,
) -> AxzbResult: ...
