"""What the lux tests share: scenes with a point source, the isotropic IES file."""

import json

import numpy as np


LM_PER_W = 683.0  # the candela's definition (lm/W at 540 THz), written here independently of the code


def inverse_square_cosine(intensity_cd, source, points, normal):
    """``E = I cos / d^2`` (lx), zero where the source is behind the surface; ``intensity_cd`` per point."""
    d = source - points
    dist = np.linalg.norm(d, axis=-1)
    cos = np.clip(d @ normal / dist, 0, None)
    return intensity_cd * cos / dist ** 2


SCENE_XML = """<scene version="3.0.0">
    <emitter type="point"><point name="position" x="0" y="0" z="3"/><float name="intensity" value="{w}"/></emitter>
    <shape type="rectangle"><transform name="to_world"><scale x="6" y="6"/></transform></shape>
</scene>
"""


def strict_json(text):
    def refuse(name):
        raise ValueError(f'non-standard JSON constant {name}')
    return json.loads(text, parse_constant=refuse)
