"""Fast collision geometry: one capsule per link, analytic distances, a default pair list.

* :mod:`.fitting` — a link's URDF geometry (meshes, boxes, cylinders, spheres) as balls, and
  the capsule that encloses it (principal axes refined by a direction search);
* :mod:`.distance` — pure vectorised kernels: segment–segment closest points, capsule–plane,
  capsule–box/cylinder through coal, point–box gaps;
* :mod:`.cache` — the fitted capsules and the sampled pair distances, written once to a file
  next to the robot file (or a per-user cache folder), keyed by the content hash;
* :mod:`.model` — :class:`CapsuleModel`: the capsules on a :class:`RobotModel` and the default
  pair list (one rigid body, adjacent links, the SRDF's disabled pairs and pairs that never
  come near over random joint samples left out);
* :mod:`.query` — :class:`CollisionQuery`: per tick, the closest pairs with their witness
  points, and the Jacobian rows of their distances.
"""

from cartesio_cli.robot.collision.model import CapsuleModel, capsule_model
from cartesio_cli.robot.collision.query import ActivePairs, CollisionQuery, Obstacle

__all__ = ["ActivePairs", "CapsuleModel", "CollisionQuery", "Obstacle", "capsule_model"]
