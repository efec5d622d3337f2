"""Robust CoM regions of multi-contact static equilibrium.

Implements Audren & Kheddar, "3D robust stability polyhedron in
multi-contact", IEEE T-RO 2018: the static stability polygon (section II),
the robust polyhedron P by recursive projection, bounds and prism
intersection (sections III, V), point testing (VII), morphing (VIII-B) and
robust polygons at a height (VIII-C). Units: m, kg, m/s^2, N; H-reps are
``A x <= b``.

Typical use::

    from robust_region import Stance, Contact, lozenge, robust_polyhedron
    stance = Stance(mass, gravity, contacts, com_ball=..., force_limit=...)
    P = robust_polyhedron(stance, lozenge(1.0, stance.gravity))
    P.contains(points)  # inner approximation: certified robust CoMs
"""

#: Version of the robust-posegen distribution (robust_region, posegen,
#: robots).
__version__ = "0.2.0"

from .accelerations import (
    AccelerationSet,
    ball,
    explicit,
    lozenge,
    square,
    static,
)
from .contacts import Contact
from .exceptions import (
    EmptyRegionError,
    ForceLimitTooLooseError,
    FormatError,
    GeometryError,
    InfeasibleError,
    InvalidInputError,
    NoEquilibriumError,
    ProblemTooLargeError,
    RobustRegionError,
    SolverError,
    UnboundedRegionError,
)
from .feasibility import equilibrium_slack, is_in_equilibrium
from .io import load_region, load_stance, save_region, save_stance
from .margin import robustness_margin, signed_distance, static_margin
from .morphing import (
    interpolate_keypoints,
    minkowski_combination,
    morph_polyhedra,
)
from .polygon import Polygon
from .polyhedron import (
    Polyhedron,
    polyhedron_from_halfspaces,
    polyhedron_from_vertices,
    symmetric_difference,
)
from .region import (
    Region,
    bounds_polyhedron,
    robust_polygon,
    robust_polyhedron,
    static_polygon,
)
from .sampling import SamplingResult, naive_classify, sample_validation
from .stance import ComBall, Stance
from .testing import ClassificationResult, classify_points
from .update import TrackedRegion, track_polyhedron, update_polyhedron

__all__ = [
    "AccelerationSet",
    "ClassificationResult",
    "ComBall",
    "Contact",
    "EmptyRegionError",
    "ForceLimitTooLooseError",
    "FormatError",
    "GeometryError",
    "InfeasibleError",
    "InvalidInputError",
    "NoEquilibriumError",
    "Polygon",
    "Polyhedron",
    "ProblemTooLargeError",
    "Region",
    "RobustRegionError",
    "SamplingResult",
    "SolverError",
    "Stance",
    "TrackedRegion",
    "UnboundedRegionError",
    "__version__",
    "ball",
    "bounds_polyhedron",
    "classify_points",
    "equilibrium_slack",
    "explicit",
    "interpolate_keypoints",
    "is_in_equilibrium",
    "load_region",
    "load_stance",
    "lozenge",
    "minkowski_combination",
    "morph_polyhedra",
    "naive_classify",
    "polyhedron_from_halfspaces",
    "polyhedron_from_vertices",
    "robust_polygon",
    "robust_polyhedron",
    "robustness_margin",
    "sample_validation",
    "save_region",
    "save_stance",
    "signed_distance",
    "square",
    "static",
    "static_margin",
    "static_polygon",
    "symmetric_difference",
    "track_polyhedron",
    "update_polyhedron",
]
