"""The renderer-neutral scene model: tessellated shapes, materials, textures, lights, scene scripts.

A scene script builds a :class:`Scene`; both renderers and the ground-truth ray caster consume
the same world-space triangles (:attr:`SceneObject.mesh`)::

    from lfsynth.synthesis.scene import Scene, shapes, materials, textures, transform
    scene = Scene("example")
    scene.add("wall", shapes.rectangle(2, 2), materials.Diffuse(textures.noise(seed=1)),
              transform(translate=(0, 0, 3), rotate_deg=(180, 0, 0)))
"""

from lfsynth._renamed import moved_child
from lfsynth.core.mesh import TriMesh, load_mesh
from lfsynth.synthesis.scene import lights, materials, shapes, textures
from lfsynth.synthesis.scene.model import Scene, SceneObject
from lfsynth.synthesis.scene.transforms import look_at, transform

__all__ = [
    "Scene",
    "SceneObject",
    "TriMesh",
    "load_mesh",
    "lights",
    "materials",
    "shapes",
    "textures",
    "look_at",
    "transform",
]


def __getattr__(name: str):
    """Children of this package's lfsynth 0.1 name that moved (deprecated aliases)."""
    return moved_child(__name__, name)
